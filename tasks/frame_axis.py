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
