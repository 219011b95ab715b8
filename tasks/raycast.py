"""An Open3D raycasting scene of one triangle mesh: the renderer, the contact detector, the depth lift and
the user-twin feature marking all ask it for ray hits and closest points."""
from __future__ import annotations

import numpy as np

from twinframe.core.lazy import lazy_import

o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it


def raycasting_scene(vertices: np.ndarray, faces: np.ndarray):
    """A RaycastingScene of one triangle mesh ((N, 3) m, (M, 3) int)."""
    t = o3d.t.geometry.TriangleMesh()
    t.vertex.positions = o3d.core.Tensor(np.asarray(vertices, np.float32))
    t.triangle.indices = o3d.core.Tensor(np.asarray(faces, np.int32))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(t)
    return scene
