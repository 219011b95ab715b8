"""A simulated DOFBOT on loopback TCP and a pseudo-terminal, speaking both wire protocols byte for byte.

It behaves like the pointing paper's robot server (`$20...#`, first command of each 1024-byte read, fixed
move time, no reply) and like Yahboom's serial board (`FF FC` frames, read-back replies `FF FB`),
moves its servos linearly over the commanded time, refuses what those refuse, and records every
command it received. An optional image server plays the robot's port 6103 (one JPEG, then close).
"""
from __future__ import annotations

import os
import select
import socket
import sys
import threading
import time
import tty
from dataclasses import asdict, dataclass, field
from typing import Callable, Optional, TextIO

import numpy as np

from twinframe.core.errors import ConfigError
from twinframe.hardware import protocols as P
from twinframe.hardware.arm.model import ArmModel, load_arm_model
from twinframe.hardware.arm.servo import pulse_to_servo, servo_ranges, servo_to_pulse

_LOOPBACK = ("127.", "localhost", "::1")


@dataclass
class Received:
    """One command as the arm saw it."""

    t_s: float
    transport: str                     # "tcp" | "pty"
    protocol: str                      # "seed-tcp" | "yahboom-serial"
    raw: str                           # text for seed-tcp, spaced hex for yahboom-serial
    kind: str                          # move6 | move1 | torque | read | invalid
    accepted: bool
    servo_deg: Optional[list[float]] = None
    time_ms: Optional[int] = None
    note: str = ""

    def line(self) -> str:
        what = f" servo_deg={self.servo_deg}" if self.servo_deg is not None else ""
        when = f" time_ms={self.time_ms}" if self.time_ms is not None else ""
        verdict = "accepted" if self.accepted else "REJECTED"
        return (f"[{self.t_s:8.3f}s] {self.transport} {self.protocol} {self.kind} {verdict}{what}{when} "
                f"raw={self.raw}{' (' + self.note + ')' if self.note else ''}")


@dataclass
class _Servo:
    start: float
    target: float
    t0: float = 0.0
    duration_s: float = 0.0

    def at(self, t: float) -> float:
        if self.duration_s <= 0 or t >= self.t0 + self.duration_s:
            return self.target
        return self.start + (self.target - self.start) * max(0.0, t - self.t0) / self.duration_s


