"""register: align the twin (its feature labelled) to the real cloud and carry the feature labels across.

Steps (the feature paper, Figure 3, improved): data preparation (outlier filtering, the twin's hull point
cloud, normals), coarse alignment from pose hypotheses that survive any pose (every viewing
direction of the twin, at several rolls, scaled to the cloud's silhouette), fine alignment by a
two-sided similarity ICP that also matches the twin surface the sensor would see, a local
refinement of the feature's neighbourhood for the real object's other proportions, and label
transfer to the real points. Methods "icp", "fpfh" and "paper" are the baselines it is measured against.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, ClassVar, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core import codec
from twinframe.core.artifacts import Artifact, FeatureType, PointCloud, TwinFeature, register_type
from twinframe.core.errors import PipelineError
from twinframe.core.geometry import frame_from_axes
from twinframe.tasks.frame_axis import on_own_axis, revolution_axis
from twinframe.tasks.frame_rim import hollow_depth, ring_radius
from twinframe.tasks.register.affine import similar
from twinframe.tasks.register.align import Side, agreement, camera_visible, camera_weights, query
from twinframe.tasks.register.default import align_default, local_radius
from twinframe.tasks.register.prep import PreparedCloud, check_cloud, prepare_cloud, twin_size
from twinframe.tasks.register.twin import TwinSample, sample_twin, with_feature_region
from twinframe.tasks.register.twin_frame import complete_feature


class RegisterConfig(BaseModel):
    """Settings of the register stage; distances are in metres of the real cloud."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    method: Literal["default", "icp", "fpfh", "paper"] = "default"
    voxel_size_m: float = Field(0.0025, gt=0.0)      # working resolution; other tolerances are multiples of it
    min_points: int = Field(200, ge=10)              # fewer finite points than this is an error
    flat_tolerance_m: float = Field(2e-4, ge=0.0)    # a cloud thinner than this in every direction is flat
    min_fitness: float = Field(0.5, ge=0.0, le=1.0)  # share of real points the aligned twin explains, below: error
    min_coverage: float = Field(0.5, ge=0.0, le=1.0)  # share of the twin's sensor-facing surface the cloud shows
    n_views: int = Field(32, ge=4)                   # viewing directions tried for the coarse hypotheses
    n_rolls: int = Field(10, ge=1)                   # rolls per viewing direction
    n_candidates: int = Field(6, ge=1)               # hypotheses refined by coarse ICP
    n_finalists: int = Field(3, ge=1)                # hypotheses refined at full resolution
    local_refine: bool = True                        # refine the feature's neighbourhood on its own (affine)
    local_stiffness: float = Field(3e-4, ge=0.0)     # how strongly that refinement is held to the global similarity
    feature_view_prior: float = Field(0.15, ge=0.0)   # tie-break: weight for poses under which the sensor sees the feature
    tip_cue: float = Field(0.8, ge=0.0, le=1.0)      # vertex: share of a pose's score resting on real points at its tip
    sensor2cloud: Optional[tuple[tuple[float, ...], ...]] = None   # (4, 4) sensor pose; None = cloud in sensor frame
    max_points: int = Field(120_000, ge=1000)        # a denser capture (full resolution) keeps every k-th point
    seed: int = 0


