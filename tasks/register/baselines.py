"""The methods the default is measured against: plain point-to-plane ICP, Open3D FPFH + RANSAC + ICP, and
the paper's coarse-to-fine method as its text describes it (the feature paper, "Feature Transfer to Object's Point Cloud")."""
from __future__ import annotations

from typing import Any

import numpy as np

from twinframe.core.lazy import lazy_import
from twinframe.tasks.register.align import Poses
from twinframe.tasks.register.prep import PreparedCloud
from twinframe.tasks.register.twin import TwinSample

cluster = lazy_import("sklearn.cluster")
o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it


def align_icp(tw: TwinSample, twin, prepared: PreparedCloud, feature2twin, extent_twin, cfg,
              diag: list[dict[str, Any]]) -> tuple[Poses, np.ndarray]:
    """Point-to-plane ICP from the centroids put together, the twin's axes as they are (no scale)."""
    T = _icp(tw, prepared, _centroid_start(tw, prepared), cfg.voxel_size_m)
    diag.append({"step": "icp", "rotation_deg_from_start": _angle_deg(T[:3, :3])})
    pose = _pose(T)
    return pose, pose.matrices()[0]


def align_fpfh(tw: TwinSample, twin, prepared: PreparedCloud, feature2twin, extent_twin, cfg,
               diag: list[dict[str, Any]]) -> tuple[Poses, np.ndarray]:
    """Open3D's global registration: FPFH features, RANSAC on feature matches, then point-to-plane ICP, with
    the twin first scaled by the ratio of the clouds' largest spreads (FPFH is not scale invariant)."""
    vox = 2.0 * cfg.voxel_size_m
    scale = float(np.sqrt(np.linalg.eigvalsh(np.cov(prepared.points.T))[-1] / np.linalg.eigvalsh(np.cov(tw.points.T))[-1]))
    src, tgt = _pcd(tw.points * scale, tw.normals).voxel_down_sample(vox), _pcd(prepared.points, prepared.normals).voxel_down_sample(vox)
    param = o3d.geometry.KDTreeSearchParamHybrid(radius=5.0 * vox, max_nn=100)
    f_src = o3d.pipelines.registration.compute_fpfh_feature(src, param)
    f_tgt = o3d.pipelines.registration.compute_fpfh_feature(tgt, param)
    o3d.utility.random.seed(cfg.seed)
    reg = o3d.pipelines.registration
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        result = reg.registration_ransac_based_on_feature_matching(
            src, tgt, f_src, f_tgt, True, 1.5 * vox, reg.TransformationEstimationPointToPoint(False), 3,
            [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * vox)],
            reg.RANSACConvergenceCriteria(100000, 0.999))
    diag.append({"step": "fpfh_ransac", "fitness": float(result.fitness), "inlier_rmse_m": float(result.inlier_rmse),
                 "scale": scale})
    pose = _pose(_icp(tw, prepared, np.asarray(result.transformation), cfg.voxel_size_m, scale))
    pose.s[:] = scale
    return pose, pose.matrices()[0]


def align_paper(tw: TwinSample, twin, prepared: PreparedCloud, feature2twin, extent_twin, cfg,
                diag: list[dict[str, Any]]) -> tuple[Poses, np.ndarray]:
    """Data preparation (filtered real cloud, the twin's hull point cloud, the real cloud randomly upsampled
    to the twin's point count), coarse point-to-plane ICP, then K-means segmentation of both clouds into
    principal components with each segment scaled and centred on its real counterpart; the feature's
    segment gives the map used near the feature."""
    rng = np.random.default_rng(cfg.seed)
    real = prepared.points
    if len(real) < len(tw.points):
        extra = real[rng.integers(0, len(real), len(tw.points) - len(real))]
        real = np.concatenate([real, extra + rng.normal(0.0, 0.25 * cfg.voxel_size_m, extra.shape)])
    T = _icp(tw, prepared, _centroid_start(tw, prepared), cfg.voxel_size_m)
    pose = _pose(T)
    twin_c = tw.points @ T[:3, :3].T + T[:3, 3]
    k = 3
    km_t = cluster.KMeans(k, n_init=3, random_state=cfg.seed).fit(twin_c)
    km_r = cluster.KMeans(k, n_init=3, random_state=cfg.seed).fit(real)
    from scipy.optimize import linear_sum_assignment
    cost = np.linalg.norm(km_t.cluster_centers_[:, None] - km_r.cluster_centers_[None], axis=2)
    rows, cols = linear_sum_assignment(cost)
    match = dict(zip(rows, cols))
    feat_seg = int(np.bincount(km_t.labels_[tw.label == 1], minlength=k).argmax()) if (tw.label == 1).any() else 0
    seg_t = twin_c[km_t.labels_ == feat_seg]
    seg_r = real[km_r.labels_ == match[feat_seg]]
    c_t, c_r = seg_t.mean(0), seg_r.mean(0)
    scale = float(np.sqrt(((seg_r - c_r) ** 2).sum(1).mean() / max(((seg_t - c_t) ** 2).sum(1).mean(), 1e-12)))
    local = Poses(np.array([scale]), pose.R.copy(), (scale * (pose.t[0] - c_t) + c_r)[None])
    diag.append({"step": "paper_segments", "k": k, "feature_segment": feat_seg, "segment_scale": scale,
                 "segment_shift_m": float(np.linalg.norm(c_r - c_t))})
    return pose, local.matrices()[0]


BASELINES = {"icp": align_icp, "fpfh": align_fpfh, "paper": align_paper}


def _icp(tw: TwinSample, prepared: PreparedCloud, start: np.ndarray, vox: float, scale: float = 1.0) -> np.ndarray:
    reg = o3d.pipelines.registration
    src, tgt = _pcd(tw.points * scale, tw.normals), _pcd(prepared.points, prepared.normals)
    T = np.asarray(start, np.float64)
    for dist in (8.0 * vox, 3.0 * vox):
        T = np.asarray(reg.registration_icp(src, tgt, dist, T, reg.TransformationEstimationPointToPlane(),
                                            reg.ICPConvergenceCriteria(max_iteration=30)).transformation)
    return T


def _centroid_start(tw: TwinSample, prepared: PreparedCloud) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = prepared.points.mean(0) - tw.points.mean(0)
    return T


def _pose(T: np.ndarray) -> Poses:
    return Poses(np.array([1.0]), np.asarray(T[:3, :3], np.float64)[None].copy(), np.asarray(T[:3, 3], np.float64)[None].copy())


def _pcd(points: np.ndarray, normals: np.ndarray) -> o3d.geometry.PointCloud:
    p = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(points, np.float64)))
    p.normals = o3d.utility.Vector3dVector(np.asarray(normals, np.float64))
    return p


def _angle_deg(R: np.ndarray) -> float:
    return float(np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1.0, 1.0))))