@dataclass
class SimulatedDofbot:
    """Start it, point a Link at `tcp_url` or `pty_path`, read `received` afterwards.

    tcp: "HOST:PORT" on loopback (port 0 picks a free one) or None; pty: also serve a pseudo-terminal.
    seed_move_ms: the fixed move time of the robot server (2000 ms on the real robot).
    """

    model: Optional[ArmModel] = None
    tcp: Optional[str] = "127.0.0.1:0"
    pty: bool = False
    seed_move_ms: int = P.SEED_MOVE_MS
    start_pose: str = "home"
    drop_after: Optional[int] = None      # fault injection: close the client's connection after N commands
    on_command: Optional[Callable[[Received], None]] = None
    received: list[Received] = field(default_factory=list)

    def __post_init__(self):
        self.model = self.model or load_arm_model()
        pose = self.model.pose_servo_deg(self.start_pose)
        self._servos = [_Servo(float(a), float(a)) for a in pose]
        self._torque = True
        self._jammed: dict[int, float] = {}
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._sock: Optional[socket.socket] = None
        self._t0 = time.monotonic()
        self._ranges = servo_ranges(self.model)
        self.tcp_address: Optional[tuple[str, int]] = None
        self.pty_path: Optional[str] = None
        self._fds: tuple[int, int] | None = None

    # ------------------------------------------------------------ lifecycle
    def start(self) -> "SimulatedDofbot":
        if self.tcp is not None:
            host, port = _split_loopback(self.tcp)
            self._sock = socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET, socket.SOCK_STREAM)
            self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            self._sock.bind((host, port))
            self._sock.listen(5)
            self._sock.settimeout(0.1)
            self.tcp_address = self._sock.getsockname()[:2]
            self._spawn(self._accept_loop)
        if self.pty:
            master, slave = os.openpty()
            tty.setraw(slave)
            self._fds = (master, slave)
            self.pty_path = os.ttyname(slave)
            self._spawn(self._pty_loop, master)
        return self

    def stop(self) -> None:
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        if self._sock is not None:
            self._sock.close()
        if self._fds is not None:
            for fd in self._fds:
                os.close(fd)
            self._fds = None

    def __enter__(self) -> "SimulatedDofbot":
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()

    @property
    def tcp_url(self) -> str:
        host, port = self.tcp_address
        return f"socket://{host}:{port}"

    # ------------------------------------------------------------ state
    def servo_deg(self) -> np.ndarray:
        """(6,) float64 present servo angles."""
        t = time.monotonic()
        with self._lock:
            return np.array([s.at(t) for s in self._servos])

    def jam(self, servo_id: int, at_deg: Optional[float] = None) -> None:
        """Fault injection: servo_id stops moving (stays at at_deg, default where it is); None frees it."""
        with self._lock:
            if at_deg is None and servo_id in self._jammed:
                del self._jammed[servo_id]
                return
            s = self._servos[servo_id - 1]
            here = s.at(time.monotonic()) if at_deg is None else float(at_deg)
            s.start = s.target = here
            s.duration_s = 0.0
            self._jammed[servo_id] = here

    def moves(self) -> list[list[float]]:
        """The servo angles of every accepted six-servo move, in order."""
        with self._lock:
            return [r.servo_deg for r in self.received if r.kind == "move6" and r.accepted]

    def wait_for_moves(self, n: int, timeout_s: float = 10.0) -> list[list[float]]:
        """The accepted moves once there are at least `n` (or when `timeout_s` has passed): the arm's
        protocol has no acknowledgement, so a sender is done before this side has read the last frame."""
        deadline = time.monotonic() + timeout_s
        while len(self.moves()) < n and time.monotonic() < deadline:
            time.sleep(0.01)
        return self.moves()

    def records(self) -> list[dict]:
        with self._lock:
            return [asdict(r) for r in self.received]

    # ------------------------------------------------------------ transports
    def _spawn(self, fn, *args) -> None:
        t = threading.Thread(target=fn, args=args, daemon=True)
        t.start()
        self._threads.append(t)

    def _accept_loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except (socket.timeout, OSError):
                continue
            conn.settimeout(0.1)
            self._spawn(self._conn_loop, conn)

    def _conn_loop(self, conn: socket.socket) -> None:
        session = _Session(self, "tcp", lambda b: conn.sendall(b))
        with conn:
            while not self._stop.is_set():
                if self.drop_after is not None and len(self.received) >= self.drop_after:
                    self.drop_after = None
                    return
                try:
                    chunk = conn.recv(1024)
                except socket.timeout:
                    continue
                except OSError:
                    return
                if not chunk:
                    return
                session.feed(chunk)

    def _pty_loop(self, master: int) -> None:
        session = _Session(self, "pty", lambda b: os.write(master, b))
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select([master], [], [], 0.1)
                if ready:
                    session.feed(os.read(master, 1024))
            except OSError:
                return

    # ------------------------------------------------------------ the board
    def _record(self, rec: Received) -> None:
        with self._lock:
            self.received.append(rec)
        if self.on_command is not None:
            self.on_command(rec)

    def _now(self) -> float:
        return round(time.monotonic() - self._t0, 3)

    def _move(self, angles: list[float], ids: list[int], time_ms: int) -> None:
        t = time.monotonic()
        with self._lock:
            if not self._torque:
                return
            for sid, a in zip(ids, angles):
                if sid in self._jammed:
                    continue
                s = self._servos[sid - 1]
                lo, hi = self._ranges[sid - 1]
                s.start, s.target, s.t0, s.duration_s = s.at(t), float(min(max(a, lo), hi)), t, time_ms / 1000.0

    def _pulse(self, servo_id: int) -> int:
        return int(servo_to_pulse(self.model, self.servo_deg())[servo_id - 1])

    def handle_seed(self, transport: str, chunk: bytes) -> None:
        """One recv() of the robot server: analyse the first `$...#` only."""
        try:
            text = chunk.decode("utf-8")
        except UnicodeDecodeError:
            self._record(Received(self._now(), transport, "seed-tcp", chunk.hex(" ").upper(), "invalid", False,
                                  note="not UTF-8 text (the robot server's decode would fail)"))
            return
        cmd = P.seed_first_command(text)
        if cmd is None:
            self._record(Received(self._now(), transport, "seed-tcp", text, "invalid", False, note="no $...# command"))
            return
        try:
            vals = P.seed_parse(cmd)
        except P.ProtocolError as e:
            self._record(Received(self._now(), transport, "seed-tcp", cmd, "invalid", False, note=str(e)))
            return
        note = f"{len(text) - len(cmd)} other bytes in this read ignored" if len(text) != len(cmd) else ""
        over = [i + 1 for i, v in enumerate(vals) if v > self._ranges[i][1]]
        if over:   # Arm_Lib's write6 refuses angles above 180 (270 for servo 5) and moves nothing
            self._record(Received(self._now(), transport, "seed-tcp", cmd, "move6", False, [float(v) for v in vals],
                                  self.seed_move_ms, f"servo(s) {over} above range; Arm_Lib refuses the whole write"))
            return
        if any(v < 0 for v in vals):
            note = (note + "; " if note else "") + "negative angle passed unchecked, as Arm_Lib does; servo clamps at 0"
        self._move([float(v) for v in vals], [1, 2, 3, 4, 5, 6], self.seed_move_ms)
        self._record(Received(self._now(), transport, "seed-tcp", cmd, "move6", True, [float(v) for v in vals],
                              self.seed_move_ms, note))

    def handle_frame(self, transport: str, fr: P.Frame, reply: Callable[[bytes], None]) -> None:
        """One Yahboom serial frame."""
        raw = fr.raw.hex(" ").upper()
        rec = Received(self._now(), transport, "yahboom-serial", raw, "invalid", False)
        if fr.header != P.HOST_HEADER:
            rec.note = "a reply header from the host"
        elif fr.func == P.FUNC_SIX_WRITE and len(fr.data) == 14:
            pulses = [(fr.data[2 * i] << 8) | fr.data[2 * i + 1] for i in range(6)]
            rec.kind, rec.time_ms = "move6", (fr.data[12] << 8) | fr.data[13]
            rec.servo_deg = [round(pulse_to_servo(self.model, i + 1, p), 2) for i, p in enumerate(pulses)]
            bad = self._bad_pulses(pulses, range(1, 7))
            rec.note = bad or self._bad_time(rec.time_ms)
            if not rec.note:
                rec.accepted = True
                self._move(rec.servo_deg, [1, 2, 3, 4, 5, 6], rec.time_ms)
        elif P.FUNC_SINGLE_WRITE < fr.func <= P.FUNC_SINGLE_WRITE + 6 and len(fr.data) == 4:
            sid = fr.func - P.FUNC_SINGLE_WRITE
            pulse, rec.time_ms = (fr.data[0] << 8) | fr.data[1], (fr.data[2] << 8) | fr.data[3]
            rec.kind, rec.servo_deg = "move1", [float(sid), round(pulse_to_servo(self.model, sid, pulse), 2)]
            rec.note = self._bad_pulses([pulse], [sid]) or self._bad_time(rec.time_ms)
            if not rec.note:
                rec.accepted = True
                self._move([rec.servo_deg[1]], [sid], rec.time_ms)
        elif fr.func == P.FUNC_TORQUE and len(fr.data) == 1 and fr.data[0] in (0, 1):
            rec.kind, rec.accepted, rec.note = "torque", True, "on" if fr.data[0] else "off"
            with self._lock:
                self._torque = bool(fr.data[0])
        elif P.FUNC_READ < fr.func <= P.FUNC_READ + 6 and not fr.data:
            sid = fr.func - P.FUNC_READ
            rec.kind, rec.accepted = "read", True
            rec.note = f"servo {sid} -> pulse {self._pulse(sid)}"
            reply(P.read_reply(sid, self._pulse(sid)))
        else:
            rec.note = f"unknown function 0x{fr.func:02X} with {len(fr.data)} data bytes"
        self._record(rec)

    def _bad_pulses(self, pulses, ids) -> str:
        bad = []
        for sid, p in zip(ids, pulses):
            sv = self.model.servos[sid - 1]
            if not sv.pulse_min_us <= p <= sv.pulse_min_us + sv.pulse_span_us:
                bad.append(f"servo {sid} pulse {p} outside {sv.pulse_min_us}..{sv.pulse_min_us + sv.pulse_span_us}")
        return "; ".join(bad)

    @staticmethod
    def _bad_time(time_ms: int) -> str:
        return "" if time_ms <= P.MAX_TIME_MS else f"time {time_ms} ms beyond the 12-bit field ({P.MAX_TIME_MS})"


