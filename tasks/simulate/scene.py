"""Simulated tabletop scenes: the tool resting on a table in one of its stable poses, other objects beside it,
seen by a depth camera from above the table, as a depth image (and the same capture without the scene).

The table is the plane z = 0 of the table frame (z up). The camera sits elevation_deg above the table
at distance_m from the tool, looking at it (OpenCV camera: x right, y down, z forward). Depth noise is
Gaussian along the ray, pixels drop out at random and at grazing angles, and flying pixels (depths
mixed between the two sides of a silhouette) appear at depth edges, as time-of-flight and stereo
cameras give them.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.errors import PipelineError
from twinframe.core.geometry import look_rotation
from twinframe.core.lazy import lazy_import
from twinframe.tasks.shapes.stable import stable_faces

o3d = lazy_import("open3d")          # loaded on first use
trimesh = lazy_import("trimesh")


class SceneConfig(BaseModel):
    """The scene and the camera: image, optics, where the camera may stand, sensor errors, the distractors."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    resolution_px: tuple[int, int] = (480, 480)              # width, height
    fov_deg: float = Field(60.0, gt=5.0, lt=170.0)           # horizontal field of view
    elevation_deg: tuple[float, float] = (25.0, 75.0)        # camera above the table plane
    distance_m: tuple[float, float] = (0.4, 0.65)            # camera to the tool's centre
    gap_m: tuple[float, float] = (0.03, 0.10)                # between the tool and each distractor
    table_size_m: tuple[float, float] = (1.4, 1.0)
    noise_m: float = Field(0.001, ge=0.0)                    # depth noise standard deviation along the ray
    dropout: float = Field(0.05, ge=0.0, lt=1.0)             # pixels lost at random
    grazing_limit_deg: float = Field(82.0, gt=0.0, le=90.0)  # pixels seen more obliquely than this are lost
    flying_pixels: float = Field(0.5, ge=0.0, le=1.0)        # share of depth-edge pixels given a mixed depth
    min_feature_visible: float = Field(0.5, gt=0.0, le=1.0)  # share of the feature's probes the camera must see
    max_view_angle_deg: float = Field(70.0, gt=0.0, le=180.0)  # camera within this of the feature's z axis
    seed: int = 0


