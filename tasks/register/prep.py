"""Data preparation for registration: checks on the real cloud, outlier filtering, downsampling and normals."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from twinframe.core.errors import PipelineError
from twinframe.core.lazy import lazy_import

o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it


@dataclass(frozen=True)
class PreparedCloud:
    """The real cloud after filtering, in the sensor's frame (sensor at the origin).

    full (N, 3) the kept input points, full_index (N,) their rows in the input; points (M, 3) and
    normals (M, 3) the working cloud (one point per voxel, normals facing the sensor), tree over points.
    """

    full: np.ndarray
    full_index: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    tree: cKDTree
    n_input: int
    n_outliers: int


def check_cloud(points: np.ndarray, min_points: int, flat_tolerance_m: float) -> np.ndarray:
    """The finite rows of points (N, 3); PipelineError when too few remain or they lie on a line or plane."""
    pts = np.asarray(points, np.float64).reshape(-1, 3)
    finite = np.isfinite(pts).all(axis=1)
    pts = pts[finite]
    if len(pts) < min_points:
        raise PipelineError(f"register: the real cloud has {len(pts)} finite points, fewer than min_points "
                            f"{min_points}; capture the object closer or with a finer resolution")
    spread = np.sqrt(np.maximum(np.linalg.eigvalsh(np.cov((pts - pts.mean(0)).T)), 0.0))
    if spread[2] < 1e-4:
        raise PipelineError(f"register: the real cloud has no extent (largest spread {spread[2]:.2e} m); "
                            f"expected an object of a few centimetres at least")
    if spread[0] < flat_tolerance_m:
        raise PipelineError(f"register: the real cloud is flat (thickness {spread[0] * 1000:.3f} mm < "
                            f"{flat_tolerance_m * 1000:.3f} mm); a plane cannot fix the object's pose, "
                            f"capture the object itself rather than its support")
    return finite


def prepare_cloud(points: np.ndarray, voxel_m: float, min_points: int) -> PreparedCloud:
    """Voxel-downsample, drop isolated points (flying pixels, clutter specks) and small far clusters, and
    estimate normals oriented toward the sensor at the origin."""
    pts = np.asarray(points, np.float64)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    down = pcd.voxel_down_sample(voxel_m)
    _, keep = down.remove_radius_outlier(nb_points=4, radius=2.5 * voxel_m)
    down = down.select_by_index(keep)
    _, keep = down.remove_statistical_outlier(nb_neighbors=12, std_ratio=3.0)
    down = down.select_by_index(keep)
    work = np.asarray(down.points)
    work = work[_main_clusters(work, 3.0 * voxel_m)]
    if len(work) < min(min_points, 50):
        raise PipelineError(f"register: only {len(work)} points are left after removing outliers at voxel "
                            f"{voxel_m * 1000:.1f} mm (from {len(pts)}); the capture is too sparse or mostly clutter, "
                            f"try a smaller voxel_size_m")
    down = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(work))
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=4.0 * voxel_m, max_nn=24))
    down.orient_normals_towards_camera_location(np.zeros(3))
    normals = np.asarray(down.normals).copy()
    tree = cKDTree(work)
    d, _ = tree.query(pts, distance_upper_bound=1.5 * voxel_m, workers=-1)
    full_index = np.flatnonzero(np.isfinite(d))
    return PreparedCloud(pts[full_index], full_index, work, normals, tree, len(pts), len(pts) - len(full_index))


def downsample(points: np.ndarray, normals: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One point (the first) per voxel of `voxel_m`: (K, 3) points and their normals."""
    key = np.floor(points / voxel_m).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    first.sort()
    return points[first], normals[first]


def _main_clusters(points: np.ndarray, eps_m: float, keep_fraction: float = 0.05) -> np.ndarray:
    """(N,) bool: points of connected clusters (link distance eps_m) holding at least keep_fraction of all."""
    pairs = cKDTree(points).query_pairs(eps_m, output_type="ndarray")
    n = len(points)
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = connected_components(graph, directed=False)
    counts = np.bincount(label)
    big = counts >= max(keep_fraction * n, min(20, counts.max()))
    return big[label]