class _Session:
    """One connection: the first byte decides the protocol (0xFF: serial frames, else seed text)."""

    def __init__(self, arm: SimulatedDofbot, transport: str, send: Callable[[bytes], None]):
        self.arm, self.transport, self.send = arm, transport, send
        self.mode: Optional[str] = None
        self.parser = P.FrameParser()
        self._errors_seen = 0

    def feed(self, chunk: bytes) -> None:
        if self.mode is None:
            self.mode = "yahboom-serial" if chunk[:1] == b"\xff" else "seed-tcp"
        if self.mode == "seed-tcp":
            self.arm.handle_seed(self.transport, chunk)
            return
        for fr in self.parser.feed(chunk):
            self.arm.handle_frame(self.transport, fr, self._reply)
        for err in self.parser.errors[self._errors_seen:]:
            self.arm._record(Received(self.arm._now(), self.transport, "yahboom-serial", "", "invalid", False, note=err))
        self._errors_seen = len(self.parser.errors)

    def _reply(self, data: bytes) -> None:
        try:
            self.send(data)
        except OSError:
            pass


class ImageServer:
    """Plays the robot's image port: every connection gets the JPEG bytes, then the server closes it."""

    def __init__(self, jpeg: bytes, address: str = "127.0.0.1:0"):
        host, port = _split_loopback(address)
        self.jpeg = jpeg
        self._sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self._sock.bind((host, port))
        self._sock.listen(2)
        self._sock.settimeout(0.1)
        self.address = self._sock.getsockname()[:2]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def start(self) -> "ImageServer":
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        self._sock.close()

    def __enter__(self):
        return self.start()

    def __exit__(self, *exc):
        self.stop()

    def _loop(self) -> None:
        while not self._stop.is_set():
            try:
                conn, _ = self._sock.accept()
            except (socket.timeout, OSError):
                continue
            with conn:
                try:
                    conn.sendall(self.jpeg)
                except OSError:
                    pass