@dataclass(frozen=True)
class Registration(Artifact):
    """What register found. transforms (each (4, 4)): twin2cloud (similarity: scale * rotation, translation),
    cloud2twin, feature_twin2cloud (the refined map used near the feature) and feature2cloud_prior (the
    twin's feature frame carried to the cloud, rigid). labelled_cloud: the real points kept after outlier
    filtering (of a capture of more than max_points, an even share of at most max_points), in the cloud's frame, normals toward the sensor, labels 1 = feature, 0 = other."""

    type_name: ClassVar[str] = "registration"
    transforms: dict[str, np.ndarray]
    fitness: float
    inlier_rmse_m: float
    labelled_cloud: PointCloud
    feature_type: FeatureType
    feature_extent_m: float
    method: str
    diagnostics: tuple[dict[str, Any], ...] = field(default_factory=tuple)
    feature_size_xy_m: tuple[float, float] = (0.0, 0.0)    # the twin's feature patch along the prior's x and y, scaled
    patch_seen_share: tuple[float, float] = (1.0, 1.0)     # share of those spans the sensor sees under the pose
    tip_offset_m: tuple[float, float, float] = (0.0, 0.0, 0.0)   # vertex: origin minus the seen tip's centroid
    feature_ring_m: float = 0.0         # plane: the radius of the twin's feature when it is a round ring (a rim), scaled
    feature_hollow_m: float = 0.0       # plane: how deep the twin's feature lies below its rim's plane (a scoop), scaled
    rival_share: float = 0.0            # best score of a pose with the feature elsewhere, over the chosen one's
    feature_fitness: float = 1.0        # fitness and coverage of the feature's neighbourhood alone
    feature_coverage: float = 1.0
    feature_axial: bool = False         # plane: the twin's feature sits on the twin's own axis of revolution (a vessel)

    def parts(self) -> dict[str, bytes]:
        meta = {"schema": self.schema_version, "method": self.method, "fitness": _round(self.fitness),
                "inlier_rmse_m": _round(self.inlier_rmse_m), "feature_type": self.feature_type,
                "feature_extent_m": _round(self.feature_extent_m),
                "feature_size_xy_m": [_round(v) for v in self.feature_size_xy_m],
                "patch_seen_share": [_round(v) for v in self.patch_seen_share],
                "tip_offset_m": [_round(v) for v in self.tip_offset_m],
                "feature_ring_m": _round(self.feature_ring_m), "feature_hollow_m": _round(self.feature_hollow_m),
                "rival_share": _round(self.rival_share), "feature_fitness": _round(self.feature_fitness),
                "feature_coverage": _round(self.feature_coverage), "feature_axial": bool(self.feature_axial),
                "transforms": {k: _round(np.asarray(v, np.float64)).tolist() for k, v in sorted(self.transforms.items())},
                "diagnostics": [_jsonable(d) for d in self.diagnostics]}
        return {"registration.json": codec.json_bytes(meta), "labelled_cloud.ply": self.labelled_cloud.ply()}

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]) -> "Registration":
        meta = codec.json_load(parts["registration.json"])
        return cls({k: np.asarray(v, np.float64) for k, v in meta["transforms"].items()}, meta["fitness"],
                   meta["inlier_rmse_m"], PointCloud.from_ply(parts["labelled_cloud.ply"]), meta["feature_type"],
                   meta["feature_extent_m"], meta["method"], tuple(meta["diagnostics"]),
                   tuple(meta.get("feature_size_xy_m", (0.0, 0.0))), tuple(meta.get("patch_seen_share", (1.0, 1.0))),
                   tuple(meta.get("tip_offset_m", (0.0, 0.0, 0.0))), float(meta.get("feature_ring_m", 0.0)),
                   float(meta.get("feature_hollow_m", 0.0)), float(meta.get("rival_share", 0.0)),
                   float(meta.get("feature_fitness", 1.0)), float(meta.get("feature_coverage", 1.0)),
                   bool(meta.get("feature_axial", False)))


register_type(Registration)


