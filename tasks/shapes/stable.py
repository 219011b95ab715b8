"""Stable resting poses of a mesh on a plane: the convex hull's faces that hold the centre of mass above them."""
from __future__ import annotations

import numpy as np


def stable_faces(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(outward normals (P, 3), probabilities (P,)) of the faces of the convex hull the object can rest on: the
    centre of mass projects inside the face; probability by the solid angle the face subtends from it (the
    quasi-static drop model)."""
    from scipy.spatial import ConvexHull

    com = centre_of_mass(vertices, faces)
    hull = ConvexHull(vertices)
    tri = vertices[hull.simplices]
    eq = hull.equations                           # outward normal (3), offset
    group = _coplanar_groups(eq, np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1))
    a, b, c = tri[:, 0] - com, tri[:, 1] - com, tri[:, 2] - com
    na, nb, nc = (np.linalg.norm(x, axis=1) for x in (a, b, c))
    num = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    den = na * nb * nc + np.einsum("ij,ij->i", a, b) * nc + np.einsum("ij,ij->i", a, c) * nb + np.einsum("ij,ij->i", b, c) * na
    solid = 2.0 * np.arctan2(num, den)
    normals, weights = [], []
    for g in np.unique(group):
        sel = np.flatnonzero(group == g)
        n = eq[sel[0], :3]
        p = com - (com @ n + eq[sel[0], 3]) * n      # the centre of mass dropped onto the face's plane
        if _inside(p, tri[sel], n).any():
            normals.append(n)
            weights.append(float(solid[sel].sum()))
    if not normals:                               # numerically no face holds it: rest on the largest
        areas = np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
        return eq[[int(np.argmax(areas))], :3], np.ones(1)
    w = np.asarray(weights)
    return np.asarray(normals), w / w.sum()


def _inside(p: np.ndarray, tri: np.ndarray, n: np.ndarray) -> np.ndarray:
    """(T,) bool: p (on the triangles' plane) inside each triangle of tri (T, 3, 3); the hull's vertex order is
    not oriented, so inside means on the same side of all three edges."""
    s = np.stack([np.cross(tri[:, (k + 1) % 3] - tri[:, k], p - tri[:, k]) @ n for k in range(3)], axis=1)
    return (s >= -1e-12).all(axis=1) | (s <= 1e-12).all(axis=1)


def centre_of_mass(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(3,) centre of mass of a closed mesh of uniform density (signed tetrahedra from the origin); the mean of
    the vertices when the mesh encloses no volume. Parts that overlap count twice, which moves it little."""
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    vol = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6.0
    total = vol.sum()
    if abs(total) < 1e-12:
        return vertices.mean(0)
    return ((a + b + c) / 4.0 * vol[:, None]).sum(0) / total


def _coplanar_groups(eq: np.ndarray, area: np.ndarray, angle_deg: float = 2.0, offset_m: float = 0.001) -> np.ndarray:
    """(T,) group id of each hull triangle: triangles within angle_deg and offset_m of a larger one's plane."""
    cos = np.cos(np.radians(angle_deg))
    group = -np.ones(len(eq), np.int64)
    for i in np.argsort(-area):
        if group[i] >= 0:
            continue
        same = (group < 0) & (eq[:, :3] @ eq[i, :3] > cos) & (np.abs(eq[:, 3] - eq[i, 3]) < offset_m)
        group[same] = i
    return group
