"""The pointing flow (the pointing paper): capture -> quadrant (closed label set) -> centroid by symmetry -> IK -> dispatch."""
from __future__ import annotations

from pathlib import Path
from typing import Any, Callable, Optional

from pydantic import BaseModel, ConfigDict, model_validator

from twinframe.core.artifacts import ModelLog, Picture
from twinframe.flows.engine.runner import FlowDef
from twinframe.flows.engine.stage import Stage
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.pipelines import slots as backends
from twinframe.flows.pipelines.common import dispatch_plan, dispatch_stage, dispatch_summary
from twinframe.flows.pipelines.config import arm_config_model
from twinframe.flows.pipelines.modellog import with_log
from twinframe.tasks import pointing
from twinframe.tasks.pointing import PointTarget, QuadrantAnswer
from twinframe.tasks.wheel import WheelConfig


class CaptureSource(BaseModel):
    """Where the picture of the wheel comes from: exactly one of an image file, a camera, the robot's image server."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    image: Optional[Path] = None
    camera: Optional[int] = None           # an OpenCV camera index
    server: Optional[str] = None           # HOST:PORT of the robot's image server (port 6103 sends one JPEG)
    timeout_s: float = 5.0

    @model_validator(mode="after")
    def _exactly_one(self) -> "CaptureSource":
        given = [k for k in ("image", "camera", "server") if getattr(self, k) is not None]
        if len(given) != 1:
            raise ValueError(f"give exactly one of image, camera or server (got {', '.join(given) or 'none'})")
        return self


def _run_quadrant(inputs, cfg, backend, run_cfg):
    return with_log(backend, {"answer": pointing.name_quadrant(inputs["input.image"].rgb, run_cfg.task, backend)})


def _run_centroid(inputs, cfg, backend, run_cfg):
    return {"target": pointing.centroid_target(inputs["quadrant.answer"], run_cfg.wheel)}


def _run_point_dispatch(inputs, cfg, backend, run_cfg):
    import numpy as np

    from twinframe.tasks import motion
    target = inputs["centroid.target"]
    return dispatch_plan(run_cfg, cfg, lambda model: motion.plan_to_point(
        np.asarray(target.target_base_m), model, cfg, normal_base=np.asarray(target.normal_base),
        standoff_m=target.standoff_m))


QUADRANT = Stage(
    name="quadrant", run=_run_quadrant, outputs={"answer": QuadrantAnswer, "modellog": ModelLog},
    inputs=("input.image",), slot="quadrant", reads=("task",),
    doc="wheel picture + request -> a quadrant from the closed label set, or not_recognized")

CENTROID = Stage(
    name="centroid", run=_run_centroid, outputs={"target": PointTarget}, inputs=("quadrant.answer",),
    reads=("wheel",),
    doc="quadrant -> its centroid on the wheel by symmetry (base frame)")


def capture_image(src: CaptureSource):
    """(H, W, 3) uint8 RGB from the configured source."""
    from twinframe.hardware import camera
    if src.image is not None:
        return camera.capture_image(str(src.image))
    if src.camera is not None:
        return camera.capture_image(int(src.camera))
    return camera.capture_image(src.server, timeout_s=src.timeout_s)


def _pointing_ingest(cfg, store: ArtifactStore) -> dict[str, str]:
    rgb = capture_image(cfg.capture)
    return {"input.image": store.put_artifact(Picture(rgb, "capture"), meta={"stage": "input", "output": "image"})}


def _pointing_summary(cfg, get: Callable[[str], Any]) -> dict:
    out: dict = {}
    answer = get("quadrant.answer")
    if answer is not None:
        out["quadrant"] = answer.label
        out["answer"] = {"raw": answer.raw_answer, "reason": answer.reason, "backend": answer.backend}
    target = get("centroid.target")
    if target is not None:
        out["target_base"] = list(target.target_base_m)
    out |= dispatch_summary(cfg, get)
    return out


POINTING = FlowDef(
    name="pointing",
    stages=(QUADRANT, CENTROID, dispatch_stage("centroid.target", _run_point_dispatch)),
    slots=backends.POINTING_SLOTS,
    ingest=_pointing_ingest,
    summarize=_pointing_summary,
    extra_fields={"capture": (CaptureSource, ...), "wheel": (WheelConfig, WheelConfig()),
                  "arm": (Optional[arm_config_model()], None)},
)
