"""Read a user's point cloud (PLY, PCD, XYZ, NPY; metres or millimetres) into a PointCloud in metres,
dropping non-finite points."""
from __future__ import annotations

import pathlib

import numpy as np

from twinframe.core.artifacts import PointCloud
from twinframe.core.errors import ConfigError
from twinframe.core.lazy import lazy_import

o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it

SUFFIXES = (".ply", ".pcd", ".xyz", ".xyzn", ".xyzrgb", ".txt", ".npy")
UNIT_SCALE_M = {"m": 1.0, "mm": 1e-3}


def load_point_cloud(path: pathlib.Path, units: str = "m") -> tuple[PointCloud, int]:
    """Read `path` and return (cloud, n_dropped) where n_dropped counts points with NaN or infinite xyz.

    units: the file's length unit, "m" or "mm"; the cloud returned is in metres either way.

    PLY (ASCII or binary, either byte order) and PCD (through Open3D) keep their normals and colours; XYZ-style
    text has one point per line (x y z, then optionally nx ny nz and/or r g b); NPY holds an (N, 3),
    (N, 6) or (N, 9) float array (xyz, then normals if unit length else colours, then colours) or a
    structured array with fields x, y, z. Raises ConfigError for a missing, unknown, unreadable or
    empty file, or one without a single finite point.
    """
    path = pathlib.Path(path)
    if units not in UNIT_SCALE_M:
        raise ConfigError(f"real_object.units is {units!r}, expected one of {', '.join(UNIT_SCALE_M)}")
    if not path.is_file():
        raise ConfigError(f"point cloud file {str(path)!r} does not exist or is not a file; "
                          f"give the path of a PLY, PCD, XYZ or NPY file in metres")
    suffix = path.suffix.lower()
    if suffix not in SUFFIXES:
        raise ConfigError(f"point cloud file {path.name!r} has suffix {suffix!r}, expected one of "
                          f"{', '.join(SUFFIXES)}; convert it to PLY, PCD, XYZ or NPY")
    try:
        if suffix == ".ply":
            points, normals, colors = _read_ply(path)
        elif suffix == ".pcd":
            points, normals, colors = _read_pcd(path)
        elif suffix == ".npy":
            points, normals, colors = _split_columns(_read_npy(path), path)
        else:
            points, normals, colors = _split_columns(_read_text(path), path)
    except ConfigError:
        raise
    except (OSError, ValueError) as exc:
        raise ConfigError(f"could not read point cloud {path.name!r}: {exc}; check that the file is a "
                          f"valid {suffix[1:].upper()} point cloud") from exc
    if len(points) == 0:
        raise ConfigError(f"point cloud {path.name!r} holds 0 points; expected a capture of the object "
                          f"(check the file was written completely)")
    finite = np.isfinite(points).all(axis=1)
    n_dropped = int(len(points) - finite.sum())
    if not finite.any():
        raise ConfigError(f"point cloud {path.name!r} holds {len(points)} points and none has finite "
                          f"coordinates; expected x, y, z in metres")
    cloud = PointCloud(points[finite].astype(np.float64) * UNIT_SCALE_M[units],
                       None if normals is None else _clean_normals(normals[finite]),
                       None if colors is None else colors[finite])
    return cloud, n_dropped


def _read_pcd(path: pathlib.Path) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
        pcd = o3d.io.read_point_cloud(str(path), remove_nan_points=False, remove_infinite_points=False)
    points = np.asarray(pcd.points, np.float64).copy()
    if len(points) == 0 and path.stat().st_size > 0 and "\nPOINTS 0" not in path.read_bytes()[:4096].decode("ascii", "replace"):
        raise ConfigError(f"could not parse point cloud {path.name!r} as PCD; check the header and that the "
                          f"file is not truncated")
    normals = np.asarray(pcd.normals, np.float64).copy() if pcd.has_normals() else None
    colors = _to_uint8(np.asarray(pcd.colors, np.float64)) if pcd.has_colors() else None
    return points, normals, colors


