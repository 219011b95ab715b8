"""OpenAI (chat with images, images API) and OpenAI-compatible backends against loopback servers."""
from __future__ import annotations

import json

import numpy as np
import pytest

from tests.models.conftest import FAST, tiny_masks
from tests.models.fake_providers import FakeProvider, Reply, openai_chat, openai_images, rate_limited, user_text
from twinframe.core.artifacts import TwinSet
from twinframe.core.errors import PipelineError
from twinframe.tasks.models.foundation.openai_backend import (
    DalleTwin,
    OpenAIDetector,
    OpenAIInterpreter,
    OpenAIQuadrant,
    OpenAIScorer,
)
from twinframe.tasks.models.foundation.openai_compatible import CompatibleDetector
from twinframe.tasks.models.foundation.prompts import PAPER_EXAMPLE_ANSWER
from twinframe.tasks.twin import TwinConfig


def _make(cls, fake, **kw):
    return cls(cls.Settings(base_url=fake.base_url + "/v1", **{**FAST, **kw}))


def test_interpret_over_chat_completions(key_env):
    with FakeProvider("openai", lambda r: openai_chat(json.dumps(PAPER_EXAMPLE_ANSWER)), key=key_env) as fake:
        spec = _make(OpenAIInterpreter, fake).interpret("please put a nail in the wall")
    (req,) = fake.requests
    assert req.path == "/v1/chat/completions" and req.headers["authorization"] == f"Bearer {key_env}"
    assert req.json["model"] == "gpt-4o" and req.json["response_format"] == {"type": "json_object"}
    assert req.json["messages"][0]["role"] == "system"
    assert spec.feature_key == "striking_face" and spec.backend == "openai:gpt-4o"


def test_detector_asks_the_relation_query_per_view_and_converts_boxes(key_env, twins, spec):
    def answer(req):
        img = req.images[0]
        ys, xs = np.nonzero(img[..., 0] < 128)          # the fake "model" finds the dark block
        h, w = img.shape[:2]
        box = [round(xs.min() / w * 1000), round(ys.min() / h * 1000), round((xs.max() + 1) / w * 1000),
               round((ys.max() + 1) / h * 1000)]
        if xs.min() == 12:                              # view 2: "not visible"
            return openai_chat(json.dumps({"found": False, "box": None, "reason": "hidden"}))
        return openai_chat(json.dumps({"found": True, "box": box, "confidence": 0.8, "reason": "the face"}))

    with FakeProvider("openai", answer, key=key_env) as fake:
        det = _make(OpenAIDetector, fake).detect(twins, spec)
    assert len(fake.requests) == 4
    assert spec.detection_query in user_text(fake.requests[0]) and "0-1000" in user_text(fake.requests[0])
    b = {vb.view: vb for vb in det.boxes}
    assert b[0].box_xyxy == pytest.approx((4, 8, 20, 24), abs=0.1) and b[0].confidence == 0.8
    assert b[3].box_xyxy == pytest.approx((16, 8, 32, 24), abs=0.1)
    assert b[2].box_xyxy is None and b[2].reason == "hidden"
    assert det.query.startswith(spec.detection_query)


def test_scorer_and_quadrant_over_chat(key_env, twins, spec):
    reply = {"candidates": [{"view": v, "score": s, "reason": "r"} for v, s in ((0, 2), (1, 8), (2, 8), (3, 5))]}
    with FakeProvider("openai", lambda r: openai_chat(json.dumps(reply)), key=key_env) as fake:
        scores = _make(OpenAIScorer, fake).score(twins, tiny_masks(twins), spec)
    assert scores.chosen == 1                       # a tie goes to the first view
    assert len(fake.requests[0].images) == 4
    with FakeProvider("openai", lambda r: openai_chat("lower_right"), script=(rate_limited("openai"),),
                      key=key_env) as fake:
        assert _make(OpenAIQuadrant, fake).quadrant(np.zeros((16, 16, 3), np.uint8), "yellow") == "lower_right"
    assert "response_format" not in fake.requests[-1].json


