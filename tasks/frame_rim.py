"""Rims refit on the real points: an opening's circle and a hollow's rim plane, wherever the twin's labels fell.

An opening's frame is the rim circle's centre on the rim plane (docs/design.md). Labels carried from a twin
of other proportions land on part of the rim, on a handle that reaches the rim's level (a measuring cup),
or nowhere at all when the real vessel is taller than the twin; a footprint of the labelled points then
puts the centre far off. The rim itself is plain to see: around the opening's axis it is the object's
top along z. So in every sector around the prior's axis the highest real point is taken, and a circle of
about the twin's rim radius is fitted to those points (RANSAC, then least squares): its centre is the
origin, the plane through its points the rim plane.

A scoop's frame is its hollow's rim plane, origin at the rim's middle, z out of the concave side. The
labelled real points are the hollow; the highest of them in every sector round it are its rim; the plane
through those is the rim plane, and an ellipse through them (those toward the handle, where a neck joins
or the rim fades out, left out) gives the middle. A twin's bowl shorter than the real one labels only part
of it (the tip side, where the twin's tip was put), so the hollow is first grown along the tool over the
real points, slice by slice, until its section narrows into the neck (grow_hollow).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twinframe.core.geometry import basis_across


@dataclass(frozen=True)
class RimFit:
    """A rim found on the real points: origin (3,) on the rim plane, its normal z (3,), the rim points used
    (K, 3), the circle's radius (m), its rms residual (m) and the share of the circle its points cover."""

    origin: np.ndarray
    z: np.ndarray
    points: np.ndarray
    radius_m: float
    residual_m: float
    arc_share: float


def ring_radius(region: np.ndarray, feature2twin: np.ndarray, surface: np.ndarray, min_hole: float = 0.55,
                min_depth: float = 0.3) -> float:
    """The radius (twin metres) of an opening's rim: a feature surface region (K, 3) that is a round ring
    about the feature's z axis (its inner radius more than min_hole of its outer, points all round) with
    nothing of the twin's surface (M, 3) inside it closer below its plane than min_depth of its radius
    (a vessel's hollow, not a foot ring round a recessed bottom); else 0."""
    if len(region) < 30:
        return 0.0
    o, z = feature2twin[:3, 3], feature2twin[:3, 2]
    rel = region - o
    u, v = rel @ feature2twin[:3, 0], rel @ feature2twin[:3, 1]
    r = np.hypot(u, v)
    inner, mid, outer = np.percentile(r, [5, 50, 95])
    sectors = np.unique(np.floor((np.arctan2(v, u) + np.pi) / (2 * np.pi) * 36).astype(int) % 36)
    if not (outer > 0 and inner > min_hole * outer and len(sectors) >= 32):
        return 0.0
    rel_s = surface - o
    h = rel_s @ z
    lateral = np.linalg.norm(rel_s - np.outer(h, z), axis=1)
    inside = (lateral < 0.5 * mid) & (h < 0.5 * mid)
    if inside.any() and float(-h[inside].max()) < min_depth * mid:
        return 0.0
    return float(mid)


