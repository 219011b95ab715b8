"""The axis of a surface of revolution, fitted to points and their normals: a vessel's true axis on the real points.

A twin of other proportions (a shallow bowl for a deep one) can register tilted tens of degrees, because a
partial view of a round vessel fits a tilted vessel of another profile about as well. The real points
still say where the axis is: on a surface of revolution every normal line meets the axis, so with the
axis as a line (direction a, moment m = p x a) each point x with normal n satisfies
(x x n) . a + n . m = 0 (a linear line complex, the classic reconstruction of surfaces of revolution).
The least-squares line with |a| = 1 is an eigenvector; robust weights leave out what is not round (a
mug's handle, outliers). The fit says whether the twin's feature sits on its own axis (a bottom, an
opening) and, on the real points, where that axis really points.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twinframe.core.geometry import basis_across, frame_from_axes


@dataclass(frozen=True)
class Axis:
    """A fitted axis: direction (3,) unit, a point on it (3,), the rms residual (m) of the inliers, their share,
    how well the direction is pinned (smallest over second-smallest eigenvalue; small is well pinned) and
    the position (the normals' spread across the axis in its least spread direction: a flat patch, all
    normals along the axis, leaves the axis free to slide over it, 0)."""

    direction: np.ndarray
    point: np.ndarray
    residual_m: float
    inlier_share: float
    ambiguity: float
    lateral_spread: float

    def pinned(self, max_ambiguity: float = 0.1, min_spread: float = 0.02, min_inliers: float = 0.6) -> bool:
        """Direction and position both fixed by the points, most of them round about it."""
        return self.ambiguity <= max_ambiguity and self.lateral_spread >= min_spread and self.inlier_share >= min_inliers


def revolution_axis(points: np.ndarray, normals: np.ndarray, scale_floor_m: float = 0.001, iterations: int = 6,
                    max_points: int = 6000, seed: int = 0) -> Axis | None:
    """The axis of revolution of the surface that points (N, 3) with unit normals (N, 3) sample, by iteratively
    reweighted least squares (Tukey weights, residual scale at least scale_floor_m); None when too few points."""
    if len(points) < 30 or normals is None or len(normals) != len(points):
        return None
    if len(points) > max_points:
        pick = np.random.default_rng(seed).choice(len(points), max_points, replace=False)
        points, normals = points[pick], normals[pick]
    c = points.mean(0)
    X = points - c
    rows = np.hstack([np.cross(X, normals), normals])           # rows . (a, m) = 0 on the axis
    w = np.ones(len(rows))
    a = m = None
    for _ in range(iterations):
        M = (rows * w[:, None]).T @ rows / max(w.sum(), 1e-9)
        Maa, Mam, Mmm = M[:3, :3], M[:3, 3:], M[3:, 3:]
        try:
            S = Maa - Mam @ np.linalg.solve(Mmm + 1e-12 * np.eye(3), Mam.T)
        except np.linalg.LinAlgError:
            return None
        evals, evecs = np.linalg.eigh(S)
        a = evecs[:, 0]
        m = -np.linalg.solve(Mmm + 1e-12 * np.eye(3), Mam.T @ a)
        r = rows @ np.concatenate([a, m])
        k = 3.0 * max(1.4826 * float(np.median(np.abs(r))), scale_floor_m)
        w = np.clip(1.0 - (r / k) ** 2, 0.0, None) ** 2
        if w.sum() < 10:
            return None
    r = rows @ np.concatenate([a, m])
    inl = np.abs(r) < 3.0 * max(1.4826 * float(np.median(np.abs(r))), scale_floor_m)
    resid = float(np.sqrt(np.mean(r[inl] ** 2))) if inl.any() else float("inf")
    across = normals[inl] - np.outer(normals[inl] @ a, a)
    spread = float(np.linalg.eigvalsh(across.T @ across / max(int(inl.sum()), 1))[1])   # [0] is along a
    return Axis(a, c + np.cross(a, m), resid, float(inl.mean()), float(evals[0] / max(evals[1], 1e-18)), spread)


def on_own_axis(axis: Axis | None, feature2twin: np.ndarray, size_m: float, max_tilt_deg: float = 3.0,
                max_offset: float = 0.03) -> bool:
    """Whether a twin's feature frame (4, 4) lies on the twin's own axis of revolution (a vessel's bottom or
    opening): the axis pinned, along the feature's z and through its origin (offset a share of size_m)."""
    if axis is None or not axis.pinned():
        return False
    z, o = feature2twin[:3, 2], feature2twin[:3, 3]
    tilt = np.degrees(np.arccos(min(1.0, abs(float(axis.direction @ z)))))
    offset = float(np.linalg.norm(np.cross(o - axis.point, axis.direction)))
    return bool(tilt <= max_tilt_deg and offset <= max_offset * size_m)


