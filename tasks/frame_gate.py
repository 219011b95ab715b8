"""The frame stage's last word: a frame less sure than `min_confidence` is refused, never handed on.

A wrong frame is worse than none (a robot would act on it), so a frame whose confidence falls below the
floor fails the run with a RefusalError whose details carry the refused frame for inspection. The
confidence is the fit's (registration fitness x feature support x agreement of the refit with the twin,
tasks/frame.py) weighed by what the registration saw of the feature itself (weigh_evidence): a frame the
real points do not show near the feature stands on the twin's pose alone, which can be confidently wrong
(a pitcher registered about its axis with the spout on the far side, a shaker upside down).
"""
from __future__ import annotations

from twinframe.core.artifacts import FeatureFrame
from twinframe.core.errors import RefusalError


def evidence_factor(reg, feature_type: str, min_feature_coverage: float, unseen_face: float) -> float:
    """How far (0..1) the registration's own evidence about the feature backs a frame of `reg`:

    - feature coverage: the share of the twin's feature neighbourhood facing the sensor that the cloud shows;
      under min_feature_coverage the feature is not where the pose puts it (the factor falls in proportion);
    - a plane's face that the sensor cannot see at all under the pose (patch_seen_share 0 both ways): the
      labels then lie on some other surface the pose carried them to, and only unseen_face of the
      confidence is kept; seen over part of its span, in proportion up to a third of it. An opening's rim
      and a hollow are refit from their own points and judged there (tasks/frame_rim.py)."""
    factor = 1.0
    cov = float(getattr(reg, "feature_coverage", 1.0))
    if min_feature_coverage > 0 and cov < min_feature_coverage:
        factor *= max(cov, 0.0) / min_feature_coverage
    if feature_type == "plane" and float(getattr(reg, "feature_ring_m", 0.0)) <= 0 \
            and float(getattr(reg, "feature_hollow_m", 0.0)) <= 0:
        seen = max(getattr(reg, "patch_seen_share", (1.0, 1.0)))
        factor *= unseen_face + (1.0 - unseen_face) * min(1.0, float(seen) / 0.3)
    return float(factor)


def weigh_evidence(frame: FeatureFrame, reg, min_feature_coverage: float, unseen_face: float) -> FeatureFrame:
    """`frame` with its confidence times evidence_factor (the frame itself when that is 1)."""
    factor = evidence_factor(reg, frame.feature_type, min_feature_coverage, unseen_face)
    if factor >= 1.0:
        return frame
    return frame.model_copy(update={"confidence": float(frame.confidence) * factor})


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
