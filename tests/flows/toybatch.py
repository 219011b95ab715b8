"""A one-stage flow for batch tests: its stage records which process ran it and can hold until released.

Registered in the flow catalog by `tests/flows/workerhook/sitecustomize.py`, so worker processes
(Prefect's process pool, Dask workers) and `twinframe` subprocesses know it too.
"""
from __future__ import annotations

import os
import time
from pathlib import Path
from typing import ClassVar

from pydantic import BaseModel, ConfigDict

from twinframe.core.artifacts import JsonArtifact, register_type
from twinframe.flows.engine.runner import FlowDef
from twinframe.flows.engine.stage import Stage


@register_type
class Count(JsonArtifact):
    type_name: ClassVar[str] = "toybatch_count"
    value: int


class WorkCfg(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    n: int = 1
    hold: bool = False         # wait while $TOYBATCH_HOLD names an existing file (at most 60 s)
    sleep_s: float = 0.0


def _work(inputs, cfg, backend, run_cfg):
    log = os.environ.get("TOYBATCH_LOG")
    if log:
        with open(log, "a") as f:                 # one line per computation: "n pid"
            f.write(f"{cfg.n} {os.getpid()}\n")
    hold = os.environ.get("TOYBATCH_HOLD")
    deadline = time.monotonic() + 60
    while cfg.hold and hold and Path(hold).exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(cfg.sleep_s)
    return {"count": Count(value=cfg.n * 10)}


TOYBATCH = FlowDef(
    name="toybatch",
    stages=(Stage("work", _work, {"count": Count}, (), WorkCfg, code=("tests.flows.toybatch",)),),
    slots={}, ingest=lambda cfg, store: {}, summarize=lambda cfg, get: {},
)


def register() -> None:
    from twinframe.flows.pipelines.catalog import FLOWS
    FLOWS.setdefault("toybatch", TOYBATCH)


def computations(log: Path) -> list[tuple[int, int]]:
    """(n, pid) of every computation of the work stage, in order."""
    if not log.exists():
        return []
    return [tuple(map(int, line.split())) for line in log.read_text().split("\n") if line.strip()]
