"""Servo mapping: joint radians <-> servo degrees <-> bus-servo pulses, per the arm model's data."""
from __future__ import annotations

import numpy as np

from twinframe.hardware.arm.model import ArmModel


def joint_to_servo(model: ArmModel, q: np.ndarray, gripper_deg: float | np.ndarray) -> np.ndarray:
    """q (..., 5) float64 rad -> (..., 6) float64 servo degrees (servo 6 = gripper_deg), unrounded."""
    q = np.asarray(q, dtype=np.float64)
    sign, zero, off = _servo_params(model)
    s = np.degrees(q) * sign + zero + off
    g = np.broadcast_to(np.asarray(gripper_deg, np.float64), q.shape[:-1])[..., None]
    return np.concatenate([s, g], axis=-1)


def servo_to_joint(model: ArmModel, servo_deg: np.ndarray) -> np.ndarray:
    """(..., 6) or (..., 5) servo degrees -> (..., 5) float64 joint radians."""
    s = np.asarray(servo_deg, dtype=np.float64)[..., :5]
    sign, zero, off = _servo_params(model)
    return np.radians(sign * (s - zero - off))


def quantize_servo(servo_deg: np.ndarray) -> np.ndarray:
    """Round servo degrees to the whole degrees both wire protocols carry (round half away from zero)."""
    s = np.asarray(servo_deg, dtype=np.float64)
    return np.sign(s) * np.floor(np.abs(s) + 0.5)


def servo_to_pulse(model: ArmModel, servo_deg: np.ndarray, rounding: str = "nearest") -> np.ndarray:
    """(6,) servo degrees -> (6,) int64 pulse widths (us), with Arm_Lib's mirroring of servos 2-4.

    rounding "nearest" gives the closest pulse; "truncate" reproduces Arm_Lib's int() byte for byte.
    """
    s = np.asarray(servo_deg, dtype=np.float64)
    out = np.empty(6, dtype=np.int64)
    for i, sv in enumerate(model.servos):
        a = sv.range_deg[1] - s[i] if sv.mirrored else s[i]
        exact = sv.pulse_min_us + sv.pulse_span_us * a / sv.range_deg[1]
        out[i] = int(np.floor(exact + 0.5)) if rounding == "nearest" else int(exact)
    return out


def pulse_to_servo(model: ArmModel, servo_id: int, pulse_us: int) -> float:
    """A read-back pulse of one servo (1-6) -> servo degrees (unrounded)."""
    sv = model.servos[servo_id - 1]
    a = (pulse_us - sv.pulse_min_us) * sv.range_deg[1] / sv.pulse_span_us
    return float(sv.range_deg[1] - a if sv.mirrored else a)


def servo_ranges(model: ArmModel) -> np.ndarray:
    """(6, 2) float64 allowed servo degrees per servo."""
    return np.array([sv.range_deg for sv in model.servos], dtype=np.float64)


def _servo_params(model: ArmModel) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    sign = np.array([j.sign for j in model.joints], np.float64)
    zero = np.array([j.zero_servo_deg for j in model.joints], np.float64)
    off = np.array([j.offset_deg for j in model.joints], np.float64)
    return sign, zero, off