@dataclass(frozen=True)
class SceneCapture:
    """One simulated frame. depth_m (H, W) float64 metres (0 = no return), part (H, W) int64 per pixel (-1 no
    return, 0 table, 1 the tool, 2... the distractors), isolated_depth_m (H, W) the same camera and sensor
    errors over the tool alone; K (3, 3); object2camera and table2camera (4, 4); the distractors' names."""

    depth_m: np.ndarray
    part: np.ndarray
    isolated_depth_m: np.ndarray
    K: np.ndarray
    object2camera: np.ndarray
    table2camera: np.ndarray
    distractors: tuple[str, ...]

    def cloud(self, isolated: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(N, 3) points of the valid pixels in the camera frame, and their part ids (N,)."""
        depth = self.isolated_depth_m if isolated else self.depth_m
        return depth_to_points(depth, self.K), self.part[depth > 0]


def depth_to_points(depth_m: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(N, 3) camera-frame points of the pixels of (H, W) depth_m with depth > 0 (pixel centres at integers,
    as Open3D and OpenCV take them), row-major order."""
    h, w = depth_m.shape
    v, u = np.nonzero(depth_m > 0)
    z = depth_m[v, u]
    return np.stack([(u - K[0, 2]) * z / K[0, 0], (v - K[1, 2]) * z / K[1, 1], z], axis=1)


def stable_pose(mesh: Any, rng: np.random.Generator) -> np.ndarray:
    """(4, 4) object2table of `mesh` (vertices, faces) resting on the table z = 0 in one of its stable poses
    (drawn by their probability), turned by a random angle about the table's z, centred on the origin."""
    v = np.asarray(mesh.vertices, np.float64)
    normals, probs = stable_faces(v, np.asarray(mesh.faces, np.int64))
    n = normals[int(rng.choice(len(normals), p=probs))]
    R = look_rotation(n, (1.0, 0.0, 0.0) if abs(n[0]) < 0.9 else (0.0, 1.0, 0.0))[[0, 1, 2]]
    R = np.stack([R[0], -R[1], -R[2]])           # rows: the resting face's outward normal becomes -z (down)
    yaw = rng.uniform(0.0, 2 * np.pi)
    Rz = np.array([[math.cos(yaw), -math.sin(yaw), 0.0], [math.sin(yaw), math.cos(yaw), 0.0], [0.0, 0.0, 1.0]])
    T = np.eye(4)
    T[:3, :3] = Rz @ R
    w = v @ T[:3, :3].T
    T[:3, 3] = -np.array([0.5 * (w[:, 0].min() + w[:, 0].max()), 0.5 * (w[:, 1].min() + w[:, 1].max()), w[:, 2].min()])
    return T


def simulate_scene(tool: Any, feature_points: np.ndarray, distractors: Sequence[tuple[str, Any]], cfg: SceneConfig,
                   attempts: int = 60, feature_axis: np.ndarray | None = None) -> SceneCapture:
    """A tabletop scene of `tool` (vertices, faces in metres) with the `distractors` ((name, mesh) each) beside it,
    seen from a camera that sees at least cfg.min_feature_visible of `feature_points` ((K, 3), tool frame) and,
    when `feature_axis` (3,) (the feature's z, tool frame) is given, stands within cfg.max_view_angle_deg of it.

    Raises PipelineError when no stable pose and camera in `attempts` shows the feature.
    """
    rng = np.random.default_rng(cfg.seed)
    best = 0.0
    for _ in range(attempts):
        tool2table = stable_pose(tool, rng)
        placed = [(_arrays(tool), tool2table)]
        for _name, mesh in distractors:
            placed.append((_arrays(mesh), _beside(placed, mesh, rng, cfg)))
        meshes = [_posed(v, f, T) for (v, f), T in placed]
        scene = _raycaster(meshes + [_table(cfg)])
        probes = feature_points @ tool2table[:3, :3].T + tool2table[:3, 3]
        axis = None if feature_axis is None else tool2table[:3, :3] @ np.asarray(feature_axis, np.float64)
        for _ in range(30):
            world2camera = _camera(meshes[0][0], rng, cfg)
            if axis is not None:
                eye = np.linalg.inv(world2camera)[:3, 3]
                view = eye - probes.mean(0)
                if view @ axis < np.cos(np.radians(cfg.max_view_angle_deg)) * np.linalg.norm(view):
                    continue
            seen = _visible(scene, world2camera, probes)
            best = max(best, seen)
            if seen >= cfg.min_feature_visible:
                break
        else:
            continue
        K = _intrinsics(cfg)
        noise_seed = int(rng.integers(2 ** 31))
        depth, part = _render(meshes + [_table(cfg)], [1 + i for i in range(len(meshes))] + [0], world2camera, K,
                              cfg, np.random.default_rng(noise_seed))
        iso, _ = _render(meshes[:1], [1], world2camera, K, cfg, np.random.default_rng(noise_seed))
        return SceneCapture(depth, part, iso, K, world2camera @ tool2table, world2camera,
                            tuple(n for n, _ in distractors))
    raise PipelineError(f"scene: no stable pose and camera in {attempts} tries saw {cfg.min_feature_visible:.0%} of the "
                        f"feature (best {best:.0%}); lower min_feature_visible or use fewer distractors")


# ---------------------------------------------------------------- helpers

def _arrays(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    return np.asarray(mesh.vertices, np.float64), np.asarray(mesh.faces, np.int64)


def _posed(v: np.ndarray, f: np.ndarray, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    return v @ T[:3, :3].T + T[:3, 3], f


def _table(cfg: SceneConfig) -> tuple[np.ndarray, np.ndarray]:
    box = trimesh.creation.box(extents=(cfg.table_size_m[0], cfg.table_size_m[1], 0.03))
    return np.asarray(box.vertices) - np.array([0.0, 0.0, 0.015]), np.asarray(box.faces, np.int64)


def _beside(placed, mesh: Any, rng: np.random.Generator, cfg: SceneConfig, tries: int = 40) -> np.ndarray:
    """(4, 4) object2table of a distractor resting gap_m (drawn) from the tool and clear of the others."""
    from scipy.spatial import cKDTree

    tool_v = _posed(*placed[0][0], placed[0][1])[0]
    others = [_posed(*vf, T)[0] for vf, T in placed]
    for _ in range(tries):
        T = stable_pose(mesh, rng)
        v = _posed(*_arrays(mesh), T)[0]
        gap = rng.uniform(*cfg.gap_m)
        a = rng.uniform(0.0, 2 * np.pi)
        direction = np.array([math.cos(a), math.sin(a), 0.0])
        tree = cKDTree(tool_v[:, :2])
        lo, hi = 0.0, 1.0
        for _ in range(30):                       # distance along `direction` at which the footprints are `gap` apart
            mid = 0.5 * (lo + hi)
            d, _ = tree.query(v[:, :2] + mid * direction[:2])
            lo, hi = (mid, hi) if d.min() < gap else (lo, mid)
        T[:3, 3] += hi * direction
        moved = v + hi * direction
        if all(cKDTree(o[:, :2]).query(moved[:, :2])[0].min() >= 0.02 for o in others[1:]):
            return T
    raise PipelineError("scene: could not place a distractor clear of the others; use fewer distractors")


def _camera(tool_v: np.ndarray, rng: np.random.Generator, cfg: SceneConfig) -> np.ndarray:
    """(4, 4) world2camera above the table, looking at the tool's centre."""
    centre = 0.5 * (tool_v.min(0) + tool_v.max(0))
    elev = math.radians(rng.uniform(*cfg.elevation_deg))
    azim = rng.uniform(0.0, 2 * np.pi)
    dist = rng.uniform(*cfg.distance_m)
    eye = centre + dist * np.array([math.cos(elev) * math.cos(azim), math.cos(elev) * math.sin(azim), math.sin(elev)])
    target = centre + rng.normal(0.0, 0.01, 3)
    R = look_rotation(target - eye, (0.0, 0.0, 1.0))
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = -R @ eye
    return T


def _intrinsics(cfg: SceneConfig) -> np.ndarray:
    width, height = cfg.resolution_px
    f = 0.5 * width / math.tan(math.radians(cfg.fov_deg) / 2.0)
    return np.array([[f, 0.0, (width - 1) / 2.0], [0.0, f, (height - 1) / 2.0], [0.0, 0.0, 1.0]])


def _raycaster(meshes):
    scene = o3d.t.geometry.RaycastingScene()
    for v, f in meshes:
        scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)), o3d.core.Tensor(f.astype(np.uint32)))
    return scene