def refit_rim(points: np.ndarray, prior: np.ndarray, radius_m: float, max_tilt_deg: float,
              n_sectors: int = 72, tol_m: float = 0.0025, min_depth: float = 0.3, seed: int = 0) -> RimFit | None:
    """The rim of radius about radius_m (m) among the real points (N, 3) around the axis of `prior` (4, 4, z
    out of the opening), or None when too little of a circle of that size is seen or it has a floor close
    behind it (less than min_depth of its radius: a bottom's foot ring)."""
    z0, o0 = prior[:3, 2], prior[:3, 3]
    e1, e2 = basis_across(z0)
    rel = points - o0
    h = rel @ z0
    u, v = rel @ e1, rel @ e2
    r = np.hypot(u, v)
    # the real rim may be a rim radius above or below the twin's (a taller vessel), and off its axis a little
    near = (r > 0.5 * radius_m) & (r < 1.6 * radius_m) & (np.abs(h) < radius_m + 0.01)
    if near.sum() < 20:
        return None
    sector = np.floor((np.arctan2(v[near], u[near]) + np.pi) / (2 * np.pi) * n_sectors).astype(np.int64) % n_sectors
    idx = np.flatnonzero(near)
    top = []
    for s in np.unique(sector):
        ins = idx[sector == s]
        hs = h[ins]
        top.extend(ins[hs > hs.max() - 0.0015])             # the sector's highest points: the rim's top there
    top = np.asarray(top, np.int64)
    if len(top) < 12:
        return None
    Q = points[top]
    z, c = rim_plane(Q, z0, tol_m)
    if np.degrees(np.arccos(np.clip(z @ z0, -1.0, 1.0))) > max_tilt_deg:
        z, c = z0, o0 + z0 * float(np.median(h[top]))
    f1, f2 = basis_across(z)
    q = np.stack([(Q - c) @ f1, (Q - c) @ f2], 1)
    circle = _ransac_circle(q, (0.6 * radius_m, 1.6 * radius_m), tol_m, np.random.default_rng(seed))
    if circle is None:
        return None
    centre, rc, inl = circle
    ang = np.arctan2(q[inl, 1] - centre[1], q[inl, 0] - centre[0])
    arc = len(np.unique(np.floor((ang + np.pi) / (2 * np.pi) * 36).astype(int) % 36)) / 36.0
    if inl.sum() < 12 or arc < 0.25:
        return None
    resid = float(np.sqrt(np.mean((np.hypot(*(q[inl] - centre).T) - rc) ** 2)))
    origin = c + f1 * centre[0] + f2 * centre[1]
    origin = origin + z * float(np.median((Q[inl] - origin) @ z))
    # an opening looks into a hollow: real points inside the circle lie deep below it or not at all; a floor
    # just behind the circle is a foot ring round a bottom (the twin registered upside down), not a rim
    rel = points - origin
    depth = rel @ z
    axial = np.linalg.norm(rel - np.outer(depth, z), axis=1) < 0.5 * rc
    inside = axial & (depth < 0.5 * rc)
    if inside.sum() >= 5 and float(-np.percentile(depth[inside], 95)) < min_depth * rc:
        return None
    return RimFit(origin, z, Q[inl], float(rc), resid, float(arc))


def hollow_depth(region: np.ndarray, feature2twin: np.ndarray) -> float:
    """How deep (twin metres) a feature surface region (K, 3) lies below its frame's plane in its middle: a
    hollow framed at its rim (a scoop) is deep there, a face or a ring not (0)."""
    if len(region) < 30:
        return 0.0
    rel = region - feature2twin[:3, 3]
    h = rel @ feature2twin[:3, 2]
    u, v = rel @ feature2twin[:3, 0], rel @ feature2twin[:3, 1]
    half_u, half_v = (0.5 * float(np.subtract(*np.percentile(a, [98, 2]))) for a in (u, v))
    if min(half_u, half_v) <= 0:
        return 0.0
    middle = np.hypot(u / half_u, v / half_v) < 0.35
    if middle.sum() < 5:
        return 0.0
    depth = -float(np.median(h[middle]))
    return depth if depth > 0.1 * np.sqrt(half_u * half_v) else 0.0


