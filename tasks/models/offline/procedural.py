"""The offline twin backend: parametric category meshes posed in the task relation, ray-cast from four views.

Rendering uses Open3D's RaycastingScene: shaded RGB (Lambert key and fill lights + ambient, smooth normals below
a crease angle, antialiased outlines) on a plain white background, and beside each image its depth (z along the
optical axis, m), part-id map (of each pixel centre), intrinsics and extrinsics (OpenCV: +z forward, +y down).
Deterministic for a seed.
"""
from __future__ import annotations

import difflib
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Camera, Mesh, TaskSpec, TwinScene, TwinSet, TwinView
from twinframe.core.errors import ConfigError
from twinframe.core.geometry import look_rotation
from twinframe.core.lazy import lazy_import
from twinframe.tasks.mesh_io import UserTwinMesh
from twinframe.tasks.models.offline.procedural_scenes import RELATIONS, Relation, contact_relation, fitted_target_scale
from twinframe.tasks.models.offline.user_twin import RegionSettings, user_tool
from twinframe.tasks.raycast import raycasting_scene
from twinframe.tasks.shapes.catalog import PartedMesh, make_object, sample_params

o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it
trimesh = lazy_import("trimesh")    # loaded on first use

# Albedo (linear 0..1 RGB) per part name: metal heads, wooden handles, glazed mugs, as a photo would show them.
PART_COLOURS: dict[str, tuple[float, float, float]] = {
    "handle": (0.70, 0.50, 0.30), "head": (0.26, 0.27, 0.30), "face": (0.84, 0.83, 0.78), "claw": (0.26, 0.27, 0.30),
    "base": (0.80, 0.68, 0.52), "body": (0.20, 0.36, 0.62), "rim": (0.74, 0.16, 0.14),
    "shaft": (0.70, 0.72, 0.75), "tip": (0.14, 0.14, 0.16),
    "edge": (0.88, 0.89, 0.90), "blade": (0.56, 0.58, 0.62),
    "neck": (0.60, 0.62, 0.65), "cap": (0.72, 0.73, 0.76),
    "chuck": (0.55, 0.56, 0.58), "grip": (0.13, 0.13, 0.13), "battery": (0.17, 0.17, 0.18),
    "nail_shank": (0.38, 0.40, 0.46), "nail_head": (0.38, 0.40, 0.46),
    "tabletop": (0.45, 0.30, 0.18), "legs": (0.35, 0.23, 0.14),
    "bottle_body": (0.25, 0.55, 0.30), "bottle_neck": (0.25, 0.55, 0.30),
    "bowl": (0.55, 0.70, 0.75), "screw_shank": (0.78, 0.66, 0.34), "screw_head": (0.78, 0.66, 0.34),
    "crust": (0.72, 0.48, 0.22), "pancake": (0.86, 0.66, 0.36), "plate": (0.35, 0.45, 0.56),
    "board": (0.80, 0.62, 0.40), "water": (0.62, 0.80, 0.95), "coffee": (0.36, 0.22, 0.12),
    "salt": (0.95, 0.95, 0.93),
    "bowl_foot": (0.45, 0.30, 0.55), "bowl_wall": (0.55, 0.70, 0.75), "bowl_rim": (0.50, 0.25, 0.60),
    "cup_base": (0.80, 0.62, 0.36), "cup_wall": (0.25, 0.45, 0.65), "cup_rim": (0.74, 0.16, 0.14),
    "glass_base": (0.80, 0.62, 0.36), "glass_wall": (0.45, 0.68, 0.70), "glass_rim": (0.74, 0.16, 0.14),
    "pitcher_body": (0.30, 0.45, 0.68), "spout": (0.88, 0.60, 0.20), "pitcher_handle": (0.30, 0.45, 0.68),
    "scoop": (0.74, 0.76, 0.79), "spoon_handle": (0.45, 0.33, 0.22), "ladle_handle": (0.18, 0.18, 0.19),
    "pan_floor": (0.22, 0.22, 0.24), "pan_wall": (0.62, 0.30, 0.18), "pan_handle": (0.10, 0.10, 0.10),
    "egg_white": (0.96, 0.94, 0.86), "egg_yolk": (0.98, 0.72, 0.10),
    "plate_foot": (0.70, 0.72, 0.74), "plate_well": (0.30, 0.55, 0.40), "plate_rim": (0.35, 0.45, 0.56),
    "jaw": (0.55, 0.57, 0.60), "pivot": (0.40, 0.41, 0.44), "nut": (0.85, 0.52, 0.10), "bolt": (0.22, 0.22, 0.25),
    "wire": (0.80, 0.45, 0.20),
    "user_body": (0.62, 0.55, 0.48), "user_feature": (0.86, 0.62, 0.22),   # a user's twin mesh: body, feature
}
# Per tool, colours that differ from the shared table above (a red screwdriver handle, a yellow drill).
TOOL_COLOURS: dict[str, dict[str, tuple[float, float, float]]] = {
    "mug": {"handle": (0.20, 0.36, 0.62)},
    "screwdriver": {"handle": (0.85, 0.20, 0.15)},
    "knife": {"handle": (0.12, 0.12, 0.13)},
    "spatula": {"handle": (0.15, 0.15, 0.15), "neck": (0.15, 0.15, 0.15), "blade": (0.70, 0.72, 0.75)},
    "salt_shaker": {"body": (0.55, 0.75, 0.85)},
    "power_drill": {"body": (0.95, 0.75, 0.10)},
    "wrench": {"handle": (0.30, 0.32, 0.36), "head": (0.80, 0.82, 0.85)},
    "pliers": {"grip": (0.80, 0.15, 0.12)},
    "scissors": {"edge": (0.78, 0.79, 0.81), "blade": (0.60, 0.62, 0.66), "upper_blade": (0.60, 0.62, 0.66),
                 "handle": (0.12, 0.32, 0.70)},
}
_VIEW_OFFSETS = np.array([-0.5, -1 / 6, 1 / 6, 0.5])     # times azimuth_spread_deg


