"""Live per-stage progress for people, on stderr (stdout stays clean for --json)."""
from __future__ import annotations

import sys
import threading
import time

from twinframe.flows.engine.runner import StageReport

_MARK = {"ran": "✓", "cached": "·", "failed": "✗", "would run": "▸", "not run": " "}


class StageProgress:
    """Prints one line per stage: a live spinner with elapsed seconds on a terminal, plain lines otherwise."""

    def __init__(self, stream=None, enabled: bool = True):
        self.stream = stream or sys.stderr
        self.enabled = enabled
        self.live = enabled and self.stream.isatty()
        self._current: StageReport | None = None
        self._t0 = 0.0
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None

    def __call__(self, report: StageReport, done: bool) -> None:
        if not self.enabled:
            return
        if not done:
            self._current, self._t0 = report, time.perf_counter()
            if self.live:
                self._stop.clear()
                self._thread = threading.Thread(target=self._spin, daemon=True)
                self._thread.start()
            return
        self._stop.set()
        if self._thread:
            self._thread.join()
            self._thread = None
        line = format_stage(report)
        self.stream.write(("\r\033[K" if self.live else "") + line + "\n")
        self.stream.flush()

    def note(self, message: str) -> None:
        if self.enabled:
            self.stream.write(f"  {message}\n")
            self.stream.flush()

    def _spin(self) -> None:
        frames = "⠋⠙⠹⠸⠼⠴⠦⠧⠇⠏"
        i = 0
        while not self._stop.wait(0.1):
            el = time.perf_counter() - self._t0
            self.stream.write(f"\r\033[K{frames[i % len(frames)]} {self._current.name:<12} running {el:6.1f} s")
            self.stream.flush()
            i += 1


def format_stage(r: StageReport) -> str:
    out = next(iter(r.outputs.values()), "")
    digest = out.split(":")[-1][:10] if out else ""
    why = r.reason if r.status in ("ran", "would run") else ""
    if r.status == "failed":
        why = "see below"
    return f"{_MARK.get(r.status, '?')} {r.name:<12} {r.status:<9} {r.seconds:6.2f} s  {digest:<10}  {why}".rstrip()
