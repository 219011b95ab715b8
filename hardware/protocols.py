"""The two wire protocols: the pointing paper's robot server's `$20...#` text frames and Yahboom's `FF FC` serial frames.

seed-tcp: `$20` + six zero-padded 3-digit servo angles + `#` (22 characters) to the robot server's TCP
command port; it moves in a fixed 2000 ms and never replies (docs/hardware.md, the pointing paper's MainRobot.py).
yahboom-serial: host frame `FF FC LEN FUNC DATA... SUM`, LEN = frame length - 2,
SUM = (LEN + FUNC + sum(DATA)) & 0xFF, values big-endian; replies start `FF FB` (docs/hardware.md).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from twinframe.core.errors import HardwareError

SEED_FRAME_LEN = 22
SEED_MOVE_MS = 2000                   # the robot server's fixed move time

HOST_HEADER = b"\xff\xfc"
REPLY_HEADER = b"\xff\xfb"
FUNC_SIX_WRITE = 0x1D                 # six positions + time (one source says 0x1E: a protocol setting)
FUNC_SINGLE_WRITE = 0x10              # + servo id: posH posL timeH timeL
FUNC_TORQUE = 0x1A                    # 1 on, 0 off
FUNC_READ = 0x30                      # + servo id, no data; reply FF FB 06 0A posH posL (0x30+id) SUM
REPLY_READ = 0x0A
MAX_TIME_MS = 4095                    # the bus servos' time field is 12 bits


class ProtocolError(HardwareError):
    """A frame could not be encoded or a reply could not be decoded."""


# ---------------------------------------------------------------- seed-tcp

def seed_frame(servo_deg: Sequence[int]) -> bytes:
    """Six whole servo degrees -> b"$20" + six 3-digit fields + b"#" (22 bytes)."""
    vals = [int(v) for v in servo_deg]
    if len(vals) != 6 or any(float(a) != float(b) for a, b in zip(vals, servo_deg)):
        raise ProtocolError(f"seed-tcp frame needs six whole servo degrees, got {list(servo_deg)}")
    if any(v < 0 or v > 999 for v in vals):
        raise ProtocolError(f"seed-tcp frame fields are 3 digits (0..999), got {vals}")
    return ("$20" + "".join(f"{v:03d}" for v in vals) + "#").encode("ascii")


def seed_parse(cmd: str) -> list[int]:
    """The robot server's Analysis(): `$20` + six 3-character integer fields + `#`, exactly 22 characters.

    Raises ProtocolError where the server logs "incorrect format" or fails to parse an integer.
    """
    if cmd[1:3] != "20" or len(cmd) != SEED_FRAME_LEN:
        raise ProtocolError(f"seed-tcp: incorrect command format {cmd!r} (want '$20' + 18 digits + '#', 22 characters)")
    try:
        return [int(cmd[3 + 3 * i: 6 + 3 * i]) for i in range(6)]
    except ValueError:
        raise ProtocolError(f"seed-tcp: a servo field of {cmd!r} is not an integer") from None


def seed_first_command(chunk: str) -> str | None:
    """What the server analyses in one recv(): the text from the first '$' to the first '#', if ordered."""
    i, j = chunk.find("$"), chunk.find("#")
    return chunk[i:j + 1] if i >= 0 and j > i else None


# ---------------------------------------------------------------- yahboom-serial

@dataclass(frozen=True)
class Frame:
    """One decoded frame: header (HOST_HEADER or REPLY_HEADER), function byte, data bytes, raw bytes."""

    header: bytes
    func: int
    data: bytes
    raw: bytes


def checksum(length: int, func: int, data: bytes) -> int:
    return (length + func + sum(data)) & 0xFF


def frame(func: int, data: bytes = b"", header: bytes = HOST_HEADER) -> bytes:
    length = len(data) + 3            # LEN, FUNC, DATA..., SUM = frame length - 2
    return header + bytes([length, func]) + data + bytes([checksum(length, func, data)])


def move6_frame(pulses: Sequence[int], time_ms: int, func: int = FUNC_SIX_WRITE) -> bytes:
    """Six pulse widths (us) reached in time_ms -> `FF FC 11 1D p1H p1L ... p6H p6L tH tL SUM`."""
    _check_time(time_ms)
    if len(pulses) != 6:
        raise ProtocolError(f"six-servo write needs 6 pulses, got {len(pulses)}")
    return frame(func, b"".join(_u16(p) for p in pulses) + _u16(time_ms))


def move1_frame(servo_id: int, pulse: int, time_ms: int) -> bytes:
    """One servo (1-6) to pulse (us) in time_ms -> `FF FC 07 (0x10+id) posH posL tH tL SUM`."""
    _check_id(servo_id)
    _check_time(time_ms)
    return frame(FUNC_SINGLE_WRITE + servo_id, _u16(pulse) + _u16(time_ms))


def torque_frame(on: bool) -> bytes:
    """Torque on or off for all servos -> `FF FC 04 1A 01|00 SUM`."""
    return frame(FUNC_TORQUE, bytes([1 if on else 0]))


def read_frame(servo_id: int) -> bytes:
    """Ask one servo's position -> `FF FC 03 (0x30+id) SUM`."""
    _check_id(servo_id)
    return frame(FUNC_READ + servo_id)


