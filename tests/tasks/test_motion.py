"""Motion plans and the safety checks: order of poses, step limit, workspace, joint limits, artifacts."""
import numpy as np
import pytest

from twinframe.core.artifacts import ARTIFACT_TYPES, FeatureFrame
from twinframe.core.errors import SafetyError
from twinframe.hardware.arm.kinematics import fk
from twinframe.hardware.arm.model import load_arm_model
from twinframe.hardware.arm.safety import JointPlan, MotionConfig, check_commands, check_plan
from twinframe.tasks.motion import plan_from_frame, plan_to_point


@pytest.fixture(scope="module")
def model():
    return load_arm_model()


def _frame(origin, name="base"):
    return FeatureFrame(feature_type="plane", origin=origin, x_axis=(1, 0, 0), y_axis=(0, 1, 0), z_axis=(0, 0, 1),
                        confidence=1.0, frame_name=name)


def test_plan_from_frame_goes_home_approach_retreat_home(model):
    cfg = MotionConfig()
    plan = plan_from_frame(_frame((0.12, 0.03, 0.04)), model, cfg)
    key = [c.pose for c in plan.commands if ".via" not in c.pose]
    assert key == ["home", "pre_approach", "approach", "retreat", "home"]
    servo = np.array([c.servo_deg for c in plan.commands])
    assert np.all(servo == np.round(servo))
    assert np.abs(np.diff(servo, axis=0)).max() <= cfg.max_step_deg
    by = {c.pose: c for c in plan.commands}
    tip = fk(model, np.array(by["approach"].joint_rad))[:3, 3]
    assert np.linalg.norm(tip - [0.12, 0.03, 0.04]) < 0.004            # whole-degree servo resolution
    pre = np.array(by["pre_approach"].target_base_m)
    assert np.allclose(pre, [0.12, 0.03, 0.04 + cfg.approach_offset_m])
    assert plan.approach_dir_base == [-0.0, -0.0, -1.0] or np.allclose(plan.approach_dir_base, [0, 0, -1])


def test_plan_is_a_registered_artifact_with_stable_bytes(model):
    plan = plan_from_frame(_frame((0.12, 0.03, 0.04)), model)
    parts = plan.parts()
    assert ARTIFACT_TYPES["jointplan"] is JointPlan
    again = JointPlan.from_parts(parts)
    assert again == plan and again.parts() == parts
    assert plan_from_frame(_frame((0.12, 0.03, 0.04)), model).parts() == parts


def test_camera_frame_goes_through_camera2base(model):
    cam2base = ((1.0, 0, 0, 0.10), (0, 1.0, 0, 0.0), (0, 0, 1.0, 0.0), (0, 0, 0, 1.0))
    plan = plan_from_frame(_frame((0.02, 0.03, 0.04), name="cloud"), model, MotionConfig(camera2base=cam2base))
    assert np.allclose(plan.target_base_m, [0.12, 0.03, 0.04])


def test_plan_to_point_with_standoff(model):
    plan = plan_to_point(np.array([0.23, 0.03, 0.25]), model, MotionConfig(), normal_base=(-1, 0, 0), standoff_m=0.02)
    by = {c.pose: c for c in plan.commands}
    assert np.allclose(by["approach"].target_base_m, [0.21, 0.03, 0.25])
    assert plan.source == "point" and 0 <= plan.orientation_residual_deg <= 30


def test_unreachable_target_is_refused_with_the_pose_named(model):
    with pytest.raises(SafetyError, match="no joint solution for pose 'pre_approach'.*out of reach"):
        plan_from_frame(_frame((0.5, 0.0, 0.05)), model)


def test_joint_limit_rejection_names_joint_and_limit(model):
    with pytest.raises(SafetyError, match=r"joint 4 \(wrist_pitch\) at -90.00 deg is outside its limit \[-89.95, 89.95\]"):
        check_commands(np.array([[90, 90, 90, 0, 90, 90]]), ["approach"], model, MotionConfig())
    with pytest.raises(SafetyError, match=r"servo 5 at 271 deg is outside its range \[0, 270\]"):
        check_commands(np.array([[90, 90, 90, 90, 271, 90]]), ["approach"], model, MotionConfig())


def test_workspace_rejection_below_the_table(model):
    with pytest.raises(SafetyError, match="pose 'approach'.*below the workspace floor \\(the table\\)"):
        check_commands(np.array([[90, 10, 10, 90, 90, 90]]), ["approach"], model, MotionConfig())
    with pytest.raises(SafetyError, match="outside the workspace box"):
        check_commands(np.array([[90, 60, 90, 90, 90, 90]]), ["reach"], model,
                       MotionConfig(workspace_max_m=(0.1, 0.35, 0.5)))


def test_step_rejection_names_the_limit(model):
    with pytest.raises(SafetyError, match="servo 2 would move 40.0 deg in one step.*max_step_deg = 30"):
        check_commands(np.array([[90, 90, 90, 90, 90, 90], [90, 130, 90, 90, 90, 90]]), ["home", "next"], model,
                       MotionConfig())
    with pytest.raises(SafetyError, match="per-step limit"):
        plan_from_frame(_frame((0.12, 0.03, 0.04)), model, MotionConfig(interpolate=False, max_step_deg=10))


def test_check_plan_catches_a_tampered_plan(model):
    plan = plan_from_frame(_frame((0.12, 0.03, 0.04)), model)
    cmds = list(plan.commands)
    cmds[2] = cmds[2].model_copy(update={"servo_deg": [90.0, 10.0, 10.0, 90.0, 90.0, 180.0]})
    bad = plan.model_copy(update={"commands": cmds})
    with pytest.raises(SafetyError):
        check_plan(bad, model, MotionConfig(max_step_deg=180))


def test_camera2base_must_be_rigid():
    from pydantic import ValidationError
    with pytest.raises(ValidationError, match="rigid"):
        MotionConfig(camera2base=((2.0, 0, 0, 0), (0, 1.0, 0, 0), (0, 0, 1.0, 0), (0, 0, 0, 1.0)))