def end_face(points: np.ndarray, normals: np.ndarray, labelled: np.ndarray, face_z: np.ndarray, size_m: float,
             scale_floor_m: float = 0.0005, min_tilt_deg: float = 30.0, end_share: float = 0.25,
             cone_deg: float = 20.0) -> tuple[np.ndarray, np.ndarray] | None:
    """The flat end of a round twin that a wrongly chosen face stands for: (mask (N,) of the twin's surface
    sample points (N, 3) with outward normals (N, 3) on that end's face, its outward normal (3,)), or None.

    A bottom seen at a grazing angle is labelled mostly on the foot of the wall around it, so the face with the
    most labels is a sliver of the wall; but a vessel's bottom (or opening) lies across its axis, at the end of
    it. When the twin is a surface of revolution (axis pinned), the face found (normal face_z) is tilted more
    than min_tilt_deg from that axis, and the labelled points (K, 3) lie in the last end_share of the twin's
    span along the axis, the face is the twin's surface at that end facing out along the axis."""
    end = _labelled_end(points, normals, labelled, face_z, scale_floor_m, min_tilt_deg, end_share, 10)
    if end is None:
        return None
    axis, a, t, span, out, level = end
    tol = max(0.001, 0.005 * size_m)
    on = (np.abs(t - level) < 2.0 * tol) & (normals @ out > np.cos(np.radians(cone_deg)))
    if on.sum() < 30:
        return None
    # a vessel's end is round about its axis: its points go all round it, centred on it (the flat top of a
    # hammer's head along a round handle, a strip, is no end of a vessel)
    rel = points[on] - axis.point
    across = rel - np.outer(rel @ a, a)
    outer = float(np.percentile(np.linalg.norm(across, axis=1), 95))
    if outer <= 0 or float(np.linalg.norm(across.mean(0))) > 0.15 * outer or not _round_about(across, a):
        return None                                  # not round: a box's end (a hammer's head), not a vessel's
    # ... and spans the twin there: the wall next to it stands about as far from the axis (a round cap on a
    # handle's end, under a hammer's head reaching far out sideways, is no vessel's end either)
    band = np.abs(t - level) < 0.1 * span
    rel_b = points[band] - axis.point
    wall = float(np.percentile(np.linalg.norm(rel_b - np.outer(rel_b @ a, a), axis=1), 95))
    if outer < 0.6 * wall:
        return None
    return on, out


def ring_end(points: np.ndarray, normals: np.ndarray, labelled: np.ndarray, face_z: np.ndarray,
             scale_floor_m: float = 0.0005, min_tilt_deg: float = 30.0, end_share: float = 0.25
             ) -> tuple[np.ndarray, np.ndarray] | None:
    """The round end of a vessel that labels in a ring just inside it stand for, when end_face finds no face
    there: (feature2twin (4, 4) across the axis at that end, z out of it; the labelled points (K, 3) of the
    ring), or None.

    A mug's opening lifted from a view into it labels the band of wall inside its rim; the face with most
    labels is then a sliver of that wall, tilted from the axis, and the rim's top is too thin for the twin's
    sample to hold a face there. But labels that go all round the axis at one end of it, as wide as the
    vessel there, are that end. Conditions as end_face: the axis pinned, the face found tilted more than
    min_tilt_deg from it, the labels' middle in the last end_share of the span."""
    end = _labelled_end(points, normals, labelled, face_z, scale_floor_m, min_tilt_deg, end_share, 30)
    if end is None:
        return None
    axis, a, t, span, out, level = end
    rel = labelled - axis.point
    t_l = rel @ a
    at_end = np.abs(t_l - level) < end_share * span
    across = rel[at_end] - np.outer(t_l[at_end], a)
    # a rim seen past what pours into it (a bottle's neck, its stream) misses the arc they hide: three quarters
    # of the way round, at one distance, is a ring all the same
    if at_end.sum() < 30 or not _round_about(across, a, min_share=0.75):
        return None
    radius = np.linalg.norm(across, axis=1)
    outer = float(np.percentile(radius, 95))
    if outer <= 0 or float(np.linalg.norm(across.mean(0))) > 0.5 * outer:
        return None                                  # off the axis: not the vessel's own end (one view's labels
                                                     # lean to the far side of the rim it looks into)
    band = np.abs(t - level) < end_share * span
    rel_b = points[band] - axis.point
    wall = float(np.percentile(np.linalg.norm(rel_b - np.outer(rel_b @ a, a), axis=1), 95))
    if outer < 0.6 * wall:
        return None                                  # a ring well inside the end (a spout's bore), not the end
    # x toward the wall side the labels favoured, across the axis
    return frame_from_axes(axis.point + a * float(level), out, face_z, z_is_unit=True), labelled[at_end]


