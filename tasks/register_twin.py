"""The twin side of registration: a labelled surface sample of the twin mesh and the twin's own feature frame."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d
from scipy.spatial import cKDTree

from flows.errors import ConfigError
from tasks.artifacts import TwinFeature


@dataclass(frozen=True)
class TwinSample:
    """Area-uniform surface sample of the twin (twin frame): points (N, 3), normals (N, 3) outward,
    label (N,) int (1 = feature), a KD-tree over the points and a ray-casting scene of the mesh."""

    points: np.ndarray
    normals: np.ndarray
    label: np.ndarray
    tree: cKDTree
    scene: o3d.t.geometry.RaycastingScene
    centroid: np.ndarray
    size_m: float                   # bounding-box diagonal


def sample_twin(twin: TwinFeature, spacing_m: float, seed: int = 0, max_points: int = 40000) -> TwinSample:
    """Sample the twin's surface about every `spacing_m` (its hull point cloud), with labels and normals."""
    v = np.asarray(twin.mesh.vertices, np.float64)
    f = np.asarray(twin.mesh.faces, np.int64)
    if len(f) == 0 or len(v) < 3:
        raise ConfigError(f"register: the twin mesh has {len(v)} vertices and {len(f)} faces; expected a "
                          f"triangle mesh of the tool (check the reconstruct stage's output)")
    part = np.asarray(twin.mesh.part, np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cross = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    keep = area > 1e-14
    f, a, b, c, cross, area = f[keep], a[keep], b[keep], c[keep], cross[keep], area[keep]
    face_n = cross / (2.0 * area[:, None])
    face_label = (part[f] == 1).sum(axis=1) >= 2
    n = int(np.clip(area.sum() / spacing_m ** 2, 500, max_points))
    rng = np.random.default_rng(seed)
    pick = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    pts = (1 - s)[:, None] * a[pick] + (s * (1 - r2))[:, None] * b[pick] + (s * r2)[:, None] * c[pick]
    normals = _outward(v, f, face_n)[pick]
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    lo, hi = v.min(0), v.max(0)
    return TwinSample(pts, normals, face_label[pick].astype(np.int32), cKDTree(pts),
                      scene, (area[:, None] * (a + b + c) / 3.0).sum(0) / area.sum(), float(np.linalg.norm(hi - lo)))


def twin_feature_frame(twin: TwinFeature) -> tuple[np.ndarray, float]:
    """The twin's feature frame (4, 4) feature2twin and the feature's size in metres, from its labels.

    Rules (DESIGN.md conventions): z starts as the area-weighted mean outward normal of the labelled
    faces. plane: z = the normal of a plane fitted to the labelled surface, origin at the centre of
    the labelled patch (a rim ring gives the ring's centre, in the air). edge: x along the labelled
    strip pointing away from the object's centre (heel to tip), z the mean normal made orthogonal
    to x, origin at the edge's outermost point halfway along it. vertex: z the mean normal (or the
    strip's long axis when the labelled part is elongated), origin at the front-most labelled point.
    """
    v = np.asarray(twin.mesh.vertices, np.float64)
    f = np.asarray(twin.mesh.faces, np.int64)
    part = np.asarray(twin.mesh.part, np.int64)
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    cross = np.cross(b - a, c - a)
    area = 0.5 * np.linalg.norm(cross, axis=1)
    ok = area > 1e-14
    face_n = np.zeros_like(cross)
    face_n[ok] = cross[ok] / (2.0 * area[ok, None])
    face_n = _outward(v, f, face_n)
    centres = (a + b + c) / 3.0
    obj_centre = (area[:, None] * centres).sum(0) / max(area.sum(), 1e-12)
    lab = ((part[f] == 1).sum(axis=1) >= 2) & ok
    if lab.sum() < 1:
        pts = np.asarray(twin.feature_points, np.float64).reshape(-1, 3)
        if len(pts) < 3:
            raise ConfigError(f"register: the twin labels {int((part == 1).sum())} feature vertices and "
                              f"{len(pts)} feature points; expected a labelled feature (check reconstruct)")
        return _frame_from_points(pts, None, obj_centre, twin.feature_type)
    # dense area-weighted sample of the labelled faces, so big and small triangles count by area
    rng = np.random.default_rng(0)
    idx = np.flatnonzero(lab)
    pick = idx[rng.choice(len(idx), size=min(4000, max(400, 20 * len(idx))), p=area[idx] / area[idx].sum())]
    r1, r2 = rng.random(len(pick)), rng.random(len(pick))
    s = np.sqrt(r1)
    pts = (1 - s)[:, None] * a[pick] + (s * (1 - r2))[:, None] * b[pick] + (s * r2)[:, None] * c[pick]
    mean_n = (area[idx, None] * face_n[idx]).sum(0)
    return _frame_from_points(pts, mean_n, obj_centre, twin.feature_type)


def _frame_from_points(pts: np.ndarray, mean_n: np.ndarray | None, obj_centre: np.ndarray,
                       feature_type: str) -> tuple[np.ndarray, float]:
    centre = pts.mean(0)
    evals, evecs = np.linalg.eigh(np.cov((pts - centre).T))
    e_small, e_mid, e_big = evecs[:, 0], evecs[:, 1], evecs[:, 2]
    outward = centre - obj_centre if mean_n is None or np.linalg.norm(mean_n) < 1e-12 else mean_n
    outward = outward / max(np.linalg.norm(outward), 1e-12)
    if feature_type == "plane":
        z = e_small * np.sign(e_small @ outward or 1.0)
        x = _orthogonal(e_big, z)
        rel = pts - centre
        u, w = rel @ x, rel @ np.cross(z, x)
        origin = centre + x * 0.5 * (u.max() + u.min()) + np.cross(z, x) * 0.5 * (w.max() + w.min())
        extent = float(2.0 * np.percentile(np.hypot(u, w), 95))
    elif feature_type == "edge":
        x = e_big * np.sign(e_big @ (centre - obj_centre) or 1.0)
        z = _orthogonal(outward, x)
        t = (pts - centre) @ x
        mid = 0.5 * (t.max() + t.min())
        slab = np.abs(t - mid) < max(0.05 * (t.max() - t.min()), 1e-4)
        zz = (pts[slab] - centre) @ z
        origin = centre + x * mid + z * zz.max() + np.cross(z, x) * np.median((pts[slab] - centre) @ np.cross(z, x))
        extent = float(t.max() - t.min())
    else:
        elongated = evals[2] > 4.0 * evals[1]
        z = e_big * np.sign(e_big @ outward or 1.0) if elongated else outward
        x = _orthogonal(e_big if not elongated else e_mid, z)
        d = (pts - centre) @ z
        front = d > d.max() - max(0.002, 0.02 * (d.max() - d.min()))
        origin = pts[front].mean(0) + z * (d.max() - d[front].mean())
        extent = 0.0
    y = np.cross(z, x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, y, z, origin
    return T, extent


def _orthogonal(v: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Unit vector of v made orthogonal to unit z (any orthogonal direction when v is parallel to z)."""
    x = v - (v @ z) * z
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    return x / np.linalg.norm(x)


def _outward(v: np.ndarray, f: np.ndarray, face_n: np.ndarray) -> np.ndarray:
    """Face normals flipped, for the whole mesh at once, so that they point out of the enclosed volume.

    Meshes from scans or reconstruction are not always consistently wound; when the signed volume is
    negative the winding is inward and every normal is flipped.
    """
    a, b, c = v[f[:, 0]], v[f[:, 1]], v[f[:, 2]]
    signed = np.einsum("ij,ij->i", a - a.mean(0), np.cross(b - a.mean(0), c - a.mean(0))).sum()
    return -face_n if signed < 0 else face_n