_PLY_SCALARS = {"char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
                "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
                "float": "f4", "float32": "f4", "double": "f8", "float64": "f8"}


def _read_ply(path: pathlib.Path) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    """Vertex element of an ASCII or binary PLY; elements before it must be scalar-only.

    Read here, not by a library: Open3D's reader stops at an ASCII `inf` and leaves the rows it did not read
    (and those of a truncated file) as uninitialised memory without an error; trimesh reads a truncated ASCII
    body without a word and ASCII values at their declared float32 precision.
    """
    data = path.read_bytes()
    if not data.startswith(b"ply"):
        raise ConfigError(f"{path.name!r} does not start with 'ply'; it is not a PLY file")
    end = data.find(b"end_header")
    if end < 0:
        raise ConfigError(f"PLY file {path.name!r} has no 'end_header' line; the header is broken")
    body = end + len(b"end_header")
    body += 2 if data[body:body + 2] == b"\r\n" else 1
    fmt, elements = None, []                      # elements: [name, count, [(prop, type or None for list)]]
    for raw in data[:end].decode("ascii", "replace").splitlines():
        tok = raw.split()
        if tok[:1] == ["format"]:
            fmt = tok[1]
        elif tok[:1] == ["element"]:
            elements.append([tok[1], int(tok[2]), []])
        elif tok[:1] == ["property"] and elements:
            if tok[1] == "list":
                elements[-1][2].append((tok[-1], None))
            elif tok[1] in _PLY_SCALARS:
                elements[-1][2].append((tok[2], _PLY_SCALARS[tok[1]]))
            else:
                raise ConfigError(f"PLY file {path.name!r} has property type {tok[1]!r}, which is not a PLY type")
    if fmt not in ("ascii", "binary_little_endian", "binary_big_endian"):
        raise ConfigError(f"PLY file {path.name!r} has format {fmt!r}, expected ascii or binary")
    offset, line = body, 0
    text_lines = data[body:].decode("ascii", "replace").splitlines() if fmt == "ascii" else []
    for name, count, props in elements:
        if name != "vertex" and any(t is None for _, t in props):
            if name == "face" or count == 0:
                break                              # faces come after the vertices in any usable file
            raise ConfigError(f"PLY file {path.name!r} has list element {name!r} before its vertices; "
                              f"re-export it with the vertex element first")
        if name == "vertex" and any(t is None for _, t in props):
            raise ConfigError(f"PLY file {path.name!r} has list properties on its vertices; expected scalars")
        if fmt == "ascii":
            rows = text_lines[line:line + count]
            line += count
            if name != "vertex":
                continue
            if len(rows) < count:
                raise ConfigError(f"PLY file {path.name!r} declares {count} vertices but holds {len(rows)}; "
                                  f"the file is truncated")
            table = np.array([r.split()[:len(props)] for r in rows], dtype=np.float64).reshape(count, len(props))
            cols = {p: table[:, i] for i, (p, _) in enumerate(props)}
        else:
            order = "<" if fmt == "binary_little_endian" else ">"
            dtype = np.dtype([(p, order + t) for p, t in props])
            if len(data) < offset + dtype.itemsize * count:
                raise ConfigError(f"PLY file {path.name!r} declares {count} {name} rows but is too short; "
                                  f"the file is truncated")
            if name != "vertex":
                offset += dtype.itemsize * count
                continue
            rows = np.frombuffer(data, dtype=dtype, count=count, offset=offset)
            cols = {p: rows[p].astype(np.float64) for p, _ in props}
        return _ply_columns(cols, path)
    raise ConfigError(f"PLY file {path.name!r} has no vertex element; expected points with x, y, z")


