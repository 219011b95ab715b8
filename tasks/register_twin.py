"""The twin side of registration: an exposed, labelled surface sample of the twin mesh and the twin's feature frame."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from tasks.lazy import lazy_import
o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it
from scipy.spatial import cKDTree

from flows.errors import ConfigError
from tasks.artifacts import TwinFeature


@dataclass(frozen=True)
class TwinSample:
    """Area-uniform sample of the twin's outer surface (twin frame): points (N, 3), outward normals (N, 3),
    label (N,) int32 (1 = feature), a KD-tree over the points and a ray-casting scene of the mesh."""

    points: np.ndarray
    normals: np.ndarray
    label: np.ndarray
    tree: cKDTree
    scene: o3d.t.geometry.RaycastingScene
    centroid: np.ndarray
    size_m: float                   # bounding-box diagonal
    patch_points: np.ndarray        # (K, 3) the feature patch: the twin's feature points, else its labelled samples
    patch_normals: np.ndarray       # (K, 3) their outward normals


def sample_twin(twin: TwinFeature, spacing_m: float, seed: int = 0, max_points: int = 8000) -> TwinSample:
    """The twin's hull point cloud: its surface sampled about every `spacing_m`, keeping only points seen
    from outside (faces buried inside overlapping parts are dropped), with labels and outward normals."""
    v, f, area, face_n, face_label = _faces(twin)
    scene = _scene(v, f)
    n = int(np.clip(area.sum() / spacing_m ** 2, 500, max_points))
    pts, pick = _sample_faces(v, f, area, np.arange(len(f)), n, seed)
    normals = face_n[pick]
    keep = exposed(scene, pts, normals, float(np.linalg.norm(v.max(0) - v.min(0))))
    if keep.sum() < 100:
        keep[:] = True
    pts, normals, label = pts[keep], normals[keep], face_label[pick][keep].astype(np.int32)
    fp = np.asarray(twin.feature_points, np.float64).reshape(-1, 3)
    if len(fp) >= 10:
        if len(fp) > 400:
            fp = fp[np.random.default_rng(seed).choice(len(fp), 400, replace=False)]
        closest = scene.compute_closest_points(o3d.core.Tensor(fp.astype(np.float32)))
        patch, patch_n = fp, face_n[closest["primitive_ids"].numpy().astype(np.int64)]
    else:
        patch, patch_n = pts[label == 1], normals[label == 1]
    return TwinSample(pts, normals, label, cKDTree(pts), scene, pts.mean(0), float(np.linalg.norm(v.max(0) - v.min(0))),
                      patch, patch_n)


def twin_feature_frame(twin: TwinFeature) -> tuple[np.ndarray, float]:
    """The twin's feature frame (4, 4) feature2twin and the feature's size in metres, from its labels.

    The outward direction o is the mean outward normal of the labelled surface seen from outside;
    when that is weak (a thin plate labelled on both sides) the mean normal at the twin's feature
    points (the patch lifted from the chosen image) decides. plane: z = normal of the plane fitted
    to the labelled surface facing o, origin at the patch centre (a rim ring gives the ring's centre,
    in the air). edge: x along the labelled strip pointing away from the object's centre (heel to
    tip), z = o made orthogonal to x, origin at the outermost point halfway along. vertex: z = o,
    origin at the front-most labelled point.
    """
    v, f, area, face_n, face_label = _faces(twin)
    scene = _scene(v, f)
    size = float(np.linalg.norm(v.max(0) - v.min(0)))
    all_pts, all_pick = _sample_faces(v, f, area, np.arange(len(f)), 1500, 1)
    obj_centre = all_pts[exposed(scene, all_pts, face_n[all_pick], size)].mean(0)
    fp = np.asarray(twin.feature_points, np.float64).reshape(-1, 3)
    fp_n = None
    if len(fp) >= 10:
        closest = scene.compute_closest_points(o3d.core.Tensor(fp.astype(np.float32)))
        fp_n = face_n[closest["primitive_ids"].numpy().astype(np.int64)]
    idx = np.flatnonzero(face_label)
    if len(idx):
        pts, pick = _sample_faces(v, f, area, idx, 2000, 2)
        normals = face_n[pick]
        keep = exposed(scene, pts, normals, size)
        if keep.sum() >= 10:
            pts, normals = pts[keep], normals[keep]
    elif fp_n is not None:
        pts, normals = fp, fp_n
    else:
        raise ConfigError(f"register: the twin labels {int((np.asarray(twin.mesh.part) == 1).sum())} feature "
                          f"vertices and has {len(fp)} feature points; expected a labelled feature (check reconstruct)")
    o = _exposed_mean_normal(scene, v, f, area, face_n, idx, size) if len(idx) else normals.mean(0)
    if np.linalg.norm(o) < 0.15 and fp_n is not None:
        o = fp_n.mean(0)
    if np.linalg.norm(o) < 1e-6:
        o = pts.mean(0) - obj_centre
    o = o / np.linalg.norm(o)
    return _frame_from_points(pts, normals, o, obj_centre, twin.feature_type)


def exposed(scene: o3d.t.geometry.RaycastingScene, pts: np.ndarray, normals: np.ndarray, size_m: float,
            tolerance_m: float = 3e-4) -> np.ndarray:
    """(N,) bool: points that some outside viewpoint among 20 directions sees (not buried in the mesh)."""
    dirs = _fibonacci(20)
    facing = normals @ dirs.T > 0.05                              # (N, 32)
    ii, jj = np.nonzero(facing)
    far = 2.0 * size_m + 0.1
    origins = pts[ii] + dirs[jj] * far
    rays = np.concatenate([origins, -dirs[jj]], axis=1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    seen = np.zeros(len(pts), bool)
    np.logical_or.at(seen, ii, t >= far - tolerance_m - 1e-5 * far)
    return seen


def _exposed_mean_normal(scene, v, f, area, face_n, idx, size_m, max_faces: int = 6000) -> np.ndarray:
    """Area-weighted mean outward normal of faces `idx`, each weighted by the fraction of it seen from outside."""
    if len(idx) > max_faces:
        idx = np.random.default_rng(3).choice(idx, max_faces, replace=False, p=area[idx] / area[idx].sum())
    a, b, c = v[f[idx, 0]], v[f[idx, 1]], v[f[idx, 2]]
    g = (a + b + c) / 3.0
    probes = np.concatenate([g, (g + a) / 2, (g + b) / 2, (g + c) / 2])
    seen = exposed(scene, probes, np.tile(face_n[idx], (4, 1)), size_m).reshape(4, -1).mean(0)
    total = (area[idx] * seen).sum()
    return (area[idx, None] * seen[:, None] * face_n[idx]).sum(0) / max(total, 1e-12)


def _frame_from_points(pts: np.ndarray, normals: np.ndarray, o: np.ndarray, obj_centre: np.ndarray,
                       feature_type: str) -> tuple[np.ndarray, float]:
    centre = pts.mean(0)
    evals, evecs = np.linalg.eigh(np.cov((pts - centre).T))
    if feature_type == "plane":
        z = evecs[:, 0] * (1.0 if evecs[:, 0] @ o >= 0 else -1.0)
        for _ in range(3):                                         # keep the face that looks along z, refit
            face = normals @ z > np.cos(np.radians(30))
            if face.sum() < 10:
                break
            c = pts[face].mean(0)
            w, e = np.linalg.eigh(np.cov((pts[face] - c).T))
            z = e[:, 0] * (1.0 if e[:, 0] @ z >= 0 else -1.0)
        face = normals @ z > np.cos(np.radians(30))
        sel = pts[face] if face.sum() >= 10 else pts
        c = sel.mean(0)
        x = _orthogonal(np.linalg.eigh(np.cov((sel - c).T))[1][:, 2], z)
        y = np.cross(z, x)
        u, w = (sel - c) @ x, (sel - c) @ y
        origin = c + x * 0.5 * (u.max() + u.min()) + y * 0.5 * (w.max() + w.min())
        extent = float(max(u.max() - u.min(), w.max() - w.min()))
    elif feature_type == "edge":
        x = evecs[:, 2] * (1.0 if evecs[:, 2] @ (centre - obj_centre) >= 0 else -1.0)
        z = _orthogonal(o, x)
        t = (pts - centre) @ x
        mid = 0.5 * (t.max() + t.min())
        slab = np.abs(t - mid) < max(0.05 * (t.max() - t.min()), 1e-4)
        y = np.cross(z, x)
        origin = centre + x * mid + z * ((pts[slab] - centre) @ z).max() + y * np.median((pts[slab] - centre) @ y)
        extent = float(t.max() - t.min())
    else:
        z = o
        x = _orthogonal(evecs[:, 2] if abs(evecs[:, 2] @ z) < 0.9 else evecs[:, 1], z)
        d = (pts - centre) @ z
        front = d > d.max() - max(0.001, 0.02 * (d.max() - d.min()))
        origin = pts[front].mean(0) + z * (d.max() - d[front].mean())
        extent = 0.0
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, origin
    return T, extent


def _faces(twin: TwinFeature):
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
    f, cross, area = f[keep], cross[keep], area[keep]
    face_n = cross / (2.0 * area[:, None])
    signed = np.einsum("ij,ij->i", v[f[:, 0]] - v.mean(0), cross).sum()
    if signed < 0:                 # inward winding (some scans and reconstructions): flip every normal
        face_n = -face_n
    face_label = (part[f] == 1).sum(axis=1) >= 2
    return v, f, area, face_n, face_label


def _scene(v: np.ndarray, f: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    return scene


def _sample_faces(v, f, area, idx, n, seed) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    pick = idx[rng.choice(len(idx), size=n, p=area[idx] / area[idx].sum())]
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    a, b, c = v[f[pick, 0]], v[f[pick, 1]], v[f[pick, 2]]
    return (1 - s)[:, None] * a + (s * (1 - r2))[:, None] * b + (s * r2)[:, None] * c, pick


def _fibonacci(n: int) -> np.ndarray:
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5 ** 0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)


def _orthogonal(v: np.ndarray, z: np.ndarray) -> np.ndarray:
    """Unit vector of v made orthogonal to unit z (any orthogonal direction when v is parallel to z)."""
    x = v - (v @ z) * z
    if np.linalg.norm(x) < 1e-9:
        x = np.cross(z, [1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0])
    return x / np.linalg.norm(x)
