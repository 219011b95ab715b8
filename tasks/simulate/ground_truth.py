"""Ground-truth measures for benchmarks and tests: mask IoU, lifted-point precision against the twin's
part ids, and a frame built from an origin and two axes."""
from __future__ import annotations

import numpy as np

from twinframe.core.artifacts import TwinFeature, TwinSet
from twinframe.core.lazy import lazy_import

o3d = lazy_import("open3d")


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two (H, W) bool masks (0 when both are empty)."""
    return float((a & b).sum() / max((a | b).sum(), 1))


def lifted_point_precision(twins: TwinSet, feature: TwinFeature) -> float:
    """Fraction of the feature points (twin frame) whose nearest tool triangle lies on the feature part."""
    from twinframe.tasks.models.offline.depth_lift import tool_mesh
    from twinframe.tasks.models.offline.procedural import raycasting_scene

    tool2scene = np.asarray(twins.scene.tool2scene)
    pts = feature.feature_points @ tool2scene[:3, :3].T + tool2scene[:3, 3]
    v, f = tool_mesh(twins)
    mesh = twins.scene_mesh
    on_tool = np.isin(mesh.part, twins.scene.tool_parts)
    face_part = mesh.part[mesh.faces[np.all(on_tool[mesh.faces], axis=1)][:, 0]]
    hit = raycasting_scene(v, f).compute_closest_points(o3d.core.Tensor(pts.astype(np.float32)))
    return float(np.mean(face_part[hit["primitive_ids"].numpy().astype(np.int64)] == twins.scene.feature_part))


def frame_matrix(origin, z, x) -> np.ndarray:
    """(4, 4) right-handed frame at `origin` with z along `z` and x along `x` made orthogonal to it."""
    z = np.asarray(z, float) / np.linalg.norm(z)
    x = np.asarray(x, float) - z * (np.asarray(x, float) @ z)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, origin
    return T
