"""The arm model as data: DH rows, link lengths, joint limits, servo mapping and named poses (configs/arms)."""
from __future__ import annotations

import math
from pathlib import Path
from typing import Literal, Optional

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, PrivateAttr, ValidationError, model_validator

from twinframe.core.errors import ConfigError
from twinframe.core.resources import data_path

DEFAULT_ARM_PATH = data_path("arms", "dofbot.yaml")

_FROZEN = ConfigDict(frozen=True, extra="forbid")


class Links(BaseModel):
    """Link lengths of the pointing paper's geometry (metres)."""

    model_config = _FROZEN
    d1_m: float = Field(gt=0)
    a2_m: float = Field(gt=0)
    a3_m: float = Field(gt=0)
    d5_m: float = Field(gt=0)
    source: str


class DHRow(BaseModel):
    """One standard DH row: DH theta = joint angle + theta_offset_deg, then d, a, alpha."""

    model_config = _FROZEN
    joint: int
    theta_offset_deg: float
    d_m: float
    a_m: float
    alpha_deg: float
    source: str


class Joint(BaseModel):
    """One revolute joint and its servo: joint_deg = sign * (servo_deg - zero_servo_deg - offset_deg)."""

    model_config = _FROZEN
    name: str
    servo: int = Field(ge=1, le=6)
    sign: Literal[1, -1] = 1
    zero_servo_deg: float = 90.0
    offset_deg: float = 0.0
    limits_deg: tuple[float, float]
    source: str

    @model_validator(mode="after")
    def _ordered(self):
        if not self.limits_deg[0] < self.limits_deg[1]:
            raise ValueError(f"limits_deg must be [low, high] with low < high, got {list(self.limits_deg)}")
        return self


class Servo(BaseModel):
    """One bus servo: pulse_us = pulse_min_us + pulse_span_us * a / range_deg[1], mirrored first if set."""

    model_config = _FROZEN
    id: int = Field(ge=1, le=6)
    range_deg: tuple[float, float]
    pulse_min_us: int
    pulse_span_us: int = Field(gt=0)
    mirrored: bool = False
    source: str


class Gripper(BaseModel):
    model_config = _FROZEN
    servo: int = 6
    pointing_deg: float = 180.0
    source: str = ""


class Pose(BaseModel):
    model_config = _FROZEN
    servo_deg: tuple[float, float, float, float, float, float]
    source: str


class ArmModel(BaseModel):
    """A 5-joint arm of the structure of the pointing paper (yaw, three parallel pitches, roll) and its six servos."""

    model_config = _FROZEN
    name: str
    schema_version: int = 1
    links: Links
    dh: tuple[DHRow, DHRow, DHRow, DHRow, DHRow]
    joints: tuple[Joint, Joint, Joint, Joint, Joint]
    servos: tuple[Servo, Servo, Servo, Servo, Servo, Servo]
    gripper: Gripper = Gripper()
    poses: dict[str, Pose]
    home_pose: str = "home"

    _dh: np.ndarray = PrivateAttr()
    _limits: np.ndarray = PrivateAttr()

    @model_validator(mode="after")
    def _structure(self):
        problems = []
        L = self.links
        want = [(0.0, L.d1_m, 0.0, 90.0), (None, 0.0, L.a2_m, 0.0), (None, 0.0, L.a3_m, 0.0),
                (None, 0.0, 0.0, 90.0), (None, L.d5_m, 0.0, 0.0)]
        for i, (row, (_, d, a, alpha)) in enumerate(zip(self.dh, want)):
            if row.joint != i + 1:
                problems.append(f"dh.{i}.joint: must be {i + 1}, got {row.joint}")
            for key, got, exp in (("d_m", row.d_m, d), ("a_m", row.a_m, a), ("alpha_deg", row.alpha_deg, alpha)):
                if not math.isclose(got, exp, abs_tol=1e-12):
                    problems.append(f"dh.{i}.{key}: the analytic IK needs {exp} (the pointing paper's Table 1 form with links), got {got}")
        for i, j in enumerate(self.joints):
            if j.servo != i + 1:
                problems.append(f"joints.{i}.servo: joint {i + 1} must drive servo {i + 1}, got {j.servo}")
        for i, s in enumerate(self.servos):
            if s.id != i + 1:
                problems.append(f"servos.{i}.id: must be {i + 1}, got {s.id}")
        if self.home_pose not in self.poses:
            problems.append(f"home_pose: no pose named {self.home_pose!r} (poses: {sorted(self.poses)})")
        if problems:
            raise ValueError("; ".join(problems))
        return self

    def model_post_init(self, _ctx) -> None:
        dh = np.array([[math.radians(r.theta_offset_deg), r.d_m, r.a_m, math.radians(r.alpha_deg)] for r in self.dh])
        lim = []
        for j, s in zip(self.joints, self.servos):
            # the servo range seen as joint degrees, intersected with the joint's own limits
            ends = sorted(j.sign * (v - j.zero_servo_deg - j.offset_deg) for v in s.range_deg)
            lim.append((max(j.limits_deg[0], ends[0]), min(j.limits_deg[1], ends[1])))
        self._dh = dh
        self._limits = np.radians(np.array(lim))

    @property
    def dh_array(self) -> np.ndarray:
        """(5, 4) float64: theta_offset_rad, d_m, a_m, alpha_rad per joint."""
        return self._dh

    @property
    def limits_rad(self) -> np.ndarray:
        """(5, 2) float64 effective joint limits: the joint's limits intersected with its servo's range."""
        return self._limits

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    def pose_servo_deg(self, name: Optional[str] = None) -> np.ndarray:
        """(6,) float64 servo degrees of a named pose (default: the home pose)."""
        key = name or self.home_pose
        if key not in self.poses:
            raise ConfigError(f"arm model {self.name}: no pose named {key!r}; known poses: {sorted(self.poses)}")
        return np.array(self.poses[key].servo_deg, dtype=np.float64)


def load_arm_model(path: str | Path | None = None) -> ArmModel:
    """Read and validate an arm model YAML (default: configs/arms/dofbot.yaml beside the package)."""
    p = Path(path) if path is not None else DEFAULT_ARM_PATH
    try:
        raw = yaml.safe_load(p.read_text())
    except FileNotFoundError:
        raise ConfigError(f"arm model file {p} does not exist; pass an existing configs/arms/*.yaml") from None
    except yaml.YAMLError as e:
        raise ConfigError(f"arm model file {p} is not valid YAML: {e}") from None
    return arm_model_from_dict(raw, str(p))


def arm_model_from_dict(raw: object, where: str = "arm") -> ArmModel:
    """Validate a parsed YAML tree; ConfigError lists every problem with its YAML path."""
    if not isinstance(raw, dict):
        raise ConfigError(f"{where}: the arm model must be a mapping, got {type(raw).__name__}")
    try:
        return ArmModel.model_validate(raw)
    except ValidationError as e:
        lines = []
        for err in e.errors():
            loc = ".".join(str(x) for x in err["loc"]) or "(top)"
            lines.append(f"{loc}: {err['msg']}")
        raise ConfigError(f"{where}: invalid arm model: " + "; ".join(lines)) from None
