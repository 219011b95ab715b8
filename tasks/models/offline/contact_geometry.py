"""Detect backend `contact-geometry`: the tool surface that meets the target, found from the twin's own geometry.

This is the offline, geometry-based stand-in for a vision-language model asked the TaskSpec's relation query
("where is the hammer surface which touches the nail?"). Where a VLM reads the image, this backend reads what the
procedural twin knows besides the image: the scene mesh with its part ids and each view's part-id map and camera.
The relevant region is the tool part whose surface comes nearest the target side of the scene (the target and
whatever flows between them: water, coffee, salt); its visible pixels give the box. A view where that part is
hidden, or shows too little of itself, gets no box and a reason.
"""
from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Detections, Mesh, TaskSpec, TwinSet, TwinView, ViewBox
from twinframe.core.errors import PipelineError
from twinframe.core.lazy import lazy_import
from twinframe.tasks.models.offline.procedural import camera_rays
from twinframe.tasks.raycast import raycasting_scene

cv2 = lazy_import("cv2")            # loaded on first use
o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it
trimesh = lazy_import("trimesh")    # loaded on first use


class ContactGeometryDetector:
    """Box of the tool part nearest the target in each view; confidence from visible area and facing."""

    class Settings(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")
        kind: Literal["contact-geometry"] = "contact-geometry"
        sample_spacing_m: float = Field(0.0015, gt=0.0)      # surface sampling of the tool's parts
        min_visible_px: int = Field(40, ge=1)                # fewer visible pixels = hidden
        min_visible_fraction: float = Field(0.2, ge=0.0, le=1.0)   # of the part's unoccluded image area
        box_pad_px: int = Field(2, ge=0)
        contact_band_m: float = Field(0.001, ge=0.0)         # parts this much farther than the nearest also touch

    def __init__(self, settings: "ContactGeometryDetector.Settings | None" = None):
        self.settings = settings or ContactGeometryDetector.Settings()

    def detect(self, twins: TwinSet, spec: TaskSpec) -> Detections:
        mesh, sc = twins.scene_mesh, twins.scene
        if mesh is None:
            raise PipelineError("detect (contact-geometry): the twins carry no scene mesh, which this detector reads; "
                                "twins from a text-to-image backend need an image-reading detect backend "
                                "(backends.detect: openai-compatible).")
        part, dist = self._contact_part(mesh, sc.tool_parts, sc.target_parts)
        name = sc.part_names.get(part, str(part))
        target = ", ".join(sorted({sc.part_names[p] for p in sc.target_parts}))
        why = f"the {sc.tool} {name} (part {part}) is the tool surface nearest the {target} ({dist * 1000:.1f} mm)"
        part_scene = raycasting_scene(*_part_mesh(mesh, [part]))
        boxes = [self._box(i, v, part, part_scene, why) for i, v in enumerate(twins.views)]
        return Detections(query=spec.detection_query, boxes=boxes, backend=self.settings.kind)

    def _contact_part(self, mesh: Mesh, tool_parts: list[int], target_parts: list[int]) -> tuple[int, float]:
        """The part nearest the target; of parts about as near (within contact_band_m: a face pressed flat on a
        board and the rim around it), the one with the most surface that near, i.e. the one that touches."""
        target = raycasting_scene(*_part_mesh(mesh, target_parts))
        dists: dict[int, tuple[np.ndarray, float]] = {}
        for p in tool_parts:
            pts = _surface_samples(mesh, p, self.settings.sample_spacing_m)
            if len(pts) == 0:
                continue
            v, f = _part_mesh(mesh, [p])
            area = float(trimesh.Trimesh(v, f, process=False).area)
            dists[p] = (target.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy(), area)
        if not dists:
            return tool_parts[0], np.inf
        nearest = min(float(d.min()) for d, _ in dists.values())
        band = nearest + self.settings.contact_band_m
        touching = {p: area * float(np.mean(d <= band)) for p, (d, area) in dists.items() if d.min() <= band}
        part = max(touching, key=lambda p: (touching[p], -p))
        return part, float(dists[part][0].min())

    def _box(self, i: int, view: TwinView, part: int, part_scene, why: str) -> ViewBox:
        s = self.settings
        if view.part_id is None:
            raise PipelineError(f"detect (contact-geometry): view {i} has no part-id map; this detector needs the "
                                "procedural twin's sidecars.")
        visible = view.part_id == part
        n_vis = int(visible.sum())
        n_full, normals, rays = _unoccluded(view, part_scene)
        frac = n_vis / max(n_full, 1)
        if n_vis < s.min_visible_px or frac < s.min_visible_fraction:
            return ViewBox(view=i, box_xyxy=None, confidence=0.0,
                           reason=f"hidden: {n_vis} px of the region visible ({100 * frac:.0f}% of its unoccluded "
                                  f"area; need {s.min_visible_px} px and {100 * s.min_visible_fraction:.0f}%); {why}")
        facing = float(np.mean(np.abs(np.einsum("kc,kc->k", normals[visible], rays[visible]))))
        conf = float(np.sqrt(min(frac, 1.0) * facing))
        x0, y0, x1, y1 = _main_bbox(visible)
        h, w = visible.shape
        box = (float(max(x0 - s.box_pad_px, 0)), float(max(y0 - s.box_pad_px, 0)),
               float(min(x1 + s.box_pad_px, w)), float(min(y1 + s.box_pad_px, h)))
        return ViewBox(view=i, box_xyxy=box, confidence=round(conf, 6),
                       reason=f"{why}; {n_vis} px visible ({100 * min(frac, 1.0):.0f}% of its unoccluded area), "
                              f"facing the camera {facing:.2f}")


def _part_mesh(mesh: Mesh, parts: list[int]) -> tuple[np.ndarray, np.ndarray]:
    keep = np.all(np.isin(np.asarray(mesh.part), parts)[np.asarray(mesh.faces)], axis=1)
    return np.asarray(mesh.vertices), np.asarray(mesh.faces)[keep]


def _surface_samples(mesh: Mesh, part: int, spacing_m: float) -> np.ndarray:
    v, f = _part_mesh(mesh, [part])
    if len(f) == 0:
        return np.zeros((0, 3))
    tm = trimesh.Trimesh(v, f, process=False)
    n = int(np.clip(tm.area / spacing_m ** 2, 200, 40000))
    pts, _ = trimesh.sample.sample_surface(tm, n, seed=0)
    return np.concatenate([pts, v[np.unique(f)]])


def _unoccluded(view: TwinView, part_scene) -> tuple[int, np.ndarray, np.ndarray]:
    """Pixels the part would cover with nothing in front, counted on a canvas 3x the image so parts cut off by
    the frame count in full; plus per-pixel (H, W, 3) normals of the part and unit ray directions."""
    cam = view.camera
    rays = camera_rays(cam)
    hit = part_scene.cast_rays(o3d.core.Tensor(rays))
    normals = hit["primitive_normals"].numpy().astype(np.float64)
    dirs = rays[..., 3:].astype(np.float64)
    dirs /= np.linalg.norm(dirs, axis=-1, keepdims=True)
    n_in = int(np.isfinite(hit["t_hit"].numpy()).sum())
    stride = 3
    big = part_scene.cast_rays(o3d.core.Tensor(_canvas_rays(cam, stride=stride)))
    n_big = int(np.isfinite(big["t_hit"].numpy()).sum()) * stride * stride
    return max(n_in, n_big), normals, dirs


def _canvas_rays(cam, factor: int = 3, stride: int = 3) -> np.ndarray:
    """(K, 6) rays over a canvas `factor` times the image on each side, one every `stride` pixels."""
    K, c2w = np.asarray(cam.K), np.asarray(cam.cam2world)
    pad_w, pad_h = (factor - 1) * cam.width // 2, (factor - 1) * cam.height // 2
    u, v = np.meshgrid(np.arange(-pad_w, cam.width + pad_w, stride, dtype=np.float64),
                       np.arange(-pad_h, cam.height + pad_h, stride, dtype=np.float64))
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1) @ c2w[:3, :3].T
    o = np.broadcast_to(c2w[:3, 3], d.shape)
    return np.concatenate([o, d], -1).reshape(-1, 6).astype(np.float32)


def _main_bbox(mask: np.ndarray) -> tuple[int, int, int, int]:
    """Half-open pixel box (x0, y0, x1, y1) of the mask's components, specks under 2% of its area left out."""
    n, _, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    total = int(mask.sum())
    keep = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= max(3, 0.02 * total)] or list(range(1, n))
    x0 = min(stats[k, cv2.CC_STAT_LEFT] for k in keep)
    y0 = min(stats[k, cv2.CC_STAT_TOP] for k in keep)
    x1 = max(stats[k, cv2.CC_STAT_LEFT] + stats[k, cv2.CC_STAT_WIDTH] for k in keep)
    y1 = max(stats[k, cv2.CC_STAT_TOP] + stats[k, cv2.CC_STAT_HEIGHT] for k in keep)
    return int(x0), int(y0), int(x1), int(y1)
