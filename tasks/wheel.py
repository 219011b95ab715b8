"""The colour wheel of the pointing task (the pointing paper): closed quadrant labels, answer validation, and the
centroid of a quadrant from the wheel's symmetry, in the arm's base frame."""
from __future__ import annotations

import math
import re

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.errors import PipelineError

QUADRANT_LABELS = ("upper_left", "upper_right", "lower_left", "lower_right")
NOT_RECOGNIZED = "not_recognized"

# (sign along the wheel's up axis, sign along its right axis) of each quadrant's centroid
_SIGNS = {"upper_left": (1, -1), "upper_right": (1, 1), "lower_left": (-1, -1), "lower_right": (-1, 1)}
_VERTICAL = {"upper": "upper", "top": "upper", "up": "upper", "lower": "lower", "bottom": "lower", "down": "lower"}
_HORIZONTAL = {"left": "left", "right": "right"}


class WheelConfig(BaseModel):
    """Where the wheel is, in the arm's base frame, and how its quadrants are seen.

    Defaults: the pointing paper's set-up, a wheel standing upright in front of the arm, facing it, fitted to
    the four pointing poses of the pointing paper's code (vlm_robotics RuedaColorEs.py) through this arm model's
    forward kinematics (tool points at about x 0.20-0.22 m, y -0.04..0.05 m, z 0.24-0.32 m).
    """

    model_config = ConfigDict(frozen=True, extra="forbid")
    centre_base_m: tuple[float, float, float] = (0.23, 0.008, 0.285)
    radius_m: float = Field(0.08, gt=0)
    normal_base: tuple[float, float, float] = (-1.0, 0.0, 0.0)   # out of the printed face, towards the arm
    up_base: tuple[float, float, float] = (0.0, 0.0, 1.0)        # what the camera image shows as "upper"
    orientation_deg: float = 0.0          # turn of the quadrant axes about the normal, counter-clockwise as seen
    standoff_m: float = Field(0.02, ge=0)  # the tool point stops this far in front of the wheel
    # the pointing paper's four representative colours, one per quadrant, on a 12-colour artist's wheel with
    # yellow centred upper left (documentation of the default wheel and the demo image)
    quadrant_colours: dict[str, tuple[str, ...]] = {
        "upper_left": ("yellow-green", "yellow", "yellow-orange"),
        "upper_right": ("orange", "red-orange", "red"),
        "lower_right": ("red-violet", "violet", "blue-violet"),
        "lower_left": ("blue", "blue-green", "green"),
    }


def normalize_quadrant(answer: str) -> str:
    """A backend's free-text answer -> one of QUADRANT_LABELS, or NOT_RECOGNIZED when it names none or
    more than one ("Lower right", "the lower-left quadrant", "UPPER_LEFT" are all recognised)."""
    text = str(answer).strip().lower()
    if text in QUADRANT_LABELS:
        return text
    words = re.findall(r"[a-z]+", text.replace("_", " ").replace("-", " "))
    vert = {_VERTICAL[w] for w in words if w in _VERTICAL}
    horiz = {_HORIZONTAL[w] for w in words if w in _HORIZONTAL}
    if len(vert) == 1 and len(horiz) == 1:
        return f"{vert.pop()}_{horiz.pop()}"
    return NOT_RECOGNIZED


def quadrant_axes(wheel: WheelConfig) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(up, right, normal) unit vectors (3,) of the wheel in the base frame; right = up x normal."""
    n = _unit(wheel.normal_base, "normal_base")
    up = np.asarray(wheel.up_base, np.float64)
    up = _unit(up - up.dot(n) * n, "up_base (it must not be along normal_base)")
    right = np.cross(up, n)
    phi = math.radians(wheel.orientation_deg)
    up_r = math.cos(phi) * up - math.sin(phi) * right
    right_r = math.cos(phi) * right + math.sin(phi) * up
    return up_r, right_r, n


def quadrant_centroid(label: str, wheel: WheelConfig) -> np.ndarray:
    """(3,) float64 base-frame centroid of a quarter disc: 4r/(3 pi) along each of its two axes
    (4 sqrt(2) r / (3 pi) ~ 0.60 r from the centre along the bisector). PipelineError for a label
    outside QUADRANT_LABELS (including NOT_RECOGNIZED)."""
    if label not in _SIGNS:
        raise PipelineError(f"quadrant: the answer {label!r} is not one of {', '.join(QUADRANT_LABELS)}, so there is "
                            f"nothing to point at; ask again naming a colour on the wheel, or check the quadrant backend.")
    up, right, _ = quadrant_axes(wheel)
    su, sr = _SIGNS[label]
    k = 4.0 * wheel.radius_m / (3.0 * math.pi)
    return np.asarray(wheel.centre_base_m, np.float64) + k * (su * up + sr * right)


def quadrant_of_angle(angle_deg: float | np.ndarray) -> str | np.ndarray:
    """Image angle about the wheel centre (degrees, counter-clockwise from image right, y up) -> label."""
    a = np.mod(np.asarray(angle_deg, np.float64), 360.0)
    idx = np.floor(a / 90.0).astype(int) % 4            # 0: upper right, 1: upper left, 2: lower left, 3: lower right
    names = np.array(["upper_right", "upper_left", "lower_left", "lower_right"])
    out = names[idx]
    return str(out) if out.ndim == 0 else out


def _unit(v, name: str) -> np.ndarray:
    v = np.asarray(v, np.float64)
    n = np.linalg.norm(v)
    if n < 1e-9:
        raise PipelineError(f"wheel: {name} has zero length; give a direction in the base frame")
    return v / n
