"""A user's twin mesh as a parted tool: the faces near the marked (or, with none marked, found) feature points become
the feature part, with its frame by the feature-type conventions of docs/design.md, so the procedural twin can pose
and render it like a built-in family.

The feature frame, in the mesh's own coordinates:
- plane: the flat region the points lie on (grown over neighbouring faces that keep its normal); origin at the
  region's centroid, z the outward normal (the side a ray leaves the mesh from), x away from the body's centroid.
  A region that is a ring with nothing at its centre (a rim) is an opening: origin at the fitted circle's centre,
  in the air, z along its axis out of the opening.
- edge: x along the region's line, pointing away from the body's centroid; origin halfway along; z from the
  material behind the edge towards the edge.
- vertex: z along the tool's nearby axis towards the marked tip; origin the front-most point of the region.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twinframe.core.errors import ConfigError
from twinframe.core.geometry import orthogonal_unit
from twinframe.core.lazy import lazy_import
from twinframe.tasks.mesh_io import UserTwinMesh
from twinframe.tasks.models.offline.feature_finder import ROLES, find_feature
from twinframe.tasks.raycast import raycasting_scene
from twinframe.tasks.shapes.catalog import FeatureGT, PartedMesh

o3d = lazy_import("open3d")          # loaded on first use
trimesh = lazy_import("trimesh")    # loaded on first use
spatial = lazy_import("scipy.spatial")

BODY, FEATURE = "user_body", "user_feature"      # part names; their colours are in procedural.PART_COLOURS
MIN_SIZE_M, MAX_SIZE_M = 0.01, 3.0               # a hand tool's diagonal lies between these
FOOT_FRAC = 0.05                                 # a support face's part: its foot up to this much of the size


@dataclass(frozen=True)
class RegionSettings:
    """How the marked points become the feature region (from twinframe.tasks.twin.TwinConfig)."""

    max_point_offset_m: float      # a marked point farther than this from the surface is refused
    feature_radius_m: float        # faces this near a marked point join the region
    flat_angle_deg: float          # plane: neighbouring faces within this angle of its normal join it


def user_tool(user: UserTwinMesh, category: str, feature_key: str, feature_type: str, feature_name: str,
              settings: RegionSettings) -> PartedMesh:
    """The user's mesh as a PartedMesh of two parts (body 0, feature 1) with the feature's FeatureGT.

    With no points marked, feature_finder proposes them from the mesh's geometry by the feature's rule.
    Raises ConfigError naming the twin.* field and what to do: a mesh of implausible size (wrong units), no
    points marked and a feature the geometry cannot decide, points off the surface, a region that is empty or the
    whole mesh."""
    v = np.asarray(user.mesh.vertices, np.float64)
    f = np.asarray(user.mesh.faces, np.int64)
    # a support face's foot round it, and a rim's band, must be faces of their own (see _with_foot, _region): a
    # coarse mesh's wall is a few faces from its rim to its foot, and any face touching the band would join it
    if ROLES.get(feature_key) in ("support", "mouth"):
        v, f = trimesh.remesh.subdivide_to_size(v, f, FOOT_FRAC * float(np.linalg.norm(np.ptp(v, axis=0))) / 2,
                                                max_iter=6)
    tm = trimesh.Trimesh(v, f, process=False)
    keep = tm.area_faces > 0
    if not keep.all():                                  # zero-area triangles have no normal: drop them
        tm = trimesh.Trimesh(v, f[keep], process=False)
    tm.fix_normals()          # one winding per connected piece, outward where it is closed: normals can be read
    f = np.asarray(tm.faces, np.int64)
    size = float(np.linalg.norm(np.ptp(v, axis=0)))
    _check_size(size, user)
    pts = np.asarray(user.feature_points, np.float64).reshape(-1, 3)
    found = None
    if len(pts) == 0:         # none marked: found from the mesh's geometry by the feature's rule, or refused
        found = find_feature(tm, feature_key, feature_type, feature_name, user.source, _scale(user))
        pts = found.points
    found_ring = found.ring if found is not None else None
    scene = raycasting_scene(v, f)
    snapped, tri = _closest(scene, pts)
    offset = np.linalg.norm(snapped - pts, axis=1)
    worst = int(np.argmax(offset))
    if offset[worst] > settings.max_point_offset_m:
        raise ConfigError(
            f"twin.feature_points: point {worst} {np.round(pts[worst] / _scale(user), 6).tolist()} lies "
            f"{offset[worst] * 1000:.1f} mm from the surface of {user.source!r} (at most "
            f"stages.twin.max_point_offset_m = {settings.max_point_offset_m * 1000:.1f} mm); mark points on the "
            f"{feature_name}, in the mesh file's coordinates and units (twin.mesh_units: {user.units})")
    ring = found_ring if found_ring is not None else _marked_ring(scene, snapped) if feature_type == "plane" else None
    region = _region(tm, snapped, tri, feature_type, settings, ring)
    if not region.any():
        raise ConfigError(f"twin.feature_points: the {len(pts)} points mark no face of {user.source!r}; "
                          "mark points on the feature's surface")
    if region.all():
        raise ConfigError(f"twin.feature_points: the region they mark covers all {len(f)} faces of "
                          f"{user.source!r}, so nothing is left to tell the {feature_name} from the rest; mark "
                          f"only the {feature_name}, or lower stages.twin.feature_radius_m")
    feature2object, extent = _feature_frame(tm, scene, region, snapped, feature_type, size, ring)
    if found is not None and found.support is not None:     # the footprint on the support plane, by convention
        origin, z = found.support
        areas = tm.area_faces
        body_centre = (tm.triangles_center * areas[:, None]).sum(0) / areas.sum()
        feature2object = _frame(origin, z, _away(origin, body_centre, z, tm.triangles_center[region]))
    if ROLES.get(feature_key) == "support":
        region = _with_foot(tm, region, feature2object, size)
    return _parted(category, v, f, region, FeatureGT(feature_key, feature_type, 1, feature2object, extent))


def _with_foot(tm, region: np.ndarray, feature2object: np.ndarray, size: float) -> np.ndarray:
    """The face it stands on and the foot round it (the surface within FOOT_FRAC of the object's size above that
    face, inside its footprint), as the families' base parts are: when it stands on the target, the face itself is
    hidden from every camera and only the foot's side shows which part meets the target. The frame stays the
    face's."""
    d = tm.triangles_center - feature2object[:3, 3]
    up = d @ -feature2object[:3, 2]
    radial = np.linalg.norm(d - np.outer(d @ feature2object[:3, 2], feature2object[:3, 2]), axis=1)
    reach = float(radial[region].max()) + FOOT_FRAC * size        # the footprint's outer radius, and a little
    # nothing lies beyond the face it stands on (a hull plane), so whatever is at its level is the foot too: a second
    # layer of faces on the face (a mesh of double-sided faces, wound the other way) would else be body
    foot = (up <= FOOT_FRAC * size) & (radial <= reach)
    return region | foot


