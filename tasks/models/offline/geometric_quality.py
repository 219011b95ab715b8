"""Score backend `geometric-quality`: each candidate mask judged by measurable quality, all four kept with reasons.

The offline stand-in for the second VLM agent that compares the four segmented twins. Per candidate, from the
mask and its back-projected depth: does the lifted surface have the shape the feature type needs (flatness for
a plane, linearity for an edge, compactness for a vertex); how well the mask fills its (rotated) bounding box; how
squarely the feature faces the camera; how much of it the other views' masks confirm where those views see the
same surface (lifted through their depth and cameras); and whether it has enough pixels to judge at all.
"""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import CandidateScore, Masks, Scores, TaskSpec, TwinSet, TwinView
from twinframe.core.lazy import lazy_import
from twinframe.tasks.models.offline.depth_lift import cross_view_votes, lift_pixels

cv2 = lazy_import("cv2")                # loaded on first use: cached runs never pay for it

_MEASURE = {"plane": "flatness", "edge": "linearity", "vertex": "compactness"}


class GeometricQualityScorer:
    """Weighted sum of geometry, fill, facing and cross-view agreement, times a support factor, in [0, 1]."""

    class Settings(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")
        kind: Literal["geometric-quality"] = "geometric-quality"
        weight_geometry: float = Field(0.3, ge=0)
        weight_fill: float = Field(0.15, ge=0)
        weight_facing: float = Field(0.25, ge=0)
        weight_agreement: float = Field(0.3, ge=0)
        agreement_tol_m: float = Field(0.003, gt=0)      # another view sees a point where its depth agrees so
        plane_thickness_ratio: float = Field(0.5, gt=0)  # plane: thickness / width (PCA) at which flatness is 0
        edge_width_ratio: float = Field(0.25, gt=0)      # edge: width / length (PCA) at which linearity is 0
        compact_scale_m: float = Field(0.02, gt=0)       # vertex regions of this RMS radius score 0.5
        support_px: int = Field(400, ge=1)               # masks smaller than this are trusted less
        min_points: int = Field(30, ge=3)                # fewer lifted points cannot be judged: score 0

    def __init__(self, settings: "GeometricQualityScorer.Settings | None" = None):
        self.settings = settings or GeometricQualityScorer.Settings()

    def score(self, twins: TwinSet, masks: Masks, spec: TaskSpec) -> Scores:
        s = self.settings
        ftype = spec.feature_type
        points = [lift_pixels(v, m) if m is not None and v.depth is not None else None
                  for v, m in zip(twins.views, masks.masks)]
        cands = []
        for i, (view, mask) in enumerate(zip(twins.views, masks.masks)):
            if mask is None:
                cands.append(CandidateScore(view=i, score=0.0, reason=f"no mask: {masks.reasons[i]}"))
                continue
            if view.depth is None:
                cands.append(CandidateScore(view=i, score=0.0, reason="no depth map to judge the mask's geometry by"))
                continue
            cands.append(self._one(i, view, mask, points[i], twins, masks, ftype))
        best = max(range(len(cands)), key=lambda k: (cands[k].score, -k))
        return Scores(candidates=cands, chosen=best, backend=s.kind, feature_type=ftype)

    def _one(self, i: int, view: TwinView, mask: np.ndarray, pts: np.ndarray, twins: TwinSet, masks: Masks,
             ftype: str) -> CandidateScore:
        s = self.settings
        n_px = int(mask.sum())
        if len(pts) < s.min_points:
            return CandidateScore(view=i, score=0.0, reason=f"only {len(pts)} mask pixels with depth "
                                                            f"(need {s.min_points}) to judge the geometry by")
        pc = lift_pixels(view, mask, frame="camera")
        lam, vec = _pca(pc)
        ray = pc.mean(0) / np.linalg.norm(pc.mean(0))
        if ftype == "plane":
            geom = 1 - np.sqrt(lam[2] / max(lam[1], 1e-12)) / s.plane_thickness_ratio
            facing = abs(float(vec[:, 2] @ ray))
        elif ftype == "edge":
            geom = 1 - np.sqrt(lam[1] / max(lam[0], 1e-12)) / s.edge_width_ratio
            facing = float(np.sqrt(max(0.0, 1 - (vec[:, 0] @ ray) ** 2)))
        else:
            geom = 1 / (1 + np.sqrt(lam.sum()) / s.compact_scale_m)
            facing = _pixel_facing(view, mask)
        geom = float(np.clip(geom, 0.0, 1.0))
        fill = _oriented_fill(mask)
        support, against = cross_view_votes(pts, twins.views, masks.masks, skip=i, tol_m=s.agreement_tol_m)
        judged = int(support.sum() + against.sum())
        agree = float(support.sum() / judged) if judged else None
        support = min(1.0, n_px / s.support_px)
        wsum = s.weight_geometry + s.weight_fill + s.weight_facing + s.weight_agreement
        agree_v = 0.5 if agree is None else agree
        total = (s.weight_geometry * geom + s.weight_fill * fill + s.weight_facing * facing
                 + s.weight_agreement * agree_v) / max(wsum, 1e-12)
        score = float(np.clip(total * np.sqrt(support), 0.0, 1.0))
        comp = {_MEASURE[ftype]: round(float(geom), 4), "fill": round(float(fill), 4),
                "facing": round(float(facing), 4), "agreement": round(float(agree_v), 4),
                "support": round(float(support), 4)}
        agree_txt = ("no other view sees it" if agree is None
                     else f"{100 * agree:.0f}% of what other views see confirmed by their masks")
        reason = (f"{ftype}: {_MEASURE[ftype]} {geom:.2f}, fills {100 * fill:.0f}% of its box, facing {facing:.2f}, "
                  f"{agree_txt}, {n_px} px -> {score:.2f}")
        return CandidateScore(view=i, score=round(score, 6), reason=reason, components=comp)


def _oriented_fill(mask: np.ndarray) -> float:
    """Share of the mask's minimum-area (rotated) bounding box that the mask covers."""
    ys, xs = np.nonzero(mask)
    (_, _), (w, h), _ = cv2.minAreaRect(np.stack([xs, ys], 1).astype(np.float32))
    return float(min(1.0, len(xs) / max((w + 1.0) * (h + 1.0), 1.0)))


def _pca(pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues (3,) descending and eigenvectors (3, 3) as columns of the points' covariance."""
    c = np.cov((pts - pts.mean(0)).T)
    lam, vec = np.linalg.eigh(c)
    return np.maximum(lam[::-1], 0.0), vec[:, ::-1]


def _pixel_facing(view: TwinView, mask: np.ndarray) -> float:
    """Mean |normal . ray| over the mask, normals from the depth map's point grid (mask pixels whose four
    neighbours have depth)."""
    ys, xs = np.nonzero(mask)
    y0, y1 = max(ys.min() - 1, 0), min(ys.max() + 2, mask.shape[0])
    x0, x1 = max(xs.min() - 1, 0), min(xs.max() + 2, mask.shape[1])
    K = np.asarray(view.camera.K, np.float64)
    z = view.depth[y0:y1, x0:x1].astype(np.float64)
    u, v = np.meshgrid(np.arange(x0, x1, dtype=np.float64), np.arange(y0, y1, dtype=np.float64))
    P = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], -1)
    n = np.cross(np.gradient(P, axis=1), np.gradient(P, axis=0))
    norm = np.linalg.norm(n, axis=-1)
    has = z > 0
    valid = mask[y0:y1, x0:x1] & has & (norm > 0)
    valid[1:-1, 1:-1] &= has[:-2, 1:-1] & has[2:, 1:-1] & has[1:-1, :-2] & has[1:-1, 2:]
    valid[[0, -1], :] = False
    valid[:, [0, -1]] = False
    if not valid.any():
        return 0.0
    rays = P[valid] / np.linalg.norm(P[valid], axis=-1, keepdims=True)
    return float(np.mean(np.abs(np.einsum("kc,kc->k", n[valid] / norm[valid][:, None], rays))))
