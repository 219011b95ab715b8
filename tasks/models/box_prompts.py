"""The box-prompt loop every segmenter shares: one mask per view from its detector box, or the reason there is none."""
from __future__ import annotations

from typing import Callable, Optional

import numpy as np

from twinframe.core.artifacts import Detections, Masks, TwinSet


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