class ProceduralTwin:
    """Twin backend `procedural`: the task's tool and target built from twinframe.tasks.shapes.catalog, rendered from four views.

    With a user's twin mesh (`twin.mesh`), that mesh stands in for the tool's family, posed by its marked feature."""

    renders_user_mesh = True

    class Settings(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")
        kind: Literal["procedural"] = "procedural"
        crease_angle_deg: float = Field(35.0, ge=0.0, le=90.0)   # smooth shading below this angle
        antialias: int = Field(2, ge=1, le=4)     # colour from antialias x antialias rays per pixel (1 = off)

    def __init__(self, settings: "ProceduralTwin.Settings | None" = None):
        self.settings = settings or ProceduralTwin.Settings()

    def make_twins(self, spec: TaskSpec, cfg, user: UserTwinMesh | None = None) -> TwinSet:
        """Build, pose and render the twin scene of `spec` (cfg: twinframe.tasks.twin.TwinConfig); the tool is
        `user`'s mesh as it is (no variation) when given, else a variant of its family for cfg.seed."""
        rel = _relation(spec, user is not None)
        rng = np.random.default_rng(cfg.seed)
        if user is None:
            tool = make_object(spec.tool, sample_params(spec.tool, rng, cfg.scale_range, cfg.variation))
        else:
            region = RegionSettings(cfg.max_point_offset_m, cfg.feature_radius_m, cfg.flat_angle_deg)
            tool = user_tool(user, spec.tool, spec.feature_key, spec.feature_type, spec.feature, region)
        params = sample_params(spec.target, rng, (1.0, 1.0), cfg.variation * cfg.target_variation_frac)
        target = make_object(spec.target, params)
        if rel.fit_target:
            target = make_object(spec.target, {**params, "scale": params["scale"] * fitted_target_scale(
                tool, target, spec.feature_key)})
        target2scene, feature2scene = rel.place(tool, target, cfg.contact_gap_m)
        feature = tool.features[spec.feature_key]
        tool2scene = feature2scene @ np.linalg.inv(feature.feature2object)
        tool_s, target_s = tool.transformed(tool2scene), target.transformed(target2scene)
        medium = rel.medium(tool_s, target_s, feature2scene) if rel.medium else []
        mesh, names = _combine(tool_s, target_s, medium)
        n_tool = len(tool.part_names)
        cameras = _cameras(rel, tool, tool_s, feature2scene, cfg, rng)
        renderer = _Renderer(mesh, _albedo(spec.tool, names), cfg, self.settings.crease_angle_deg,
                             self.settings.antialias)
        views = tuple(renderer.render(cam) for cam in cameras)
        scene = TwinScene(tool=spec.tool, target=spec.target, part_names=names, tool_parts=list(range(n_tool)),
                          target_parts=list(range(n_tool, len(names))), feature_part=int(feature.part),
                          tool2scene=tool2scene.tolist(), seed=cfg.seed,
                          backend="procedural" if user is None else f"procedural, twin.mesh {user.source}")
        return TwinSet(views, scene, mesh)


def render_views(twins: TwinSet, cameras: list[Camera], cfg,
                 settings: "ProceduralTwin.Settings | None" = None) -> tuple[TwinView, ...]:
    """The twins' scene seen from other cameras, with the same colours, light and shading (cfg: TwinConfig)."""
    settings = settings or ProceduralTwin.Settings()
    names = {int(k): v for k, v in twins.scene.part_names.items()}
    renderer = _Renderer(twins.scene_mesh, _albedo(twins.scene.tool, names), cfg, settings.crease_angle_deg,
                         settings.antialias)
    return tuple(renderer.render(cam) for cam in cameras)


def look_at(position, target) -> np.ndarray:
    """(4, 4) cam2world of a camera at `position` looking at `target`, OpenCV axes, scene +Z up in the image."""
    return _look_at(np.asarray(position, np.float64), np.asarray(target, np.float64))


def camera_rays(camera: Camera, offset_px: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """(H, W, 6) float32 rays (origin, direction) through every pixel centre (+ offset_px); a direction has
    camera z = 1, so the hit distance along it is the z-depth."""
    K, c2w = np.asarray(camera.K, np.float64), np.asarray(camera.cam2world, np.float64)
    u, v = np.meshgrid(np.arange(camera.width, dtype=np.float64) + offset_px[0],
                       np.arange(camera.height, dtype=np.float64) + offset_px[1])
    d_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    d = d_cam @ c2w[:3, :3].T
    o = np.broadcast_to(c2w[:3, 3], d.shape)
    return np.concatenate([o, d], -1).astype(np.float32)


def _pixel_rays(camera: Camera, u: np.ndarray, v: np.ndarray) -> np.ndarray:
    """(K, 6) float32 rays through pixel positions (u, v) (float pixels, 0 = first pixel's centre)."""
    K, c2w = np.asarray(camera.K, np.float64), np.asarray(camera.cam2world, np.float64)
    d = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones(len(u))], -1) @ c2w[:3, :3].T
    return np.concatenate([np.broadcast_to(c2w[:3, 3], d.shape), d], -1).astype(np.float32)


