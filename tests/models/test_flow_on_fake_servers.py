"""The feature flow with every model slot on loopback fake providers: switching slots is a few YAML lines.

Slots: interpret and score on a Claude fake (Messages API), twin on a DALL-E fake (images API), detect on a
CogVLM fake behind an OpenAI-style API, reconstruct on an SF3D fake answering a GLB; segment stays on the
offline GrabCut (SAM 2 runs locally, not over HTTP).
"""
from __future__ import annotations

import json

import numpy as np
import pytest

from tests.models.fake_providers import HEAD_X1, OBJECT_BOX, FakeProvider, backends_yaml, feature_responders
from tests.models.test_no_key_leaks import assert_no_key_anywhere
from twinframe.flows.pipelines.feature import FEATURE
from twinframe.tasks.models.foundation.anthropic_backend import ClaudeInterpreter, ClaudeScorer
from twinframe.tasks.models.foundation.openai_backend import DalleTwin
from twinframe.tasks.models.foundation.openai_compatible import CompatibleDetector
from twinframe.tasks.models.foundation.sf3d_backend import Sf3dReconstructor
from twinframe.tasks.models.offline.grabcut import GrabCutSegmenter
from twinframe.tasks.twin import TwinConfig

MODEL_STAGES = ("interpret", "twin", "detect", "segment", "score", "reconstruct")


@pytest.fixture
def fakes(key_env):
    r = feature_responders()
    with FakeProvider("anthropic", r["anthropic"], key=key_env) as a, \
            FakeProvider("openai", r["images"], key=key_env) as o, \
            FakeProvider("openai", r["cogvlm"]) as c, FakeProvider("plain", r["sf3d"]) as s:
        yield {"anthropic": a, "images": o, "cogvlm": c, "sf3d": s}


def test_model_slots_chain_in_process(fakes):
    url = {k: v.base_url for k, v in fakes.items()}
    spec = ClaudeInterpreter(ClaudeInterpreter.Settings(base_url=url["anthropic"])).interpret(
        "please put a nail in the wall")
    twins = DalleTwin(DalleTwin.Settings(base_url=url["images"] + "/v1")).make_twins(spec, TwinConfig())
    det = CompatibleDetector(CompatibleDetector.Settings(base_url=url["cogvlm"] + "/v1")).detect(twins, spec)
    x0, y0, x1, y1 = OBJECT_BOX
    for vb in det.boxes:                              # the head of the fake tool in every view
        assert vb.box_xyxy == pytest.approx((x0, y0 + 4 * vb.view, HEAD_X1, y1 + 4 * vb.view), abs=1.0)
    masks = GrabCutSegmenter().segment(twins, det)
    assert all(m is not None and m.sum() > 0.9 * (HEAD_X1 - x0) * (y1 - y0) for m in masks.masks)
    scores = ClaudeScorer(ClaudeScorer.Settings(base_url=url["anthropic"])).score(twins, masks, spec)
    assert scores.chosen == 0
    feat = Sf3dReconstructor(Sf3dReconstructor.Settings(endpoint=url["sf3d"] + "/generate")).reconstruct(
        twins, masks, scores)
    pts = feat.feature_points
    assert len(pts) > 50 and np.ptp(pts[:, 2]) < 1e-6          # one face of the box: a plane
    assert feat.feature_type == "plane" and pts[:, 0].min() > 0  # the head's side of the face


def test_feature_flow_on_fake_servers_via_the_cli(cli, fakes, tmp_path):
    stages = [s.name for s in FEATURE.stages]
    missing = [s for s in MODEL_STAGES if s not in stages]
    if missing:
        pytest.skip(f"the feature flow has no {', '.join(missing)} stage yet (flows/dag.py), so not every model "
                    "slot can be switched to a fake provider")
    urls = {k: v.base_url for k, v in fakes.items()}
    cfg = tmp_path / "run.yaml"
    cfg.write_text("flow: feature\ntask: please put a nail in the wall\n" + backends_yaml(urls, list(MODEL_STAGES)))
    first = cli("run", cfg, "--json", "--to", "reconstruct")
    assert first.returncode == 0, first.stderr
    out = json.loads(first.stdout)
    assert [(s["name"], s["status"]) for s in out["stages"]] == [(s, "ran") for s in MODEL_STAGES]
    assert out["task"]["tool"] == "hammer" and out["task"]["feature_type"] == "plane"
    assert all("modellog" in s["outputs"] for s in out["stages"] if s["name"] != "segment")
    asked = {k: len(v.requests) for k, v in fakes.items()}
    assert asked == {"anthropic": 2, "images": 4, "cogvlm": 4, "sf3d": 1}

    again = json.loads(cli("run", cfg, "--json", "--to", "reconstruct").stdout)      # remote results are cached
    assert {s["status"] for s in again["stages"]} == {"cached"}
    assert {k: len(v.requests) for k, v in fakes.items()} == asked

    reask = json.loads(cli("run", cfg, "--json", "--to", "reconstruct", "--from", "score").stdout)
    status = {s["name"]: s["status"] for s in reask["stages"]}
    assert status["score"] == "ran" and status["detect"] == "cached"                # re-asking is explicit
    assert len(fakes["anthropic"].requests) == asked["anthropic"] + 1

    stored = [p.read_bytes() for p in cli.store.rglob("*") if p.is_file()]
    assert any(b'"exchanges"' in b and b"/v1/images/generations" in b for b in stored)   # the requests were kept
    assert_no_key_anywhere([first], cli.store)                    # the fakes demanded the sentinel key


def test_pointing_flow_with_gpt4o_on_a_fake_server(cli, key_env, tmp_path):
    import cv2

    from tests.models.fake_providers import openai_chat, user_text
    from tests.models.test_no_key_leaks import assert_no_key_anywhere

    wheel = np.zeros((120, 160, 3), np.uint8)
    wheel[:60, :80], wheel[:60, 80:], wheel[60:, :80], wheel[60:, 80:] = (128, 0, 128), (255, 140, 0), \
        (0, 160, 150), (250, 220, 0)
    cv2.imwrite(str(tmp_path / "wheel.png"), cv2.cvtColor(wheel, cv2.COLOR_RGB2BGR))

    def gpt4o(req):
        return openai_chat("upper_right" if 'request: "point to the orange' in user_text(req) else "somewhere teal-ish")

    with FakeProvider("openai", gpt4o, key=key_env) as fake:
        cfg = tmp_path / "point.yaml"
        cfg.write_text("flow: pointing\ntask: point to the orange colour\ncapture:\n  image: wheel.png\n"
                       f"backends:\n  quadrant:\n    kind: openai\n    base_url: {fake.base_url}/v1\n    max_reasks: 1\n")
        r = cli("run", cfg, "--json")
        lost = cli("run", cfg, "--json", "--set", "task=point to the teal colour")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["quadrant"] == "upper_right" and len(out["target_base"]) == 3
    assert fake.requests[0].images[0].shape == (120, 160, 3)
    assert "upper_left, upper_right, lower_left, lower_right" in user_text(fake.requests[0])
    assert json.loads(lost.stdout)["quadrant"] == "not_recognized"          # outside the closed set, twice
    assert len(fake.requests) == 3
    assert_no_key_anywhere([r, lost], cli.store)
