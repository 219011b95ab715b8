"""FK/IK of the DOFBOT: round trips on seeded random joints, both elbow branches, projection, failures."""
import numpy as np
import pytest

from twinframe.hardware.arm.kinematics import BRANCH_NAMES, JOINT_LIMIT, TOO_FAR, fk, fk_points, ik, ik_tilted
from twinframe.hardware.arm.model import load_arm_model
from twinframe.hardware.arm.servo import servo_to_joint


@pytest.fixture(scope="module")
def model():
    return load_arm_model()


def _random_q(model, n, seed):
    lim = model.limits_rad
    return np.random.default_rng(seed).uniform(lim[:, 0], lim[:, 1], (n, 5))


def test_upright_pose_is_straight_up(model):
    T = fk(model, np.zeros(5))
    L = model.links
    assert np.allclose(T[:3, 3], [0, 0, L.d1_m + L.a2_m + L.a3_m + L.d5_m])
    assert np.allclose(T[:3, 2], [0, 0, 1])
    pts = fk_points(model, np.zeros(5))
    assert pts.shape == (5, 3) and np.allclose(pts[2], [0, 0, L.d1_m + L.a2_m])


def test_paper_closed_form_position_matches_dh_chain(model):
    # seed-001 Section 3.1: p = (c1 k, s1 k, d1 + a2 s2 + a3 s23 - d5 cos(234)) with DH angles
    q = _random_q(model, 200, 1)
    L, off = model.links, model.dh_array[:, 0]
    t = q + off
    t2, t23, t234 = t[:, 1], t[:, 1] + t[:, 2], t[:, 1] + t[:, 2] + t[:, 3]
    k = L.a2_m * np.cos(t2) + L.a3_m * np.cos(t23) + L.d5_m * np.sin(t234)
    z = L.d1_m + L.a2_m * np.sin(t2) + L.a3_m * np.sin(t23) - L.d5_m * np.cos(t234)
    p = np.stack([np.cos(t[:, 0]) * k, np.sin(t[:, 0]) * k, z], 1)
    assert np.allclose(fk(model, q)[:, :3, 3], p, atol=1e-12)


def test_roundtrip_recovers_random_joints_in_all_branches(model):
    q = _random_q(model, 5000, 7)
    T = fk(model, q)
    res = ik(model, T[:, :3, 3], T[:, :3, 2], q_current=q, tool_x=T[:, :3, 0])
    assert res.success.all()
    assert np.abs(res.q - q).max() < 1e-7
    assert set(np.unique(res.branch)) == {0, 1, 2, 3}          # every branch is exercised
    T2 = fk(model, res.q)
    assert np.linalg.norm(T2[:, :3, 3] - T[:, :3, 3], axis=1).max() < 1e-9
    assert np.abs(T2[:, :3, :3] - T[:, :3, :3]).max() < 1e-9
    assert np.allclose(res.orientation_residual_rad, 0, atol=1e-9)


def test_both_elbow_branches_reach_the_same_point(model):
    q_down = np.radians([10, -20, 40, -30, 0])
    T = fk(model, q_down)
    near_up = ik(model, T[:3, 3], T[:3, 2], q_current=np.radians([10, 30, -40, 10, 0]))
    near_down = ik(model, T[:3, 3], T[:3, 2], q_current=q_down)
    assert near_down.success and near_up.success
    assert BRANCH_NAMES[int(near_down.branch)] == "front/elbow_down"
    assert BRANCH_NAMES[int(near_up.branch)] == "front/elbow_up"
    assert np.sign(near_down.q[2]) == -np.sign(near_up.q[2])
    for r in (near_up, near_down):
        assert np.allclose(fk(model, r.q)[:3, 3], T[:3, 3], atol=1e-12)


def test_off_plane_direction_is_projected_and_residual_reported(model):
    q = np.radians([20, -30, 50, 10, 0])
    T = fk(model, q)
    target, reachable = T[:3, 3], T[:3, 2]
    n = np.array([-np.sin(q[0]), np.cos(q[0]), 0.0])             # normal of the arm's vertical plane
    want = reachable + 0.4 * n
    want /= np.linalg.norm(want)
    res = ik(model, target, want, q_current=q)
    assert res.success
    T2 = fk(model, res.q)
    assert np.allclose(T2[:3, 3], target, atol=1e-12)
    assert np.allclose(T2[:3, 2], reachable, atol=1e-9)
    assert np.isclose(res.orientation_residual_rad, np.arctan(0.4), atol=1e-9)


def test_unreachable_target_fails_with_reason_and_no_usable_joints(model):
    res = ik(model, np.array([[0.6, 0.0, 0.1], [0.1, 0.0, 0.2]]), np.array([0, 0, -1.0]))
    assert not res.success[0] and res.reason_code[0] == TOO_FAR
    assert np.isnan(res.q[0]).all() and res.branch[0] == -1
    assert "out of reach" in res.reason(0) and "0.1657 m" in res.reason(0)


def test_joint_limit_failure_names_the_joint_and_limit(model):
    # straight behind and low: the base would have to turn past +-90 deg or the shoulder past its limit
    res = ik(model, np.array([-0.05, 0.0, 0.02]), np.array([0, 0, -1.0]))
    assert not res.success and res.reason_code == JOINT_LIMIT
    msg = res.reason()
    assert "outside its limit" in msg and "deg" in msg and "joint" in msg


def test_batch_shape_is_kept(model):
    q = _random_q(model, 6, 3).reshape(2, 3, 5)
    T = fk(model, q)
    assert T.shape == (2, 3, 4, 4)
    res = ik(model, T[..., :3, 3], T[..., :3, 2], q_current=q)
    assert res.q.shape == (2, 3, 5) and res.success.shape == (2, 3) and len(res.reasons) == 6


def test_tilted_ik_finds_the_smallest_tilt(model):
    # pointing straight down at a far point is out of reach; a tilted tool reaches it
    target, down = np.array([0.27, 0.0, 0.05]), np.array([0, 0, -1.0])
    assert not ik(model, target, down).success
    res = ik_tilted(model, target, down, max_tilt_deg=60, step_deg=1)
    assert res.success
    T = fk(model, res.q)
    assert np.allclose(T[:3, 3], target, atol=1e-12)
    tilt = np.degrees(res.orientation_residual_rad)
    assert 0 < tilt <= 60 and np.isclose(np.degrees(np.arccos(-T[2, 2])), tilt, atol=1e-6)
    finer = ik(model, target, res.tool_dir * 0 + _tilt(down, target, np.radians(tilt - 1)))
    assert not finer.success                                    # one step less tilt does not reach


def _tilt(d, target, angle):
    er = np.array([target[0], target[1], 0]) / np.hypot(*target[:2])
    return np.cos(angle) * d + np.sin(angle) * er


def test_home_pose_is_inside_limits(model):
    q = servo_to_joint(model, model.pose_servo_deg("home"))
    lim = model.limits_rad
    assert np.all((q >= lim[:, 0]) & (q <= lim[:, 1]))
