"""The model log every model stage outputs: each request and reply its backend made (none offline)."""
from __future__ import annotations

from twinframe.core.artifacts import ModelLog


def with_log(backend, outputs: dict) -> dict:
    """Add the model log: every request and reply the backend made for this stage (none offline)."""
    exchanges = list(getattr(backend, "exchanges", []) or [])
    if hasattr(backend, "exchanges"):
        backend.exchanges.clear()
    kind = getattr(getattr(backend, "settings", None), "kind", type(backend).__name__)
    return {**outputs, "modellog": ModelLog(backend=kind, exchanges=exchanges)}
