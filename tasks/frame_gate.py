"""The frame stage's last word: a frame less sure than `min_confidence` is refused, never handed on.

A wrong frame is worse than none (a robot would act on it), so a frame whose confidence falls below the
floor fails the run with a RefusalError whose details carry the refused frame for inspection. The
confidence is the fit's (registration fitness x feature support x agreement of the refit with the twin,
tasks/frame.py) weighed by what the registration saw of the feature itself (weigh_evidence): a frame the
real points do not show near the feature stands on the twin's pose alone, which can be confidently wrong
(a pitcher registered about its axis with the spout on the far side, a shaker upside down).
"""
from __future__ import annotations

import numpy as np

from twinframe.core.artifacts import FeatureFrame
from twinframe.core.errors import RefusalError


def evidence_factor(reg, feature_type: str, min_feature_coverage: float, unseen_face: float,
                    frame: FeatureFrame | None = None) -> float:
    """How far (0..1) the registration's own evidence about the feature backs a frame of `reg`:

    - feature coverage: the share of the twin's feature neighbourhood facing the sensor that the cloud shows;
      under min_feature_coverage the feature is not where the pose puts it (the factor falls in proportion);
    - a plane's face that the sensor cannot see at all under the pose (patch_seen_share 0 both ways): the
      labels then lie on some other surface the pose carried them to, and only unseen_face of the
      confidence is kept; seen over part of its span, in proportion up to a third of it. The twin's pose is
      only a prediction of what the sensor sees: where the real points show `frame`'s face itself
      (real_face_share), that counts as seen too. An opening's rim and a hollow are refit from their own points
      and judged there (tasks/frame_rim.py)."""
    factor = 1.0
    cov = float(getattr(reg, "feature_coverage", 1.0))
    if min_feature_coverage > 0 and cov < min_feature_coverage:
        factor *= max(cov, 0.0) / min_feature_coverage
    if feature_type == "plane" and float(getattr(reg, "feature_ring_m", 0.0)) <= 0 \
            and float(getattr(reg, "feature_hollow_m", 0.0)) <= 0:
        seen = max(getattr(reg, "patch_seen_share", (1.0, 1.0)))
        if seen < 0.3 and frame is not None:
            seen = max(seen, real_face_share(reg, frame))
        factor *= unseen_face + (1.0 - unseen_face) * min(1.0, float(seen) / 0.3)
    return float(factor)


def weigh_evidence(frame: FeatureFrame, reg, min_feature_coverage: float, unseen_face: float) -> FeatureFrame:
    """`frame` with its confidence times evidence_factor (the frame itself when that is 1)."""
    factor = evidence_factor(reg, frame.feature_type, min_feature_coverage, unseen_face, frame)
    if factor >= 1.0:
        return frame
    return frame.model_copy(update={"confidence": float(frame.confidence) * factor})


def real_face_share(reg, frame: FeatureFrame, tol_m: float = 0.006, agreement_deg: float = 40.0) -> float:
    """How much (0..1) of the twin's feature patch the real points show as a face where `frame` puts it: the real
    points of reg.labelled_cloud within tol_m of the frame's plane whose normals lie within agreement_deg of its z,
    within the patch's size of its origin; their span along the frame's x and y over the twin's patch span there
    (reg.feature_size_xy_m), the lesser of the two.

    The cloud's normals point to the sensor, so a face the sensor could not see (the pose turned it away: a
    shaker upside down, its frame's z pointing down) has no such points, whatever lies near its plane. The twin
    may hide a face the real object shows (a twin's recessed bottom behind its own foot ring at 70 deg, a small
    head's face at a grazing angle under a pose a few degrees off): the points the sensor returned decide.
    tol_m and agreement_deg are the frame stage's face growth (3 plane_inlier_m, normal_agreement_deg)."""
    size = np.asarray(getattr(reg, "feature_size_xy_m", (0.0, 0.0)), np.float64)
    cloud = getattr(reg, "labelled_cloud", None)
    if cloud is None or cloud.normals is None or len(size) != 2 or size.min() <= 0:
        return 0.0
    T = frame.matrix()
    rel = np.asarray(cloud.points, np.float64) - T[:3, 3]
    u, v, d = rel @ T[:3, 0], rel @ T[:3, 1], rel @ T[:3, 2]
    on = (np.abs(d) < tol_m) & (np.asarray(cloud.normals, np.float64) @ T[:3, 2] > np.cos(np.radians(agreement_deg))) \
        & (np.hypot(u, v) < float(size.max()))
    if on.sum() < 10:
        return 0.0
    span = [float(np.subtract(*np.percentile(a[on], [98, 2]))) for a in (u, v)]
    return float(min(1.0, span[0] / size[0], span[1] / size[1]))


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
