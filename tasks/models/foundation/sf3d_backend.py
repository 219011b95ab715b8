"""Reconstruct backend `sf3d`: Stable Fast 3D rebuilds the tool's mesh from the chosen twin image (as the feature paper
did), and the feature mask is carried onto the mesh by projecting its vertices back into that image.

Two ways to run SF3D: the `sf3d` package with a local checkpoint folder (config.yaml and model.safetensors of
stabilityai/stable-fast-3d; the package is installed from github.com/Stability-AI/stable-fast-3d), or an HTTP
`endpoint` that takes the image as a multipart file field `file` and answers the GLB (model/gltf-binary), as
the repository's server.py does. Either way the image sent is RGBA with the tool cut out and framed the way
SF3D's resize_foreground frames it (`foreground_ratio`), so the view SF3D reconstructs from is known: its
camera sits at `camera_distance` on the -z axis of the exported GLB frame, looking along +z with +y up, with
a vertical field of view `fov_deg` over the framed square. A vertex is feature (label 1) when it is visible
from that camera and projects inside the mask. The mesh is in SF3D's own normalised units (about one unit
across), which registration scales to the real cloud.
"""
from __future__ import annotations

import importlib.util
import io
import math
from pathlib import Path
from typing import Literal, Optional

import cv2
import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Masks, Mesh, Scores, TwinFeature, TwinSet, TwinView
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.core.fingerprint import file_fingerprint
from twinframe.tasks.models.foundation.http_client import HttpClient, RemoteSettings, check_remote, require_modules

_REPO = "github.com/Stability-AI/stable-fast-3d"