def lip_point(points: np.ndarray, normals: np.ndarray, labelled: np.ndarray, size_m: float,
              scale_floor_m: float = 0.0005, end_share: float = 0.25, min_reach: float = 0.6,
              band_share: float = 0.1) -> np.ndarray | None:
    """A tip on a round vessel's lip (a pitcher's spout): feature2twin (4, 4) with z out along the lip, level
    with the rim, x up the vessel's axis toward the opening, origin at the lip's extreme point that way; None
    when the twin is no vessel (no pinned axis of revolution) or the labelled points (K, 3) do not lie out on
    its rim (a drill's or a screwdriver's tip lies on its own axis, a tip's own end).

    A tool's tip is framed by the axis of the material around it; a spout has none: around it lies the
    vessel's rim, whose axis is the vessel's. The spout is where the rim reaches farthest out from that
    axis, in the direction of the labels (the side away from the handle)."""
    axis = revolution_axis(points, normals, scale_floor_m)
    if axis is None or not axis.pinned() or len(labelled) < 10:
        return None
    a = axis.direction
    t = (points - axis.point) @ a
    lo, hi = float(t.min()), float(t.max())
    span = hi - lo
    tl = float(np.median((labelled - axis.point) @ a))
    if span <= 0 or lo + end_share * span < tl < hi - end_share * span:
        return None
    up = a if tl >= hi - end_share * span else -a               # toward the end the lip is at (the opening)
    level = hi if up @ a > 0 else lo
    rel_l = labelled - axis.point
    across_l = rel_l - np.outer(rel_l @ a, a)
    d = across_l.mean(0)
    rel = points - axis.point
    across = rel - np.outer(rel @ a, a)
    near_end = np.abs(t - level) < band_share * span
    wall = float(np.percentile(np.linalg.norm(across[near_end], axis=1), 50)) if near_end.sum() >= 10 else 0.0
    if wall <= 0 or np.linalg.norm(d) < min_reach * wall or not _round_about(across[near_end], a):
        return None                                 # the labels are not out on a rim round the axis (pliers' jaws)
    d = d / np.linalg.norm(d)
    radial = np.linalg.norm(across, axis=1)
    for _ in range(3):      # the labels may lie to one side of the spout: centre on the rim's farthest reach
        cone = near_end & (across @ d > np.cos(np.radians(45.0)) * radial)
        if cone.sum() < 3:
            break
        far = cone & (radial > radial[cone].max() - 0.003)
        d = across[far].mean(0)
        d = d / np.linalg.norm(d)
    side = np.cross(a, d)
    beam = near_end & (np.abs(across @ side) < max(0.003, 0.05 * size_m)) & (across @ d > 0)
    if beam.sum() < 3:
        return None
    reach = across[beam] @ d
    front = points[beam][reach > reach.max() - 0.002]
    origin = front[np.argmax(front @ up)] if len(front) else points[beam][np.argmax(reach)]
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = up, np.cross(d, up), d, origin
    return T


def _labelled_end(points, normals, labelled, face_z, scale_floor_m, min_tilt_deg, end_share, min_labels):
    """(axis, its direction a, every point's position t along a, the span of t, the end's outward direction, its
    level on t) of the end of a round twin (points (N, 3), normals (N, 3)) that labels (K, 3) lie at, when the
    axis is pinned, the face found (normal face_z) lies more than min_tilt_deg off it and the labels' middle
    lies in the last end_share of the span; else None (labels along the middle of the wall: no end is meant)."""
    axis = revolution_axis(points, normals, scale_floor_m)
    if axis is None or not axis.pinned() or len(labelled) < min_labels:
        return None
    a = axis.direction
    if abs(float(face_z @ a)) > np.cos(np.radians(min_tilt_deg)):
        return None                                  # the face already lies across the axis
    t = (points - axis.point) @ a
    lo, hi = float(t.min()), float(t.max())
    span = hi - lo
    if span <= 0:
        return None
    tl = float(np.median((labelled - axis.point) @ a))
    if tl <= lo + end_share * span:
        return axis, a, t, span, -a, lo
    if tl >= hi - end_share * span:
        return axis, a, t, span, a, hi
    return None


def _round_about(across: np.ndarray, a: np.ndarray, n_sectors: int = 36, min_share: float = 0.9) -> bool:
    """Whether points, given as their offsets (K, 3) across the axis direction a, go all round the axis at
    about one distance: nearly every sector (min_share of them) holds some, and the farthest reach of most
    sectors is within a quarter of the others' (a vessel's end or rim; a box's end or a pair of jaws is not)."""
    if len(across) < 30:
        return False
    e1, e2 = basis_across(a)
    ang = np.arctan2(across @ e2, across @ e1)
    sector = np.floor((ang + np.pi) / (2 * np.pi) * n_sectors).astype(int) % n_sectors
    if len(np.unique(sector)) < min_share * n_sectors:
        return False
    r = np.linalg.norm(across, axis=1)
    reach = np.array([r[sector == k].max() for k in np.unique(sector)])
    return bool(np.percentile(reach, 10) >= 0.75 * np.percentile(reach, 90))