def register(twin: TwinFeature, cloud: PointCloud, cfg: RegisterConfig) -> Registration:
    """Align `twin` (twin frame) to `cloud` (sensor frame, or cfg.sensor2cloud) and label the feature's real points.

    Raises PipelineError when the cloud has too few points, is flat, or the best alignment explains
    less than cfg.min_fitness of the real points or shows less than cfg.min_coverage of the twin's
    surface that faces the sensor (another object, or the tool hidden in clutter).
    """
    sensor2cloud = np.eye(4) if cfg.sensor2cloud is None else np.asarray(cfg.sensor2cloud, np.float64)
    cloud2sensor = np.linalg.inv(sensor2cloud)
    pts = np.asarray(cloud.points, np.float64)
    diag: list[dict[str, Any]] = []
    if len(pts) > cfg.max_points:                # full resolution: an even share of the points is kept
        step = int(np.ceil(len(pts) / cfg.max_points))
        diag.append({"step": "thin_cloud", "points_in": int(len(pts)), "every": step})
        pts = pts[::step]
    finite = check_cloud(pts, cfg.min_points, cfg.flat_tolerance_m, twin_size(twin.mesh.vertices))
    pts_s = pts[finite] @ cloud2sensor[:3, :3].T + cloud2sensor[:3, 3]
    prepared = prepare_cloud(pts_s, cfg.voxel_size_m, cfg.min_points)
    diag.append({"step": "prepare_cloud", "points_in": int(len(pts)), "nonfinite": int((~finite).sum()),
                 "outliers_removed": prepared.n_outliers, "working_points": int(len(prepared.points))})
    tw = sample_twin(twin, cfg.voxel_size_m, cfg.seed)
    feature2twin, extent_twin, region = complete_feature(twin, tw)
    ring_twin = ring_radius(region, feature2twin, tw.points) if twin.feature_type == "plane" else 0.0
    hollow_twin = hollow_depth(region, feature2twin) if twin.feature_type == "plane" else 0.0
    axial = twin.feature_type == "plane" and on_own_axis(revolution_axis(tw.points, tw.normals, 0.2 * cfg.voxel_size_m),
                                                           feature2twin, tw.size_m)
    tw = with_feature_region(tw, region, max(1.5 * cfg.voxel_size_m, 0.08 * extent_twin))
    diag.append({"step": "prepare_twin", "hull_points": int(len(tw.points)), "feature_points": int(tw.label.sum()),
                 "twin_size_m": tw.size_m, "feature_axial": bool(axial)})
    if cfg.method == "default":
        global_pose, local_map = align_default(tw, prepared, feature2twin, extent_twin, cfg, diag,
                                              twin.feature_type)
    else:
        from twinframe.tasks.register.baselines import BASELINES
        global_pose, local_map = BASELINES[cfg.method](tw, twin, prepared, feature2twin, extent_twin, cfg, diag)
    fine_twin = Side(tw.points, tw.normals, tw.tree)
    cloud_side = Side(prepared.points, prepared.normals, prepared.tree)
    fitness, coverage, rmse = (float(a[0]) for a in agreement(global_pose, fine_twin, tw.scene, cloud_side,
                                                             3.0 * cfg.voxel_size_m))
    diag.append({"step": "agreement", "fitness": fitness, "coverage": coverage, "inlier_rmse_m": rmse,
                 "scale": float(global_pose.s[0])})
    if fitness < cfg.min_fitness:
        raise PipelineError(f"register: fitness {fitness:.2f} < min_fitness {cfg.min_fitness:.2f} (share of real "
                            f"points within {3 * cfg.voxel_size_m * 1000:.1f} mm of the aligned twin); crop the cloud "
                            f"to the tool named in the task (a table or other objects left in it count against the "
                            f"fit), or lower min_fitness")
    if coverage < cfg.min_coverage:
        raise PipelineError(f"register: coverage {coverage:.2f} < min_coverage {cfg.min_coverage:.2f} (share of the "
                            f"aligned twin's surface facing the sensor that the cloud shows within "
                            f"{3 * cfg.voxel_size_m * 1000:.1f} mm); check that the cloud shows the tool named in the "
                            f"task, or lower min_coverage")
    T_global = global_pose.matrices()[0]
    T_local = np.asarray(local_map, np.float64)
    f_fit, f_cov = _feature_agreement(global_pose, tw, prepared, feature2twin, extent_twin, cfg.voxel_size_m)
    rival = next((float(d["rival_share"]) for d in diag if d.get("step") == "fine" and "rival_share" in d), 0.0)
    diag.append({"step": "feature_agreement", "fitness": f_fit, "coverage": f_cov, "rival_share": rival})
    labels = transfer_labels(tw, T_global, T_local, prepared, feature2twin, extent_twin, cfg.voxel_size_m)
    diag.append({"step": "transfer_labels", "feature_points": int(labels.sum())})
    prior = carry_frame(T_local, feature2twin, twin.feature_type)
    nearest = prepared.full_nearest if prepared.full_nearest is not None else query(prepared.tree, prepared.full)[1]
    normals_cloud = prepared.normals[nearest]
    out_pts = prepared.full @ sensor2cloud[:3, :3].T + sensor2cloud[:3, 3]
    out_nrm = normals_cloud @ sensor2cloud[:3, :3].T
    transforms = {"twin2cloud": sensor2cloud @ T_global, "cloud2twin": np.linalg.inv(sensor2cloud @ T_global),
                  "feature_twin2cloud": sensor2cloud @ T_local, "feature2cloud_prior": sensor2cloud @ prior,
                  "sensor2cloud": sensor2cloud}
    size_xy, seen_share = _patch_view(tw, feature2twin, T_local)
    tip_offset = _tip_offset(tw, feature2twin, T_local, prior) if twin.feature_type == "vertex" else np.zeros(3)
    tip_offset = sensor2cloud[:3, :3] @ tip_offset
    local_scale = float(np.cbrt(abs(np.linalg.det(T_local[:3, :3]))))
    return Registration(transforms, fitness, rmse, PointCloud(out_pts, out_nrm, None, labels.astype(np.int32)),
                        twin.feature_type, float(extent_twin * local_scale), cfg.method, tuple(diag), size_xy,
                        seen_share, tuple(float(v) for v in tip_offset), float(ring_twin * local_scale),
                        float(hollow_twin * local_scale), rival, f_fit, f_cov, bool(axial))


