"""Simulated single-view depth camera over a mesh: a partial, noisy capture in the sensor's frame.

The sensor sits at the origin looking along +z (OpenCV: x right, y down), as a depth camera delivers
its cloud. Depth noise is Gaussian along the ray, pixels drop out at random and at grazing angles,
and a fraction of outliers (flying pixels behind silhouettes, clutter around the object) is added.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import FeatureFrame, PointCloud, TwinFeature
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.core.geometry import basis_across, look_rotation
from twinframe.core.lazy import lazy_import

o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it


class CaptureConfig(BaseModel):
    """How the simulated depth camera sees: image size, optics, viewpoint range and sensor errors."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    resolution_px: tuple[int, int] = (640, 480)            # width, height
    fov_deg: float = Field(60.0, gt=5.0, lt=170.0)         # horizontal field of view
    distance_m: tuple[float, float] = (0.35, 0.6)          # camera-to-object range for chosen viewpoints
    noise_m: float = Field(0.001, ge=0.0)                  # depth noise standard deviation along the ray
    dropout: float = Field(0.02, ge=0.0, lt=1.0)           # fraction of object pixels lost at random
    grazing_limit_deg: float = Field(82.0, gt=0.0, le=90.0)  # pixels seen more obliquely than this are lost
    outlier_fraction: float = Field(0.02, ge=0.0, lt=1.0)  # outliers added, as a fraction of object points
    max_view_angle_deg: float = Field(65.0, gt=0.0, le=180.0)  # viewpoint cone around the feature's z axis
    min_feature_visible: float = Field(0.5, gt=0.0, le=1.0)    # fraction of feature samples the view must see
    seed: int = 0


def simulate_capture(mesh: Any, object2camera: np.ndarray, cfg: CaptureConfig) -> PointCloud:
    """Ray-cast `mesh` (trimesh.Trimesh, shapes.PartedMesh or artifacts.Mesh; vertices in metres) posed
    by object2camera (4, 4) and return the capture: points (N, 3) float64 in the camera frame."""
    cloud, _ = simulate_capture_parts(mesh, object2camera, cfg)
    return cloud


