"""Read a depth camera's frame (16-bit depth PNG, optional colour, pinhole intrinsics) into a PointCloud.

The conversion is Open3D's RGBD tools (`RGBDImage.create_from_color_and_depth`,
`PointCloud.create_from_rgbd_image` / `create_from_depth_image`); the cloud is in the camera's frame
(OpenCV: x right, y down, z forward), as every capture twinframe reads.
"""
from __future__ import annotations

import json
import pathlib
from dataclasses import dataclass

import numpy as np

from twinframe.core.artifacts import PointCloud
from twinframe.core.errors import ConfigError
from twinframe.core.lazy import lazy_import

o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it


@dataclass(frozen=True)
class PinholeIntrinsics:
    """A pinhole camera: focal lengths and principal point in pixels, image size in pixels."""

    fx: float
    fy: float
    cx: float
    cy: float
    width: int
    height: int

    def matrix(self) -> np.ndarray:
        """(3, 3) K."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    def open3d_dict(self) -> dict:
        """The JSON form Open3D's PinholeCameraIntrinsic writes (column-major intrinsic_matrix)."""
        return {"width": int(self.width), "height": int(self.height),
                "intrinsic_matrix": [self.fx, 0.0, 0.0, 0.0, self.fy, 0.0, self.cx, self.cy, 1.0]}


def read_intrinsics(path: pathlib.Path, field: str = "real_object.intrinsics") -> PinholeIntrinsics:
    """An Open3D PinholeCameraIntrinsic JSON file ({"width", "height", "intrinsic_matrix": 9 numbers,
    column-major}) or a mapping with fx, fy, cx, cy, width, height. ConfigError naming `field` otherwise."""
    path = pathlib.Path(path)
    try:
        data = json.loads(path.read_text())
    except FileNotFoundError:
        raise ConfigError(f"{field}: file {str(path)!r} does not exist; give fx, fy, cx, cy, width, height "
                          f"inline or the JSON file Open3D's PinholeCameraIntrinsic writes") from None
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{field}: {path.name!r} is not a readable JSON file ({exc}); expected "
                          f'{{"width": W, "height": H, "intrinsic_matrix": [fx, 0, 0, 0, fy, 0, cx, cy, 1]}}') from None
    if not isinstance(data, dict):
        raise ConfigError(f"{field}: {path.name!r} holds a {type(data).__name__}, expected a JSON object with "
                          f"width, height and intrinsic_matrix")
    if "intrinsic_matrix" in data:
        m = data["intrinsic_matrix"]
        if not (isinstance(m, list) and len(m) == 9 and all(isinstance(v, (int, float)) for v in m)):
            raise ConfigError(f"{field}: intrinsic_matrix in {path.name!r} is {m!r}, expected 9 numbers "
                              f"(a 3x3 matrix, column-major, as Open3D writes it)")
        data = {"fx": m[0], "fy": m[4], "cx": m[6], "cy": m[7], "width": data.get("width"),
                "height": data.get("height")}
    return intrinsics_from_mapping(data, f"{field} ({path.name})")


def intrinsics_from_mapping(data: dict, field: str = "real_object.intrinsics") -> PinholeIntrinsics:
    """PinholeIntrinsics from {fx, fy, cx, cy, width, height}; ConfigError naming `field` for a bad value."""
    missing = [k for k in ("fx", "fy", "cx", "cy", "width", "height") if data.get(k) is None]
    if missing:
        raise ConfigError(f"{field}: missing {', '.join(missing)}; expected fx, fy, cx, cy (pixels) and "
                          f"width, height (pixels) of the depth image")
    try:
        vals = {k: float(data[k]) for k in ("fx", "fy", "cx", "cy", "width", "height")}
    except (TypeError, ValueError):
        raise ConfigError(f"{field}: fx, fy, cx, cy, width and height must be numbers, got "
                          f"{ {k: data[k] for k in ('fx', 'fy', 'cx', 'cy', 'width', 'height')} }") from None
    if not (vals["fx"] > 0 and vals["fy"] > 0 and vals["width"] >= 1 and vals["height"] >= 1
            and vals["width"] == int(vals["width"]) and vals["height"] == int(vals["height"])):
        raise ConfigError(f"{field}: fx {vals['fx']}, fy {vals['fy']} must be > 0 and width {vals['width']}, "
                          f"height {vals['height']} whole numbers >= 1")
    return PinholeIntrinsics(vals["fx"], vals["fy"], vals["cx"], vals["cy"], int(vals["width"]), int(vals["height"]))