def _feature_agreement(pose, tw: TwinSample, prepared: PreparedCloud, feature2twin: np.ndarray, extent_twin: float,
                       voxel_m: float) -> tuple[float, float]:
    """Fitness (share of the real points near the feature that the aligned twin explains) and coverage
    (share of the twin's feature neighbourhood facing the sensor that the cloud shows), within 3 voxels:
    the whole object may fit well while the end that carries the feature does not (a drill's chuck laid
    on its motor's back). (1, 1) when too little of either side lies near the feature to tell."""
    radius = local_radius(extent_twin, tw.size_m)
    centre = feature2twin[:3, 3]
    T = pose.matrices()[0]
    s = float(pose.s[0])
    inlier = 3.0 * voxel_m
    near_t = np.flatnonzero(np.linalg.norm(tw.points - centre, axis=1) < radius)
    near_c = np.flatnonzero(np.linalg.norm(prepared.points - (T[:3, :3] @ centre + T[:3, 3]), axis=1) < s * radius)
    fit = cov = 1.0
    if len(near_c) >= 10:
        Y = (prepared.points[near_c] - T[:3, 3]) @ np.linalg.inv(T[:3, :3]).T
        fit = float((query(tw.tree, Y)[0] * s < inlier).mean())
    seen = near_t[camera_visible(pose, tw.scene, tw.points[near_t], tw.normals[near_t])[0]]
    if len(seen) >= 10:
        X = tw.points[seen] @ T[:3, :3].T + T[:3, 3]
        cov = float((query(prepared.tree, X)[0] < inlier).mean())
    return fit, cov


def _tip_offset(tw: TwinSample, feature2twin: np.ndarray, T: np.ndarray, prior: np.ndarray,
                depth_m: float = 0.003, radius_m: float = 0.02) -> np.ndarray:
    """(3,) cloud vector from the centroid of the twin's tip end that the sensor would see (the last depth_m
    along the axis) to the tip on the axis, across the axis only: a side view sees one side of a tip."""
    rel = tw.points - feature2twin[:3, 3]
    t = rel @ feature2twin[:3, 2]
    lat = np.linalg.norm(rel - np.outer(t, feature2twin[:3, 2]), axis=1)
    end = (t > -depth_m) & (lat < radius_m)
    if end.sum() < 3:
        return np.zeros(3)
    seen = camera_weights(similar(T[:3, :3], T[:3, 3]), tw.scene, tw.points[end], tw.normals[end])[0] > 0.3
    if seen.sum() < 3:
        return np.zeros(3)
    c = tw.points[end][seen].mean(0) @ T[:3, :3].T + T[:3, 3]
    off = prior[:3, 3] - c
    z = prior[:3, 2]
    return off - (off @ z) * z


def carry_frame(twin2cloud: np.ndarray, feature2twin: np.ndarray, feature_type: str) -> np.ndarray:
    """The twin's feature frame carried by a similarity or affine (4, 4) twin2cloud, made rigid again: the
    origin maps as a point; a plane's z as a normal (inverse transpose), an edge's x and z and a vertex's
    z as directions along the surface."""
    A, t = twin2cloud[:3, :3], twin2cloud[:3, 3]
    F = feature2twin
    origin = A @ F[:3, 3] + t
    x = A @ F[:3, 0]
    z = np.linalg.inv(A).T @ F[:3, 2] if feature_type == "plane" else A @ F[:3, 2]
    return frame_from_axes(origin, z, x)


