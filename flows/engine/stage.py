"""A stage declared once: inputs, outputs, config model, backend slot, code version, and its cache key."""
from __future__ import annotations

import hashlib
from dataclasses import dataclass, field
from typing import Any, Callable, Optional

from pydantic import BaseModel

from twinframe.core import codec
from twinframe.flows.engine.code_version import code_version, roots_of


@dataclass(frozen=True)
class Stage:
    """One node of a flow's DAG.

    inputs: names of artifacts it consumes, each `"<stage>.<output>"` or `"input.<name>"` (a file the
    config names, ingested before the run). optional_inputs: `"input.<name>"` files the stage uses when the
    config gives them (a user's twin mesh); those given join the cache key like inputs, the rest are
    left out of it. outputs: output name -> artifact type. reads: dotted
    config paths outside `stages.<name>` that change its result (e.g. `task`). The code version is
    computed from what `run` really imports (`code_version.py`); `code` adds modules it loads by name.
    """

    name: str
    run: Callable[..., dict[str, Any]]
    outputs: dict[str, type]
    inputs: tuple[str, ...] = ()
    config: Optional[type[BaseModel]] = None
    slot: Optional[str] = None
    reads: tuple[str, ...] = ()
    version: str = "1"
    code: tuple[str, ...] = ()
    cached: bool = True
    when: Optional[str] = None     # a config path that must be set for the stage to run (e.g. "arm")
    doc: str = ""
    optional_inputs: tuple[str, ...] = ()     # last, so that positional Stage(...) calls keep their meaning

    def code_version(self, backend: Optional[type] = None) -> str:
        """`version` + the hash of every project module the stage runs: its adapter, config and output
        types, the backend class chosen for its slot, and all they import."""
        roots = roots_of(self.run, *(t for t in (self.config, backend) if t is not None), *self.outputs.values())
        return code_version(self.version, roots | set(self.code), adapter=self.run)


class StageFailed(Exception):
    """Raised by a stage adapter that failed but has outputs worth keeping (what was sent to an arm):
    the runner stores them, not in the index, then raises `error`."""

    def __init__(self, error: Exception, outputs: dict):
        super().__init__(str(error))
        self.error, self.outputs = error, outputs


@dataclass(frozen=True)
class KeyParts:
    """What a cache key is made of, kept in run records so `status` can say why a stage re-runs."""

    stage: str
    code: str
    settings: dict
    backend: dict
    reads: dict
    inputs: dict

    def key(self) -> str:
        blob = codec.json_bytes({"stage": self.stage, "code": self.code, "settings": self.settings,
                                 "backend": self.backend, "reads": self.reads, "inputs": self.inputs})
        return "sha256:" + hashlib.sha256(blob).hexdigest()

    def as_dict(self) -> dict:
        return {"stage": self.stage, "code": self.code, "settings": self.settings, "backend": self.backend,
                "reads": self.reads, "inputs": self.inputs}


def explain_change(old: dict, new: KeyParts) -> str:
    """Why `new` differs from the key parts of an earlier run of the same stage, in a few words."""
    if old.get("code") != new.code:
        return "changed code"
    reasons = []
    for label, a, b in (("setting", old.get("settings", {}), new.settings),
                        ("backend", old.get("backend", {}), new.backend),
                        ("setting", old.get("reads", {}), new.reads)):
        changed = sorted(k for k in set(a) | set(b) if a.get(k) != b.get(k))
        reasons += [f"changed {label} {k}" for k in changed]
    changed_inputs = sorted(k for k in set(old.get("inputs", {})) | set(new.inputs)
                            if old.get("inputs", {}).get(k) != new.inputs.get(k))
    reasons += [f"changed input {k}" for k in changed_inputs]
    return "; ".join(reasons) or "not in the index (removed by gc or found corrupt)"


def flat_settings(model: BaseModel | None) -> dict:
    """A config model as a flat {dotted.field: value} dict of JSON values."""
    if model is None:
        return {}
    return _flatten(model.model_dump(mode="json"))


def _flatten(obj: Any, prefix: str = "") -> dict:
    if isinstance(obj, dict) and obj:
        out: dict = {}
        for k, v in obj.items():
            out |= _flatten(v, f"{prefix}{k}.")
        return out
    return {prefix[:-1]: obj}


__all__ = ["Stage", "StageFailed", "KeyParts", "explain_change", "flat_settings", "field"]
