"""Read a user's twin mesh (PLY, OBJ, STL, GLB/GLTF, OFF) and its marked feature points into a UserTwinMesh in metres."""
from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass
from typing import ClassVar, Sequence

import numpy as np
import yaml

from twinframe.core import codec
from twinframe.core.artifacts import Artifact, Mesh, register_type
from twinframe.core.errors import ConfigError
from twinframe.core.lazy import lazy_import

trimesh = lazy_import("trimesh")    # loaded on first use

MESH_SUFFIXES = (".ply", ".obj", ".stl", ".glb", ".gltf", ".off")
POINT_SUFFIXES = (".json", ".yaml", ".yml", ".xyz", ".txt", ".npy", ".ply")
UNIT_SCALE_M = {"m": 1.0, "cm": 1e-2, "mm": 1e-3}


@dataclass(frozen=True)
class UserTwinMesh(Artifact):
    """A user's twin mesh as read from its file: mesh (vertices (N, 3) float64 m, faces (M, 3) int64, part 0),
    feature_points (K, 3) float64 m in the mesh's own coordinates (K = 0: none marked), the file's name and units."""

    type_name: ClassVar[str] = "usertwinmesh"
    mesh: Mesh
    feature_points: np.ndarray
    source: str
    units: str = "m"

    def parts(self) -> dict[str, bytes]:
        meta = {"source": self.source, "units": self.units, "schema": self.schema_version}
        return {"usertwinmesh.json": codec.json_bytes(meta), "mesh.ply": self.mesh.ply(),
                "feature_points.npz": codec.npz_bytes({"points": np.asarray(self.feature_points, np.float64)})}

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]) -> "UserTwinMesh":
        meta = codec.json_load(parts["usertwinmesh.json"])
        pts = codec.npz_load(parts["feature_points.npz"])["points"]
        return cls(Mesh.from_ply(parts["mesh.ply"]), np.asarray(pts, np.float64).reshape(-1, 3), meta["source"],
                   meta["units"])


register_type(UserTwinMesh)


def load_twin_mesh(path: pathlib.Path, units: str = "m",
                   feature_points: Sequence[Sequence[float]] | pathlib.Path | None = None) -> UserTwinMesh:
    """Read `path` (a scene, as GLB files hold, is concatenated with its node transforms) and the marked points
    (a list of [x, y, z], or a file of them), both in the file's `units`, into one artifact in metres.

    Raises ConfigError, naming the field and what to do, for a missing or unreadable file, one that holds no
    triangles, or points that are not a list of [x, y, z]."""
    path = pathlib.Path(path)
    if units not in UNIT_SCALE_M:
        raise ConfigError(f"twin.mesh_units is {units!r}, expected one of {', '.join(UNIT_SCALE_M)}")
    if not path.is_file():
        raise ConfigError(f"twin.mesh: file {str(path)!r} does not exist or is not a file; give the path of a "
                          f"PLY, OBJ, STL or GLB mesh of the tool (relative paths resolve against the config file)")
    suffix = path.suffix.lower()
    if suffix not in MESH_SUFFIXES:
        raise ConfigError(f"twin.mesh: {path.name!r} has suffix {suffix!r}, expected one of "
                          f"{', '.join(MESH_SUFFIXES)}; export the model as PLY, OBJ, STL or GLB")
    vertices, faces = _read_mesh(path, suffix)
    scale = UNIT_SCALE_M[units]
    pts = _read_points(feature_points) * scale
    return UserTwinMesh(Mesh(vertices * scale, faces, np.zeros(len(vertices), np.int64)), pts, path.name, units)


def _read_mesh(path: pathlib.Path, suffix: str) -> tuple[np.ndarray, np.ndarray]:
    not_mesh = (f"twin.mesh: {path.name!r} is not a triangle mesh trimesh can read as {suffix[1:].upper()}")
    try:
        loaded = trimesh.load(path, file_type=suffix[1:], force="mesh", process=True)
    except Exception as exc:       # trimesh raises many kinds for a damaged file: each means "not a mesh"
        raise ConfigError(f"{not_mesh} ({type(exc).__name__}: {exc}); check that the file is complete, or "
                          "export it again as PLY, OBJ, STL or GLB") from None
    faces = np.asarray(getattr(loaded, "faces", np.zeros((0, 3))), np.int64).reshape(-1, 3)
    vertices = np.asarray(getattr(loaded, "vertices", np.zeros((0, 3))), np.float64).reshape(-1, 3)
    if len(faces) == 0 or len(vertices) < 3:
        raise ConfigError(f"{not_mesh}: it holds {len(vertices)} vertices and {len(faces)} triangles; a point "
                          "cloud is not a twin: give the tool's surface mesh (PLY, OBJ, STL or GLB with faces)")
    if not np.isfinite(vertices).all():
        raise ConfigError(f"{not_mesh}: {int((~np.isfinite(vertices).all(axis=1)).sum())} vertices have NaN or "
                          "infinite coordinates; repair the mesh (e.g. in MeshLab or Blender) and export it again")
    return vertices, faces


def _read_points(given) -> np.ndarray:
    """(K, 3) float64 points from a list of [x, y, z] or a file (JSON/YAML list, XYZ text, NPY, PLY vertices)."""
    if given is None:
        return np.zeros((0, 3))
    if isinstance(given, (str, pathlib.Path)):
        data = _read_points_file(pathlib.Path(given))
    else:
        data = given
    try:
        pts = np.asarray(data, np.float64)
    except (TypeError, ValueError):
        pts = None
    if pts is None or pts.ndim != 2 or pts.shape[1] != 3 or not np.isfinite(pts).all():
        raise ConfigError("twin.feature_points: expected a list of [x, y, z] points (numbers, in the mesh file's "
                          "units and coordinates) or a file of them, e.g. feature_points: [[0.052, 0.0, 0.3]]")
    return pts


def _read_points_file(path: pathlib.Path):
    if not path.is_file():
        raise ConfigError(f"twin.feature_points: file {str(path)!r} does not exist or is not a file; give a list "
                          "of [x, y, z] points or the path of a JSON, XYZ, NPY or PLY file of them")
    suffix = path.suffix.lower()
    if suffix not in POINT_SUFFIXES:
        raise ConfigError(f"twin.feature_points: {path.name!r} has suffix {suffix!r}, expected one of "
                          f"{', '.join(POINT_SUFFIXES)}")
    try:
        if suffix == ".json":
            data = json.loads(path.read_text())
            return data.get("feature_points", data) if isinstance(data, dict) else data
        if suffix in (".yaml", ".yml"):
            data = yaml.safe_load(path.read_text())
            return data.get("feature_points", data) if isinstance(data, dict) else data
        if suffix == ".npy":
            return np.load(path, allow_pickle=False)
        if suffix == ".ply":
            vert, _ = codec.ply_load(path.read_bytes())
            return np.stack([vert["x"], vert["y"], vert["z"]], axis=1)
        return np.loadtxt(path, ndmin=2)[:, :3]
    except (OSError, ValueError, KeyError, IndexError, yaml.YAMLError) as exc:
        raise ConfigError(f"twin.feature_points: could not read {path.name!r}: {exc}; expected [x, y, z] points "
                          "(one per line for XYZ text)") from None


__all__ = ["UserTwinMesh", "load_twin_mesh", "MESH_SUFFIXES", "UNIT_SCALE_M"]
