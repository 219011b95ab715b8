"""Shared helpers for the detect / segment / score / reconstruct tests: task specs and cached twins."""
from functools import lru_cache

from twinframe.core.artifacts import TaskSpec
from twinframe.flows.pipelines.slots import default_backend
from twinframe.tasks.twin import TwinConfig, make_twins

FEATURE_TYPES = {"striking_face": "plane", "bottom": "plane", "opening": "plane", "tip": "vertex",
                 "cutting_edge": "edge", "blade": "plane", "dispensing_top": "plane", "chuck_tip": "vertex"}


def spec_for(tool: str, target: str, feature_key: str) -> TaskSpec:
    return TaskSpec(request=f"use the {tool} on the {target}", task_id=f"{tool}_{target}", tool=tool, target=target,
                    action="using", feature=feature_key.replace("_", " "), feature_key=feature_key,
                    feature_type=FEATURE_TYPES[feature_key], image_prompt="",
                    detection_query=f"Where is 'the part of the {tool} that meets the {target}' in the image?")


@lru_cache(maxsize=8)
def twins_for(tool: str, target: str, feature_key: str, seed: int = 0, size: int = 256):
    return make_twins(spec_for(tool, target, feature_key), TwinConfig(seed=seed, image_size_px=size), default_backend('twin'))