def serve(tcp: str | None, pty: bool, out: TextIO = sys.stdout, seed_move_ms: int = P.SEED_MOVE_MS,
          model: Optional[ArmModel] = None, image_jpeg: bytes | None = None, image_tcp: str | None = None) -> None:
    """`twinframe arm simulate`: serve until KeyboardInterrupt, printing every command received."""
    if tcp is None and not pty:
        raise ConfigError("arm simulate: give --tcp HOST:PORT, --pty, or both")
    arm = SimulatedDofbot(model=model, tcp=tcp, pty=pty, seed_move_ms=seed_move_ms,
                          on_command=lambda r: print(r.line(), file=out, flush=True))
    images = ImageServer(image_jpeg, image_tcp or "127.0.0.1:0") if image_jpeg is not None else None
    with arm:
        if arm.tcp_address:
            print(f"simulated DOFBOT listening on {arm.tcp_url} (seed-tcp text or yahboom-serial frames)", file=out, flush=True)
        if arm.pty_path:
            print(f"simulated DOFBOT serial pseudo-terminal: {arm.pty_path}", file=out, flush=True)
        if images is not None:
            images.start()
            print(f"image server on {images.address[0]}:{images.address[1]}", file=out, flush=True)
        try:
            while True:
                time.sleep(0.2)
        except KeyboardInterrupt:
            print(f"stopped after {len(arm.received)} commands", file=out, flush=True)
        finally:
            if images is not None:
                images.stop()


def _split_loopback(address: str) -> tuple[str, int]:
    host, _, port = address.rpartition(":")
    host = host.strip("[]") or "127.0.0.1"
    if not host.startswith(_LOOPBACK):
        raise ConfigError(f"the simulated arm listens on loopback only, got host {host!r}; use 127.0.0.1:PORT")
    try:
        return host, int(port)
    except ValueError:
        raise ConfigError(f"bad address {address!r}: want HOST:PORT, e.g. 127.0.0.1:6104") from None
