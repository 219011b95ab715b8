"""The twin side of registration: an exposed, labelled surface sample of the twin mesh (its hull point cloud)."""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from twinframe.core.artifacts import TwinFeature
from twinframe.core.errors import ConfigError
from twinframe.core.lazy import lazy_import

spatial = lazy_import("scipy.spatial")
o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it


@dataclass(frozen=True)
class TwinSample:
    """Area-uniform sample of the twin's outer surface (twin frame): points (N, 3), outward normals (N, 3),
    label (N,) int32 (1 = feature), a KD-tree over the points and a ray-casting scene of the mesh."""

    points: np.ndarray
    normals: np.ndarray
    label: np.ndarray
    tree: spatial.cKDTree
    scene: o3d.t.geometry.RaycastingScene
    centroid: np.ndarray
    size_m: float                   # bounding-box diagonal
    patch_points: np.ndarray        # (K, 3) the feature patch: the twin's feature points, else its labelled samples
    patch_normals: np.ndarray       # (K, 3) their outward normals


def sample_twin(twin: TwinFeature, spacing_m: float, seed: int = 0, max_points: int = 8000) -> TwinSample:
    """The twin's hull point cloud: its surface sampled about every `spacing_m`, keeping only points seen
    from outside (faces buried inside overlapping parts are dropped), with labels and outward normals."""
    v, f, area, face_n, face_label = mesh_faces(twin)
    scene = mesh_scene(v, f)
    n = int(np.clip(area.sum() / spacing_m ** 2, 500, max_points))
    pts, pick = sample_faces(v, f, area, np.arange(len(f)), n, seed)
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
    return TwinSample(pts, normals, label, spatial.cKDTree(pts), scene, pts.mean(0),
                      float(np.linalg.norm(v.max(0) - v.min(0))), patch, patch_n)


def with_feature_region(tw: TwinSample, region: np.ndarray, radius_m: float) -> TwinSample:
    """tw with label 1 on the samples within radius_m of the completed feature surface region (K, 3)."""
    if len(region) < 10:
        return tw
    d, _ = spatial.cKDTree(region).query(tw.points, distance_upper_bound=radius_m)
    label = np.isfinite(d).astype(np.int32)
    if label.sum() < 5:
        return tw
    return replace(tw, label=label)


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


def mesh_faces(twin: TwinFeature):
    """Vertices (V, 3), faces (F, 3) without degenerate ones, their areas (F,), outward unit normals (F, 3)
    and whether each face is labelled (F,) bool (two of its vertices have part 1)."""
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


def mesh_scene(v: np.ndarray, f: np.ndarray) -> o3d.t.geometry.RaycastingScene:
    """An Open3D ray-casting scene of the triangles."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    return scene


def sample_faces(v, f, area, idx, n, seed) -> tuple[np.ndarray, np.ndarray]:
    """n points (n, 3) uniform by area over the faces idx, and the face of each (n,)."""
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
