"""Data preparation for registration: checks on the real cloud, outlier filtering, downsampling and normals."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twinframe.core.errors import PipelineError
from twinframe.core.lazy import lazy_import

spatial = lazy_import("scipy.spatial")
csgraph = lazy_import("scipy.sparse.csgraph")
sparse = lazy_import("scipy.sparse")
o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it


@dataclass(frozen=True)
class PreparedCloud:
    """The real cloud after filtering, in the sensor's frame (sensor at the origin).

    full (N, 3) the kept input points, full_index (N,) their rows in the input; points (M, 3) and
    normals (M, 3) the working cloud (one point per voxel, normals facing the sensor), tree over points;
    full_nearest (N,) the row in points nearest each kept point (found while filtering: callers reuse it
    instead of querying the full cloud again).
    """

    full: np.ndarray
    full_index: np.ndarray
    points: np.ndarray
    normals: np.ndarray
    tree: spatial.cKDTree
    n_input: int
    n_outliers: int
    full_nearest: np.ndarray | None = None


# A cloud this many times the twin's size is the twin's size in millimetres read as metres: the commonest
# units mistake. The band allows for the real object being up to 3x larger or smaller than the twin.
MM_RATIO_BAND = (1000.0 / 3.0, 1000.0 * 3.0)
# Median local surface variation (64 neighbours) above this: the points fill a volume, there is no surface.
# Measured: depth captures 0.01-0.08 (real scans) up to 0.18 (a simulated capture with 6 mm noise);
# uniform noise 0.27.
MAX_NOISE_VARIATION = 0.22


def check_cloud(points: np.ndarray, min_points: int, flat_tolerance_m: float,
                twin_size_m: float | None = None) -> np.ndarray:
    """The finite rows of points (N, 3); PipelineError when too few remain, they lie on a line or plane, or
    the cloud is about 1000 times the twin's size twin_size_m (its bounding-box diagonal): millimetres."""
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
    _check_units(pts, twin_size_m)
    if spread[0] < flat_tolerance_m:
        raise PipelineError(f"register: the real cloud is flat (thickness {spread[0] * 1000:.3f} mm < "
                            f"{flat_tolerance_m * 1000:.3f} mm); a plane cannot fix the object's pose, "
                            f"capture the object itself rather than its support")
    return finite


def twin_size(vertices: np.ndarray) -> float:
    """Bounding-box diagonal (m) of the twin's vertices (N, 3)."""
    v = np.asarray(vertices, np.float64).reshape(-1, 3)
    return float(np.linalg.norm(np.ptp(v, axis=0))) if len(v) else 0.0


def _check_units(pts: np.ndarray, twin_size_m: float | None) -> None:
    size = float(np.linalg.norm(np.percentile(pts, 99, axis=0) - np.percentile(pts, 1, axis=0)))
    if twin_size_m:
        ratio = size / twin_size_m
        if MM_RATIO_BAND[0] <= ratio <= MM_RATIO_BAND[1]:
            raise PipelineError(f"register: the real cloud spans {size:.1f} m, {ratio:.0f} times the twin's "
                                f"{twin_size_m:.2f} m; this looks like millimetres: set real_object.units: mm "
                                "in the config (or convert the file to metres)")
    elif size > 50.0 and size / 1000.0 < 3.0:
        raise PipelineError(f"register: the real cloud spans {size:.1f} m, far more than an object on a table; "
                            "this looks like millimetres: set real_object.units: mm in the config (or convert "
                            "the file to metres)")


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
        raise PipelineError(f"register: no object was found in the real cloud: only {len(work)} of its {len(pts)} "
                            f"points are left after removing isolated points at voxel {voxel_m * 1000:.1f} mm "
                            "(a capture of an object keeps most of them; noise or scattered clutter keeps none); "
                            "check that the file holds the capture, in metres (else set real_object.units), or "
                            "try a larger voxel_size_m if the capture is sparse")
    tree = spatial.cKDTree(work)                 # built once: the noise check and the callers query it
    variation = _surface_variation(work, tree)
    if variation > MAX_NOISE_VARIATION:
        raise PipelineError(f"register: no object was found in the real cloud: its points fill a volume instead "
                            f"of lying on surfaces (median local surface variation {variation:.2f} > "
                            f"{MAX_NOISE_VARIATION:.2f}; depth captures, even noisy ones, measure under 0.2), as random noise does; "
                            "check that the file holds a depth capture of the object")
    down = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(work))
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=4.0 * voxel_m, max_nn=24))
    down.orient_normals_towards_camera_location(np.zeros(3))
    normals = np.asarray(down.normals).copy()
    d, j = tree.query(pts, distance_upper_bound=1.5 * voxel_m, workers=-1)
    full_index = np.flatnonzero(np.isfinite(d))
    return PreparedCloud(pts[full_index], full_index, work, normals, tree, len(pts), len(pts) - len(full_index),
                         j[full_index])


def downsample(points: np.ndarray, normals: np.ndarray, voxel_m: float) -> tuple[np.ndarray, np.ndarray]:
    """One point (the first) per voxel of `voxel_m`: (K, 3) points and their normals."""
    key = np.floor(points / voxel_m).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    first.sort()
    return points[first], normals[first]


def _main_clusters(points: np.ndarray, eps_m: float, keep_fraction: float = 0.05) -> np.ndarray:
    """(N,) bool: points of connected clusters (link distance eps_m) holding at least keep_fraction of all."""
    n = len(points)
    if n == 0:
        return np.zeros(0, bool)
    pairs = spatial.cKDTree(points).query_pairs(eps_m, output_type="ndarray")
    graph = sparse.coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, label = csgraph.connected_components(graph, directed=False)
    counts = np.bincount(label)
    big = counts >= max(keep_fraction * n, min(20, counts.max()))
    return big[label]


def _surface_variation(points: np.ndarray, tree=None, k: int = 64, max_queries: int = 5000) -> float:
    """Median over (at most max_queries evenly spaced) points (N, 3) of lambda_min / sum(lambda) of their
    k-neighbourhood's covariance: near 0 on a surface, 1/3 for points spread evenly through a volume.
    k is large so that sensor noise of a few millimetres still reads as a (rough) surface. `tree`: a
    cKDTree over points when the caller has one."""
    k = min(k, len(points))
    if k < 4:
        return 0.0
    step = max(1, len(points) // max_queries)
    if step == 1:           # every point is a query: Open3D's covariances of the k nearest, twice as fast
        pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
        pcd.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(k))
        cov = np.asarray(pcd.covariances)
    else:
        _, idx = (spatial.cKDTree(points) if tree is None else tree).query(points[::step], k=k, workers=-1)
        nb = points[idx]
        nb = nb - nb.mean(axis=1, keepdims=True)
        cov = np.matmul(nb.transpose(0, 2, 1), nb)      # a matrix product: einsum is 4x slower
    ev = np.linalg.eigvalsh(cov)
    return float(np.median(ev[:, 0] / np.maximum(ev.sum(axis=1), 1e-30)))