def load_depth_image(depth_path: pathlib.Path, intrinsics: PinholeIntrinsics, *, color_path: pathlib.Path | None = None,
                     depth_scale: float = 1000.0, depth_trunc_m: float = 3.0) -> PointCloud:
    """The cloud (N, 3) of a 16-bit depth image (`depth_scale` units per metre, 0 = no return; returns
    farther than depth_trunc_m are dropped), with colours (N, 3) uint8 when `color_path` is given.

    Raises ConfigError naming the field: a missing or unreadable file, a depth image that is not
    single-channel 16-bit, a colour image or intrinsics of another size, or no valid depth at all.
    """
    import cv2

    depth = _read_image(depth_path, "real_object.depth", cv2)
    if depth.ndim != 2 or depth.dtype != np.uint16:
        kind = f"{depth.dtype} with {1 if depth.ndim == 2 else depth.shape[2]} channel(s)"
        raise ConfigError(f"real_object.depth: {pathlib.Path(depth_path).name!r} is {kind}, expected a single-channel "
                          f"16-bit PNG ({depth_scale:g} units per metre, 0 = no return); an 8-bit image cannot hold "
                          f"depth, save the camera's raw depth frame instead")
    h, w = depth.shape
    if (w, h) != (intrinsics.width, intrinsics.height):
        raise ConfigError(f"real_object.intrinsics: width x height {intrinsics.width}x{intrinsics.height} does not "
                          f"match the depth image {pathlib.Path(depth_path).name!r}, {w}x{h}; give the intrinsics of "
                          f"the stream the depth image came from")
    valid = (depth > 0) & (depth.astype(np.float64) / depth_scale <= depth_trunc_m)
    if not (depth > 0).any():
        raise ConfigError(f"real_object.depth: {pathlib.Path(depth_path).name!r} ({w}x{h}) is all zeros (no return "
                          f"anywhere); check the camera saw the scene and that the file is its depth stream")
    if not valid.any():
        raise ConfigError(f"real_object.depth_trunc_m: every return of {pathlib.Path(depth_path).name!r} lies "
                          f"beyond {depth_trunc_m:g} m (nearest {depth[depth > 0].min() / depth_scale:.3f} m at "
                          f"depth_scale {depth_scale:g}); raise depth_trunc_m or check depth_scale")
    pin = o3d.camera.PinholeCameraIntrinsic(w, h, intrinsics.fx, intrinsics.fy, intrinsics.cx, intrinsics.cy)
    depth_o3d = o3d.geometry.Image(np.ascontiguousarray(depth))
    if color_path is None:
        pcd = o3d.geometry.PointCloud.create_from_depth_image(depth_o3d, pin, depth_scale=depth_scale,
                                                              depth_trunc=depth_trunc_m, project_valid_depth_only=True)
        return PointCloud(np.asarray(pcd.points, np.float64).copy())
    color = _read_image(color_path, "real_object.color", cv2)
    if color.shape[:2] != (h, w):
        raise ConfigError(f"real_object.color: {pathlib.Path(color_path).name!r} is {color.shape[1]}x{color.shape[0]}, "
                          f"the depth image {pathlib.Path(depth_path).name!r} is {w}x{h}; give a colour image "
                          f"registered to the depth image (same size)")
    if color.dtype != np.uint8:
        color = np.clip(np.rint(color.astype(np.float64) / np.iinfo(color.dtype).max * 255.0), 0, 255).astype(np.uint8)
    if color.ndim == 2:
        color = np.repeat(color[:, :, None], 3, axis=2)
    color = np.ascontiguousarray(cv2.cvtColor(color[:, :, :3], cv2.COLOR_BGR2RGB))
    rgbd = o3d.geometry.RGBDImage.create_from_color_and_depth(o3d.geometry.Image(color), depth_o3d,
                                                              depth_scale=depth_scale, depth_trunc=depth_trunc_m,
                                                              convert_rgb_to_intensity=False)
    pcd = o3d.geometry.PointCloud.create_from_rgbd_image(rgbd, pin, project_valid_depth_only=True)
    colors = np.clip(np.rint(np.asarray(pcd.colors) * 255.0), 0, 255).astype(np.uint8)
    return PointCloud(np.asarray(pcd.points, np.float64).copy(), None, colors)


def depth_png_bytes(depth_m: np.ndarray, depth_scale: float = 1000.0) -> bytes:
    """A 16-bit PNG of an (H, W) depth image in metres (NaN or <= 0: no return, stored as 0)."""
    import cv2

    d = np.nan_to_num(np.asarray(depth_m, np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    raw = np.clip(np.rint(d * depth_scale), 0, 65535).astype(np.uint16)
    ok, buf = cv2.imencode(".png", raw)
    if not ok:
        raise ConfigError("could not encode the depth image as PNG")
    return buf.tobytes()


def _read_image(path: pathlib.Path, field: str, cv2) -> np.ndarray:
    path = pathlib.Path(path)
    if not path.is_file():
        raise ConfigError(f"{field}: file {str(path)!r} does not exist or is not a file; give the path of the "
                          f"camera's image (PNG)")
    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise ConfigError(f"{field}: {path.name!r} is not an image OpenCV can read; save it as PNG")
    return img
