"""The pointing flow through the engine: a wheel picture to the simulated arm, and the students' prompt loop."""
from __future__ import annotations

import argparse
import json
import re

import numpy as np
import pytest

from twinframe.flows import api
from twinframe.flows.cli.arm import _point
from twinframe.flows.engine.store import ArtifactStore
from twinframe.hardware.simulator import SimulatedDofbot
from twinframe.tasks.simulate.wheel_images import WheelImageParams, jpeg_bytes, render_wheel
from twinframe.tasks.wheel import WheelConfig, quadrant_centroid

FAST_ARM = {"seed_move_ms": 20, "settle_ms": 10, "read_timeout_s": 0.5, "retries": 1, "retry_backoff_s": 0.01}


@pytest.fixture
def wheel_jpg(tmp_path):
    img, truth = render_wheel(WheelImageParams(rotation_deg=8.0, cast_rgb=(1.08, 1.0, 0.9)))
    path = tmp_path / "wheel.jpg"
    path.write_bytes(jpeg_bytes(img))
    return path, truth


def test_pointing_run_sends_exactly_the_planned_commands(tmp_path, wheel_jpg):
    path, truth = wheel_jpg
    with SimulatedDofbot(seed_move_ms=20) as arm:
        cfg = {"flow": "pointing", "task": "point to the orange colour", "capture": {"image": str(path)},
               "arm": {"link": arm.tcp_url, "protocol": "seed-tcp", "execute": True, **FAST_ARM},
               "stages": {"dispatch": {"move_time_ms": 20}}}
        res = api.execute(api.load(None, data=cfg), store=ArtifactStore(tmp_path / "s"), use_prefect=False)
        moves = arm.wait_for_moves(len(res.as_json().get("dispatch", {}).get("commands", [])))
    assert res.error is None, res.error
    out = res.as_json()
    assert out["quadrant"] == truth.quadrant("orange")
    expected = quadrant_centroid(truth.quadrant("orange"), WheelConfig())        # the flow's default wheel
    np.testing.assert_allclose(out["target_base"], expected, atol=1e-9)
    assert out["dispatch"]["executed"] is True
    assert moves == [c["servo_deg"] for c in out["dispatch"]["commands"]]
    assert json.loads(json.dumps(out))["flow"] == "pointing"


def test_answer_outside_the_label_set_fails_clearly_and_nothing_moves(tmp_path, wheel_jpg):
    path, truth = wheel_jpg
    store = ArtifactStore(tmp_path / "s")
    with SimulatedDofbot(seed_move_ms=20) as arm:
        cfg = {"flow": "pointing", "task": "point to the thing over there", "capture": {"image": str(path)},
               "arm": {"link": arm.tcp_url, "execute": True, **FAST_ARM}}
        res = api.execute(api.load(None, data=cfg), store=store, use_prefect=False)
        nothing = list(arm.received)
        # the same arm settings with a task it recognizes: the link is live, so the silence above was the refusal
        ok = api.execute(api.load(None, data={**cfg, "task": "point to the orange colour"}), store=store,
                         use_prefect=False)
        moves = arm.moves()
    assert nothing == []
    assert res.summary["quadrant"] == "not_recognized"
    assert res.error is not None and "is not one of upper_left" in str(res.error)
    assert "dispatch" not in res.summary
    assert ok.error is None, ok.error
    out = ok.as_json()
    assert out["quadrant"] == truth.quadrant("orange") and out["dispatch"]["executed"] is True
    assert moves == [c["servo_deg"] for c in out["dispatch"]["commands"]] and len(moves) >= 3


@pytest.mark.slow
def test_prompt_loop_asks_again_after_not_recognized(prefect_api, tmp_path, wheel_jpg):
    path, _ = wheel_jpg
    said, asked = [], iter(["point to the blue colour", ""])
    with SimulatedDofbot(seed_move_ms=20) as arm:
        args = argparse.Namespace(request="point to that one", image=path, camera=None, server=None,
                                  link=arm.tcp_url, protocol="seed-tcp", execute=True, backend="colour",
                                  set=[f"arm.{k}={v}" for k, v in FAST_ARM.items()], store=tmp_path / "s",
                                  json=False, debug=False)
        rc = _point(args, ask=lambda prompt: next(asked), say=said.append)
        sent = re.search(r"(\d+) commands sent", said[1] if len(said) > 1 else "")
        moves = arm.wait_for_moves(int(sent.group(1)) if sent else 0)
    assert rc == 0
    assert said[0].startswith("not recognized") and "ask again" in said[0]
    assert said[1].startswith("lower left") and "sent to the arm" in said[1]
    assert f"{len(moves)} commands sent" in said[1] and len(moves) >= 5   # home, approach, ..., home
