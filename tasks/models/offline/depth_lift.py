"""Reconstruct backend `depth-lift`: the chosen mask lifted through its depth map and camera onto the twin mesh.

Where SF3D would rebuild a mesh from the single image, the procedural twin already has its mesh and each image's
depth, so the mask's pixels are lifted to 3D exactly, kept where they lie on the tool's surface, and transferred
to the tool mesh's vertices as a label. Everything is returned in the twin's frame: the tool's own frame
(scene2tool = inv(tool2scene)), where registration expects it.
"""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Masks, Mesh, Scores, TwinFeature, TwinSet, TwinView
from twinframe.core.errors import PipelineError
from twinframe.core.lazy import lazy_import
from twinframe.tasks.raycast import raycasting_scene

cv2 = lazy_import("cv2")            # loaded on first use
o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it
trimesh = lazy_import("trimesh")    # loaded on first use
spatial = lazy_import("scipy.spatial")     # loaded on first use


class DepthLift:
    """Lift the chosen mask to 3D and label the tool mesh's vertices near the lifted points (1 feature, 0 other)."""

    class Settings(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")
        kind: Literal["depth-lift"] = "depth-lift"
        erode_px: int = Field(1, ge=0)                      # mask border pixels dropped (mixed depth, unsure)
        max_surface_distance_m: float = Field(0.002, gt=0)  # lifted points farther from the tool are dropped
        label_radius_m: float = Field(0.003, gt=0)          # tool vertices this near a lifted point are feature
        max_edge_m: float = Field(0.004, gt=0)              # the tool mesh is subdivided to this edge length
        min_points: int = Field(20, ge=1)
        cross_check: bool = True                            # drop points the other views' masks contradict
        cross_check_tol_m: float = Field(0.003, gt=0)       # depth agreement that makes a point visible there

    def __init__(self, settings: "DepthLift.Settings | None" = None):
        self.settings = settings or DepthLift.Settings()

    def reconstruct(self, twins: TwinSet, masks: Masks, scores: Scores) -> TwinFeature:
        s = self.settings
        i = scores.chosen
        if not 0 <= i < len(twins.views) or i >= len(masks.masks) or masks.masks[i] is None:
            raise PipelineError(f"reconstruct (depth-lift): the chosen view {i} has no mask "
                                f"({masks.reasons[i] if 0 <= i < len(masks.reasons) else 'no such view'}); "
                                "re-run score or segment.")
        view = twins.views[i]
        if view.depth is None or twins.scene_mesh is None:
            raise PipelineError("reconstruct (depth-lift): the twins carry no depth map or scene mesh, which this "
                                "backend lifts through; twins from a text-to-image model need "
                                "backends.reconstruct: sf3d.")
        if scores.feature_type is None:
            raise PipelineError("reconstruct (depth-lift): the scores do not say the feature type; re-run score.")
        mask = masks.masks[i]
        if s.erode_px > 0:
            k = cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (2 * s.erode_px + 1, 2 * s.erode_px + 1))
            eroded = cv2.erode(mask.astype(np.uint8), k).astype(bool)
            mask = eroded if eroded.sum() >= s.min_points else mask
        pts = lift_pixels(view, mask)
        if s.cross_check:
            support, against = cross_view_votes(pts, twins.views, masks.masks, skip=i, tol_m=s.cross_check_tol_m)
            keep = against <= support
            pts = pts[keep] if keep.sum() >= s.min_points else pts
        tv, tf = tool_mesh(twins)
        d = raycasting_scene(tv, tf).compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()
        pts = pts[d <= s.max_surface_distance_m]
        if len(pts) < s.min_points:
            raise PipelineError(f"reconstruct (depth-lift): only {len(pts)} of the mask's points in view {i} lie on "
                                f"the tool (need {s.min_points}); the mask misses the tool; inspect the masks.")
        scene2tool = np.linalg.inv(np.asarray(twins.scene.tool2scene if twins.scene.tool2scene is not None
                                              else np.eye(4), np.float64))
        v, f = trimesh.remesh.subdivide_to_size(tv, tf, max_edge=s.max_edge_m, max_iter=12)
        v_tool = v @ scene2tool[:3, :3].T + scene2tool[:3, 3]
        pts_tool = pts @ scene2tool[:3, :3].T + scene2tool[:3, 3]
        near, _ = spatial.cKDTree(pts_tool).query(v_tool, k=1, distance_upper_bound=s.label_radius_m)
        labels = np.isfinite(near).astype(np.int64)
        return TwinFeature(Mesh(v_tool, np.asarray(f, np.int64), labels), pts_tool, scores.feature_type, i, s.kind)


def lift_pixels(view: TwinView, mask: np.ndarray, frame: str = "world") -> np.ndarray:
    """(K, 3) float64 points of the mask's pixels with depth, in the scene ("world") or camera frame."""
    v, u = np.nonzero(np.asarray(mask, bool) & (view.depth > 0))
    z = view.depth[v, u].astype(np.float64)
    K = np.asarray(view.camera.K, np.float64)
    pc = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], 1)
    if frame == "camera":
        return pc
    c2w = np.asarray(view.camera.cam2world, np.float64)
    return pc @ c2w[:3, :3].T + c2w[:3, 3]


def cross_view_votes(points: np.ndarray, views, masks, skip: int, tol_m: float) -> tuple[np.ndarray, np.ndarray]:
    """For (K, 3) scene points, how many other views see each point and hold it in their mask (support) or see
    it and leave it out (against). A view sees a point when its depth there matches within tol_m; masks are
    grown by one pixel so outlines do not count against. Returns two (K,) int arrays."""
    support = np.zeros(len(points), np.int64)
    against = np.zeros(len(points), np.int64)
    grow = np.ones((3, 3), np.uint8)
    for j, (view, mask) in enumerate(zip(views, masks)):
        if j == skip or mask is None or view.depth is None:
            continue
        K, c2w = np.asarray(view.camera.K, np.float64), np.asarray(view.camera.cam2world, np.float64)
        pc = (points - c2w[:3, 3]) @ c2w[:3, :3]
        z = pc[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = np.round(K[0, 0] * pc[:, 0] / z + K[0, 2])
            v = np.round(K[1, 1] * pc[:, 1] / z + K[1, 2])
        h, w = view.depth.shape
        inside = (z > 0) & (u >= 0) & (u < w) & (v >= 0) & (v < h)
        ui, vi = u[inside].astype(np.int64), v[inside].astype(np.int64)
        seen = np.zeros(len(points), bool)
        seen[inside] = np.abs(view.depth[vi, ui] - z[inside]) < tol_m
        held = np.zeros(len(points), bool)
        held[inside] = cv2.dilate(np.asarray(mask, np.uint8), grow)[vi, ui] > 0
        support += seen & held
        against += seen & ~held
    return support, against


def tool_mesh(twins: TwinSet) -> tuple[np.ndarray, np.ndarray]:
    """The tool alone from the scene mesh: (N, 3) vertices in the scene frame and (M, 3) faces re-indexed."""
    mesh = twins.scene_mesh
    on_tool = np.isin(np.asarray(mesh.part), twins.scene.tool_parts)
    faces = np.asarray(mesh.faces)[np.all(on_tool[np.asarray(mesh.faces)], axis=1)]
    used = np.unique(faces)
    remap = np.full(len(mesh.vertices), -1, np.int64)
    remap[used] = np.arange(len(used))
    return np.asarray(mesh.vertices, np.float64)[used], remap[faces]