def simulate_capture_parts(mesh: Any, object2camera: np.ndarray, cfg: CaptureConfig) -> tuple[PointCloud, np.ndarray]:
    """As simulate_capture, also returning the part id (N,) int of each point's triangle (-1 for outliers,
    0 everywhere when the mesh has no parts)."""
    vertices, faces, part = _mesh_arrays(mesh)
    T = np.asarray(object2camera, np.float64)
    v_cam = vertices @ T[:3, :3].T + T[:3, 3]
    rng = np.random.default_rng(cfg.seed)
    width, height = cfg.resolution_px
    K = intrinsics(cfg)
    u, v = np.meshgrid(np.arange(width) + 0.5, np.arange(height) + 0.5)
    dirs = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], axis=-1).reshape(-1, 3)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v_cam.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    rays = np.concatenate([np.zeros_like(dirs), dirs], axis=1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    depth = hit["t_hit"].numpy().astype(np.float64)
    tri = hit["primitive_ids"].numpy().astype(np.int64)
    normal = hit["primitive_normals"].numpy().astype(np.float64)
    ok = np.isfinite(depth) & (depth > 0.05)
    ray_unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    cos_incidence = np.abs(np.sum(normal * ray_unit, axis=1))
    ok &= cos_incidence > math.cos(math.radians(cfg.grazing_limit_deg))
    ok &= rng.random(len(ok)) >= cfg.dropout
    idx = np.flatnonzero(ok)
    z = depth[idx] + rng.normal(0.0, cfg.noise_m, len(idx)) if cfg.noise_m > 0 else depth[idx]
    points = dirs[idx] * z[:, None]
    tri_part = part[faces[tri[idx], 0]] if len(idx) else np.zeros(0, np.int64)
    outliers = _outliers(points, dirs[idx], z, int(round(cfg.outlier_fraction * len(points))), rng)
    all_points = np.concatenate([points, outliers], axis=0)
    all_part = np.concatenate([tri_part, -np.ones(len(outliers), np.int64)])
    order = rng.permutation(len(all_points))
    return PointCloud(all_points[order]), all_part[order]


def intrinsics(cfg: CaptureConfig) -> np.ndarray:
    """(3, 3) pinhole matrix of the simulated camera (square pixels, centred principal point)."""
    width, height = cfg.resolution_px
    f = 0.5 * width / math.tan(math.radians(cfg.fov_deg) / 2.0)
    return np.array([[f, 0.0, width / 2.0], [0.0, f, height / 2.0], [0.0, 0.0, 1.0]])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    """(4, 4) world2camera of an OpenCV camera at `eye` looking at `target` with image-up near `up`."""
    R = look_rotation(np.asarray(target, float) - np.asarray(eye, float), up)   # rows: camera axes in world coordinates
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ np.asarray(eye, float)
    return T


def look_at_object2camera(mesh: Any, feature2object: np.ndarray | None, rng: np.random.Generator,
                          cfg: CaptureConfig, feature_points: np.ndarray | None = None,
                          attempts: int = 200) -> np.ndarray:
    """Choose a random viewpoint that sees the feature and return object2camera (4, 4).

    The camera direction is drawn within cfg.max_view_angle_deg of the feature's z axis (anywhere
    when feature2object is None), at a distance in cfg.distance_m, aimed near the object's centre
    with a random roll; it is kept when at least cfg.min_feature_visible of `feature_points`
    ((K, 3) object frame; default: the feature origin and a ring around it) are unoccluded.
    Raises PipelineError when no view in `attempts` sees the feature.
    """
    vertices, faces, _ = _mesh_arrays(mesh)
    lo, hi = vertices.min(0), vertices.max(0)
    centre, size = (lo + hi) / 2.0, float(np.linalg.norm(hi - lo))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    if feature2object is not None and feature_points is None:
        feature_points = feature_samples(feature2object, 0.03)
    best = None
    for _ in range(attempts):
        d = _random_direction(rng, None if feature2object is None else np.asarray(feature2object)[:3, 2],
                              cfg.max_view_angle_deg)
        dist = rng.uniform(*cfg.distance_m) + 0.5 * size
        target = centre + rng.normal(0.0, 0.05 * size, 3)
        up = _random_direction(rng, None, 180.0)
        object2camera = look_at(target + d * dist, target, up)
        if feature_points is None:
            return object2camera
        seen = visible_fraction(scene, object2camera, feature_points)
        if seen >= cfg.min_feature_visible:
            return object2camera
        best = seen if best is None else max(best, seen)
    raise PipelineError(f"capture: no viewpoint in {attempts} tries saw at least {cfg.min_feature_visible:.0%} of "
                        f"the feature (best {best or 0:.0%}); raise max_view_angle_deg or lower min_feature_visible")


def visible_fraction(scene: o3d.t.geometry.RaycastingScene, object2camera: np.ndarray, points: np.ndarray,
                     tolerance_m: float = 0.002) -> float:
    """Fraction of `points` ((K, 3) object frame) that the camera at object2camera sees unoccluded."""
    cam = np.linalg.inv(np.asarray(object2camera))[:3, 3]
    d = np.asarray(points, np.float64) - cam
    dist = np.linalg.norm(d, axis=1)
    rays = np.concatenate([np.repeat(cam[None], len(d), 0), d / dist[:, None]], axis=1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    return float(np.mean(t >= dist - tolerance_m))


def feature_samples(feature2object: np.ndarray, extent_m: float, feature_type: str = "plane", n: int = 8) -> np.ndarray:
    """(1 + n, 3) probe points on a feature (object frame), nudged 1 mm outward along its z: a plane's
    origin and a ring of radius 0.3 * extent, an edge's points along x within 0.4 * extent of its
    middle, a vertex's point and a 1 mm ring around it."""
    T = np.asarray(feature2object, np.float64)
    if feature_type == "edge":
        local = np.stack([np.linspace(-0.4, 0.4, n + 1) * extent_m, np.zeros(n + 1), np.zeros(n + 1)], axis=1)
    else:
        radius = 0.3 * extent_m if feature_type == "plane" else 0.001
        a = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
        ring = np.stack([radius * np.cos(a), radius * np.sin(a), np.zeros(n)], axis=1)
        local = np.concatenate([np.zeros((1, 3)), ring])
    local = local + np.array([0.0, 0.0, 0.001])
    return local @ T[:3, :3].T + T[:3, 3]


def random_variant(category: str, feature_key: str, rng: np.random.Generator):
    """A random variant of `category` (proportions and scale drawn from `rng`, never the canonical twin) that
    has `feature_key`; an unknown category or feature is a ConfigError naming the choices."""
    from twinframe.tasks.shapes import catalog as shapes

    if category not in shapes.TOOL_CATEGORIES:
        raise ConfigError(f"capture: unknown category {category!r}; expected one of {', '.join(shapes.TOOL_CATEGORIES)}")
    obj = shapes.make_object(category, shapes.sample_params(category, rng, scale_range=(0.85, 1.2), variation=0.2))
    if feature_key not in obj.features:
        raise ConfigError(f"capture: {category} has no feature {feature_key!r}; expected one of {', '.join(obj.features)}")
    return obj


def make_demo_capture(category: str, feature_key: str, seed: int, cfg: CaptureConfig) -> tuple[PointCloud, FeatureFrame]:
    """A sample capture of a random variant of `category` (not its canonical twin) seen from a viewpoint
    that shows `feature_key`, and the feature's ground-truth frame in the capture's coordinates."""
    rng = np.random.default_rng(seed)
    obj = random_variant(category, feature_key, rng)
    gt = obj.features[feature_key]
    object2camera = look_at_object2camera(obj, gt.feature2object, rng, cfg,
                                          feature_points=feature_samples(gt.feature2object, gt.extent_m, gt.feature_type))
    cloud = simulate_capture(obj, object2camera, cfg.model_copy(update={"seed": int(rng.integers(2**31))}))
    return cloud, frame_from_matrix(object2camera @ gt.feature2object, gt.feature_type, gt.extent_m)


def twin_feature_from_shape(obj: Any, feature_key: str, view_tilt_deg: float = 40.0, label: str = "patch",
                            resolution_px: int = 200) -> TwinFeature:
    """A TwinFeature made from a shapes.PartedMesh as the reconstruct stage (depth-lift) makes one: a camera
    looks at the feature from view_tilt_deg off its z axis, the feature part's pixels are lifted to 3D as
    the feature points, and the mesh (subdivided to 4 mm edges) gets part = 1 on the vertices within 3 mm
    of them (label="patch"), or on every vertex of the feature part (label="part")."""
    import trimesh

    from twinframe.core.artifacts import Mesh

    if feature_key not in obj.features:
        raise ConfigError(f"capture: {obj.category} has no feature {feature_key!r}; expected one of {', '.join(obj.features)}")
    gt = obj.features[feature_key]
    T = np.asarray(gt.feature2object, np.float64)
    size = float(np.linalg.norm(np.ptp(np.asarray(obj.vertices), axis=0)))
    tilt = math.radians(view_tilt_deg)
    view = math.cos(tilt) * T[:3, 2] + math.sin(tilt) * T[:3, 1]
    eye = T[:3, 3] + view * (2.0 * size + 0.2)
    object2camera = look_at(eye, T[:3, 3], T[:3, 0])
    cfg = CaptureConfig(resolution_px=(resolution_px, resolution_px), fov_deg=2 * math.degrees(math.atan(0.6 * size / (2.0 * size + 0.2))),
                        noise_m=0.0, dropout=0.0, outlier_fraction=0.0, grazing_limit_deg=85.0)
    cloud, part = simulate_capture_parts(obj, object2camera, cfg)
    camera2object = np.linalg.inv(object2camera)
    pts = cloud.points[part == gt.part] @ camera2object[:3, :3].T + camera2object[:3, 3]
    if label == "part":
        v, f = np.asarray(obj.vertices, np.float64), np.asarray(obj.faces, np.int64)
        labels = (np.asarray(obj.part) == gt.part).astype(np.int64)
    else:
        v, f = trimesh.remesh.subdivide_to_size(np.asarray(obj.vertices, np.float64), np.asarray(obj.faces, np.int64),
                                                max_edge=0.004, max_iter=12)
        from scipy.spatial import cKDTree
        near, _ = cKDTree(pts).query(v, distance_upper_bound=0.003) if len(pts) else (np.full(len(v), np.inf), None)
        labels = np.isfinite(near).astype(np.int64)
    return TwinFeature(Mesh(v, np.asarray(f, np.int64), labels), pts, gt.feature_type, view=-1, backend="shapes")


def frame_from_matrix(feature2cloud: np.ndarray, feature_type: str, extent_m: float = 0.0,
                      confidence: float = 1.0) -> FeatureFrame:
    """A FeatureFrame from a (4, 4) rigid feature2cloud transform."""
    T = np.asarray(feature2cloud, np.float64)
    return FeatureFrame(feature_type=feature_type, origin=tuple(T[:3, 3]), x_axis=tuple(T[:3, 0]),
                        y_axis=tuple(T[:3, 1]), z_axis=tuple(T[:3, 2]), confidence=confidence, extent_m=extent_m)


def _mesh_arrays(mesh: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vertices = np.asarray(mesh.vertices, np.float64)
    faces = np.asarray(mesh.faces, np.int64)
    if vertices.ndim != 2 or vertices.shape[1] != 3 or len(faces) == 0:
        raise ConfigError(f"capture: the mesh has vertices of shape {vertices.shape} and {len(faces)} faces; "
                          f"expected (N, 3) vertices and at least one triangle")
    part = getattr(mesh, "part", None)
    part = np.zeros(len(vertices), np.int64) if part is None else np.asarray(part, np.int64)
    return vertices, faces, part


def _random_direction(rng: np.random.Generator, axis: np.ndarray | None, max_angle_deg: float) -> np.ndarray:
    """A unit vector uniform on the spherical cap of half-angle max_angle_deg around `axis`."""
    cos_min = math.cos(math.radians(min(max_angle_deg, 180.0)))
    cz = rng.uniform(cos_min, 1.0)
    phi = rng.uniform(0.0, 2 * np.pi)
    s = math.sqrt(max(0.0, 1 - cz * cz))
    local = np.array([s * math.cos(phi), s * math.sin(phi), cz])
    if axis is None:
        return _random_unit(rng) if max_angle_deg >= 180.0 else local
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    e1, e2 = basis_across(a)
    return local[0] * e1 + local[1] * e2 + local[2] * a


def _random_unit(rng: np.random.Generator) -> np.ndarray:
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _outliers(points: np.ndarray, dirs: np.ndarray, z: np.ndarray, n: int, rng: np.random.Generator) -> np.ndarray:
    """Half flying pixels (object rays pushed 1-10 cm deeper), half clutter in the object's enlarged box."""
    if n == 0 or len(points) == 0:
        return np.zeros((0, 3))
    n_fly = n // 2
    pick = rng.integers(0, len(points), n_fly)
    flying = dirs[pick] * (z[pick] + rng.uniform(0.01, 0.10, n_fly))[:, None]
    lo, hi = points.min(0), points.max(0)
    centre, half = (lo + hi) / 2.0, (hi - lo) / 2.0 * 1.5 + 0.01
    clutter = centre + rng.uniform(-1.0, 1.0, (n - n_fly, 3)) * half
    return np.concatenate([flying, clutter], axis=0)
