"""Ground-truth measures for benchmarks and tests: mask IoU, lifted-point precision against the twin's
part ids, and frame_matrix (core.geometry's frame built from an origin and two axes)."""
from __future__ import annotations

import numpy as np

from twinframe.core.artifacts import TwinFeature, TwinSet
from twinframe.core.geometry import frame_from_axes as frame_matrix  # noqa: F401  (the name benchmarks and tests use)
from twinframe.core.lazy import lazy_import

o3d = lazy_import("open3d")


def mask_iou(a: np.ndarray, b: np.ndarray) -> float:
    """IoU of two (H, W) bool masks (0 when both are empty)."""
    return float((a & b).sum() / max((a | b).sum(), 1))


def lifted_point_precision(twins: TwinSet, feature: TwinFeature) -> float:
    """Fraction of the feature points (twin frame) whose nearest tool triangle lies on the feature part."""
    from twinframe.tasks.models.offline.depth_lift import tool_mesh
    from twinframe.tasks.raycast import raycasting_scene

    tool2scene = np.asarray(twins.scene.tool2scene)
    pts = feature.feature_points @ tool2scene[:3, :3].T + tool2scene[:3, 3]
    v, f = tool_mesh(twins)
    mesh = twins.scene_mesh
    on_tool = np.isin(mesh.part, twins.scene.tool_parts)
    face_part = mesh.part[mesh.faces[np.all(on_tool[mesh.faces], axis=1)][:, 0]]
    hit = raycasting_scene(v, f).compute_closest_points(o3d.core.Tensor(pts.astype(np.float32)))
    return float(np.mean(face_part[hit["primitive_ids"].numpy().astype(np.int64)] == twins.scene.feature_part))
