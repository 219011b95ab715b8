"""detect: twin images + the TaskSpec's relation query -> a box (or a reason) per image (the feature paper, Figure 2 step 3)."""
from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Detections, TaskSpec, TwinSet, ViewBox
from twinframe.tasks.models.base import DetectBackend


class DetectConfig(BaseModel):
    """What the stage demands of any detector: boxes below `min_confidence` are dropped with their reason kept."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    min_confidence: float = Field(0.05, ge=0.0, le=1.0)


def detect(twins: TwinSet, spec: TaskSpec, cfg: DetectConfig, backend: DetectBackend) -> Detections:
    """Boxes of the task-relevant region per view."""
    found = backend.detect(twins, spec)
    boxes = []
    for b in found.boxes:
        if b.box_xyxy is not None and b.confidence < cfg.min_confidence:
            b = ViewBox(view=b.view, box_xyxy=None, confidence=b.confidence,
                        reason=f"confidence {b.confidence:.2f} < min_confidence {cfg.min_confidence:.2f}; {b.reason}")
        boxes.append(b)
    return found.model_copy(update={"boxes": boxes})