class Sf3dReconstructor:
    """Mesh from the chosen image and mask; label 1 on vertices of the feature, in SF3D's frame."""

    class Settings(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")
        kind: Literal["sf3d"] = "sf3d"
        checkpoint: Optional[Path] = None          # folder holding config.yaml and model.safetensors
        endpoint: Optional[str] = None             # e.g. http://127.0.0.1:8000/generate (answers a GLB)
        device: str = "cpu"
        texture_resolution: int = Field(512, ge=64, le=4096)
        remesh: Literal["none", "triangle", "quad"] = "none"
        vertex_count: int = -1
        foreground_ratio: float = Field(0.85, gt=0.1, le=1.0)   # SF3D's default framing of the object
        fov_deg: float = Field(40.0, gt=5, lt=120)              # SF3D's default_fovy_deg
        camera_distance: float = Field(1.6, gt=0)               # SF3D's default_distance
        white_level: int = Field(246, ge=0, le=256)             # background of twins without part ids
        min_silhouette_overlap: float = Field(0.6, ge=0, le=1)  # visible vertices that must land on the object
        min_points: int = Field(10, ge=1)
        api_key_env: Optional[str] = None          # a key for the endpoint, sent as a Bearer token
        timeout_s: float = Field(300.0, gt=0, le=3600)
        max_retries: int = Field(2, ge=0, le=10)
        backoff_s: float = Field(2.0, ge=0, le=60)
        max_backoff_s: float = Field(30.0, ge=0, le=600)

    def __init__(self, settings: Optional["Sf3dReconstructor.Settings"] = None):
        self.settings = s = settings or self.Settings()
        self.exchanges: list[dict] = []
        problem = self.problem(s)
        if problem:
            raise ConfigError(problem)
        self.client = None
        if s.endpoint:
            rs = RemoteSettings(model="stable-fast-3d", base_url=s.endpoint, api_key_env=s.api_key_env,
                                timeout_s=s.timeout_s, max_retries=s.max_retries, backoff_s=s.backoff_s,
                                max_backoff_s=s.max_backoff_s)
            self.client = HttpClient("sf3d", rs, key_required=bool(s.api_key_env), extra="sf3d",
                                     exchanges=self.exchanges)
        self._model = None

    @classmethod
    def problem(cls, s) -> str:
        if bool(s.checkpoint) == bool(s.endpoint):
            return ("backends.reconstruct (sf3d): set exactly one of checkpoint (a local folder with config.yaml "
                    "and model.safetensors) or endpoint (an HTTP URL that answers a GLB)")
        if s.endpoint:
            try:
                require_modules(["httpx"], "sf3d")
            except ConfigError as e:
                return str(e)
            return ""
        missing = [m for m in ("torch", "sf3d") if importlib.util.find_spec(m) is None]
        if missing:
            return (f"the sf3d reconstruct backend with a local checkpoint needs {' and '.join(missing)}, not "
                    f"installed; install torch (pip install 'twinframe[sf3d]' torch==2.13.0) and the sf3d package "
                    f"from {_REPO}, or set endpoint to a server that runs it")
        missing_files = [f for f in ("config.yaml", "model.safetensors") if not (Path(s.checkpoint) / f).is_file()]
        if missing_files:
            return (f"backends.reconstruct.checkpoint: {s.checkpoint} has no {' or '.join(missing_files)}; point it "
                    "at the downloaded stabilityai/stable-fast-3d folder")
        return ""

    @classmethod
    def check(cls, settings, contact: bool = True) -> tuple[bool, str]:
        problem = cls.problem(settings)
        if problem:
            return False, problem
        if settings.endpoint:
            rs = RemoteSettings(model="sf3d", base_url=settings.endpoint, api_key_env=settings.api_key_env)
            return check_remote(rs, "", extra="sf3d", key_required=bool(settings.api_key_env), contact=contact)
        return True, f"checkpoint {settings.checkpoint} found; device {settings.device}"

    @classmethod
    def fingerprint_settings(cls, settings) -> str:
        if settings.checkpoint:
            return file_fingerprint(Path(settings.checkpoint) / "model.safetensors")
        return "endpoint"

    def reconstruct(self, twins: TwinSet, masks: Masks, scores: Scores) -> TwinFeature:
        s = self.settings
        i = scores.chosen
        if not 0 <= i < len(twins.views) or i >= len(masks.masks) or masks.masks[i] is None:
            raise PipelineError(f"reconstruct (sf3d): the chosen view {i} has no mask; re-run score or segment")
        feature_type = getattr(scores, "feature_type", None)
        if feature_type is None:
            raise PipelineError("reconstruct (sf3d): the scores do not say the feature type; re-run score")
        view, mask = twins.views[i], np.asarray(masks.masks[i], bool)
        alpha = object_alpha(view, mask, twins.scene.tool_parts, s.white_level)
        rgba, frame = framed_rgba(view.rgb, alpha, s.foreground_ratio)
        vertices, faces = self._mesh(rgba)
        labels, overlap = label_vertices(vertices, faces, alpha, mask, frame, s.fov_deg, s.camera_distance)
        if overlap < s.min_silhouette_overlap:
            raise PipelineError(f"reconstruct (sf3d): only {overlap:.0%} of the mesh's visible vertices project onto "
                                f"the object in view {i} (need {s.min_silhouette_overlap:.0%}); the mesh does not "
                                "line up with the image: check fov_deg, camera_distance and foreground_ratio against "
                                "the SF3D server's settings")
        if labels.sum() < s.min_points:
            raise PipelineError(f"reconstruct (sf3d): only {int(labels.sum())} mesh vertices fall in the feature "
                                f"mask of view {i} (need {s.min_points}); the mask may be too small or hidden")
        return TwinFeature(Mesh(vertices, faces, labels), vertices[labels == 1], feature_type, i, s.kind)

    # ------------------------------------------------------------------ running SF3D
    def _mesh(self, rgba: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        import trimesh

        if self.client is not None:
            ok, png = cv2.imencode(".png", cv2.cvtColor(rgba, cv2.COLOR_RGBA2BGRA))
            key = self.client.api_key()
            glb = self.client.post_form("", {"file": ("twin.png", png.tobytes(), "image/png")}, {},
                                        {"authorization": f"Bearer {key}"} if key else {}, what="glb")
            try:
                mesh = trimesh.load(io.BytesIO(glb), file_type="glb", force="mesh")
            except Exception as e:              # trimesh raises many types on bad bytes
                raise PipelineError(f"reconstruct (sf3d): {self.settings.endpoint} answered {len(glb)} bytes that "
                                    f"are not a GLB mesh ({type(e).__name__}); check that the endpoint runs SF3D") from None
        else:
            mesh = self._run_local(rgba)
        v = np.asarray(mesh.vertices, np.float64)
        f = np.asarray(mesh.faces, np.int64)
        if len(v) == 0 or len(f) == 0:
            raise PipelineError("reconstruct (sf3d): SF3D returned an empty mesh; the framed image may hold no object")
        return v, f

    def _run_local(self, rgba: np.ndarray):
        import torch
        from PIL import Image

        s = self.settings
        if self._model is None:
            from sf3d.system import SF3D
            model = SF3D.from_pretrained(str(s.checkpoint), config_name="config.yaml", weight_name="model.safetensors")
            model.to(s.device)
            model.eval()
            self._model = model
        with torch.no_grad():
            mesh, _ = self._model.run_image(Image.fromarray(rgba, "RGBA"), bake_resolution=s.texture_resolution,
                                            remesh=s.remesh, vertex_count=s.vertex_count)
        return mesh


def object_alpha(view: TwinView, mask: np.ndarray, tool_parts: list[int], white_level: int) -> np.ndarray:
    """(H, W) bool: the tool, from the part ids when the twin has them, else the non-white regions touching the
    mask (the text-to-image prompt asks for a plain white background)."""
    if view.part_id is not None and tool_parts:
        return np.isin(view.part_id, tool_parts)
    fg = np.any(np.asarray(view.rgb) < white_level, axis=2) | mask
    n, comp = cv2.connectedComponents(fg.astype(np.uint8), connectivity=8)
    keep = np.unique(comp[mask & fg])
    keep = keep[keep > 0]
    return np.isin(comp, keep) if len(keep) else mask


def framed_rgba(rgb: np.ndarray, alpha: np.ndarray, ratio: float) -> tuple[np.ndarray, tuple[float, float, int]]:
    """The object cut out and framed as SF3D's resize_foreground does (crop to the alpha's box, pad to a square,
    then pad so the object fills `ratio` of it). Returns the (S, S, 4) uint8 RGBA image and (x0, y0, S): the
    square's top-left corner in the original image's pixels and its side."""
    ys, xs = np.nonzero(alpha)
    if len(xs) == 0:
        raise PipelineError("reconstruct (sf3d): the chosen image has no object pixels to reconstruct")
    x1, x2, y1, y2 = xs.min(), xs.max(), ys.min(), ys.max()
    w, h = x2 - x1, y2 - y1
    size = max(w, h)
    new = int(size / ratio)
    x0 = x1 - (size - w) // 2 - (new - size) // 2
    y0 = y1 - (size - h) // 2 - (new - size) // 2
    rgba = np.zeros((new, new, 4), np.uint8)
    H, W = alpha.shape
    sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x0 + new, W), min(y0 + new, H)
    rgba[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0, :3] = rgb[sy0:sy1, sx0:sx1]
    rgba[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0, 3] = np.where(alpha[sy0:sy1, sx0:sx1], 255, 0)
    return rgba, (float(x0), float(y0), new)


def project(vertices: np.ndarray, frame: tuple[float, float, int], fov_deg: float, distance: float) -> np.ndarray:
    """(N, 2) pixel coordinates in the original image of (N, 3) GLB-frame vertices seen by SF3D's input camera."""
    x0, y0, side = frame
    f = 0.5 * side / math.tan(math.radians(fov_deg) / 2)
    xc, yc, zc = -vertices[:, 0], -vertices[:, 1], vertices[:, 2] + distance    # OpenCV camera axes
    zc = np.maximum(zc, 1e-9)
    return np.stack([x0 + f * xc / zc + side / 2, y0 + f * yc / zc + side / 2], 1)


def label_vertices(vertices, faces, alpha, mask, frame, fov_deg, distance) -> tuple[np.ndarray, float]:
    """(N,) int64 labels (1 = visible and inside the mask) and the fraction of visible vertices on the object."""
    import open3d as o3d

    uv = project(vertices, frame, fov_deg, distance)
    centre = np.array([0.0, 0.0, -distance])
    d = vertices - centre
    dist = np.linalg.norm(d, axis=1)
    rays = np.concatenate([np.broadcast_to(centre, d.shape), d / np.maximum(dist, 1e-12)[:, None]], 1)
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(vertices.astype(np.float32)), o3d.core.Tensor(faces.astype(np.uint32)))
    t_hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy()
    scale = float(np.ptp(vertices, axis=0).max()) or 1.0
    visible = t_hit >= dist - 2e-3 * scale
    H, W = alpha.shape
    u, v = np.round(uv[:, 0]).astype(int), np.round(uv[:, 1]).astype(int)
    inside = (u >= 0) & (u < W) & (v >= 0) & (v < H)
    uc, vc = np.clip(u, 0, W - 1), np.clip(v, 0, H - 1)
    grown = cv2.dilate(mask.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
    on_object = inside & cv2.dilate(alpha.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)[vc, uc]
    overlap = float(on_object[visible].mean()) if visible.any() else 0.0
    labels = (visible & inside & grown[vc, uc]).astype(np.int64)
    return labels, overlap


__all__ = ["Sf3dReconstructor", "object_alpha", "framed_rgba", "project", "label_vertices"]
