"""The arm link: a pyserial port opened by URL (device path, socket://HOST:PORT, loop://), with
timeouts, framed reads and a bounded reconnect."""
from __future__ import annotations

import time
from typing import Callable, Optional

import serial

from twinframe.core.errors import HardwareError
from twinframe.hardware.protocols import Frame, FrameParser


class LinkError(HardwareError):
    """The link could not be opened, written or read in time."""


class Link:
    """One pyserial port by URL. Every failure raises LinkError naming the URL and what to check."""

    def __init__(self, url: str, *, baudrate: int = 115200, timeout_s: float = 1.0, write_timeout_s: float = 2.0,
                 connect_retries: int = 2, retry_backoff_s: float = 0.2,
                 opener: Callable[..., serial.SerialBase] = serial.serial_for_url):
        self.url = url
        self.baudrate = baudrate
        self.timeout_s = timeout_s
        self.write_timeout_s = write_timeout_s
        self.connect_retries = connect_retries
        self.retry_backoff_s = retry_backoff_s
        self._opener = opener
        self._port: Optional[serial.SerialBase] = None
        self._parser = FrameParser()
        self._pending: list[Frame] = []
        self.reconnects = 0

    # ------------------------------------------------------------ open / close
    def open(self) -> "Link":
        """Open the port, trying 1 + connect_retries times with a growing pause; LinkError if all fail."""
        last = None
        for attempt in range(self.connect_retries + 1):
            try:
                self._port = self._opener(self.url, baudrate=self.baudrate, timeout=self.timeout_s,
                                          write_timeout=self.write_timeout_s)
                self._parser = FrameParser()
                self._pending = []
                return self
            except (serial.SerialException, OSError, ValueError) as e:
                last = e
                if attempt < self.connect_retries:
                    time.sleep(self.retry_backoff_s * (attempt + 1))
        raise LinkError(f"could not open the arm link {self.url} after {self.connect_retries + 1} tries: {last}. "
                        f"Check the device path or that the robot server (or `twinframe arm simulate`) listens there.")

    def reconnect(self) -> None:
        self.close()
        self.reconnects += 1
        self.open()

    def close(self) -> None:
        if self._port is not None:
            try:
                self._port.close()
            except Exception:      # closing a dead port must not mask the error that killed it
                pass
            self._port = None

    def __enter__(self) -> "Link":
        return self.open() if self._port is None else self

    def __exit__(self, *exc) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._port is not None

    # ------------------------------------------------------------ io
    def write(self, data: bytes) -> None:
        port = self._require()
        try:
            n = port.write(data)
            port.flush()
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"writing {len(data)} bytes to {self.url} failed: {e}") from None
        if n is not None and n != len(data):
            raise LinkError(f"wrote {n} of {len(data)} bytes to {self.url}; the link is stalled")

    def read_frame(self, timeout_s: Optional[float] = None) -> Frame:
        """The next whole `FF FC`/`FF FB` frame, framed by its length byte; LinkError on timeout."""
        port = self._require()
        deadline = time.monotonic() + (self.timeout_s if timeout_s is None else timeout_s)
        pending = self._pending
        while not pending:
            left = deadline - time.monotonic()
            if left <= 0:
                raise LinkError(f"no reply frame from {self.url} within {self.timeout_s if timeout_s is None else timeout_s:.2f} s"
                                f"{'; bad bytes: ' + '; '.join(self._parser.errors[-3:]) if self._parser.errors else ''}. "
                                f"Is the arm powered and on this link?")
            try:
                port.timeout = min(left, 0.05)
                chunk = port.read(max(1, port.in_waiting or 1))
            except (serial.SerialException, OSError) as e:
                raise LinkError(f"reading from {self.url} failed: {e}") from None
            if chunk:
                pending = self._parser.feed(chunk)
        self._pending = pending[1:]
        return pending[0]

    def probe(self) -> None:
        """LinkError if the peer has gone (a socket:// peer that closed); unread bytes are kept."""
        port = self._require()
        try:
            port.timeout = 0
            waiting = port.read(1)
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"the arm link {self.url} is down: {e}") from None
        finally:
            try:
                port.timeout = self.timeout_s
            except (serial.SerialException, OSError):
                pass
        if waiting:
            self._pending.extend(self._parser.feed(waiting))

    def drain(self) -> bytes:
        """Read whatever is waiting (e.g. stale replies) without blocking."""
        port = self._require()
        self._pending = []
        try:
            return port.read(port.in_waiting) if port.in_waiting else b""
        except (serial.SerialException, OSError) as e:
            raise LinkError(f"reading from {self.url} failed: {e}") from None

    def _require(self) -> serial.SerialBase:
        if self._port is None:
            raise LinkError(f"the arm link {self.url} is not open")
        return self._port
