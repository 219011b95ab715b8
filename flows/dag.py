"""The DAGs, declared once with explicit edges: which stage feeds which, with what config and backend.

Each stage's `run` adapter only unpacks named inputs and calls the pure function in `tasks/`.
"""
from __future__ import annotations

from typing import Any, Callable

from flows import backends
from flows.config import register_union_tags
from flows.runner import FlowDef
from flows.stages import Stage
from flows.store import ArtifactStore
from tasks import interpret as interpret_mod
from tasks.artifacts import TaskSpec


def _run_interpret(inputs, cfg, backend, run_cfg):
    return {"taskspec": interpret_mod.interpret(run_cfg.task, cfg, backend)}


INTERPRET = Stage(
    name="interpret", run=_run_interpret, outputs={"taskspec": TaskSpec},
    config=interpret_mod.InterpretConfig, slot="interpret", reads=("task",),
    code=("tasks.interpret", "tasks.models.knowledge"),
    doc="request text -> TaskSpec (objects, action, feature type, the two prompts)")


def _feature_ingest(cfg, store: ArtifactStore) -> dict[str, str]:
    return {}


def _feature_summary(cfg, get: Callable[[str], Any]) -> dict:
    out: dict = {}
    spec = get("interpret.taskspec")
    if spec is not None:
        out["task"] = {"request": spec.request, "tool": spec.tool, "target": spec.target,
                       "action": spec.action, "feature_type": spec.feature_type, "feature": spec.feature,
                       "task_id": spec.task_id}
    return out


FEATURE = FlowDef(
    name="feature",
    stages=(INTERPRET,),
    slots=backends.FEATURE_SLOTS,
    ingest=_feature_ingest,
    summarize=_feature_summary,
)

FLOWS = {"feature": FEATURE}
register_union_tags(backends.all_kinds())
