"""frame: fit the task frame to the real points that registration labelled as the feature (frame conventions: docs/design.md).

The registration carries the twin's own feature frame onto the cloud (feature2cloud_prior); the fit
starts from it and refits what the real points decide: plane -> a robust plane through the labelled
points that face the prior's normal, origin at the patch centre, z the outward normal; edge -> the
line of the labelled points, origin halfway along its outermost line, x along it, z the outward
bisector carried from the twin; vertex -> the front-most labelled point along the outward axis.
"""
from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import FeatureFrame, TwinFeature
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.core.geometry import frame_from_axes, orthogonal_unit

FEATURE_TYPES = ("plane", "edge", "vertex")


class FrameConfig(BaseModel):
    """Settings of the frame stage; distances in metres of the real cloud."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    min_confidence: float = Field(0.3, ge=0.0, le=1.0)    # a frame less sure than this is refused (tasks/frame_gate.py)
    plane_inlier_m: float = Field(0.002, gt=0.0)          # robust plane fit: residual scale floor
    normal_agreement_deg: float = Field(40.0, gt=0.0, le=90.0)  # labelled points facing farther from z are not the face
    max_refit_deg: float = Field(15.0, gt=0.0, le=90.0)   # a refit turning z farther from the prior is not trusted
    min_points: int = Field(12, ge=3)                     # fewer labelled points: the frame is the prior's
    seen_share: float = Field(0.8, ge=0.0, le=1.0)        # plane: a patch seen over less of its span keeps the prior's centre
    edge_band_m: float = Field(0.004, gt=0.0)             # edge: real points this close to the blade's plane count
    edge_depth_m: float = Field(0.024, gt=0.0)            # edge: ... and this close to the prior's line along z
    edge_step_m: float = Field(0.004, gt=0.0)             # edge: the profile stepping back this much ends the edge
    vertex_radius_m: float = Field(0.005, gt=0.0)         # vertex: real points this close to the prior's axis count
    vertex_window_m: float = Field(0.06, gt=0.0)          # vertex: ... and this far along it either way
    refit: bool = True                                    # False: report the registration's prior frame


def fit_frame(reg, feature_type: str, cfg: FrameConfig, twin: TwinFeature | None = None) -> FeatureFrame:
    """The task frame of `reg` (a register.Registration) in the cloud's coordinates.

    The start is the registration's feature2cloud_prior; `twin` is needed only for a registration
    without one (the twin's frame is then carried by feature_twin2cloud). Raises ConfigError for an
    unknown feature type and PipelineError when there is nothing to start from.
    """
    if feature_type not in FEATURE_TYPES:
        raise ConfigError(f"frame: feature type {feature_type!r} is not one of {', '.join(FEATURE_TYPES)}")
    if "feature2cloud_prior" in reg.transforms:
        prior = np.asarray(reg.transforms["feature2cloud_prior"], np.float64)
    elif twin is not None and "feature_twin2cloud" in reg.transforms:
        from twinframe.tasks.register.stage import carry_frame
        from twinframe.tasks.register.twin_frame import twin_feature_frame
        feature2twin, _ = twin_feature_frame(twin)
        prior = carry_frame(np.asarray(reg.transforms["feature_twin2cloud"], np.float64), feature2twin, feature_type)
    else:
        raise PipelineError(f"frame: the registration holds transforms {sorted(reg.transforms)} but not "
                            f"feature2cloud_prior; re-run the register stage")
    cloud = reg.labelled_cloud
    labels = np.zeros(len(cloud.points), bool) if cloud.labels is None else np.asarray(cloud.labels) == 1
    every = np.asarray(cloud.points, np.float64)
    pts = every[labels]
    nrm = None if cloud.normals is None else np.asarray(cloud.normals, np.float64)[labels]
    fit_quality = float(np.clip(reg.fitness, 0.0, 1.0))
    extent = float(reg.feature_extent_m)
    if not cfg.refit or (feature_type == "plane" and len(pts) < cfg.min_points):
        support = min(1.0, len(pts) / max(cfg.min_points, 1))
        return _frame(prior, feature_type, 0.5 * fit_quality * support, len(pts), 0.0, extent)
    if feature_type == "plane":
        T, residual, agree, n_used, extent_fit = _plane(pts, nrm, prior, getattr(reg, "patch_seen_share", (1.0, 1.0)), cfg)
        extent = extent_fit or extent
    elif feature_type == "edge":
        T, residual, agree, n_used, extent_fit = _edge(pts, every, prior, extent, cfg)
        extent = extent_fit or extent
    else:
        T, residual, agree, n_used = _vertex(pts, every, prior, np.asarray(getattr(reg, "tip_offset_m", (0, 0, 0)), float), cfg)
    support = min(1.0, n_used / (3.0 * cfg.min_points))
    fit_term = float(np.exp(-(residual / (2.0 * cfg.plane_inlier_m)) ** 2))
    confidence = fit_quality * support * agree * (0.5 + 0.5 * fit_term)
    return _frame(T, feature_type, confidence, n_used, residual, extent)


def _plane(pts, nrm, prior, seen_share, cfg):
    z0, o0 = prior[:3, 2], prior[:3, 3]
    cand = pts
    if nrm is not None:
        facing = nrm @ z0 > np.cos(np.radians(cfg.normal_agreement_deg))
        if facing.sum() >= cfg.min_points:
            cand = pts[facing]
    z, c, w = _robust_plane(cand, z0, o0, cfg.plane_inlier_m)
    spread = np.sort(np.linalg.eigvalsh(np.cov((cand - cand.mean(0)).T)))
    if spread[1] < 0.05 * spread[2]:          # a sliver (an arc of a thin rim) cannot tilt the plane
        z = z0
    angle = _angle(z, z0)
    agree = max(0.0, 1.0 - angle / (2.0 * cfg.max_refit_deg))
    if angle > cfg.max_refit_deg:
        z, agree = z0, 0.5
        d = (cand - o0) @ z0
        c = o0 + z0 * np.median(d)
        w = np.abs(d - np.median(d)) < 3 * cfg.plane_inlier_m
    inl = cand[w > 0.5] if (w > 0.5).sum() >= cfg.min_points else cand
    x = orthogonal_unit(prior[:3, 0], z)
    y = np.cross(z, x)
    # the patch's footprint: the face itself when it is well seen, else every labelled point (a thin
    # rim's top is a few noisy normals, its walls project onto the same ring)
    foot = cand if len(cand) >= max(cfg.min_points, 0.3 * len(pts)) else pts
    rel = foot - c
    u, v = rel @ x, rel @ y
    lo_u, hi_u = np.percentile(u, [1, 99])
    lo_v, hi_v = np.percentile(v, [1, 99])
    extent = float(max(hi_u - lo_u, hi_v - lo_v))
    # where the twin says the sensor sees only part of the patch along an axis (a bottom seen from the
    # side), the middle of the seen points is biased: the registration's coordinate is kept along it
    mid_u = 0.5 * (lo_u + hi_u) if seen_share[0] >= cfg.seen_share else float((o0 - c) @ x)
    mid_v = 0.5 * (lo_v + hi_v) if seen_share[1] >= cfg.seen_share else float((o0 - c) @ y)
    origin = c + x * mid_u + y * mid_v
    # the plane that touches the object at its outermost layer (a mug's foot ring round a recessed
    # bottom, a crowned striking face): the outer layer's plane when it spans the patch, its offset always
    d = (cand - c) @ z
    outer = cand[d > np.percentile(d, 97) - 1.5 * cfg.plane_inlier_m]
    if len(outer) >= cfg.min_points:
        ou, ov = (outer - c) @ x, (outer - c) @ y
        if max(np.ptp(ou), np.ptp(ov)) > 0.6 * extent:
            oc = outer.mean(0)
            n = np.linalg.eigh(np.cov((outer - oc).T))[1][:, 0]
            n = n if n @ z >= 0 else -n
            if _angle(n, z) < 0.5 * cfg.max_refit_deg:
                z = n
                x = orthogonal_unit(x, z)
                y = np.cross(z, x)
        layer = float(np.median((outer - origin) @ z))
    else:
        layer = float(np.median((inl - origin) @ z))
    origin = origin + z * layer
    residual = float(np.sqrt(np.mean(((inl - origin) @ z) ** 2)))
    return frame_from_axes(origin, z, x, z_is_unit=True), residual, agree, len(inl), extent


def _edge(pts, every, prior, extent, cfg):
    """The edge from the real points along the prior's line: the run of the object's outermost profile
    (seen along z) that stays level with the line; it ends where the profile steps back (a handle,
    a bolster) or the points end (the tip). Origin halfway along that run, on its outermost points."""
    x0, z0, o0 = prior[:3, 0], prior[:3, 2], prior[:3, 3]
    y0 = np.cross(z0, x0)
    rel = every - o0
    tau, zeta, eta = rel @ x0, rel @ z0, rel @ y0
    half = max(1.6 * extent, 0.02)       # the real edge may be much longer than the twin's, the prior off along it
    near = (np.abs(eta) < cfg.edge_band_m) & (np.abs(tau) < half) & (np.abs(zeta) < cfg.edge_depth_m)
    if near.sum() < cfg.min_points:
        return prior, 0.0, 0.5, int(near.sum()), float(extent)
    tau, zeta, eta = tau[near], zeta[near], eta[near]
    width = max(0.003, extent / 40.0)
    bins = np.floor(tau / width).astype(np.int64)
    lo_bin = bins.min()
    outer = np.full(bins.max() - lo_bin + 1, np.nan)
    side = np.full(len(outer), np.nan)               # where the seen surface lies across the blade
    for b in np.unique(bins):
        inb = bins == b
        outer[b - lo_bin] = np.percentile(zeta[inb], 90)
        side[b - lo_bin] = np.median(eta[inb])
    centre_bins = np.abs((np.arange(len(outer)) + lo_bin + 0.5) * width) < max(extent / 4.0, 2 * width)
    if not np.isfinite(outer[centre_bins]).any():
        centre_bins = np.isfinite(outer)
    level = float(np.nanmedian(outer[centre_bins]))
    blade_side = float(np.nanmedian(side[centre_bins]))
    # a bin is on the edge when its outermost points are level with the line and its surface lies in the
    # blade's plane (a handle as low as the edge is thicker: its surface lies off that plane)
    on_edge = (np.isfinite(outer) & (np.abs(outer - level) < cfg.edge_step_m)
               & (np.abs(side - blade_side) < cfg.edge_band_m / 3.0))
    start = int(np.clip(-lo_bin, 0, len(outer) - 1))
    if not on_edge[start]:
        cands = np.flatnonzero(on_edge)
        if not len(cands):
            return prior, 0.0, 0.5, int(near.sum()), float(extent)
        start = int(cands[np.argmin(np.abs(cands - start))])
    first, last = start, start
    for step in (-1, 1):
        k, gap = start, 0
        while 0 <= k + step < len(outer) and gap <= 2:
            k += step
            if on_edge[k]:
                gap = 0
                first, last = min(first, k), max(last, k)
            elif np.isfinite(outer[k]) and (outer[k] < level - cfg.edge_step_m
                                            or abs(side[k] - blade_side) >= cfg.edge_band_m / 3.0):
                break                                    # the profile steps back or thickens: a handle
            else:
                gap += 1
    run = (bins - lo_bin >= first) & (bins - lo_bin <= last) & (zeta > level - cfg.edge_step_m)
    strip = every[near][run]
    if len(strip) < 3:
        return prior, 0.0, 0.5, len(strip), float(extent)
    c = strip.mean(0)
    evals, evecs = np.linalg.eigh(np.cov((strip - c).T))
    x = evecs[:, 2] * (1.0 if evecs[:, 2] @ x0 >= 0 else -1.0)
    agree = 1.0
    if _angle(x, x0) > cfg.max_refit_deg or evals[2] < 4.0 * evals[1]:
        x, agree = x0, 0.8
    z = orthogonal_unit(z0, x)
    y = np.cross(z, x)
    t = (strip - c) @ x
    lo, hi = float(t.min()), float(t.max())
    mid = 0.5 * (lo + hi)
    slab = np.abs(t - mid) < max(0.05 * (hi - lo), 0.003)
    zz = (strip[slab] - c) @ z if slab.sum() >= 3 else (strip - c) @ z
    origin = c + x * mid + z * np.percentile(zz, 90) + y * float((o0 - c) @ y)
    residual = float(np.std(zz))
    return frame_from_axes(origin, z, x, z_is_unit=True), residual, agree, len(strip), hi - lo


def _vertex(pts, every, prior, tip_offset, cfg):
    """The front-most real point near the prior's axis (the real tool may be longer or shorter), across the
    axis at the seen tip's centroid moved by tip_offset (3,) (the twin's way from its seen tip to its axis)."""
    z0, o0 = prior[:3, 2], prior[:3, 3]
    rel = every - o0
    d_all = rel @ z0
    lateral = np.linalg.norm(rel - np.outer(d_all, z0), axis=1)
    lab_rel = pts - o0
    lab_lat = np.linalg.norm(lab_rel - np.outer(lab_rel @ z0, z0), axis=1) if len(pts) else np.zeros(0)
    radius = max(cfg.vertex_radius_m, float(np.percentile(lab_lat, 90)) if len(lab_lat) >= 3 else 0.0)
    near = (lateral < radius) & (np.abs(d_all) < cfg.vertex_window_m)
    if near.sum() < 3:
        return frame_from_axes(o0, z0, prior[:3, 0], z_is_unit=True), 0.0, 0.5, int(near.sum())
    d = np.sort(d_all[near])
    top = d[-min(3, len(d))]
    front = d[d > top - 0.003]
    tip = float(np.percentile(front, 90))
    agree = 1.0 if abs(tip) < 0.5 * cfg.vertex_window_m else 0.6
    spread = float(np.std(front))
    origin = o0 + z0 * tip
    front_pts = every[near][d_all[near] > top - 0.003]
    ray = origin / max(np.linalg.norm(origin), 1e-9)                 # the sensor sits at the cloud's origin
    side_view = abs(ray @ z0) < np.cos(np.radians(45.0))              # only one side of the tip is seen
    if len(front_pts) >= 5 and side_view and np.linalg.norm(tip_offset) > 0:
        across = front_pts.mean(0) + tip_offset - o0
        across -= (across @ z0) * z0
        if np.linalg.norm(across) < radius:
            origin = origin + across
    return frame_from_axes(origin, z0, prior[:3, 0], z_is_unit=True), spread, agree, int(near.sum())


def _robust_plane(pts, z0, o0, scale_floor, iterations: int = 8):
    """Iteratively reweighted plane fit (Tukey weights) started from the prior plane: normal z (sign of z0),
    a point c on the plane and the final weights (N,)."""
    z, c = z0 / np.linalg.norm(z0), o0 + z0 * float(np.median((pts - o0) @ z0))
    w = np.ones(len(pts))
    for _ in range(iterations):
        d = (pts - c) @ z
        mad = 1.4826 * float(np.median(np.abs(d - np.median(d))))
        k = 3.0 * max(mad, scale_floor)
        w = np.clip(1.0 - (d / k) ** 2, 0.0, None) ** 2
        if w.sum() < 3:
            break
        c = (w[:, None] * pts).sum(0) / w.sum()
        cov = ((pts - c) * w[:, None]).T @ (pts - c) / w.sum()
        n = np.linalg.eigh(cov)[1][:, 0]
        z = n if n @ z0 >= 0 else -n
    return z, c, w


def _frame(T, feature_type, confidence, n_points, residual, extent) -> FeatureFrame:
    T = frame_from_axes(T[:3, 3], T[:3, 2], T[:3, 0])      # the rotation made exactly orthonormal, z kept
    return FeatureFrame(feature_type=feature_type, origin=tuple(float(v) for v in T[:3, 3]),
                        x_axis=tuple(float(v) for v in T[:3, 0]), y_axis=tuple(float(v) for v in T[:3, 1]),
                        z_axis=tuple(float(v) for v in T[:3, 2]), confidence=float(np.clip(confidence, 0.0, 1.0)),
                        n_points=int(n_points), fit_residual_m=float(residual), extent_m=float(extent))


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)), -1.0, 1.0))))
