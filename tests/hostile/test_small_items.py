"""Small hostile inputs: non-finite arm targets, numpy warnings from a noise picture."""
from __future__ import annotations

import json

import numpy as np
import pytest

from twinframe.core.errors import SafetyError
from twinframe.hardware.arm import kinematics as kin
from twinframe.hardware.arm.model import load_arm_model
from twinframe.tasks.motion import plan_to_point


@pytest.fixture(scope="module")
def arm():
    return load_arm_model()


@pytest.mark.parametrize("pos,direction", [([np.nan, 0.1, 0.2], [1.0, 0, 0]), ([0.2, np.inf, 0.2], [1.0, 0, 0]),
                                           ([0.2, 0.1, 0.2], [np.nan, 0, 0]), ([0.2, 0.1, 0.2], [-np.inf, 0, 1])])
def test_ik_names_a_non_finite_target_not_a_joint_limit(arm, pos, direction):
    with np.errstate(all="raise"):                    # and no numpy warning escapes
        for res in (kin.ik(arm, np.array(pos), np.array(direction)),
                    kin.ik_tilted(arm, np.array(pos), np.array(direction))):
            assert not bool(res.success) and np.isnan(res.q).all()
            assert res.reason() == ("the target is not finite: its position or tool direction holds NaN or an "
                                    "infinite value")


def test_ik_of_a_batch_flags_only_the_bad_rows(arm):
    good = kin.fk(arm, np.zeros(5))[:3, 3]
    res = kin.ik(arm, np.array([good, [np.nan, 0, 0]]), np.array([[0.0, 0, -1]] * 2))
    assert res.reasons[1].startswith("the target is not finite") and not res.reasons[0].startswith("the target")


def test_a_plan_to_a_nan_point_is_refused_before_any_ik(arm):
    with pytest.raises(SafetyError, match=r"the point target is not finite \(origin \[nan, 0, 0.2\] m") as err:
        plan_to_point(np.array([np.nan, 0.0, 0.2]), arm)
    assert "nothing was sent" in str(err.value) and "joint" not in str(err.value)


def test_numpy_warnings_of_a_noise_picture_stay_off_the_terminal(cli, tmp_path):
    import cv2
    cv2.imwrite(str(tmp_path / "noise.png"), np.random.default_rng(0).integers(0, 256, (480, 640, 3), np.uint8))
    cfg = tmp_path / "point.yaml"
    cfg.write_text("flow: pointing\ntask: point to the orange colour\ncapture:\n  image: noise.png\n")
    r = cli("run", cfg, "--json", timeout=120)
    assert r.returncode == 1 and "not_recognized" in r.stderr
    assert "Warning" not in r.stderr and "nanmedian" not in r.stderr, r.stderr
    record = json.loads(next((cli.store / "runs").glob("*.json")).read_text())
    quadrant = next(s for s in record["stages"] if s["name"] == "quadrant")
    assert any("All-NaN slice" in w for w in quadrant["warnings"])       # kept for whoever looks into the run
