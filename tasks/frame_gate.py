"""The frame stage's last word: a frame less sure than `min_confidence` is refused, never handed on.

A wrong frame is worse than none (a robot would act on it), so a frame whose confidence (registration
fitness x feature support x agreement of the refit with the twin, tasks/frame.py) falls below the
floor fails the run with a RefusalError whose details carry the refused frame for inspection.
"""
from __future__ import annotations

from twinframe.core.artifacts import FeatureFrame
from twinframe.core.errors import RefusalError


def refuse_unsure(frame: FeatureFrame, min_confidence: float, feature: str = "feature") -> FeatureFrame:
    """`frame` itself when its confidence reaches min_confidence; else raises RefusalError."""
    if frame.confidence >= min_confidence:
        return frame
    raise RefusalError(
        f"frame: the {feature} frame has confidence {frame.confidence:.2f} < stages.frame.min_confidence "
        f"{min_confidence:.2f}, so it is refused and nothing is dispatched (fitted on {frame.n_points} points, "
        f"residual {frame.fit_residual_m * 1000:.1f} mm); capture the object again with the {feature} facing "
        f"the camera, check the request names the right tool, or lower stages.frame.min_confidence to accept it",
        {"reason": "low_confidence", "confidence": round(float(frame.confidence), 4),
         "min_confidence": float(min_confidence), "refused_frame": frame.model_dump(mode="json")})
