"""Motion plans for the arm: home -> pre-approach -> approach -> retreat -> home, every pose solved by
inverse kinematics and every command checked (hardware.arm.safety) before the plan is returned."""
from __future__ import annotations

from typing import Optional

import numpy as np

from twinframe.core.artifacts import FeatureFrame
from twinframe.core.errors import SafetyError
from twinframe.hardware.arm.kinematics import BRANCH_NAMES, fk, ik_tilted
from twinframe.hardware.arm.model import ArmModel
from twinframe.hardware.arm.safety import (
    JointCommand,
    JointPlan,
    MotionConfig,
    check_commands,
    fmt_vector,
    interpolate_servo,
    limits_of,
)
from twinframe.hardware.arm.servo import joint_to_servo, quantize_servo, servo_to_joint

__all__ = ["MotionConfig", "JointPlan", "JointCommand", "plan_from_frame", "plan_to_point"]


def plan_from_frame(frame: FeatureFrame, model: ArmModel, cfg: MotionConfig = MotionConfig()) -> JointPlan:
    """A plan that approaches the frame's origin against its z axis, tool x along the frame's x.

    The frame is in the capture's coordinates (camera2base applies) unless frame.frame_name is "base".
    """
    T = frame.matrix()
    if frame.frame_name != "base":
        T = np.asarray(cfg.camera2base, np.float64) @ T
    return _plan(T[:3, 3], T[:3, 2], T[:3, 0], "frame", model, cfg)


def plan_to_point(target_base: np.ndarray, model: ArmModel, cfg: MotionConfig = MotionConfig(),
                  normal_base: np.ndarray = (0.0, 0.0, 1.0), standoff_m: Optional[float] = None) -> JointPlan:
    """A plan that points the tool at target_base (3,) m on a surface with outward normal_base (3,),
    stopping standoff_m out along the normal (default cfg.contact_offset_m); the roll is kept from home."""
    if standoff_m is not None:
        cfg = cfg.model_copy(update={"contact_offset_m": standoff_m})
    n = np.asarray(normal_base, np.float64)
    return _plan(np.asarray(target_base, np.float64), n / np.linalg.norm(n), None, "point", model, cfg)


# ---------------------------------------------------------------- private

def _plan(origin: np.ndarray, z: np.ndarray, x_axis: Optional[np.ndarray], source: str,
          model: ArmModel, cfg: MotionConfig) -> JointPlan:
    if not (np.isfinite(origin).all() and np.isfinite(z).all() and (x_axis is None or np.isfinite(x_axis).all())):
        raise SafetyError(f"plan: the {source} target is not finite (origin {fmt_vector(origin)} m, direction "
                          f"{fmt_vector(z)}); nothing was sent. Check the {source} that produced it "
                          f"(`twinframe artifacts show latest/{'frame.frame' if source == 'frame' else 'centroid.target'}`).")
    home_name = cfg.home_pose or model.home_pose
    home = quantize_servo(model.pose_servo_deg(home_name))
    gripper = model.gripper.pointing_deg if cfg.gripper_deg is None else cfg.gripper_deg
    retreat = cfg.approach_offset_m if cfg.retreat_offset_m is None else cfg.retreat_offset_m
    names = ["pre_approach", "approach", "retreat"]
    points = origin[None, :] + np.array([cfg.approach_offset_m, cfg.contact_offset_m, retreat])[:, None] * z[None, :]
    want = -z
    q_home = servo_to_joint(model, home)
    q, used, residual, branch = _solve_each(model, points, names, want, x_axis, q_home, cfg)
    key = _quantize_inside(model, joint_to_servo(model, q, gripper))
    seq_names, seq = [home_name], [home]
    for name, s in zip(names + [home_name], list(key) + [home]):
        if cfg.interpolate:
            steps = interpolate_servo(seq[-1], s, cfg.max_step_deg)
            seq_names += [f"{name}.via{i + 1}" for i in range(len(steps) - 1)] + [name]
            seq += list(steps)
        else:
            seq_names.append(name)
            seq.append(s)
    servo = np.array(seq)
    check_commands(servo, seq_names, model, cfg)
    qs = servo_to_joint(model, servo)
    tips = fk(model, qs)[:, :3, 3]
    targets = {n: p for n, p in zip(names, points)}
    cmds = [JointCommand(pose=n, joint_rad=[float(v) for v in qs[i]], servo_deg=[float(v) for v in servo[i]],
                         time_ms=cfg.move_time_ms,
                         target_base_m=[float(v) for v in targets[n]] if n in targets else None,
                         tool_point_base_m=[float(v) for v in tips[i]]) for i, n in enumerate(seq_names)]
    return JointPlan(arm=model.name, source=source, target_base_m=[float(v) for v in origin],
                     approach_dir_base=[float(v) for v in want], tool_dir_base=[float(v) for v in used],
                     orientation_residual_deg=float(np.degrees(residual)), branch=branch,
                     commands=cmds, limits=limits_of(cfg))


def _solve_each(model, points, names, want, x_axis, q_home, cfg):
    """IK for the pre-approach, approach and retreat points in turn, each with its smallest tilt,
    each branch chosen nearest the pose before (home first)."""
    q_prev, qs, used, residual, branch = q_home, [], None, 0.0, ""
    for name, p in zip(names, points):
        res = ik_tilted(model, p, want, q_prev, cfg.max_tilt_deg, cfg.tilt_step_deg, x_axis)
        if not bool(res.success):
            raise SafetyError(f"plan: no joint solution for pose {name!r} at {fmt_vector(p)} m (base frame), even with the "
                              f"tool tilted up to {cfg.max_tilt_deg:g} deg in the arm's plane: {res.reason()}. Nothing "
                              f"was sent; move the target, lower approach_offset_m or raise max_tilt_deg.")
        q_prev = res.q
        qs.append(res.q)
        if name == "approach":
            used, residual, branch = res.tool_dir, float(res.orientation_residual_rad), BRANCH_NAMES[int(res.branch)]
    return np.array(qs), used, residual, branch


def _quantize_inside(model: ArmModel, servo: np.ndarray) -> np.ndarray:
    """Whole servo degrees; where rounding would cross a joint limit, take the other whole degree."""
    exact = np.asarray(servo, np.float64)
    out = quantize_servo(exact)
    lim = model.limits_rad
    q = servo_to_joint(model, out)
    outside = (q < lim[:, 0]) | (q > lim[:, 1])
    other = np.where(out > exact, np.floor(exact), np.ceil(exact))
    out[..., :5] = np.where(outside, other[..., :5], out[..., :5])
    return out