class _Renderer:
    def __init__(self, mesh: Mesh, albedo: np.ndarray, cfg, crease_angle_deg: float, aa: int):
        self.faces = np.asarray(mesh.faces, np.int64)
        self.face_part = np.asarray(mesh.part, np.int64)[self.faces[:, 0]]
        tm = trimesh.Trimesh(mesh.vertices, self.faces, process=False)
        self.vertex_normals = np.asarray(tm.vertex_normals, np.float64)
        self.scene = raycasting_scene(mesh.vertices, self.faces)
        self.albedo = albedo
        self.cfg = cfg
        self.cos_crease = np.cos(np.radians(crease_angle_deg))
        self.aa = aa

    def render(self, cam: Camera) -> TwinView:
        """Depth and part ids from each pixel centre's ray; colour at the borders between parts (and the
        background) averaged over antialias x antialias rays per pixel, as a camera's pixel would."""
        rays = camera_rays(cam)
        t, prim, colour = self._shade(cam, rays.reshape(-1, 6))
        shape = rays.shape[:2]
        t, prim, colour = t.reshape(shape), prim.reshape(shape), colour.reshape(shape + (3,))
        ok = np.isfinite(t)
        part_id = np.full(shape, -1, np.int16)
        part_id[ok] = self.face_part[prim[ok]].astype(np.int16)
        if self.aa > 1:
            border = _borders(part_id)
            vv, uu = np.nonzero(border)
            offsets = (np.arange(self.aa) + 0.5) / self.aa - 0.5
            sub = np.concatenate([_pixel_rays(cam, uu + dx, vv + dy) for dy in offsets for dx in offsets])
            c = self._shade(cam, sub)[2].reshape(self.aa * self.aa, len(uu), 3)
            colour[border] = c.mean(axis=0)
        rgb = np.clip(np.round(colour * 255.0), 0, 255).astype(np.uint8)
        depth = np.where(ok, t, 0).astype(np.float32)
        return TwinView(rgb, cam, depth, part_id)

    def _shade(self, cam: Camera, rays: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For (K, 6) rays: (K,) hit distance (inf = miss), (K,) triangle ids, (K, 3) colour 0..1 (white = miss)."""
        hit = self.scene.cast_rays(o3d.core.Tensor(rays))
        t = hit["t_hit"].numpy()
        ok = np.isfinite(t)
        prim_all = hit["primitive_ids"].numpy().astype(np.int64)
        prim = prim_all[ok]
        n_face = hit["primitive_normals"].numpy()[ok].astype(np.float64)
        uv = hit["primitive_uvs"].numpy()[ok].astype(np.float64)
        corner = self.vertex_normals[self.faces[prim]]                # (K, 3, 3); corners past the crease
        sharp = np.einsum("kjc,kc->kj", corner, n_face) < self.cos_crease   # take the face normal
        corner = np.where(sharp[..., None], n_face[:, None, :], corner)
        w = np.stack([1 - uv[:, 0] - uv[:, 1], uv[:, 0], uv[:, 1]], 1)
        n = np.einsum("kj,kjc->kc", w, corner)
        n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        d = rays[ok, 3:].astype(np.float64)
        n *= -np.sign(np.einsum("kc,kc->k", n, d))[:, None]          # normals towards the camera
        key = np.asarray(self.cfg.light_direction_camera, np.float64)
        fill = key * [-1.0, -1.0, 1.0]                                  # mirrored across the optical axis
        R = np.asarray(cam.cam2world)[:3, :3]
        lit = np.zeros(len(n))
        for direction, weight in ((key, 1.0), (fill, self.cfg.fill_light)):
            d_world = R @ (direction / np.linalg.norm(direction))
            lit += weight * np.clip(n @ d_world, 0.0, 1.0)
        shade = self.cfg.ambient + (1 - self.cfg.ambient) * np.minimum(lit, 1.0)
        colour = np.ones(t.shape + (3,))
        colour[ok] = self.albedo[self.face_part[prim]] * shade[:, None]
        return t, prim_all, colour


def _borders(part_id: np.ndarray) -> np.ndarray:
    """(H, W) bool: pixels whose part id differs from a 4-neighbour's."""
    b = np.zeros(part_id.shape, bool)
    dx = part_id[:, 1:] != part_id[:, :-1]
    dy = part_id[1:, :] != part_id[:-1, :]
    b[:, 1:] |= dx
    b[:, :-1] |= dx
    b[1:, :] |= dy
    b[:-1, :] |= dy
    return b


def _relation(spec: TaskSpec, user_mesh: bool = False) -> Relation:
    key = (spec.tool, spec.target, spec.feature_key)
    if key in RELATIONS:
        return RELATIONS[key]
    if user_mesh:                  # a user's twin of a tool no relation is written for: feature on the target
        return contact_relation(*key)
    known = [" / ".join(k) for k in RELATIONS]
    close = difflib.get_close_matches(" / ".join(key), known, n=1)
    hint = f" Did you mean {close[0]!r}?" if close else ""
    raise ConfigError(f"twin (procedural): no scene for tool / target / feature {' / '.join(key)!r}.{hint} "
                      f"The procedural twin knows: {', '.join(known)}. "
                      "Use a text-to-image twin backend for other tasks, or give a twin mesh of the tool "
                      "(twin.mesh with twin.feature_points): it is posed with its feature on the target.")


def _combine(tool: PartedMesh, target: PartedMesh, medium: list) -> tuple[Mesh, dict[int, str]]:
    """One scene mesh: tool parts first (their own ids), then the target's parts, then the medium's."""
    names = {int(k): v for k, v in tool.part_names.items()}
    pieces = [(tool.vertices, tool.faces, tool.part)]
    n = len(names)
    for k, v in target.part_names.items():
        names[n + int(k)] = v if v not in names.values() else f"{target.category}_{v}"
    pieces.append((target.vertices, target.faces, target.part + n))
    for name, m in medium:
        if name not in names.values():
            names[len(names)] = name
        pid = next(k for k, v in names.items() if v == name)
        pieces.append((np.asarray(m.vertices, np.float64), np.asarray(m.faces, np.int64),
                       np.full(len(m.vertices), pid, np.int64)))
    verts, faces, part, offset = [], [], [], 0
    for v, f, p in pieces:
        verts.append(v)
        faces.append(f + offset)
        part.append(p)
        offset += len(v)
    return Mesh(np.concatenate(verts), np.concatenate(faces), np.concatenate(part)), names


def _albedo(tool: str, names: dict[int, str]) -> np.ndarray:
    own = TOOL_COLOURS.get(tool, {})
    out = np.zeros((max(names) + 1, 3))
    for pid, name in names.items():
        out[pid] = own.get(name, PART_COLOURS.get(name, (0.6, 0.6, 0.6)))
    return out


def _cameras(rel: Relation, tool: PartedMesh, tool_s: PartedMesh, feature2scene: np.ndarray, cfg,
             rng: np.random.Generator) -> list[Camera]:
    size = float(np.linalg.norm(np.ptp(tool.vertices, axis=0)))
    centre = 0.5 * (tool_s.vertices.min(0) + tool_s.vertices.max(0))
    look = (1 - rel.look_bias) * feature2scene[:3, 3] + rel.look_bias * centre
    half = np.radians(cfg.fov_deg) / 2
    dist = rel.view_fraction * size / np.sin(half)
    f = (cfg.image_size_px / 2) / np.tan(half)
    c = (cfg.image_size_px - 1) / 2
    K = np.array([[f, 0, c], [0, f, c], [0, 0, 1.0]])
    jit = rng.uniform(-1, 1, size=(4, 3))
    cams = []
    for i in range(4):
        az = np.radians(rel.azimuth_deg + _VIEW_OFFSETS[i] * cfg.azimuth_spread_deg
                        + jit[i, 0] * cfg.azimuth_jitter_deg)
        el = np.radians(np.clip(rel.elevation_deg + jit[i, 1] * cfg.elevation_jitter_deg, -75, 75))
        d = dist * (1 + jit[i, 2] * cfg.camera_distance_jitter)
        pos = look + d * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
        cams.append(Camera(K.copy(), _look_at(pos, look), cfg.image_size_px, cfg.image_size_px))
    return cams


def _look_at(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """(4, 4) cam2world, OpenCV axes: z towards the target, x right, y down, world +Z up in the image."""
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = look_rotation(target - pos, (0.0, 0.0, 1.0)).T, pos   # its rows: cam2world's columns
    return T
