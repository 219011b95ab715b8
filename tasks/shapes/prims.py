"""Mesh primitives for the procedural category shapes: lathes, tubes, hulls, boxes and frames, all in metres."""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from twinframe.core.geometry import frame_from_axes as frame  # the shape modules build their frames as prims.frame
from twinframe.core.lazy import lazy_import

trimesh = lazy_import("trimesh")    # loaded on first use


def rot_y(angle_rad: float) -> np.ndarray:
    """(4, 4) rotation about +y."""
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, 0, s, 0], [0, 1, 0, 0], [-s, 0, c, 0], [0, 0, 0, 1.0]])


def lathe(profile_rz, sections: int = 32, transform: np.ndarray | None = None) -> trimesh.Trimesh:
    """Solid of revolution about +z. profile_rz (K, 2) of (radius, z), starting and ending on the axis (r = 0)
    or closed (first == last), so the solid is watertight."""
    mesh = trimesh.creation.revolve(np.asarray(profile_rz, np.float64), sections=sections)
    if transform is not None:
        mesh.apply_transform(transform)
    return mesh


def axis2frame(p0, p1) -> np.ndarray:
    """(4, 4) transform taking +z of a local frame at the origin onto the segment p0 -> p1 (origin at p0)."""
    p0, p1 = np.asarray(p0, np.float64), np.asarray(p1, np.float64)
    d = p1 - p0
    helper = np.array([1.0, 0, 0]) if abs(d[0]) < 0.9 * np.linalg.norm(d) else np.array([0, 1.0, 0])
    return frame(p0, d, helper)


def lathe_between(p0, p1, profile_rt, sections: int = 32) -> trimesh.Trimesh:
    """Solid of revolution along the segment p0 -> p1; profile_rt (K, 2) of (radius m, fraction 0..1 along)."""
    length = float(np.linalg.norm(np.asarray(p1, np.float64) - np.asarray(p0, np.float64)))
    prof = np.asarray(profile_rt, np.float64) * [1.0, length]
    return lathe(prof, sections, axis2frame(p0, p1))


def cylinder_between(p0, p1, radius: float, sections: int = 24) -> trimesh.Trimesh:
    """Closed cylinder of `radius` from p0 to p1."""
    return trimesh.creation.cylinder(radius=radius, segment=np.array([p0, p1], np.float64), sections=sections)


def box(extents, center=(0.0, 0.0, 0.0), transform: np.ndarray | None = None) -> trimesh.Trimesh:
    """Axis-aligned box of `extents` at `center`, then `transform`."""
    T = np.eye(4)
    T[:3, 3] = center
    mesh = trimesh.creation.box(extents=np.asarray(extents, np.float64), transform=T)
    if transform is not None:
        mesh.apply_transform(transform)
    return mesh


def hull(points) -> trimesh.Trimesh:
    """Convex hull of (K, 3) points, a closed mesh."""
    return trimesh.convex.convex_hull(np.asarray(points, np.float64))


def ellipse(center, a_axis, b_axis, n: int = 16) -> np.ndarray:
    """(n, 3) points on the ellipse center + cos t * a_axis + sin t * b_axis."""
    t = np.linspace(0, 2 * np.pi, n, endpoint=False)[:, None]
    return np.asarray(center, np.float64) + np.cos(t) * np.asarray(a_axis) + np.sin(t) * np.asarray(b_axis)


def tube(path, radius, sections: int = 12) -> trimesh.Trimesh:
    """Closed tube along path (K, 3) with radius (scalar or (K,)) and flat end caps."""
    path = np.asarray(path, np.float64)
    radius = np.broadcast_to(np.asarray(radius, np.float64), (len(path),))
    tangents = np.gradient(path, axis=0)
    tangents /= np.linalg.norm(tangents, axis=1, keepdims=True)
    normal = np.cross(tangents[0], [0, 0, 1.0] if abs(tangents[0][2]) < 0.9 else [1.0, 0, 0])
    normal /= np.linalg.norm(normal)
    angles = np.linspace(0, 2 * np.pi, sections, endpoint=False)
    rings = []
    for p, t, r in zip(path, tangents, radius):
        normal = normal - t * (normal @ t)          # parallel transport of the ring's reference axis
        normal /= np.linalg.norm(normal)
        binormal = np.cross(t, normal)
        rings.append(p + r * (np.cos(angles)[:, None] * normal + np.sin(angles)[:, None] * binormal))
    verts = np.concatenate(rings + [path[:1], path[-1:]])
    k, s = len(path), sections
    faces = []
    for i in range(k - 1):
        for j in range(s):
            a, b = i * s + j, i * s + (j + 1) % s
            c, d = a + s, b + s
            faces += [[a, b, d], [a, d, c]]
    start, end = k * s, k * s + 1
    for j in range(s):
        faces.append([start, (j + 1) % s, j])
        faces.append([end, (k - 1) * s + j, (k - 1) * s + (j + 1) % s])
    mesh = trimesh.Trimesh(verts, np.asarray(faces, np.int64), process=True)
    mesh.fix_normals()
    return mesh


@dataclass
class Parts:
    """Collects named part meshes and feature frames while a category shape is built."""

    meshes: list[tuple[str, trimesh.Trimesh]] = field(default_factory=list)
    features: list[tuple[str, str, str, np.ndarray, float]] = field(default_factory=list)

    def add(self, name: str, *meshes: trimesh.Trimesh) -> None:
        for m in meshes:
            self.meshes.append((name, m))

    def feature(self, key: str, feature_type: str, part_name: str, feature2object: np.ndarray, extent_m: float) -> None:
        self.features.append((key, feature_type, part_name, feature2object, float(extent_m)))
