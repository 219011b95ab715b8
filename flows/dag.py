"""The DAGs, declared once with explicit edges: which stage feeds which, with what config and backend.

Each stage's `run` adapter only unpacks named inputs and calls the pure function in `tasks/`.
"""
from __future__ import annotations

from typing import Any, Callable, Optional

from flows import backends
from flows.config import RealObject, register_union_tags
from flows.runner import FlowDef
from flows.stages import Stage
from flows.store import ArtifactStore
from tasks import interpret as interpret_mod
from tasks import twin as twin_mod
from tasks.artifacts import ModelLog, TaskSpec, TwinSet

SHAPES = ("tasks.shapes", "tasks.shapes_prims", "tasks.shapes_tools", "tasks.shapes_targets")


def with_log(backend, outputs: dict) -> dict:
    """Add the model log: every request and reply the backend made for this stage (none offline)."""
    exchanges = list(getattr(backend, "exchanges", []) or [])
    if hasattr(backend, "exchanges"):
        backend.exchanges.clear()
    kind = getattr(getattr(backend, "settings", None), "kind", type(backend).__name__)
    return {**outputs, "modellog": ModelLog(backend=kind, exchanges=exchanges)}


def _run_interpret(inputs, cfg, backend, run_cfg):
    return with_log(backend, {"taskspec": interpret_mod.interpret(run_cfg.task, cfg, backend)})


INTERPRET = Stage(
    name="interpret", run=_run_interpret, outputs={"taskspec": TaskSpec, "modellog": ModelLog},
    config=interpret_mod.InterpretConfig, slot="interpret", reads=("task",),
    code=("tasks.interpret", "tasks.models.knowledge"),
    doc="request text -> TaskSpec (objects, action, feature type, the two prompts)")


def _run_twin(inputs, cfg, backend, run_cfg):
    return with_log(backend, {"twins": twin_mod.make_twins(inputs["interpret.taskspec"], cfg, backend)})


TWIN = Stage(
    name="twin", run=_run_twin, outputs={"twins": TwinSet, "modellog": ModelLog},
    inputs=("interpret.taskspec",), config=twin_mod.TwinConfig, slot="twin",
    code=("tasks.twin", "tasks.models.procedural", "tasks.models.procedural_scenes", *SHAPES),
    doc="TaskSpec -> four twin images (+ depth, cameras, part ids)")


def _feature_ingest(cfg, store: ArtifactStore) -> dict[str, str]:
    """The real object's capture, read once per run and stored as a PointCloud artifact."""
    if cfg.real_object is None:
        return {}
    from tasks.cloud_io import load_point_cloud
    cloud, _dropped = load_point_cloud(cfg.real_object.point_cloud)
    return {"input.cloud": store.put_artifact(cloud, meta={"stage": "input", "output": "cloud"})}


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
    stages=(INTERPRET, TWIN),
    slots=backends.FEATURE_SLOTS,
    ingest=_feature_ingest,
    summarize=_feature_summary,
    extra_fields={"real_object": (Optional[RealObject], None)},
    input_hints={"input.cloud": "real_object.point_cloud (a PLY, PCD, XYZ or NPY capture in metres)"},
)

FLOWS = {"feature": FEATURE}
register_union_tags(backends.all_kinds())