def _patch_view(tw: TwinSample, feature2twin: np.ndarray, T: np.ndarray,
                thin_m: float = 0.004) -> tuple[tuple[float, float], tuple[float, float]]:
    """The twin's feature patch facing the feature's z: its span along the frame's x and y (cloud metres), and
    the share of each span that the part the sensor would see under twin2cloud T (4, 4) covers."""
    lab = tw.label == 1
    z = feature2twin[:3, 2]
    face = lab & (tw.normals @ z > np.cos(np.radians(30)))
    sel = face if face.sum() >= 10 else lab
    if sel.sum() < 3:
        return (0.0, 0.0), (0.0, 0.0)
    pts, nrm = tw.points[sel], tw.normals[sel]
    rel = pts - feature2twin[:3, 3]
    uv = np.stack([rel @ feature2twin[:3, 0], rel @ feature2twin[:3, 1]], 1)
    pose = similar(T[:3, :3], T[:3, 3])
    seen = camera_weights(pose, tw.scene, pts, nrm)[0] > 0.3
    # a thin feature (a blade) seen from behind shows the same outline through its back face
    back = lab & (tw.normals @ z < -np.cos(np.radians(30))) & ((tw.points - feature2twin[:3, 3]) @ z > -thin_m)
    if seen.sum() < 10 and back.sum() >= 10:
        b_rel = tw.points[back] - feature2twin[:3, 3]
        b_seen = camera_weights(pose, tw.scene, tw.points[back], tw.normals[back])[0] > 0.3
        if b_seen.sum() >= 10:
            uv_b = np.stack([b_rel @ feature2twin[:3, 0], b_rel @ feature2twin[:3, 1]], 1)
            uv, seen = np.concatenate([uv, uv_b]), np.concatenate([seen, b_seen])
    lo, hi = np.percentile(uv, 1, axis=0), np.percentile(uv, 99, axis=0)
    if seen.sum() >= 10:
        vlo, vhi = np.percentile(uv[seen], 1, axis=0), np.percentile(uv[seen], 99, axis=0)
    else:
        vlo = vhi = np.zeros(2)
    s = float(pose.s[0])
    size = tuple(float(v) * s for v in hi - lo)
    share = tuple(float(np.clip(v, 0.0, 1.0)) for v in (vhi - vlo) / np.maximum(hi - lo, 1e-9))
    return size, share


def transfer_labels(tw: TwinSample, T_global: np.ndarray, T_local: np.ndarray, prepared: PreparedCloud,
                    feature2twin: np.ndarray, extent_twin: float, voxel_m: float) -> np.ndarray:
    """(N,) int labels for prepared.full: 1 where the nearest twin point (under the local map T_local (4, 4)
    near the feature, the global T_global elsewhere) is a feature point within 2 voxels."""
    labels = np.zeros(len(prepared.full), np.int64)
    lab_pts = tw.points[tw.label == 1]
    if not len(lab_pts):
        return labels
    reach = float(np.linalg.norm(lab_pts - feature2twin[:3, 3], axis=1).max())
    radius = local_radius(extent_twin, tw.size_m)
    for T, limit in ((T_global, None), (T_local, 1.5 * radius)):
        A, t = T[:3, :3], T[:3, 3]
        scale = float(np.cbrt(abs(np.linalg.det(A))))
        Y = (prepared.full - t) @ np.linalg.inv(A).T
        r = np.linalg.norm(Y - feature2twin[:3, 3], axis=1)
        near = np.flatnonzero(r < reach + 3.0 * voxel_m / scale)
        _, j = query(tw.tree, Y[near])
        d = np.linalg.norm(tw.points[j] @ A.T + t - prepared.full[near], axis=1)
        lab = (tw.label[j] == 1) & (d < 2.0 * voxel_m)
        if limit is None:
            labels[near] = lab
        else:
            inside = r[near] < limit
            labels[near[inside]] = lab[inside]
    return labels


def _round(x):
    return np.round(x, 10) if isinstance(x, np.ndarray) else float(round(float(x), 10))


def _jsonable(obj):
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, (bool, np.bool_)):
        return bool(obj)
    if isinstance(obj, (int, np.integer)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        return _round(obj)
    return obj