def grow_hollow(points: np.ndarray, labelled: np.ndarray, prior: np.ndarray, neck_fraction: float,
                min_slice_points: int = 5) -> np.ndarray:
    """(N,) bool: the labelled real points of a hollow (labelled (N,) bool over points (N, 3)) and the real points
    beside them along the tool that belong to the same bowl. The points are cut in slices across the prior's
    x (along the tool), those at the hollow's heights (along the prior's z, its labelled depth and half of it
    either way); from the labelled slices the region grows slice by slice, either way, while a slice is at
    least neck_fraction as wide as the widest labelled one: a bowl ends where it narrows into its neck (the
    handle beyond is much narrower) or where its points end (the tip). A bowl longer than the twin's is
    labelled only where the twin's lay, and the middle of those labels is off the real bowl's middle."""
    labelled = np.asarray(labelled, bool)
    if labelled.sum() < 30:
        return labelled
    z0, x0, o0 = prior[:3, 2], prior[:3, 0], prior[:3, 3]
    y0 = np.cross(z0, x0)
    rel = points - o0
    h, u, v = rel @ z0, rel @ x0, rel @ y0
    lo, hi = np.percentile(h[labelled], [2, 98])
    band = (h > lo - 0.5 * (hi - lo)) & (h < hi + 0.5 * (hi - lo))
    width = max(0.003, float(np.ptp(u[labelled])) / 30.0)
    bins = np.floor((u - u[labelled].min()) / width).astype(np.int64)
    span: dict[int, float] = {}
    for b in np.unique(bins[band]):
        vb = v[band & (bins == b)]
        if len(vb) >= min_slice_points:
            span[int(b)] = float(np.subtract(*np.percentile(vb, [98, 2])))
    # the slices the labels cover (most of their points labelled) keep their labels: beside them lie the
    # bowl's outer lip and stray points; the slices the bowl goes on over beyond them are what the twin missed
    covered = [b for b in span if labelled[band & (bins == b)].mean() >= 0.5]
    if not covered:
        return labelled
    lab_first, lab_last = min(covered), max(covered)
    widest = max(span[b] for b in covered)

    def wide(b: int) -> bool:
        return span.get(b, 0.0) >= neck_fraction * widest

    first, last = lab_first, lab_last
    # a slice left empty (dropout, a glint) between two wide ones does not end the bowl
    while wide(first - 1) or (wide(first - 2) and first - 1 not in span):
        first -= 1 if wide(first - 1) else 2
    while wide(last + 1) or (wide(last + 2) and last + 1 not in span):
        last += 1 if wide(last + 1) else 2
    beyond = ((bins >= first) & (bins < lab_first)) | ((bins > lab_last) & (bins <= last))
    return labelled | (band & beyond)


def refit_hollow(points: np.ndarray, prior: np.ndarray, max_tilt_deg: float, n_sectors: int = 36,
                 tol_m: float = 0.0025, handle_cone_deg: float = 35.0) -> RimFit | None:
    """The rim of a hollow (a scoop's bowl) among its real points (N, 3, those labelled as the feature): in
    every sector around the prior's axis (z out of the concave side) the highest points at the border,
    a plane through them, the origin at their middle on it. None when they do not go all round."""
    if len(points) < 30:
        return None
    z0, o0 = prior[:3, 2], prior[:3, 3]
    e1 = prior[:3, 0]
    e2 = np.cross(z0, e1)
    rel = points - o0
    h, u, v = rel @ z0, rel @ e1, rel @ e2
    mu, mv = 0.5 * (np.percentile(u, 98) + np.percentile(u, 2)), 0.5 * (np.percentile(v, 98) + np.percentile(v, 2))
    half_u, half_v = (0.5 * float(np.subtract(*np.percentile(a, [98, 2]))) for a in (u, v))
    if min(half_u, half_v) <= 0:
        return None
    rad = np.hypot((u - mu) / half_u, (v - mv) / half_v)
    border = rad > 0.6
    sector = np.floor((np.arctan2(v - mv, u - mu) + np.pi) / (2 * np.pi) * n_sectors).astype(np.int64) % n_sectors
    top = []
    for k in np.unique(sector[border]):
        ins = np.flatnonzero(border & (sector == k))
        top.extend(ins[h[ins] > h[ins].max() - 0.0015])
    if len(np.unique(sector[top])) < 0.75 * n_sectors:
        return None
    Q = points[np.asarray(top, np.int64)]
    z, c = rim_plane(Q, z0, tol_m)
    if np.degrees(np.arccos(np.clip(z @ z0, -1.0, 1.0))) > max_tilt_deg:
        z, c = z0, o0 + z0 * float(np.median(h[top]))
    f1 = e1 - (e1 @ z) * z
    f1 /= np.linalg.norm(f1)
    f2 = np.cross(z, f1)
    qu, qv = (Q - c) @ f1, (Q - c) @ f2
    # the middle of the rim: an ellipse along the tool's axis through the rim points, those toward the
    # handle (-x, where a neck joins the rim or the rim fades out) left out
    mid = np.array([0.5 * (qu.max() + qu.min()), 0.5 * (qv.max() + qv.min())])
    mu_, mv_ = qu - mid[0], qv - mid[1]
    away = np.degrees(np.arccos(np.clip(-mu_ / np.maximum(np.hypot(mu_, mv_), 1e-9), -1.0, 1.0))) > handle_cone_deg
    if away.sum() >= 10:
        A = np.column_stack([mu_[away] ** 2, mv_[away] ** 2, mu_[away], mv_[away]])
        ka, kb, kc, kd = np.linalg.lstsq(A, np.ones(away.sum()), rcond=None)[0]
        if ka > 0 and kb > 0:
            centre = mid + np.array([-kc / (2 * ka), -kd / (2 * kb)])
            if qu.min() <= centre[0] <= qu.max() and qv.min() <= centre[1] <= qv.max():
                mid = centre
    origin = c + f1 * mid[0] + f2 * mid[1]
    resid = float(np.sqrt(np.mean(((Q - origin) @ z) ** 2)))
    return RimFit(origin, z, Q, float(0.25 * (np.ptp(qu) + np.ptp(qv))), resid, 1.0)


