"""segment: twin images + boxes -> one binary mask per image, or a reason where there is none (Figure 2 step 4)."""
from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Detections, Masks, TwinSet
from twinframe.tasks.models.base import SegmentBackend


class SegmentConfig(BaseModel):
    """What the stage demands of any segmenter: masks under `min_mask_px` pixels are dropped with a reason."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    min_mask_px: int = Field(20, ge=1)


def segment(twins: TwinSet, detections: Detections, cfg: SegmentConfig,
            backend: SegmentBackend) -> Masks:
    """Masks from the boxes. A view without a usable box gets
    no mask and the reason, never an error for the whole run."""
    out = backend.segment(twins, detections)
    masks, reasons = [], []
    for i, (m, r) in enumerate(zip(out.masks, out.reasons)):
        if m is not None and int(m.sum()) < cfg.min_mask_px:
            masks.append(None)
            reasons.append(f"mask of {int(m.sum())} px < min_mask_px {cfg.min_mask_px}; {r}")
        else:
            masks.append(m)
            reasons.append(r)
    return Masks(tuple(masks), tuple(reasons), out.backend)
