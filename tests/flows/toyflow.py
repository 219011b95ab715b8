"""A tiny three-stage flow (a -> b -> c) for engine tests: it counts how often each stage computes."""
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
class Num(JsonArtifact):
    type_name: ClassVar[str] = "toy_num"
    value: int


class ACfg(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    start: int = 1
    sleep_s: float = 0.0


class BCfg(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    modulus: int = 100


class CCfg(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    add: int = 0


def _count(name: str) -> None:
    log = os.environ.get("TOY_COUNT_FILE")
    if log:
        with open(log, "a") as f:
            f.write(name + "\n")


def _a(inputs, cfg, backend, run_cfg):
    _count("a")
    time.sleep(cfg.sleep_s)
    return {"num": Num(value=cfg.start)}


def _b(inputs, cfg, backend, run_cfg):
    _count("b")
    return {"num": Num(value=inputs["a.num"].value % cfg.modulus)}


def _c(inputs, cfg, backend, run_cfg):
    _count("c")
    return {"num": Num(value=inputs["b.num"].value + cfg.add)}


TOY = FlowDef(
    name="toy",
    stages=(Stage("a", _a, {"num": Num}, (), ACfg, code=("tests.flows.toyflow",)),
            Stage("b", _b, {"num": Num}, ("a.num",), BCfg, code=("tests.flows.toyflow",)),
            Stage("c", _c, {"num": Num}, ("b.num",), CCfg, code=("tests.flows.toyflow",))),
    slots={}, ingest=lambda cfg, store: {}, summarize=lambda cfg, get: {"c": get("c.num").value if get("c.num") else None},
)


def counts(path: Path) -> dict[str, int]:
    if not path.exists():
        return {}
    names = path.read_text().split()
    return {n: names.count(n) for n in set(names)}