def _ply_columns(cols: dict[str, np.ndarray], path: pathlib.Path):
    if not {"x", "y", "z"} <= set(cols):
        raise ConfigError(f"PLY file {path.name!r} has vertex properties {sorted(cols)}, expected x, y, z")
    points = np.stack([cols["x"], cols["y"], cols["z"]], axis=1)
    normals = np.stack([cols["nx"], cols["ny"], cols["nz"]], axis=1) if {"nx", "ny", "nz"} <= set(cols) else None
    colors = None
    for r, g, b in (("red", "green", "blue"), ("r", "g", "b"), ("diffuse_red", "diffuse_green", "diffuse_blue")):
        if {r, g, b} <= set(cols):
            colors = _to_uint8(np.stack([cols[r], cols[g], cols[b]], axis=1), already_255=True)
            break
    return points, normals, colors


def _read_npy(path: pathlib.Path) -> np.ndarray:
    arr = np.load(path, allow_pickle=False)
    if arr.dtype.names:
        if not {"x", "y", "z"} <= set(arr.dtype.names):
            raise ConfigError(f"NPY point cloud {path.name!r} has fields {list(arr.dtype.names)}, "
                              f"expected at least x, y, z")
        names = ["x", "y", "z"] + [n for n in ("nx", "ny", "nz") if n in arr.dtype.names]
        names += [n for n in ("red", "green", "blue") if n in arr.dtype.names]
        return np.stack([arr[n].astype(np.float64) for n in names], axis=1).reshape(len(arr), -1)
    if arr.ndim == 3 and arr.shape[2] in (3, 6, 9):          # an organised (H, W, C) cloud
        arr = arr.reshape(-1, arr.shape[2])
    if arr.ndim != 2 or not np.issubdtype(arr.dtype, np.number):
        raise ConfigError(f"NPY point cloud {path.name!r} is a {arr.dtype} array of shape {arr.shape}, "
                          f"expected a numeric (N, 3), (N, 6) or (N, 9) array")
    return arr.astype(np.float64)


def _read_text(path: pathlib.Path) -> np.ndarray:
    rows = []
    for line in path.read_text(errors="replace").splitlines():
        line = line.split("#", 1)[0].replace(",", " ").strip()
        if line:
            rows.append(line.split())
    if not rows:
        return np.zeros((0, 3))
    width = len(rows[0])
    if any(len(r) != width for r in rows):
        bad = next(i for i, r in enumerate(rows) if len(r) != width)
        raise ConfigError(f"text point cloud {path.name!r} has {width} columns on its first point but "
                          f"{len(rows[bad])} on point {bad + 1}; every line must have the same columns")
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError as exc:
        raise ConfigError(f"text point cloud {path.name!r} holds a value that is not a number ({exc}); "
                          f"expected columns x y z [nx ny nz] [r g b]") from exc


def _split_columns(arr: np.ndarray, path: pathlib.Path) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
    width = arr.shape[1] if arr.ndim == 2 else 0
    if len(arr) == 0:
        return np.zeros((0, 3)), None, None
    if width not in (3, 6, 9):
        raise ConfigError(f"point cloud {path.name!r} has {width} columns, expected 3 (x y z), 6 (x y z "
                          f"plus normals or colours) or 9 (x y z, normals, colours)")
    points = arr[:, :3]
    if width == 3:
        return points, None, None
    if width == 9:
        return points, arr[:, 3:6], _to_uint8(arr[:, 6:9])
    rest = arr[:, 3:6]
    norms = np.linalg.norm(rest[np.isfinite(rest).all(1)], axis=1)
    if len(norms) and np.median(np.abs(norms - 1.0)) < 1e-3:
        return points, rest, None
    return points, None, _to_uint8(rest)


def _to_uint8(colors: np.ndarray, already_255: bool = False) -> np.ndarray:
    c = np.nan_to_num(np.asarray(colors, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    if not already_255 and len(c) and c.max() <= 1.0:
        c = c * 255.0
    return np.clip(np.rint(c), 0, 255).astype(np.uint8)


def _clean_normals(normals: np.ndarray) -> np.ndarray | None:
    n = np.nan_to_num(normals, nan=0.0, posinf=0.0, neginf=0.0)
    length = np.linalg.norm(n, axis=1, keepdims=True)
    if not (length > 1e-9).any():
        return None
    return np.where(length > 1e-9, n / np.maximum(length, 1e-12), 0.0)
