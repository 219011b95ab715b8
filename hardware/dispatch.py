"""Dispatch a checked joint plan to the arm over a link: dry run unless asked, re-checks before sending,
read-back verification where the protocol allows, bounded reconnects, and the arm left safe on failure.
Never cached: every call talks to the arm (or, dry, to nobody)."""
from __future__ import annotations

import time
from typing import ClassVar, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import JsonArtifact, register_type
from twinframe.core.errors import HardwareError
from twinframe.hardware import protocols as P
from twinframe.hardware.arm.model import ArmModel
from twinframe.hardware.arm.safety import (
    JointPlan,
    MotionConfig,
    check_commands,
    check_plan,
    config_from_limits,
    interpolate_servo,
)
from twinframe.hardware.arm.servo import pulse_to_servo, servo_to_pulse
from twinframe.hardware.link import Link, LinkError


class DispatchConfig(BaseModel):
    """Where and how to send a plan. execute=False (the default) checks and encodes but sends nothing."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    link: str = "socket://127.0.0.1:6104"
    protocol: Literal["seed-tcp", "yahboom-serial"] = "seed-tcp"
    execute: bool = False
    baudrate: int = 115200
    read_timeout_s: float = Field(0.5, gt=0)
    write_timeout_s: float = Field(2.0, gt=0)
    retries: int = Field(2, ge=0, le=10)           # reconnects per failure, and open attempts after the first
    retry_backoff_s: float = Field(0.2, ge=0)
    seed_move_ms: int = Field(2000, ge=0)          # the robot server's fixed move time: wait it after each frame
    settle_ms: int = Field(150, ge=0)              # extra wait after each move
    verify: bool = True                            # read back after each move (yahboom-serial only)
    verify_tolerance_deg: float = Field(1.0, ge=0)  # Arm_Lib truncates: allow +-1 degree
    six_write_func: int = P.FUNC_SIX_WRITE
    pulse_rounding: Literal["nearest", "truncate"] = "nearest"
    on_failure: Literal["hold", "home"] = "hold"   # hold: stop where it is; home: checked path back home


class SentFrame(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    index: int                       # command index (-1 for set-up and safety frames)
    pose: str
    frame: str                       # text (seed-tcp) or spaced hex (yahboom-serial)
    t_s: float


class ReadBack(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    index: int
    pose: str
    servo_deg: list[float]
    max_error_deg: float
    ok: bool


class DispatchLog(JsonArtifact):
    """What was planned, what was (or would be) sent, what the arm reported, and what went wrong."""

    type_name: ClassVar[str] = "dispatchlog"
    executed: bool
    link: str
    protocol: str
    commands: list[dict]             # the plan's commands (`dispatch.commands` of the JSON contract, docs/design.md)
    frames: list[str]                # the frame of each command, sent or not
    sent: list[SentFrame] = []
    readbacks: list[ReadBack] = []
    completed: bool = False
    verified: bool = False
    errors: list[str] = []
    notes: list[str] = []
    safe_action: str = ""


register_type(DispatchLog)


class DispatchError(HardwareError):
    """The arm failed or refused mid-plan; `log` holds what was sent and what was done to leave it safe."""

    def __init__(self, message: str, log: DispatchLog):
        super().__init__(message)
        self.log = log


def dispatch(plan: JointPlan, model: ArmModel, cfg: DispatchConfig = DispatchConfig(),
             motion: Optional[MotionConfig] = None) -> DispatchLog:
    """Re-check, encode and (if cfg.execute) send every command of plan. SafetyError before anything is
    sent if a check fails; DispatchError (with the log) if the arm or the link fails mid-plan."""
    limits = motion if motion is not None else config_from_limits(plan.limits)
    check_plan(plan, model, limits)
    servo = np.array([c.servo_deg for c in plan.commands])
    frames = [_encode(s, c.time_ms, model, cfg) for s, c in zip(servo, plan.commands)]
    base = dict(link=cfg.link, protocol=cfg.protocol, commands=[c.model_dump() for c in plan.commands],
                frames=[_show(f, cfg) for f in frames])
    if not cfg.execute:
        return DispatchLog(executed=False, completed=False, notes=["dry run: nothing was sent (set execute or --execute)"],
                           **base)
    run = _Run(model, cfg, limits)
    try:
        run.open()
        start = run.start(servo[0])
        if start is not None:
            extra = interpolate_servo(start, servo[0], limits.max_step_deg)[:-1]
            check_commands(np.vstack([extra, servo[:1]]) if len(extra) else servo[:1],
                           [f"to_start.via{i + 1}" for i in range(len(extra))] + [plan.commands[0].pose],
                           model, limits, previous_deg=start)
            for i, s in enumerate(extra):
                run.move(-1, f"to_start.via{i + 1}", s, plan.commands[0].time_ms)
        for k, (s, c) in enumerate(zip(servo, plan.commands)):
            run.move(k, c.pose, s, c.time_ms, frames[k])
    except (HardwareError, P.ProtocolError) as e:
        run.errors.append(str(e))
        run.leave_safe(plan, servo)
        log = run.log(base, completed=False)
        run.close()
        raise DispatchError(f"dispatch: {e} After {len(log.sent)} frames the arm was left safe: {log.safe_action}. "
                            f"The dispatch log lists what was sent.", log) from None
    run.close()
    return run.log(base, completed=True)


class _Run:
    """One execution: the link, the frames sent, the read-backs and the last position known to be reached."""

    def __init__(self, model: ArmModel, cfg: DispatchConfig, limits: MotionConfig):
        self.model, self.cfg, self.limits = model, cfg, limits
        self.link = Link(cfg.link, baudrate=cfg.baudrate, timeout_s=cfg.read_timeout_s,
                         write_timeout_s=cfg.write_timeout_s, connect_retries=cfg.retries,
                         retry_backoff_s=cfg.retry_backoff_s)
        self.sent: list[SentFrame] = []
        self.readbacks: list[ReadBack] = []
        self.errors: list[str] = []
        self.notes: list[str] = []
        self.safe_action = ""
        self.last_sent: Optional[np.ndarray] = None
        self._t0 = time.monotonic()
        self.serial = cfg.protocol == "yahboom-serial"

    def open(self) -> None:
        self.link.open()
        if not self.serial:
            self.notes.append("seed-tcp carries no replies: moves are timed, not verified")

    def start(self, first: np.ndarray) -> Optional[np.ndarray]:
        """Check the arm answers; the present servo angles if it can tell them (yahboom-serial)."""
        if not self.serial:
            return None
        self._send(-1, "torque_on", P.torque_frame(True))
        present = self.read_all()
        self.notes.append(f"arm answered; present servo_deg {np.round(present, 1).tolist()}")
        return np.round(present) if np.max(np.abs(present - first)) > self.limits.max_step_deg else None

    def move(self, index: int, pose: str, servo: np.ndarray, time_ms: int, frame: Optional[bytes] = None) -> None:
        frame = frame if frame is not None else _encode(servo, time_ms, self.model, self.cfg)
        wait_ms = (time_ms if self.serial else self.cfg.seed_move_ms) + self.cfg.settle_ms
        self._send(index, pose, frame)
        self.last_sent = servo
        time.sleep(wait_ms / 1000.0)
        if self.serial and self.cfg.verify:
            reconnects = self.link.reconnects
            try:
                self.verify(index, pose, servo)
            except HardwareError:
                if self.link.reconnects == reconnects:
                    raise
                # the link was re-opened while verifying: the frame may have been lost, send it once more
                self.notes.append(f"re-sent pose {pose!r} after a reconnect")
                self._send(index, pose, frame)
                time.sleep(wait_ms / 1000.0)
                self.verify(index, pose, servo)

    def verify(self, index: int, pose: str, servo: np.ndarray) -> None:
        for attempt in range(2):
            got = self.read_all()
            err = np.abs(got - servo)
            ok = bool(np.all(err <= self.cfg.verify_tolerance_deg + 1e-9))
            if ok or attempt == 1:
                break
            time.sleep(self.cfg.settle_ms / 1000.0)
        self.readbacks.append(ReadBack(index=index, pose=pose, servo_deg=[round(float(v), 2) for v in got],
                                       max_error_deg=round(float(err.max()), 3), ok=ok))
        if not ok:
            i = int(np.argmax(err))
            raise HardwareError(f"read-back after pose {pose!r}: servo {i + 1} reports {got[i]:.1f} deg, commanded "
                                f"{servo[i]:g} deg (tolerance +-{self.cfg.verify_tolerance_deg:g} deg); the arm may be "
                                f"blocked or a servo unpowered.")

    def read_all(self) -> np.ndarray:
        out = np.empty(6)
        for sid in range(1, 7):
            out[sid - 1] = pulse_to_servo(self.model, sid, self._ask(sid))
        return out

    def leave_safe(self, plan: JointPlan, servo: np.ndarray) -> None:
        """After a failure: hold where the arm is (serial: re-command its read-back) or go home if asked."""
        try:
            if not self.link.is_open:
                self.link.open()
            if self.cfg.on_failure == "home" and self.last_sent is not None:
                home = servo[-1]
                path = interpolate_servo(self.last_sent, home, self.limits.max_step_deg)
                check_commands(path, [f"safe_home.via{i + 1}" for i in range(len(path))], self.model, self.limits,
                               previous_deg=self.last_sent)
                for i, s in enumerate(path):
                    self._send(-1, f"safe_home.via{i + 1}", _encode(s, plan.commands[-1].time_ms, self.model, self.cfg))
                    time.sleep(((plan.commands[-1].time_ms if self.serial else self.cfg.seed_move_ms)
                                + self.cfg.settle_ms) / 1000.0)
                self.safe_action = "returned home along a checked path"
            elif self.serial:
                present = np.clip(np.round(self.read_all()), 0, None)
                self._send(-1, "hold", _encode(present, 100, self.model, self.cfg))
                self.safe_action = f"holding at its present servo_deg {present.tolist()}"
            else:
                self.safe_action = ("no further frames sent; the robot server finishes the last move "
                                    f"{[] if self.last_sent is None else self.last_sent.tolist()} and holds")
        except Exception as e:       # the link is gone: nothing more can be sent
            self.errors.append(f"leaving the arm safe failed: {e}")
            self.safe_action = ("none possible: the link is down; servos hold their last commanded position "
                                "while powered - switch the arm off if in doubt")

    def log(self, base: dict, completed: bool) -> DispatchLog:
        verified = self.serial and self.cfg.verify and completed and all(r.ok for r in self.readbacks)
        return DispatchLog(executed=True, completed=completed, verified=verified, sent=self.sent,
                           readbacks=self.readbacks, errors=self.errors, notes=self.notes,
                           safe_action=self.safe_action, **base)

    def close(self) -> None:
        self.link.close()

    def _send(self, index: int, pose: str, frame: bytes) -> None:
        for attempt in range(self.cfg.retries + 1):
            try:
                self.link.probe()
                self.link.write(frame)
                self.sent.append(SentFrame(index=index, pose=pose, frame=_show(frame, self.cfg),
                                           t_s=round(time.monotonic() - self._t0, 3)))
                return
            except LinkError as e:
                if attempt == self.cfg.retries:
                    raise
                self.notes.append(f"write failed ({e}); reconnecting ({attempt + 1}/{self.cfg.retries})")
                time.sleep(self.cfg.retry_backoff_s * (attempt + 1))
                self.link.reconnect()

    def _ask(self, sid: int) -> int:
        for attempt in range(self.cfg.retries + 1):
            try:
                self.link.drain()
                self.link.write(P.read_frame(sid))
                return P.decode_read_reply(self.link.read_frame(), sid)
            except LinkError as e:
                if attempt == self.cfg.retries:
                    raise
                self.notes.append(f"read of servo {sid} failed ({e}); reconnecting ({attempt + 1}/{self.cfg.retries})")
                time.sleep(self.cfg.retry_backoff_s * (attempt + 1))
                self.link.reconnect()
        raise AssertionError("unreachable")


def _encode(servo: np.ndarray, time_ms: int, model: ArmModel, cfg: DispatchConfig) -> bytes:
    if cfg.protocol == "seed-tcp":
        return P.seed_frame([int(v) for v in servo])
    return P.move6_frame(servo_to_pulse(model, servo, cfg.pulse_rounding), int(time_ms), cfg.six_write_func)


def _show(frame: bytes, cfg: DispatchConfig) -> str:
    return frame.decode("ascii") if cfg.protocol == "seed-tcp" else frame.hex(" ").upper()