def test_dalle_twin_makes_four_images_with_nominal_cameras(key_env, spec):
    rng = np.random.default_rng(0)

    def answer(req):
        assert req.json["response_format"] == "b64_json" and req.json["n"] == 1
        return openai_images([rng.integers(0, 255, (96, 96, 3), dtype=np.uint8)])

    with FakeProvider("openai", answer, key=key_env) as fake:
        backend = _make(DalleTwin, fake)
        twins = backend.make_twins(spec, TwinConfig(image_size_px=64))
    assert len(fake.requests) == 4 and fake.requests[0].path == "/v1/images/generations"
    assert fake.requests[0].json["prompt"] == spec.image_prompt and fake.requests[0].json["model"] == "dall-e-3"
    assert [v.rgb.shape for v in twins.views] == [(64, 64, 3)] * 4
    v = twins.views[0]
    assert v.depth is None and v.part_id is None and np.allclose(v.camera.cam2world, np.eye(4))
    assert v.camera.K[0, 2] == 32 and twins.scene.tool == "hammer" and twins.scene.part_names == {}
    assert TwinSet.from_parts(twins.parts()).views[3].rgb.shape == (64, 64, 3)    # round trip
    assert all(len(e["reply"]["data"][0]["b64_json"]["sha256"]) == 64 for e in backend.exchanges)


def test_dalle_twin_without_images_fails_clearly(key_env, spec):
    with FakeProvider("openai", lambda r: Reply(200, {"created": 0, "data": []}), key=key_env) as fake:
        with pytest.raises(PipelineError, match="answered without images"):
            _make(DalleTwin, fake).make_twins(spec, TwinConfig())


@pytest.mark.parametrize("reply, expected", [
    ("[[083,167,417,500]]", (4.0, 8.0, 20.0, 24.0)),                                   # CogVLM
    ("<ref>the face</ref><box>(83,167),(417,500)</box>", (4.0, 8.0, 20.0, 24.0)),        # Qwen-VL
    ('[{"bbox_2d": [4, 8, 20, 24], "label": "face"}]', (4.0, 8.0, 20.0, 24.0)),          # Qwen2.5-VL, pixels
])
def test_compatible_detector_parses_grounding_formats(monkeypatch, twins, spec, reply, expected):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with FakeProvider("openai", lambda r: openai_chat(reply, "cogvlm2")) as fake:
        det = _make(CompatibleDetector, fake).detect(twins, spec)
    req = fake.requests[0]
    assert "authorization" not in req.headers            # no key configured, none sent
    assert req.json["model"] == "cogvlm2" and "max_tokens" in req.json and "response_format" not in req.json
    assert user_text(req).startswith("Where is 'the hammer surface which touches the nail' in the image?")
    assert det.boxes[0].box_xyxy == pytest.approx(expected, abs=0.05)
    assert det.backend == "openai-compatible:cogvlm2"


def test_compatible_detector_reasks_then_fails_showing_the_reply(twins, spec):
    script = (openai_chat("The striking face is on the left."),)
    with FakeProvider("openai", lambda r: openai_chat("[[083,167,417,500]]"), script=script) as fake:
        det = _make(CompatibleDetector, fake).detect(twins, spec)
    assert det.boxes[0].box_xyxy is not None and len(fake.requests) == 5
    assert "[[x0,y0,x1,y1]]" in fake.requests[1].json["messages"][-1]["content"]
    with FakeProvider("openai", lambda r: openai_chat("I cannot tell.")) as fake:
        with pytest.raises(PipelineError, match=r"detect view 0 \(openai-compatible cogvlm2\).*I cannot tell"):
            _make(CompatibleDetector, fake).detect(twins, spec)


def test_compatible_detector_with_a_key_sends_it(monkeypatch, twins, spec):
    monkeypatch.setenv("TWINFRAME_TEST_KEY", "local-key")
    with FakeProvider("openai", lambda r: openai_chat("none"), key="local-key") as fake:
        det = _make(CompatibleDetector, fake, api_key_env="TWINFRAME_TEST_KEY").detect(twins, spec)
    assert all(b.box_xyxy is None for b in det.boxes)