def read_reply(servo_id: int, pulse: int) -> bytes:
    """The board's answer to read_frame -> `FF FB 06 0A posH posL (0x30+id) SUM`."""
    return frame(REPLY_READ, _u16(pulse) + bytes([FUNC_READ + servo_id]), header=REPLY_HEADER)


def decode_read_reply(fr: Frame, servo_id: int) -> int:
    """The pulse in a read reply; ProtocolError if it is not the reply for servo_id or says 'no data' (0)."""
    if fr.header != REPLY_HEADER or fr.func != REPLY_READ or len(fr.data) != 3:
        raise ProtocolError(f"expected a read reply (FF FB 06 0A ...), got {fr.raw.hex(' ').upper()}")
    if fr.data[2] != FUNC_READ + servo_id:
        raise ProtocolError(f"read reply is for register 0x{fr.data[2]:02X}, expected 0x{FUNC_READ + servo_id:02X} "
                            f"(servo {servo_id})")
    pulse = (fr.data[0] << 8) | fr.data[1]
    if pulse == 0:
        raise ProtocolError(f"servo {servo_id} answered 0 (no data): is it connected and powered?")
    return pulse


class FrameParser:
    """Stream framer for `FF FC` / `FF FB` frames: feed bytes, get whole frames; bad bytes are reported.

    Framing is by the length byte (inter-byte timeouts do not end reads on Linux, docs/hardware.md).
    """

    def __init__(self, max_len: int = 64):
        self._buf = bytearray()
        self.max_len = max_len
        self.errors: list[str] = []

    def feed(self, data: bytes) -> list[Frame]:
        self._buf += data
        out: list[Frame] = []
        while True:
            start = self._find_header()
            if start < 0:
                keep = 1 if self._buf.endswith(b"\xff") else 0
                if len(self._buf) > keep:
                    self.errors.append(f"discarded {len(self._buf) - keep} bytes without a header: "
                                       f"{bytes(self._buf[:len(self._buf) - keep]).hex(' ').upper()}")
                del self._buf[:len(self._buf) - keep]
                return out
            if start > 0:
                self.errors.append(f"discarded {start} bytes before a header: {bytes(self._buf[:start]).hex(' ').upper()}")
                del self._buf[:start]
            if len(self._buf) < 3:
                return out
            length = self._buf[2]
            if length < 3 or length > self.max_len:
                self.errors.append(f"bad length byte 0x{length:02X}; skipping the header")
                del self._buf[:2]
                continue
            total = length + 2
            if len(self._buf) < total:
                return out
            raw = bytes(self._buf[:total])
            del self._buf[:total]
            func, data, got = raw[3], raw[4:-1], raw[-1]
            want = checksum(length, func, data)
            if got != want:
                self.errors.append(f"checksum 0x{got:02X} != 0x{want:02X} in {raw.hex(' ').upper()}")
                continue
            out.append(Frame(raw[:2], func, data, raw))

    def _find_header(self) -> int:
        a, b = self._buf.find(HOST_HEADER), self._buf.find(REPLY_HEADER)
        found = [i for i in (a, b) if i >= 0]
        return min(found) if found else -1


def _u16(v: int) -> bytes:
    v = int(v)
    if not 0 <= v <= 0xFFFF:
        raise ProtocolError(f"value {v} does not fit 16 bits")
    return bytes([v >> 8, v & 0xFF])


def _check_time(time_ms: int) -> None:
    if not 0 <= int(time_ms) <= MAX_TIME_MS:
        raise ProtocolError(f"time_ms {time_ms} does not fit the servos' 12-bit time field (0..{MAX_TIME_MS} ms)")


def _check_id(servo_id: int) -> None:
    if not 1 <= int(servo_id) <= 6:
        raise ProtocolError(f"servo id must be 1..6, got {servo_id}")
