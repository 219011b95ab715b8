"""Small synthetic inputs for the model-backend tests: a task, four tiny twin images, their masks."""
from __future__ import annotations

import numpy as np
import pytest

from twinframe.core.artifacts import Camera, Masks, TaskSpec, TwinScene, TwinSet, TwinView

SENTINEL_KEY = "sk-test-SENTINEL-5f0c2d9e7b1a"


@pytest.fixture
def spec() -> TaskSpec:
    return TaskSpec(request="please put a nail in the wall", task_id="hammer_striking_face", tool="hammer",
                    target="nail", action="hammering", feature="striking face", feature_key="striking_face",
                    feature_type="plane", image_prompt="Show only hammer and nail on a plain white background.",
                    detection_query="Where is 'the hammer surface which touches the nail' in the image?")


def tiny_twins(n: int = 4, size: int = 48) -> TwinSet:
    """Four white images, each with a dark block at a different place (view i's block starts at 4 + 4 i)."""
    views = []
    for i in range(n):
        rgb = np.full((size, size, 3), 255, np.uint8)
        rgb[8:24, 4 + 4 * i:20 + 4 * i] = (60, 60, 70)
        K = np.array([[50.0, 0, size / 2], [0, 50.0, size / 2], [0, 0, 1]])
        views.append(TwinView(rgb, Camera(K, np.eye(4), size, size)))
    return TwinSet(tuple(views), TwinScene(tool="hammer", target="nail", part_names={}, tool_parts=[],
                                           target_parts=[]))


def tiny_masks(twins: TwinSet, missing: tuple[int, ...] = ()) -> Masks:
    masks = []
    for i, v in enumerate(twins.views):
        masks.append(None if i in missing else (v.rgb[..., 0] < 128))
    return Masks(tuple(masks), tuple("no box" if i in missing else "" for i in range(len(masks))), "test")


@pytest.fixture
def twins() -> TwinSet:
    return tiny_twins()


@pytest.fixture
def key_env(monkeypatch):
    """The sentinel key in the variables the backends read by default."""
    for name in ("ANTHROPIC_API_KEY", "OPENAI_API_KEY", "TWINFRAME_TEST_KEY"):
        monkeypatch.setenv(name, SENTINEL_KEY)
    return SENTINEL_KEY


FAST = {"timeout_s": 2.0, "max_retries": 2, "max_reasks": 1, "backoff_s": 0.01, "max_backoff_s": 0.05}
