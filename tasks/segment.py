"""segment: twin images + boxes -> one binary mask per image, or a reason where there is none (Figure 2 step 4)."""
from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Detections, Masks, TwinSet
from twinframe.tasks.models.base import SegmentBackend


class SegmentConfig(BaseModel):
    """What the stage demands of any segmenter: masks under `min_mask_px` pixels are dropped with a reason."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    min_mask_px: int = Field(20, ge=1)


def segment(twins: TwinSet, detections: Detections, cfg: SegmentConfig,
            backend: Optional[SegmentBackend] = None) -> Masks:
    """Masks from the boxes; backend None = the offline GrabCut segmenter. A view without a usable box gets
    no mask and the reason, never an error for the whole run."""
    if backend is None:
        from twinframe.tasks.models.offline.grabcut import GrabCutSegmenter
        backend = GrabCutSegmenter(GrabCutSegmenter.Settings())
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


def segment_each_box(twins: TwinSet, detections: Detections,
                     one: Callable[[np.ndarray, tuple], tuple[Optional[np.ndarray], str]], kind: str) -> Masks:
    """The box-prompt loop every segmenter shares: `one(rgb, box_xyxy) -> (mask or None, reason)` per
    view that has a box; a view without one gets no mask and the detector's reason."""
    boxes = {b.view: b for b in detections.boxes}
    masks: list[Optional[np.ndarray]] = []
    reasons: list[str] = []
    for i, view in enumerate(twins.views):
        b = boxes.get(i)
        if b is None or b.box_xyxy is None:
            masks.append(None)
            reasons.append(f"no box for view {i}: {b.reason if b else 'the detector returned none'}")
            continue
        mask, reason = one(view.rgb, b.box_xyxy)
        masks.append(mask)
        reasons.append(reason)
    return Masks(tuple(masks), tuple(reasons), kind)