def _check_size(size: float, user: UserTwinMesh) -> None:
    if size > MAX_SIZE_M:
        hint = "mm" if size > 300 * MAX_SIZE_M / 3 else "cm"
        raise ConfigError(f"twin.mesh: {user.source!r} is {size:.4g} m across (read as {user.units}); that looks "
                          f"like {'millimetres' if hint == 'mm' else 'centimetres'}: set twin.mesh_units: {hint}")
    if size < MIN_SIZE_M:
        raise ConfigError(f"twin.mesh: {user.source!r} is {size * 1000:.3g} mm across (read as {user.units}); "
                          f"a tool is larger: check twin.mesh_units (m, cm or mm)")


def _scale(user: UserTwinMesh) -> float:
    from twinframe.tasks.mesh_io import UNIT_SCALE_M
    return UNIT_SCALE_M.get(user.units, 1.0)


def _closest(scene, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(K, 3) nearest surface points and (K,) their triangle ids."""
    ans = scene.compute_closest_points(o3d.core.Tensor(pts.astype(np.float32)))
    return ans["points"].numpy().astype(np.float64), ans["primitive_ids"].numpy().astype(np.int64)


def _region(tm, snapped: np.ndarray, tri: np.ndarray, feature_type: str, s: RegionSettings,
            ring: tuple[np.ndarray, np.ndarray, float] | None) -> np.ndarray:
    """(M,) bool: the faces of the feature. The faces the points lie on and those within feature_radius_m of
    them; for a rim, every face near the plane of the circle they mark, within the circle and a little past it;
    for a plane, only faces facing like those, then grown over the flat region they belong to."""
    f, v = tm.faces, tm.vertices
    corners = np.concatenate([v[f], tm.triangles_center[:, None, :]], axis=1)       # (M, 4, 3)
    if ring is not None:          # the rim: the material at the opening's level, out to a little past its circle
        centre, n, r = ring         # (a rim that is not round, a measuring cup's, strays inside the fitted circle)
        d = corners - centre
        h = d @ n
        radial = np.linalg.norm(d - h[..., None] * n, axis=-1)
        return ((np.abs(h) <= 2 * s.feature_radius_m) & (radial <= r + 2 * s.feature_radius_m)).any(axis=1)
    near = np.zeros(len(f), bool)
    near[tri] = True
    d, _ = spatial.cKDTree(snapped).query(corners.reshape(-1, 3), k=1)
    near |= d.reshape(-1, 4).min(axis=1) <= s.feature_radius_m
    if feature_type != "plane":
        return near
    normals, areas = tm.face_normals, tm.area_faces
    n0 = (normals[tri] * areas[tri, None]).sum(0)
    if np.linalg.norm(n0) < 1e-12:
        return near
    n0 /= np.linalg.norm(n0)
    facing = normals @ n0 >= np.cos(np.radians(s.flat_angle_deg))
    region = near & facing
    region[tri] = True
    # grow across shared edges over faces that keep the normal and stay in the region's plane (a flat face ends
    # where the surface bends away; the far side of a thin blade is never reached)
    centre = (tm.triangles_center[region] * areas[region, None]).sum(0) / areas[region].sum()
    in_plane = np.abs((tm.triangles_center - centre) @ n0) <= max(s.feature_radius_m, 0.002)
    ok = facing & in_plane
    a, b = tm.face_adjacency[:, 0], tm.face_adjacency[:, 1]
    grow, frontier = region.copy(), region.copy()
    while frontier.any():
        step = np.zeros(len(f), bool)
        step[b[frontier[a] & ok[b] & ~grow[b]]] = True
        step[a[frontier[b] & ok[a] & ~grow[a]]] = True
        grow |= step
        frontier = step
    return grow


def _marked_ring(scene, snapped: np.ndarray) -> tuple[np.ndarray, np.ndarray, float] | None:
    """(centre, unit axis, radius) when the marked points go more than half round a circle with nothing at its
    centre (a rim: a mug's, a bowl's, a scoop's), else None."""
    if len(snapped) < 3:
        return None
    c0 = snapped.mean(0)
    axes = _pca(snapped)
    a, b, n = axes[:, 0], axes[:, 1], axes[:, 2]
    uv = np.stack([(snapped - c0) @ a, (snapped - c0) @ b], 1)
    if np.linalg.svd(uv, compute_uv=False)[-1] < 1e-6:       # points on a line: no circle
        return None
    A = np.column_stack([2 * uv, np.ones(len(uv))])            # Kasa fit: |p|^2 = 2 c.p + (r^2 - |c|^2)
    sol, *_ = np.linalg.lstsq(A, (uv ** 2).sum(1), rcond=None)
    c = sol[:2]
    r = float(np.sqrt(max(sol[2] + c @ c, 0.0)))
    if r <= 1e-4:
        return None
    radial = np.linalg.norm(uv - c, axis=1)
    ang = np.sort(np.arctan2(uv[:, 1] - c[1], uv[:, 0] - c[0]))
    largest_gap = np.max(np.diff(np.concatenate([ang, ang[:1] + 2 * np.pi])))
    centre = c0 + c[0] * a + c[1] * b
    gap = float(scene.compute_distance(o3d.core.Tensor(centre[None, :].astype(np.float32))).numpy()[0])
    if np.max(np.abs(radial - r)) < 0.15 * r and largest_gap < np.pi and gap > 0.3 * r:
        return centre, n, r
    return None


def _feature_frame(tm, scene, region: np.ndarray, snapped: np.ndarray, feature_type: str, size: float,
                   ring: tuple[np.ndarray, np.ndarray, float] | None) -> tuple[np.ndarray, float]:
    """(4, 4) feature2object and the feature's extent (m) from the region's faces."""
    areas, centers = tm.area_faces, tm.triangles_center
    body_centre = (centers * areas[:, None]).sum(0) / areas.sum()
    w = areas[region]
    sub = trimesh.Trimesh(tm.vertices, tm.faces[region], process=False)
    samples = np.concatenate([np.asarray(trimesh.sample.sample_surface(sub, 2000, seed=0)[0]),
                              tm.vertices[np.unique(tm.faces[region])]])
    centroid = (centers[region] * w[:, None]).sum(0) / w.sum()
    normal_sum = (tm.face_normals[region] * w[:, None]).sum(0)
    if ring is not None:                           # a rim: the opening's plane, origin in the air at its centre
        origin, n, radius = ring
        z = _outward(scene, origin[None, :], n, body_centre, from_centre=True)
        return _frame(origin, z, _away(origin, body_centre, z, samples)), 2.0 * radius
    if feature_type == "plane":
        n = normal_sum / np.linalg.norm(normal_sum) if np.linalg.norm(normal_sum) > 0.5 * w.sum() \
            else _pca(samples)[:, 2]
        starts = samples[np.linspace(0, len(samples) - 1, min(len(samples), 64)).astype(int)]
        z = _outward(scene, starts, n, body_centre)
        return _frame(centroid, z, _away(centroid, body_centre, z, samples)), 2.0 * float(np.sqrt(w.sum() / np.pi))
    if feature_type == "edge":
        x = _pca(samples)[:, 0]
        x = x if (centroid - body_centre) @ x >= 0 else -x
        t = (samples - centroid) @ x
        length = float(np.ptp(t))
        behind = _material_near(tm, centroid, max(0.5 * length, 0.01))
        z = orthogonal_unit(centroid - behind, x)
        slab = samples[np.abs(t - 0.5 * (t.min() + t.max())) <= max(0.05 * length, 1e-4)]
        h = slab @ z
        origin = slab[h >= h.max() - 5e-4].mean(0)               # the edge itself: the slab's outermost points
        return _frame(origin, z, x), length
    # vertex: the marked tip; z the outward axis, from the tip's faces or the tool's nearby axis
    near = _material_near(tm, snapped.mean(0), max(0.15 * size, 0.01), return_points=True)
    axes = _pca(near)
    spread = np.linalg.svd(near - near.mean(0), compute_uv=False)
    z = axes[:, 0] if (np.linalg.norm(normal_sum) < 0.3 * w.sum() or spread[0] > 2.0 * spread[1]) \
        else normal_sum / np.linalg.norm(normal_sum)
    z = z if (snapped.mean(0) - near.mean(0)) @ z >= 0 else -z
    origin = snapped[int(np.argmax(snapped @ z))]
    return _frame(origin, z, _away(origin, body_centre, z, near)), 0.0


def _outward(scene, starts: np.ndarray, n: np.ndarray, body_centre: np.ndarray, from_centre: bool = False) -> np.ndarray:
    """±n: the side rays leave the mesh from (more of them escape without a hit); a tie falls back to the
    faces' winding (n) for a surface, or away from the body's centre for an opening's centre."""
    eps = 5e-4
    escapes = []
    for d in (n, -n):
        o = starts + eps * d
        rays = np.concatenate([o, np.broadcast_to(d, o.shape)], 1).astype(np.float32)
        t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy()
        escapes.append(int(np.isinf(t).sum()))
    if escapes[0] != escapes[1]:
        return n if escapes[0] > escapes[1] else -n
    if from_centre:
        return n if (starts.mean(0) - body_centre) @ n >= 0 else -n
    return n


def _away(origin: np.ndarray, body_centre: np.ndarray, z: np.ndarray, samples: np.ndarray) -> np.ndarray:
    """x: from the body's centre towards the feature, in the feature's plane; its long axis when that is 0."""
    full = origin - body_centre
    d = full - (full @ z) * z
    if np.linalg.norm(d) > 0.05 * np.linalg.norm(full):        # else the body lies (nearly) straight behind it
        return d / np.linalg.norm(d)
    axes = _pca(samples)
    return orthogonal_unit(axes[:, 0] if abs(axes[:, 0] @ z) < 0.9 else axes[:, 1], z)


def _material_near(tm, point: np.ndarray, radius: float, return_points: bool = False):
    """The centroid (or the points) of the mesh's surface within `radius` of `point` (an even surface sample)."""
    pts, _ = trimesh.sample.sample_surface(tm, 4000, seed=0)
    pts = np.asarray(pts, np.float64)
    near = pts[np.linalg.norm(pts - point, axis=1) <= radius]
    if len(near) < 10:
        near = pts[np.argsort(np.linalg.norm(pts - point, axis=1))[:50]]
    return near if return_points else near.mean(0)


def _pca(pts: np.ndarray) -> np.ndarray:
    """(3, 3) principal axes as columns, largest spread first."""
    c = pts - pts.mean(0)
    _, _, vt = np.linalg.svd(c, full_matrices=False)
    axes = vt.T
    if axes.shape[1] < 3:
        axes = np.column_stack([axes, np.cross(axes[:, 0], axes[:, 1])])
    return axes


def _frame(origin: np.ndarray, z: np.ndarray, x: np.ndarray) -> np.ndarray:
    z = z / np.linalg.norm(z)
    x = orthogonal_unit(x, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, origin
    return T


def _parted(category: str, v: np.ndarray, f: np.ndarray, region: np.ndarray, feature: FeatureGT) -> PartedMesh:
    """Two closed-off parts that share no vertices (as the procedural families build them): body 0, feature 1."""
    verts, faces, labels, offset = [], [], [], 0
    for pid, sel in ((0, ~region), (1, region)):
        used = np.unique(f[sel])
        remap = np.full(len(v), -1, np.int64)
        remap[used] = np.arange(len(used))
        verts.append(v[used])
        faces.append(remap[f[sel]] + offset)
        labels.append(np.full(len(used), pid, np.int64))
        offset += len(used)
    return PartedMesh(category, np.concatenate(verts), np.concatenate(faces), np.concatenate(labels),
                      {0: BODY, 1: FEATURE}, {feature.key: feature})


__all__ = ["RegionSettings", "user_tool", "BODY", "FEATURE"]
