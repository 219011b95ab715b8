"""Joint plans and the safety checks every command must pass before anything is sent: joint limits,
servo ranges, a workspace box (nothing below the table, nothing inside the base) and a per-step limit."""
from __future__ import annotations

import math
from typing import ClassVar, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator

from twinframe.core.artifacts import JsonArtifact, register_type
from twinframe.core.errors import SafetyError
from twinframe.core.geometry import require_rigid
from twinframe.hardware.arm.kinematics import fk_points
from twinframe.hardware.arm.model import ArmModel
from twinframe.hardware.arm.servo import quantize_servo, servo_ranges, servo_to_joint

# a camera above the workspace looking straight down, image top towards +x: calibrate for your set-up
_CAMERA2BASE = ((0.0, -1.0, 0.0, 0.20), (-1.0, 0.0, 0.0, 0.0), (0.0, 0.0, -1.0, 0.45), (0.0, 0.0, 0.0, 1.0))


class MotionConfig(BaseModel):
    """How to move to a target and the limits every command is checked against."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    approach_offset_m: float = Field(0.05, ge=0)      # pre-approach: this far out along the frame's z
    contact_offset_m: float = Field(0.0, ge=0)        # approach: this far out along z (0 = on the origin)
    retreat_offset_m: Optional[float] = Field(None, ge=0)   # default: approach_offset_m
    max_step_deg: float = Field(30.0, gt=0)           # largest change of any servo between two commands
    interpolate: bool = True                          # split longer moves into steps within max_step_deg
    move_time_ms: int = Field(1000, ge=0, le=4095)    # per command (the seed-tcp server always takes 2000)
    max_tilt_deg: float = Field(30.0, ge=0, le=90)    # may tilt the tool this much in the arm's plane to reach
    tilt_step_deg: float = Field(1.0, gt=0)
    workspace_min_m: tuple[float, float, float] = (-0.35, -0.35, 0.01)   # z: 1 cm above the table
    workspace_max_m: tuple[float, float, float] = (0.35, 0.35, 0.50)
    base_keepout_radius_m: float = Field(0.06, ge=0)  # the base housing: a cylinder around the yaw axis
    base_keepout_height_m: float = Field(0.0925, ge=0)   # URDF base to joint 1
    camera2base: tuple[tuple[float, float, float, float], ...] = _CAMERA2BASE
    gripper_deg: Optional[float] = None               # default: the arm model's pointing gripper angle
    home_pose: Optional[str] = None                   # default: the arm model's home pose

    @field_validator("camera2base")
    @classmethod
    def _rigid(cls, v):
        return require_rigid(v)


class JointCommand(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    pose: str                        # home | pre_approach | approach | retreat | a "via" step
    joint_rad: list[float]           # (5,) the joint angles the servo command means
    servo_deg: list[float]           # (6,) whole servo degrees as sent
    time_ms: int
    target_base_m: Optional[list[float]] = None   # the tool point this pose was solved for
    tool_point_base_m: list[float]                 # FK of the command (after rounding to whole degrees)


class PlanLimits(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    max_step_deg: float
    workspace_min_m: tuple[float, float, float]
    workspace_max_m: tuple[float, float, float]
    base_keepout_radius_m: float
    base_keepout_height_m: float


class JointPlan(JsonArtifact):
    """A checked motion plan in servo commands (`dispatch.commands` of the JSON contract, docs/design.md)."""

    type_name: ClassVar[str] = "jointplan"
    arm: str
    source: Literal["frame", "point"]
    target_base_m: list[float]            # (3,) the frame origin or pointed-at point, base frame
    approach_dir_base: list[float]        # (3,) the wanted tool direction (minus the frame's z)
    tool_dir_base: list[float]            # (3,) the tool direction used at the approach pose
    orientation_residual_deg: float       # angle between the two
    branch: str
    commands: list[JointCommand]
    limits: PlanLimits


register_type(JointPlan)


def check_commands(servo_deg: np.ndarray, poses: list[str], model: ArmModel, cfg: MotionConfig,
                   previous_deg: Optional[np.ndarray] = None) -> None:
    """Raise SafetyError, naming the pose, joint and limit, unless every command (K, 6) servo degrees
    is inside the servo ranges and joint limits, keeps the arm in the workspace box and out of the
    base, and moves no servo more than max_step_deg from the command before (or from previous_deg)."""
    s = np.atleast_2d(np.asarray(servo_deg, np.float64))
    rng = servo_ranges(model)
    lim = np.degrees(model.limits_rad)
    q = servo_to_joint(model, s)
    for k in range(len(s)):
        where = f"command {k} (pose {poses[k]!r}, servo_deg {fmt_vector(s[k])})"
        for i in range(6):
            if not rng[i, 0] <= s[k, i] <= rng[i, 1]:
                raise SafetyError(f"safety: {where}: servo {i + 1} at {s[k, i]:g} deg is outside its range "
                                  f"[{rng[i, 0]:g}, {rng[i, 1]:g}] deg; nothing was sent. Re-plan with a reachable target.")
        qd = np.degrees(q[k])
        for j in range(5):
            if not lim[j, 0] - 1e-9 <= qd[j] <= lim[j, 1] + 1e-9:
                raise SafetyError(f"safety: {where}: joint {j + 1} ({model.joints[j].name}) at {qd[j]:.2f} deg is outside "
                                  f"its limit [{lim[j, 0]:.2f}, {lim[j, 1]:.2f}] deg; nothing was sent. "
                                  f"Re-plan with a reachable target or fix the arm model's limits.")
    prev = None if previous_deg is None else np.asarray(previous_deg, np.float64)
    for k in range(len(s)):
        if prev is not None:
            step = np.abs(s[k] - prev)
            i = int(np.argmax(step))
            if step[i] > cfg.max_step_deg + 1e-9:
                raise SafetyError(f"safety: command {k} (pose {poses[k]!r}): servo {i + 1} would move {step[i]:.1f} deg in one "
                                  f"step (from {prev[i]:g} to {s[k, i]:g}), over the per-step limit max_step_deg = "
                                  f"{cfg.max_step_deg:g}; nothing was sent. Enable interpolate or raise max_step_deg.")
            # the path between two commands: check a few intermediate servo positions too
            fr = np.array([0.25, 0.5, 0.75])[:, None]
            _check_workspace(prev + fr * (s[k] - prev), [f"{poses[k]} (on the way)"] * 3, model, cfg)
        _check_workspace(s[k:k + 1], [poses[k]], model, cfg)
        prev = s[k]


def check_plan(plan: JointPlan, model: ArmModel, cfg: MotionConfig) -> None:
    """Re-check every command of a plan (defence in depth before dispatch)."""
    if plan.arm != model.name:
        raise SafetyError(f"safety: the plan was made for arm {plan.arm!r}, not {model.name!r}; nothing was sent.")
    if not plan.commands:
        raise SafetyError("safety: the plan has no commands; nothing was sent.")
    check_commands(np.array([c.servo_deg for c in plan.commands]), [c.pose for c in plan.commands], model, cfg)


def limits_of(cfg: MotionConfig) -> PlanLimits:
    return PlanLimits(max_step_deg=cfg.max_step_deg, workspace_min_m=cfg.workspace_min_m,
                      workspace_max_m=cfg.workspace_max_m, base_keepout_radius_m=cfg.base_keepout_radius_m,
                      base_keepout_height_m=cfg.base_keepout_height_m)


def config_from_limits(limits: PlanLimits) -> MotionConfig:
    return MotionConfig(**limits.model_dump())


def interpolate_servo(a: np.ndarray, b: np.ndarray, max_step_deg: float) -> np.ndarray:
    """Whole-degree servo commands (n, 6) from a (exclusive) to b (inclusive), no step over max_step_deg."""
    a, b = np.asarray(a, np.float64), np.asarray(b, np.float64)
    n = max(1, int(math.ceil(np.max(np.abs(b - a)) / max_step_deg - 1e-9)))
    steps = quantize_servo(a + (b - a) * (np.arange(1, n + 1)[:, None] / n))
    steps[-1] = b
    return steps


# ---------------------------------------------------------------- private

def _check_workspace(servo: np.ndarray, poses: list[str], model: ArmModel, cfg: MotionConfig) -> None:
    q = servo_to_joint(model, servo)
    pts = fk_points(model, q)                                             # (n, 5, 3)
    t = np.linspace(0.0, 1.0, 5)[None, None, :, None]
    seg = pts[:, 1:-1, None, :] + t * (pts[:, 2:, None, :] - pts[:, 1:-1, None, :])   # shoulder->elbow->wrist->tip
    names = ("upper arm", "forearm", "gripper")
    lo, hi = np.array(cfg.workspace_min_m), np.array(cfg.workspace_max_m)
    for k in range(len(servo)):
        for li in range(3):
            for p in seg[k, li]:
                bad = np.flatnonzero((p < lo - 1e-9) | (p > hi + 1e-9))
                if len(bad):
                    a = int(bad[0])
                    axis = "xyz"[a]
                    side = "below the workspace floor (the table)" if a == 2 and p[a] < lo[a] else "outside the workspace box"
                    raise SafetyError(f"safety: pose {poses[k]!r} (servo_deg {fmt_vector(servo[k])}): the {names[li]} reaches "
                                      f"{axis} = {p[a]:.4f} m, {side} [{lo[a]:g}, {hi[a]:g}] m; nothing was sent. "
                                      f"Re-plan the target or widen workspace_min_m / workspace_max_m.")
                if np.hypot(p[0], p[1]) < cfg.base_keepout_radius_m and p[2] < cfg.base_keepout_height_m and li > 0:
                    raise SafetyError(f"safety: pose {poses[k]!r} (servo_deg {fmt_vector(servo[k])}): the {names[li]} enters the "
                                      f"base keep-out (radius {cfg.base_keepout_radius_m:g} m, height "
                                      f"{cfg.base_keepout_height_m:g} m) at {fmt_vector(p)} m; nothing was sent.")



def fmt_vector(v) -> str:
    return "[" + ", ".join(f"{float(x):.4g}" for x in np.ravel(v)) + "]"
