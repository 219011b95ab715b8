"""Capture one picture of the workspace: an image file, an OpenCV camera, or the robot's image server
(the pointing paper: connect to its port 6103 and read JPEG bytes until it closes)."""
from __future__ import annotations

import re
import socket
import time
from pathlib import Path

import cv2
import numpy as np

from twinframe.core.errors import ConfigError, HardwareError

IMAGE_SERVER_PORT = 6103
_MAX_BYTES = 32 * 1024 * 1024
_SERVER = re.compile(r"^(?:tcp://)?(\[[0-9a-fA-F:]+\]|[A-Za-z0-9.\-]+):(\d{1,5})$")


def capture_image(source: str | int | Path, timeout_s: float = 5.0) -> np.ndarray:
    """(H, W, 3) uint8 RGB from a file path, a camera index (0, "0") or an image server "HOST:PORT"."""
    if isinstance(source, int) or (isinstance(source, str) and source.strip().isdigit()):
        return read_camera(int(source), timeout_s)
    text = str(source).strip()
    m = _SERVER.match(text)
    if m and not Path(text).exists():
        return decode_image(read_image_server(m.group(1).strip("[]"), int(m.group(2)), timeout_s), f"server {text}")
    path = Path(text)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise ConfigError(f"capture: image file {path} does not exist; give an existing image, a camera index, "
                          f"or the robot's image server as HOST:{IMAGE_SERVER_PORT}") from None
    except OSError as e:
        raise ConfigError(f"capture: image file {path} cannot be read: {e.strerror}") from None
    try:
        return decode_image(data, f"file {path}")
    except HardwareError as e:
        raise ConfigError(str(e)) from None


def read_image_server(host: str, port: int, timeout_s: float = 5.0) -> bytes:
    """Connect, read until the server closes (bounded by timeout_s overall and 32 MiB), return the bytes."""
    deadline = time.monotonic() + timeout_s
    try:
        sock = socket.create_connection((host, port), timeout=timeout_s)
    except OSError as e:
        raise HardwareError(f"capture: cannot connect to the image server {host}:{port}: {e}. Is the robot's "
                            f"image server running (the pointing paper serves one JPEG on port {IMAGE_SERVER_PORT})?") from None
    chunks, total = [], 0
    with sock:
        while True:
            left = deadline - time.monotonic()
            if left <= 0:
                raise HardwareError(f"capture: the image server {host}:{port} did not finish sending within "
                                    f"{timeout_s:g} s ({total} bytes so far)")
            sock.settimeout(left)
            try:
                chunk = sock.recv(1 << 16)
            except socket.timeout:
                continue
            except OSError as e:
                raise HardwareError(f"capture: reading from the image server {host}:{port} failed: {e}") from None
            if not chunk:
                break
            chunks.append(chunk)
            total += len(chunk)
            if total > _MAX_BYTES:
                raise HardwareError(f"capture: the image server {host}:{port} sent over {_MAX_BYTES} bytes; "
                                    f"that is not one picture")
    if total == 0:
        raise HardwareError(f"capture: the image server {host}:{port} closed without sending a picture")
    return b"".join(chunks)


def read_camera(index: int, timeout_s: float = 5.0) -> np.ndarray:
    """One frame from an OpenCV camera (a few frames are skipped so exposure can settle)."""
    cap = cv2.VideoCapture(index)
    try:
        if not cap.isOpened():
            raise HardwareError(f"capture: camera {index} cannot be opened; check the device index and that no "
                                f"other program holds it")
        deadline, frame, got = time.monotonic() + timeout_s, None, 0
        while time.monotonic() < deadline and got < 5:
            ok, f = cap.read()
            if ok and f is not None:
                frame, got = f, got + 1
        if frame is None:
            raise HardwareError(f"capture: camera {index} gave no frame within {timeout_s:g} s")
        return cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
    finally:
        cap.release()


def decode_image(data: bytes, what: str = "image") -> np.ndarray:
    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR)
    if arr is None:
        raise HardwareError(f"capture: the {what} is not a picture OpenCV can decode ({len(data)} bytes, "
                            f"starting {data[:8].hex(' ').upper()})")
    return cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