def rim_plane(Q: np.ndarray, z0: np.ndarray, tol_m: float, iterations: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """A plane through the rim points (K, 3), trimmed of those off it (a handle's top): normal (sign of z0), point."""
    keep = np.ones(len(Q), bool)
    z, c = z0, Q.mean(0)
    for _ in range(iterations):
        c = Q[keep].mean(0)
        n = np.linalg.eigh(np.cov((Q[keep] - c).T))[1][:, 0]
        z = n if n @ z0 >= 0 else -n
        d = np.abs((Q - c) @ z)
        new = d < max(2.0 * tol_m, 3.0 * 1.4826 * float(np.median(d)))
        if new.sum() < 10 or (new == keep).all():
            break
        keep = new
    return z, c


def _ransac_circle(q: np.ndarray, radius_range: tuple[float, float], tol_m: float, rng: np.random.Generator,
                   trials: int = 300) -> tuple[np.ndarray, float, np.ndarray] | None:
    """The circle (centre (2,), radius, inliers (K,) bool) through most of the 2-D points q (K, 2) with its radius
    in radius_range, refined by least squares on its inliers; None when no such circle holds 12 points."""
    n = len(q)
    best, best_n = None, 11
    for _ in range(trials):
        a, b, c = q[rng.choice(n, 3, replace=False)]
        fit = _circle_through(a, b, c)
        if fit is None or not radius_range[0] <= fit[1] <= radius_range[1]:
            continue
        inl = np.abs(np.hypot(*(q - fit[0]).T) - fit[1]) < tol_m
        if inl.sum() > best_n:
            best, best_n = fit, int(inl.sum())
    if best is None:
        return None
    centre, rc = best
    for _ in range(3):
        inl = np.abs(np.hypot(*(q - centre).T) - rc) < tol_m
        centre, rc = _kasa(q[inl])
    inl = np.abs(np.hypot(*(q - centre).T) - rc) < tol_m
    if not radius_range[0] <= rc <= radius_range[1] or inl.sum() < 12:
        return None
    return centre, float(rc), inl


def _circle_through(a, b, c):
    d = 2.0 * (a[0] * (b[1] - c[1]) + b[0] * (c[1] - a[1]) + c[0] * (a[1] - b[1]))
    if abs(d) < 1e-12:
        return None
    sa, sb, sc = a @ a, b @ b, c @ c
    centre = np.array([sa * (b[1] - c[1]) + sb * (c[1] - a[1]) + sc * (a[1] - b[1]),
                       sa * (c[0] - b[0]) + sb * (a[0] - c[0]) + sc * (b[0] - a[0])]) / d
    return centre, float(np.linalg.norm(a - centre))


def _kasa(q: np.ndarray) -> tuple[np.ndarray, float]:
    """Algebraic least-squares circle through the points q (K, 2): centre (2,), radius."""
    A = np.column_stack([2 * q, np.ones(len(q))])
    sol = np.linalg.lstsq(A, (q ** 2).sum(1), rcond=None)[0]
    centre = sol[:2]
    return centre, float(np.sqrt(max(sol[2] + centre @ centre, 0.0)))
