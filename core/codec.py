"""Deterministic byte forms for artifacts: JSON, PNG, NPZ and PLY (never pickle).

Determinism matters: the store names blobs by their SHA-256, so the same content must always give
the same bytes for caching and early cutoff to work.
"""
from __future__ import annotations

import io
import json
import zipfile
from typing import Any, Mapping

import numpy as np

_ZIP_EPOCH = (1980, 1, 1, 0, 0, 0)


def json_bytes(obj: Any) -> bytes:
    """Canonical JSON: sorted keys, no spaces, UTF-8, trailing newline."""
    return (json.dumps(obj, sort_keys=True, separators=(",", ":"), ensure_ascii=False) + "\n").encode()


def json_load(data: bytes) -> Any:
    return json.loads(data.decode())


def png_bytes(image: np.ndarray) -> bytes:
    """(H, W, 3) uint8 RGB or (H, W) uint8/uint16 -> PNG bytes (RGB stored as RGB, not BGR)."""
    import cv2  # here, under the import lock: a cached run and the UI's threads may never need OpenCV
    arr = np.ascontiguousarray(image)
    if arr.ndim == 3:
        arr = cv2.cvtColor(arr, cv2.COLOR_RGB2BGR)
    ok, buf = cv2.imencode(".png", arr, [cv2.IMWRITE_PNG_COMPRESSION, 3])
    if not ok:
        raise ValueError(f"could not encode an image of shape {image.shape} and dtype {image.dtype} as PNG")
    return buf.tobytes()


def png_load(data: bytes) -> np.ndarray:
    import cv2
    arr = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if arr is None:
        raise ValueError("bytes are not a PNG image")
    if arr.ndim == 3:
        arr = cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)
    return arr


def npz_bytes(arrays: Mapping[str, np.ndarray]) -> bytes:
    """NPZ with fixed timestamps and sorted members (numpy's savez stamps the current time)."""
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for name in sorted(arrays):
            member = io.BytesIO()
            np.lib.format.write_array(member, np.ascontiguousarray(arrays[name]), allow_pickle=False)
            info = zipfile.ZipInfo(name + ".npy", date_time=_ZIP_EPOCH)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.external_attr = 0o644 << 16
            zf.writestr(info, member.getvalue())
    return buf.getvalue()


def npz_load(data: bytes) -> dict[str, np.ndarray]:
    with np.load(io.BytesIO(data), allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


_PLY_TYPES = {np.dtype("float32"): "float", np.dtype("float64"): "double", np.dtype("uint8"): "uchar",
              np.dtype("int32"): "int", np.dtype("uint32"): "uint", np.dtype("int16"): "short"}
_PLY_DTYPES = {v: k for k, v in _PLY_TYPES.items()} | {"float32": np.dtype("float32"), "float64": np.dtype("float64"),
                                                        "uint8": np.dtype("uint8"), "int32": np.dtype("int32"),
                                                        "char": np.dtype("int8"), "ushort": np.dtype("uint16")}


def ply_bytes(vertex: Mapping[str, np.ndarray], faces: np.ndarray | None = None) -> bytes:
    """Binary little-endian PLY. `vertex` maps property names (x, y, z, nx, ..., red, label) to (N,) arrays."""
    names = list(vertex)
    n = len(vertex[names[0]])
    dtype = np.dtype([(k, np.asarray(vertex[k]).dtype.newbyteorder("<")) for k in names])
    rows = np.empty(n, dtype=dtype)
    for k in names:
        rows[k] = vertex[k]
    header = ["ply", "format binary_little_endian 1.0", f"element vertex {n}"]
    header += [f"property {_PLY_TYPES[np.asarray(vertex[k]).dtype]} {k}" for k in names]
    face_part = b""
    if faces is not None:
        faces = np.asarray(faces, dtype=np.int32)
        header += [f"element face {len(faces)}", "property list uchar int vertex_indices"]
        frows = np.empty(len(faces), dtype=[("n", "u1"), ("v", "<i4", (3,))])
        frows["n"] = 3
        frows["v"] = faces
        face_part = frows.tobytes()
    header.append("end_header")
    return ("\n".join(header) + "\n").encode() + rows.tobytes() + face_part


def ply_load(data: bytes) -> tuple[dict[str, np.ndarray], np.ndarray | None]:
    """Read what `ply_bytes` writes (binary little-endian, triangle faces)."""
    end = data.index(b"end_header\n") + len(b"end_header\n")
    lines = data[:end].decode().splitlines()
    if "format binary_little_endian 1.0" not in lines:
        raise ValueError("only binary little-endian PLY written by twinframe can be read here")
    props: list[tuple[str, np.dtype]] = []
    n_vertex = n_face = 0
    element = None
    for line in lines:
        parts = line.split()
        if parts[:1] == ["element"]:
            element = parts[1]
            if element == "vertex":
                n_vertex = int(parts[2])
            elif element == "face":
                n_face = int(parts[2])
        elif parts[:1] == ["property"] and element == "vertex":
            props.append((parts[2], _PLY_DTYPES[parts[1]].newbyteorder("<")))
    vdtype = np.dtype(props)
    rows = np.frombuffer(data, dtype=vdtype, count=n_vertex, offset=end)
    vertex = {name: rows[name].astype(rows[name].dtype.newbyteorder("=")) for name, _ in props}
    faces = None
    if n_face:
        frows = np.frombuffer(data, dtype=[("n", "u1"), ("v", "<i4", (3,))], count=n_face,
                              offset=end + vdtype.itemsize * n_vertex)
        faces = frows["v"].astype(np.int64)
    return vertex, faces
