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
from twinframe.core.geometry import basis_across, frame_from_axes, orthogonal_unit
from twinframe.tasks.frame_axis import revolution_axis
from twinframe.tasks.frame_rim import grow_hollow, refit_hollow, refit_rim

FEATURE_TYPES = ("plane", "edge", "vertex")


class FrameConfig(BaseModel):
    """Settings of the frame stage; distances in metres of the real cloud."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    min_confidence: float = Field(0.4, ge=0.0, le=1.0)    # a frame less sure than this is refused (tasks/frame_gate.py;
    # 0.4, with the evidence gate: on benchmarks/real_objects.py --captures 3 it kept 162 of 163 right frames and
    # refused 4 of 5 wrong ones (163 of 164 and 4 of 4 with the scoop growth), on benchmarks/end_to_end.py kept 68
    # of 68 and refused 4 of 7; best on both: 0.35-0.4)
    plane_inlier_m: float = Field(0.002, gt=0.0)          # robust plane fit: residual scale floor
    normal_agreement_deg: float = Field(40.0, gt=0.0, le=90.0)  # labelled points facing farther from z are not the face
    max_refit_deg: float = Field(15.0, gt=0.0, le=90.0)   # a refit turning z farther from the prior is not trusted
    min_points: int = Field(12, ge=3)                     # fewer labelled points: the frame is the prior's
    seen_share: float = Field(0.8, ge=0.0, le=1.0)        # plane: a patch seen over less of its span keeps the prior's centre
    elongation: float = Field(1.1, gt=1.0)                # plane: a footprint this much longer than wide is cut ...
    wide_fraction: float = Field(0.7, gt=0.0, le=1.0)     # ... to its slices at least this share of its widest
    edge_band_m: float = Field(0.004, gt=0.0)             # edge: real points this close to the blade's plane count
    edge_depth_m: float = Field(0.024, gt=0.0)            # edge: ... and this close to the prior's line along z
    edge_step_m: float = Field(0.004, gt=0.0)             # edge: the profile stepping back this much ends the edge
    vertex_radius_m: float = Field(0.005, gt=0.0)         # vertex: real points this close to the prior's axis count
    vertex_window_m: float = Field(0.06, gt=0.0)          # vertex: ... and this far along it either way
    tip_axis_refit: bool = True                           # vertex: the axis of the round part behind the tip (a chuck)
    tip_axis_depth_m: float = Field(0.05, gt=0.0)         # ... from the real points this far behind the tip
    tip_axis_radius_m: float = Field(0.04, gt=0.0)        # ... and this close to the prior's axis
    tip_axis_min_radius_m: float = Field(0.006, gt=0.0)   # ... a thinner part (a shaft) has normals too noisy to tell
    handle_cue: bool = True                               # edge: the spine is the blade's side in line with the handle
    rim_refit: bool = True                                # plane: a rim (an opening, a scoop) is refit from its top all round
    scoop_growth: bool = True                             # plane: a hollow's labels grow along the tool to its neck
    neck_fraction: float = Field(0.5, gt=0.0, le=1.0)     # ... where its section narrows below this share of its
    # widest (tasks/frame_rim.py grow_hollow; on the real-dev spoons any share from 0.4 to 0.7 frames them right)
    unseen_opening: float = Field(0.3, ge=0.0, le=1.0)   # plane: an opening seen from behind its plane keeps this share
    axis_refit: bool = True                               # plane on a vessel's axis: the real axis turns a tilted prior
    axis_turn_deg: float = Field(7.5, gt=0.0, le=90.0)    # ... when it lies farther than this from the prior's z
    refit: bool = True                                    # False: report the registration's prior frame
    min_feature_coverage: float = Field(0.2, ge=0.0, le=1.0)   # gate: the cloud showing less of the feature's
    # sensor-facing neighbourhood than this lowers the confidence in proportion (tasks/frame_gate.py)
    unseen_face: float = Field(0.4, ge=0.0, le=1.0)       # gate: a plane whose face the pose hides keeps this share


def fit_frame(reg, feature_type: str, cfg: FrameConfig, twin: TwinFeature | None = None) -> FeatureFrame:
    """The task frame of `reg` (a register.Registration) in the cloud's coordinates.

    The start is the registration's feature2cloud_prior; `twin` is needed only for a registration
    without one (the twin's frame is then carried by feature_twin2cloud). Raises ConfigError for an
    unknown feature type and PipelineError when there is nothing to start from.
    """
    if feature_type not in FEATURE_TYPES:
        raise ConfigError(f"frame: feature type {feature_type!r} is not one of {', '.join(FEATURE_TYPES)}")
    prior = _prior(reg, feature_type, twin)
    cloud = reg.labelled_cloud
    labels = np.zeros(len(cloud.points), bool) if cloud.labels is None else np.asarray(cloud.labels) == 1
    every = np.asarray(cloud.points, np.float64)
    pts = every[labels]
    nrm = None if cloud.normals is None else np.asarray(cloud.normals, np.float64)[labels]
    fit_quality = float(np.clip(reg.fitness, 0.0, 1.0))
    extent = float(reg.feature_extent_m)
    every_nrm = None if cloud.normals is None else np.asarray(cloud.normals, np.float64)
    axis = None
    if cfg.refit and cfg.axis_refit and feature_type == "plane" and getattr(reg, "feature_axial", False):
        turned = _turn_to_axis(every, every_nrm, prior, extent, cfg, float(getattr(reg, "feature_ring_m", 0.0)) > 0)
        if turned is not None:          # the registration's tilt undone: the feature's points are found again
            prior, axis, face = turned
            if face is not None:
                pts, nrm = every[face], every_nrm[face]
        elif float(getattr(reg, "feature_ring_m", 0.0)) <= 0:
            axis = _local_axis(every, every_nrm, prior, extent, cfg)
    ring = float(getattr(reg, "feature_ring_m", 0.0))
    rim = None
    if cfg.refit and cfg.rim_refit and feature_type == "plane":
        if ring > 0:
            rim = refit_rim(every, prior, ring, cfg.max_refit_deg)
        elif float(getattr(reg, "feature_hollow_m", 0.0)) > 0:
            hollow = every[grow_hollow(every, labels, prior, cfg.neck_fraction)] if cfg.scoop_growth else pts
            rim = refit_hollow(hollow, prior, 2.0 * cfg.max_refit_deg)   # a rim all round holds a larger tilt
    if rim is None and cfg.refit and feature_type == "plane" and len(pts) < cfg.min_points:
        seeded = _face_of_few(pts, nrm, prior, every, every_nrm, cfg)
        if seeded is not None:          # a few labels on a real face larger than the twin's: that face is fitted
            pts, nrm = seeded, None
    if rim is None and (not cfg.refit or (feature_type == "plane" and len(pts) < cfg.min_points)):
        support = min(1.0, len(pts) / max(cfg.min_points, 1))
        return _frame(prior, feature_type, 0.5 * fit_quality * support, len(pts), 0.0, extent)
    if rim is not None:                  # an opening or a hollow: the rim's centre, whatever the labels covered
        T = frame_from_axes(rim.origin, rim.z, prior[:3, 0], z_is_unit=True)
        residual, n_used, extent = rim.residual_m, len(rim.points), 2.0 * rim.radius_m
        agree = 1.0 if rim.arc_share >= 0.5 else 0.8           # half a circle or more fixes its centre well
        # an opening whose plane the sensor sees from behind was never looked into: the "rim" traced is the far
        # edge of what was seen (the foot of a vessel registered upside down), and nothing confirms a hollow
        sensor = np.asarray(reg.transforms.get("sensor2cloud", np.eye(4)), np.float64)[:3, 3]
        if float(rim.z @ (sensor - rim.origin)) < 0.0:
            agree *= cfg.unseen_opening
    elif feature_type == "plane":
        seen = getattr(reg, "patch_seen_share", (1.0, 1.0)) if axis is None else (1.0, 1.0)
        sensor = np.asarray(reg.transforms.get("sensor2cloud", np.eye(4)), np.float64)[:3, 3]
        T, residual, agree, n_used, extent_fit = _plane(pts, nrm, prior, seen, cfg, every, every_nrm, sensor)
        extent = extent_fit or extent
        if axis is not None:            # a vessel's bottom is centred on its axis, whatever part of it is seen
            T = T.copy()
            T[:3, 3] = _on_line(axis.point, axis.direction, T[:3, 3], T[:3, 2])
    elif feature_type == "edge":
        T, residual, agree, n_used, extent_fit = _edge(pts, every, prior, extent, cfg)
        if agree >= 1.0 and n_used >= cfg.min_points:        # again along the line found: a prior askew of the
            T2, r2, a2, n2, e2 = _edge(pts, every, T, extent_fit, cfg)   # blade sees only part of a long edge
            if a2 >= 1.0 and e2 >= extent_fit and _angle(T2[:3, 0], prior[:3, 0]) <= cfg.max_refit_deg:
                T, residual, agree, n_used, extent_fit = T2, r2, a2, n2, e2
        if cfg.handle_cue and _handle_behind_edge(every, T) is False:
            F = T.copy()                        # the handle lies on this side: it is the spine, the edge is across
            F[:3, 1], F[:3, 2] = -T[:3, 1], -T[:3, 2]
            T2, r2, a2, n2, e2 = _edge(pts, every, F, extent_fit or extent, cfg)
            if n2 >= cfg.min_points and _handle_behind_edge(every, T2) is True:
                T, residual, agree, n_used, extent_fit = T2, r2, a2, n2, e2
        extent = extent_fit or extent
    else:
        tip_offset = np.asarray(getattr(reg, "tip_offset_m", (0, 0, 0)), float)
        n_axis = 0
        if cfg.tip_axis_refit and every_nrm is not None:
            refit, n_axis = _tip_axis(every, every_nrm, prior, cfg)
            if refit is not prior:      # on the real axis already: the twin's way from its seen tip to its own
                prior, tip_offset = refit, np.zeros(3)     # axis (another make's nose) would move it off again
        T, residual, agree, n_used = _vertex(pts, every, prior, tip_offset, cfg)
        if n_used >= 3:                 # a tip found on an axis that the round part behind it fixed: the frame
            n_used = max(n_used, n_axis)   # rests on those points too (a blunt collet has few points near its axis)
    support = min(1.0, n_used / (3.0 * cfg.min_points))
    fit_term = float(np.exp(-(residual / (2.0 * cfg.plane_inlier_m)) ** 2))
    confidence = fit_quality * support * agree * (0.5 + 0.5 * fit_term)
    return _frame(T, feature_type, confidence, n_used, residual, extent)


def tip_pinned(reg, feature_type: str, cfg: FrameConfig, twin: TwinFeature | None = None) -> bool:
    """Whether fit_frame's tip rests on the axis of the real round part behind it (a drill's chuck): such a
    tip is found on the real points themselves, so how little of the twin's feature the cloud shows under
    the registered pose says nothing against it."""
    cloud = reg.labelled_cloud
    if feature_type != "vertex" or not (cfg.refit and cfg.tip_axis_refit) or cloud.normals is None:
        return False
    prior = _prior(reg, feature_type, twin)
    refit, _ = _tip_axis(np.asarray(cloud.points, np.float64), np.asarray(cloud.normals, np.float64), prior, cfg)
    return refit is not prior


def _prior(reg, feature_type: str, twin: TwinFeature | None) -> np.ndarray:
    """The registration's feature2cloud (4, 4), where a frame's fit starts."""
    if "feature2cloud_prior" in reg.transforms:
        return np.asarray(reg.transforms["feature2cloud_prior"], np.float64)
    if twin is not None and "feature_twin2cloud" in reg.transforms:
        from twinframe.tasks.register.stage import carry_frame
        from twinframe.tasks.register.twin_frame import twin_feature_frame
        feature2twin, _ = twin_feature_frame(twin)
        return carry_frame(np.asarray(reg.transforms["feature_twin2cloud"], np.float64), feature2twin, feature_type)
    raise PipelineError(f"frame: the registration holds transforms {sorted(reg.transforms)} but not "
                        f"feature2cloud_prior; re-run the register stage")


def _plane(pts, nrm, prior, seen_share, cfg, every=None, every_nrm=None, sensor=None):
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
    # a face flat within the sensor's noise over many points is the real face, though the twin's pose tilts
    # it more than max_refit_deg (a head of other proportions): trusted up to twice that, less agreeing
    flat = np.sqrt(max(spread[0], 0.0)) < 0.5 * cfg.plane_inlier_m and len(cand) >= 3 * cfg.min_points \
        and spread[1] >= 0.05 * spread[2]
    if cfg.max_refit_deg < angle <= 2.0 * cfg.max_refit_deg and flat:
        agree = 1.0 - angle / (4.0 * cfg.max_refit_deg)
    elif angle > cfg.max_refit_deg:
        z, agree = z0, 0.5
        d = (cand - o0) @ z0
        c = o0 + z0 * np.median(d)
        w = np.abs(d - np.median(d)) < 3 * cfg.plane_inlier_m
    inl = cand[w > 0.5] if (w > 0.5).sum() >= cfg.min_points else cand
    if every is not None and every_nrm is not None and len(inl) >= cfg.min_points:
        grown = _grow_face(inl, every, every_nrm, z, c, 3.0 * cfg.plane_inlier_m, cfg.normal_agreement_deg)
        if grown is not None:
            cand = grown
    x = orthogonal_unit(prior[:3, 0], z)
    y = np.cross(z, x)
    # the patch's footprint: the face itself when it is well seen, else every labelled point (a thin
    # rim's top is a few noisy normals, its walls project onto the same ring)
    foot = cand if len(cand) >= max(cfg.min_points, 0.3 * len(pts)) else pts
    on_face = foot is cand
    rel = foot - c
    u, v = rel @ x, rel @ y
    # an elongated footprint is cut to its wide part: a blade ends where it narrows into its neck
    # (labels that ran on along a flat shank toward the handle); a round face is cut symmetrically
    wide, along = np.ones(len(foot), bool), None
    span_u, span_v = (float(np.subtract(*np.percentile(a, [98, 2]))) for a in (u, v))
    if span_u > cfg.elongation * span_v:
        wide, along = _wide_part(u, v, cfg.wide_fraction), 0
    elif span_v > cfg.elongation * span_u:
        wide, along = _wide_part(v, u, cfg.wide_fraction), 1
    lo_u, hi_u = np.percentile(u[wide], [1, 99])
    lo_v, hi_v = np.percentile(v[wide], [1, 99])
    extent = float(max(hi_u - lo_u, hi_v - lo_v))
    if not wide.all() and foot is cand:
        cand = cand[wide]
    # where the twin says the sensor sees only part of the patch along an axis (a bottom seen from the
    # side), the middle of the seen points is biased: the registration's coordinate is kept along it;
    # along a blade that narrows, the centre is its area's centre (the mean of its evenly spread points)
    mid_u = 0.5 * (lo_u + hi_u) if along != 0 else float(np.mean(u[wide]))
    mid_v = 0.5 * (lo_v + hi_v) if along != 1 else float(np.mean(v[wide]))
    # the twin's pose only predicts what the sensor sees (its own recess, or a pose a few degrees off at a grazing
    # angle, may hide its patch): a flat real face whose borders nothing in front of it hides was seen whole
    if min(seen_share) < cfg.seen_share and sensor is not None and every is not None and on_face \
            and len(foot) >= 3 * cfg.min_points and _seen_whole(foot, z, every, sensor, cfg.plane_inlier_m):
        seen_share = (1.0, 1.0)
    mid_u = mid_u if seen_share[0] >= cfg.seen_share else float((o0 - c) @ x)
    mid_v = mid_v if seen_share[1] >= cfg.seen_share else float((o0 - c) @ y)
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


def _seen_whole(face: np.ndarray, z: np.ndarray, every: np.ndarray, sensor: np.ndarray, tol_m: float,
                n_sectors: int = 16, max_hidden: float = 0.125) -> bool:
    """Whether the sensor at `sensor` (3,) saw the whole of the face `face` (K, 3, on a plane of normal z that
    faces the sensor): on the plane just beyond the face's border in every sector round its middle, nothing of
    the real cloud `every` (N, 3) lies in front of the plane on the line of sight (at most max_hidden of the
    sectors). A face cut short by an occluder (a recessed bottom behind its foot ring, a face behind another
    part) has that occluder in front of its border; a flat face cut by nothing ends where the face ends."""
    m = face.mean(0)
    if float(z @ (sensor - m)) <= 0.0:
        return False
    x, y = basis_across(z)
    rel = face - m
    u, v = rel @ x, rel @ y
    sector = np.floor((np.arctan2(v, u) + np.pi) / (2 * np.pi) * n_sectors).astype(np.int64) % n_sectors
    r = np.hypot(u, v)
    front = (every - m) @ z > 2.0 * tol_m           # in front of the plane: the face's own points hide nothing
    ray = every[front] - sensor
    hidden = 0
    for k in range(n_sectors):
        reach = r[sector == k]
        if not len(reach):
            hidden += 1                       # a sector without face points: not seen there
            continue
        a = 2 * np.pi * (k + 0.5) / n_sectors - np.pi
        probe = m + (float(reach.max()) + 2.0 * tol_m) * (np.cos(a) * x + np.sin(a) * y)
        d = probe - sensor
        length = float(np.linalg.norm(d))
        d = d / length
        along = ray @ d
        lateral = np.linalg.norm(ray - np.outer(along, d), axis=1)
        hidden += int(((lateral < tol_m) & (along > 0.0) & (along < length - 2.0 * tol_m)).sum() >= 2)
    return hidden <= max_hidden * n_sectors


def _face_of_few(pts, nrm, prior, every, every_nrm, cfg) -> np.ndarray | None:
    """The real face that a few labelled points (fewer than min_points) lie on, grown over the real points, when at
    least 3 of them face the prior's normal and the face reaches min_points; else None. A twin whose face is
    small beside the real one's (another make's head, the twin scaled to the whole tool) labels only the few
    real points its own face covers, too few to fit a plane on, while the real face they lie on is well seen."""
    if nrm is None or every_nrm is None or len(pts) < 3:
        return None
    facing = nrm @ prior[:3, 2] > np.cos(np.radians(cfg.normal_agreement_deg))
    if facing.sum() < 3:
        return None
    n = nrm[facing].mean(0)
    n /= max(float(np.linalg.norm(n)), 1e-12)
    grown = _grow_face(pts[facing], every, every_nrm, n, pts[facing].mean(0), 3.0 * cfg.plane_inlier_m,
                       cfg.normal_agreement_deg)
    return grown if grown is not None and len(grown) >= cfg.min_points else None


def _turn_to_axis(every, normals, prior, extent, cfg, rim: bool):
    """(prior turned onto the real vessel's axis, the Axis, which real points are the feature (N,) bool) when
    the real points' axis of revolution lies more than axis_turn_deg from the prior's z (a twin of other
    proportions registered askew) and within 60 deg of it; else None. A face's points (a bottom) are the
    real points at the extreme end along the axis, within the feature's size of it, its origin there; a
    rim (rim True: an opening, refit from its top anyway) keeps the prior's level, its points None."""
    if normals is None:
        return None
    axis = revolution_axis(every, normals, cfg.plane_inlier_m)
    if axis is None or not axis.pinned():
        return None
    z0, o0 = prior[:3, 2], prior[:3, 3]
    a = axis.direction if axis.direction @ z0 >= 0 else -axis.direction
    turn = _angle(a, z0)
    if not cfg.axis_turn_deg < turn <= 60.0:
        return None
    rel = every - axis.point
    t = rel @ a
    lateral = np.linalg.norm(rel - np.outer(t, a), axis=1)
    near = lateral < 0.6 * max(extent, 0.01)
    if near.sum() < cfg.min_points:
        return None
    t_end = float(np.percentile(t[near], 99.5))
    face = near & (t > t_end - max(3.0 * cfg.plane_inlier_m, 0.1 * extent))
    if face.sum() < cfg.min_points:
        return None
    if rim:
        origin, face = axis.point + a * float((o0 - axis.point) @ a), None
    else:
        origin = axis.point + a * t_end
    T = frame_from_axes(origin, a, orthogonal_unit(prior[:3, 0], a), z_is_unit=True)
    return T, axis, face


def _local_axis(every, normals, prior, extent, cfg):
    """The real vessel's axis from its points within the feature's size of the prior's axis (a pan's long handle
    and whatever else lies beyond would pull a fit over every point askew), when it is pinned and lies within
    axis_turn_deg of the prior's z (a farther one is _turn_to_axis's); else None. A partly seen face (a pan's
    floor behind its wall, a bottom seen from the side) has its middle off centre; the axis has not."""
    if normals is None or extent <= 0:
        return None
    z0, o0 = prior[:3, 2], prior[:3, 3]
    rel = every - o0
    near = np.linalg.norm(rel - np.outer(rel @ z0, z0), axis=1) < extent
    axis = revolution_axis(every[near], normals[near], cfg.plane_inlier_m)
    if axis is None or not axis.pinned() or min(_angle(axis.direction, z0), _angle(-axis.direction, z0)) > \
            cfg.axis_turn_deg:
        return None
    return axis


def _on_line(p: np.ndarray, d: np.ndarray, q: np.ndarray, n: np.ndarray) -> np.ndarray:
    """Where the line through p along d meets the plane through q with normal n (q itself when parallel)."""
    den = float(d @ n)
    return q if abs(den) < 1e-6 else p + d * float((q - p) @ n) / den


def _grow_face(face: np.ndarray, every: np.ndarray, normals: np.ndarray, z: np.ndarray, c: np.ndarray,
               tol_m: float, agreement_deg: float, cap: int = 40000) -> np.ndarray | None:
    """The real points of the face that `face` (K, 3, labelled points on the plane (z, c)) lies on: every
    point within tol_m of the plane whose normal is within agreement_deg of it (either side: a thin blade
    may be seen from behind) and that is linked to the labelled ones by steps of a few point spacings;
    an even share of at most `cap` of them. None when the face grows by nothing. Labels carried from a
    twin cover the twin's face; the real face may reach farther."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    on = (np.abs((every - c) @ z) < tol_m) & (np.abs(normals @ z) > np.cos(np.radians(agreement_deg)))
    if len(face) < 3 or not on.any():
        return None
    pool, row = _unique_rows(np.concatenate([face, every[on]]))
    face_rows = np.unique(row[: len(face)])
    if len(pool) <= len(face_rows):
        return None
    is_face = np.zeros(len(pool), bool)
    is_face[face_rows] = True
    step = int(np.ceil(len(pool) / cap))
    pool, is_face = pool[::step], is_face[::step]
    tree = cKDTree(pool)
    spacing = float(np.median(tree.query(pool[:: max(1, len(pool) // 500)], k=2)[0][:, 1]))
    radius = float(np.clip(3.0 * spacing, 0.002, 0.008))
    pairs = tree.query_pairs(radius, output_type="ndarray")
    n = len(pool)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    linked = np.isin(label, np.unique(label[is_face]))
    return pool[linked]


def _unique_rows(a: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """np.unique(a, axis=0) of (N, 3) points (the distinct rows in lexicographic order) and, for each row of a,
    its row in that result; a sort by three keys, several times faster than unique's sort of row records."""
    order = np.lexsort((a[:, 2], a[:, 1], a[:, 0]))
    s = a[order]
    new = np.ones(len(a), bool)
    new[1:] = (s[1:] != s[:-1]).any(axis=1)
    row = np.empty(len(a), np.int64)
    row[order] = np.cumsum(new) - 1
    return s[new], row


def _wide_part(u: np.ndarray, v: np.ndarray, fraction: float) -> np.ndarray:
    """(N,) bool: the points of the contiguous run of slices along u, from the widest slice on, whose
    width across (spread of v) is at least `fraction` of the widest's."""
    width = max(0.003, float(np.ptp(u)) / 30.0)
    bins = np.floor((u - u.min()) / width).astype(np.int64)
    span = np.full(bins.max() + 1, np.nan)
    for b in np.unique(bins):
        vb = v[bins == b]
        if len(vb) >= 3:
            span[b] = np.subtract(*np.percentile(vb, [98, 2]))
    if not np.isfinite(span).any():
        return np.ones(len(u), bool)
    best = int(np.nanargmax(span))
    ok = ~(span < fraction * span[best])          # empty slices (slots, dropout) do not end the run
    lo = hi = best
    while lo > 0 and ok[lo - 1]:
        lo -= 1
    while hi < len(span) - 1 and ok[hi + 1]:
        hi += 1
    keep = (bins >= lo) & (bins <= hi)
    return keep if keep.sum() >= 10 else np.ones(len(u), bool)


def _edge(pts, every, prior, extent, cfg):
    """The edge from the real points along the prior's line: the run of the object's outermost profile
    (seen along z) that stays level with the line; it ends where the profile steps back (a handle,
    a bolster) or the points end (the tip). Origin halfway along that run, on its outermost points."""
    x0, z0, o0 = prior[:3, 0], prior[:3, 2], prior[:3, 3]
    y0 = np.cross(z0, x0)
    rel = every - o0
    tau, zeta, eta = rel @ x0, rel @ z0, rel @ y0
    half = max(3.0 * extent, 0.06)       # the real edge may be much longer than the twin's, the prior off along it
    # across the line: the blade's depth inward, and farther outward, where an edge that curves up into
    # its tip runs (nothing else of the tool lies beyond its edge)
    near = (np.abs(eta) < cfg.edge_band_m) & (np.abs(tau) < half) & (zeta > -cfg.edge_depth_m) \
        & (zeta < 2.5 * cfg.edge_depth_m)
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
    # the run follows the profile from bin to bin: a real edge curves up into its tip and its blade may lie
    # a little askew of the prior's plane, so each bin is compared with the last one on the edge; the run
    # ends where the profile steps back or the surface jumps off the blade's plane (a bolster, a handle)
    # or the points end (the tip)
    start = int(np.clip(-lo_bin, 0, len(outer) - 1))
    level_ok = np.isfinite(outer) & (np.abs(outer - level) < cfg.edge_step_m) \
        & (np.abs(side - blade_side) < cfg.edge_band_m / 3.0)
    if not level_ok[start]:
        cands = np.flatnonzero(level_ok)
        if not len(cands):
            return prior, 0.0, 0.5, int(near.sum()), float(extent)
        start = int(cands[np.argmin(np.abs(cands - start))])
    first, last = start, start
    reach = max(1, int(np.ceil(2.0 * cfg.edge_step_m / width)))     # bins over which a step is judged
    for step in (-1, 1):
        k, gap, kept = start, 0, [start]
        while 0 <= k + step < len(outer) and gap <= 2:
            k += step
            if not np.isfinite(outer[k]):
                gap += 1
                continue
            recent = kept[-reach:]
            jump = abs(outer[k] - _extrapolate(kept[-3 * reach:], outer, k)) >= cfg.edge_step_m \
                or abs(side[k] - np.median(side[recent])) >= 0.75 * cfg.edge_band_m \
                or abs(outer[k] - level) >= 2.5 * cfg.edge_depth_m
            if jump:
                break                                    # the profile steps back or thickens: a handle
            gap = 0
            kept.append(k)
            first, last = min(first, k), max(last, k)
    run = (bins - lo_bin >= first) & (bins - lo_bin <= last) & (zeta > outer[bins - lo_bin] - cfg.edge_step_m)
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
    mid, arc = _arc_middle(t, (strip - c) @ z, width)
    slab = np.abs(t - mid) < max(0.05 * (hi - lo), 0.003)
    zz = (strip[slab] - c) @ z if slab.sum() >= 3 else (strip - c) @ z
    origin = c + x * mid + z * np.percentile(zz, 90) + y * float((o0 - c) @ y)
    residual = float(np.std(zz))
    return frame_from_axes(origin, z, x, z_is_unit=True), residual, agree, len(strip), max(arc, hi - lo)


def _handle_behind_edge(every: np.ndarray, T: np.ndarray, bin_m: float = 0.01) -> bool | None:
    """Whether the tool's handle lies behind the edge of frame T (4, 4: x along the edge, z from spine to edge,
    origin on it). A knife's handle sits in line with its spine and the edge drops below it, so the handle's
    points stay well back from the edge line while the blade's reach it; a frame on the spine has the
    handle reaching its line too. The handle is the thick part along x (its points spread across the
    blade's plane), the blade the thin part. None when the points cannot tell."""
    x, z, o = T[:3, 0], T[:3, 2], T[:3, 3]
    rel = every - o
    tau, zeta, eta = rel @ x, rel @ z, rel @ np.cross(z, x)
    keep = np.abs(eta) < 0.03
    tau, zeta, eta = tau[keep], zeta[keep], eta[keep]
    if len(tau) < 50:
        return None
    bins = np.floor((tau - tau.min()) / bin_m).astype(np.int64)
    spread = np.full(bins.max() + 1, np.nan)
    for b in np.unique(bins):
        if (bins == b).sum() >= 10:
            spread[b] = np.subtract(*np.percentile(eta[bins == b], [98, 2]))
    if np.isfinite(spread).sum() < 4:
        return None
    thin = float(np.nanpercentile(spread, 25))
    handle = np.isin(bins, np.flatnonzero(spread > 2.0 * thin + 0.002))
    blade = np.isin(bins, np.flatnonzero(spread < 1.5 * thin))
    if handle.sum() < 20 or blade.sum() < 20:
        return None
    depth = float(np.subtract(*np.percentile(zeta[blade], [98, 2])))
    gap = float(np.percentile(zeta[handle], 98) - np.percentile(zeta[blade], 98))
    if gap < -0.3 * depth:
        return True
    return False if gap > -0.15 * depth else None


def _extrapolate(idx: list[int], values: np.ndarray, k: int) -> float:
    """values at bin k as the line through the last bins idx continues (their median when too few): an edge
    curving smoothly into its tip follows it, a step does not."""
    if len(idx) < 4:
        return float(np.median(values[idx]))
    slope, icpt = np.polyfit(np.asarray(idx, float), values[idx], 1)
    return float(slope * k + icpt)


def _arc_middle(t: np.ndarray, h: np.ndarray, width: float) -> tuple[float, float]:
    """Where along t the outermost profile h(t) of an edge strip is halfway along its length (an edge that
    curves into its tip is longer than its chord), and that length."""
    bins = np.floor((t - t.min()) / width).astype(np.int64)
    idx = np.unique(bins)
    pos = np.array([t[bins == b].mean() for b in idx])
    top = np.array([np.percentile(h[bins == b], 90) for b in idx])
    if len(idx) < 3:
        return 0.5 * float(t.min() + t.max()), float(np.ptp(t))
    top = np.convolve(np.pad(top, 1, mode="edge"), np.ones(3) / 3, mode="valid")   # noise is not length
    pos = np.concatenate([[t.min()], pos, [t.max()]])
    top = np.concatenate([[top[0]], top, [top[-1]]])
    seg = np.hypot(np.diff(pos), np.diff(top))
    cum = np.concatenate([[0.0], np.cumsum(seg)])
    return float(np.interp(0.5 * cum[-1], cum, pos)), float(cum[-1])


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


def _tip_axis(every, normals, prior, cfg):
    """prior (4, 4) turned onto the axis of the round part behind the tip on the real points (a drill's chuck
    and the motor housing in line with it: surfaces of revolution about the drilling axis), its origin
    moved across onto that axis; prior itself when that axis is not pinned, or turns z by less than 2 deg
    (no better) or more than twice max_refit_deg (another part). Also the number of real points the axis
    was fitted on (0 when prior is returned)."""
    z0, o0 = prior[:3, 2], prior[:3, 3]
    rel = every - o0
    d = rel @ z0
    lateral = np.linalg.norm(rel - np.outer(d, z0), axis=1)
    sel = (d > -cfg.tip_axis_depth_m) & (d < 0.5 * cfg.vertex_window_m) & (lateral < cfg.tip_axis_radius_m)
    if sel.sum() < 30:
        return prior, 0
    axis = revolution_axis(every[sel], normals[sel], 0.5 * cfg.plane_inlier_m)
    if axis is None or not axis.pinned():
        return prior, 0
    a = axis.direction if axis.direction @ z0 >= 0 else -axis.direction
    turn = _angle(a, z0)
    rel_a = every[sel] - axis.point
    radius = float(np.median(np.linalg.norm(rel_a - np.outer(rel_a @ a, a), axis=1)))
    if not 2.0 <= turn <= 2.0 * cfg.max_refit_deg or radius < cfg.tip_axis_min_radius_m:
        return prior, 0
    origin = axis.point + a * float((o0 - axis.point) @ a)
    if np.linalg.norm(origin - o0) > cfg.tip_axis_radius_m:
        return prior, 0
    return frame_from_axes(origin, a, orthogonal_unit(prior[:3, 0], a), z_is_unit=True), int(sel.sum())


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