def _visible(scene, world2camera: np.ndarray, points: np.ndarray, tolerance_m: float = 0.002) -> float:
    eye = np.linalg.inv(world2camera)[:3, 3]
    d = points - eye
    dist = np.linalg.norm(d, axis=1)
    rays = np.concatenate([np.repeat(eye[None], len(d), 0), d / dist[:, None]], axis=1).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
    return float(np.mean(t >= dist - tolerance_m))


def _render(meshes, ids, world2camera, K, cfg: SceneConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """(depth (H, W) m, part (H, W)) of the meshes (world frame) with the sensor's errors."""
    width, height = cfg.resolution_px
    cam = [(v @ world2camera[:3, :3].T + world2camera[:3, 3], f) for v, f in meshes]
    scene = _raycaster(cam)
    u, v = np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))
    dirs = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1).reshape(-1, 3)
    rays = np.concatenate([np.zeros_like(dirs), dirs], 1).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy().astype(np.float64)            # along the unnormalised ray: t is the depth z
    ok = np.isfinite(t) & (t > 0.05)
    gid = hit["geometry_ids"].numpy().astype(np.int64)
    normal = hit["primitive_normals"].numpy().astype(np.float64)
    unit = dirs / np.linalg.norm(dirs, axis=1, keepdims=True)
    ok &= np.abs(np.sum(normal * unit, 1)) > math.cos(math.radians(cfg.grazing_limit_deg))
    part = np.full(len(t), -1, np.int64)
    part[ok] = np.asarray(ids, np.int64)[np.clip(gid[ok], 0, len(cam) - 1)]
    depth = np.where(ok, t, 0.0).reshape(height, width)
    part = part.reshape(height, width)
    depth = _flying(depth, cfg.flying_pixels, rng)
    noisy = depth + rng.normal(0.0, cfg.noise_m, depth.shape) * np.linalg.norm(dirs, axis=1).reshape(height, width) ** -1
    lost = rng.random(depth.shape) < cfg.dropout
    out = np.where((depth > 0) & ~lost, noisy, 0.0)
    return out, np.where(out > 0, part, -1)


def _flying(depth: np.ndarray, share: float, rng: np.random.Generator) -> np.ndarray:
    """Mix the depths of the two sides of a depth edge (> 2 cm step) into `share` of the edge pixels."""
    if share <= 0:
        return depth
    out = depth.copy()
    for axis in (0, 1):
        a = depth
        b = np.roll(depth, 1, axis=axis)
        edge = (a > 0) & (b > 0) & (np.abs(a - b) > 0.02) & (rng.random(depth.shape) < share / 2)
        mix = rng.uniform(0.1, 0.9, depth.shape)
        out = np.where(edge, mix * a + (1 - mix) * b, out)
    return out


DISTRACTOR_KINDS = ("hammer", "mug", "screwdriver", "knife", "spatula", "salt_shaker", "power_drill", "bottle", "bowl")


def make_demo_scene(category: str, feature_key: str, seed: int, cfg: SceneConfig, n_distractors: int = 2):
    """(SceneCapture, ground-truth FeatureFrame in the camera frame): a random variant of `category` (not its
    canonical twin) on a table, with `n_distractors` variants of other kinds beside it."""
    from twinframe.tasks.shapes import catalog as shapes
    from twinframe.tasks.simulate.capture import feature_samples, frame_from_matrix, random_variant

    rng = np.random.default_rng(seed)
    obj = random_variant(category, feature_key, rng)
    kinds = [k for k in DISTRACTOR_KINDS if k != category]
    names = [str(k) for k in rng.choice(kinds, size=n_distractors, replace=False)]
    others = [(k, shapes.make_object(k, shapes.sample_params(k, rng, scale_range=(0.85, 1.2), variation=0.2)))
              for k in names]
    gt = obj.features[feature_key]
    probes = feature_samples(gt.feature2object, gt.extent_m, gt.feature_type)
    scene = simulate_scene(obj, probes, others, cfg.model_copy(update={"seed": int(rng.integers(2 ** 31))}),
                           feature_axis=gt.feature2object[:3, 2])
    return scene, frame_from_matrix(scene.object2camera @ gt.feature2object, gt.feature_type, gt.extent_m)
