"""One depth + colour frame from an Intel RealSense camera (optional extra: pip install 'twinframe[realsense]').

The depth frame is aligned to the colour stream, so both images have one size and the colour stream's own
intrinsics hold for both; depth is returned in the camera's raw 16-bit units with its depth scale, exactly
what `real_object.depth`, `depth_scale` and `intrinsics` take.
"""
from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Optional

import numpy as np

from twinframe.core.errors import ConfigError, HardwareError

EXTRA = "pip install 'twinframe[realsense]'"


@dataclass(frozen=True)
class RealSenseFrame:
    """depth (H, W) uint16 raw units, color (H, W, 3) uint8 RGB, intrinsics (fx, fy, cx, cy, width, height)
    pixels, depth_scale raw units per metre, the camera's serial number."""

    depth: np.ndarray
    color: np.ndarray
    intrinsics: tuple[float, float, float, float, int, int]
    depth_scale: float
    serial: str

    def save(self, depth_path: Path, color_path: Optional[Path] = None) -> Path:
        """Write the 16-bit depth PNG, the colour PNG and `<depth stem>_intrinsics.json` (Open3D's
        PinholeCameraIntrinsic form); returns the intrinsics path."""
        import cv2

        depth_path = Path(depth_path)
        depth_path.parent.mkdir(parents=True, exist_ok=True)
        if not cv2.imwrite(str(depth_path), self.depth):
            raise ConfigError(f"capture realsense: cannot write {depth_path}; give a .png path in a writable folder")
        if color_path is not None:
            cv2.imwrite(str(color_path), cv2.cvtColor(self.color, cv2.COLOR_RGB2BGR))
        fx, fy, cx, cy, w, h = self.intrinsics
        intr = depth_path.with_name(depth_path.stem + "_intrinsics.json")
        intr.write_text(json.dumps({"width": w, "height": h, "intrinsic_matrix": [fx, 0, 0, 0, fy, 0, cx, cy, 1]},
                                   indent=1) + "\n")
        return intr


def status() -> tuple[bool, str]:
    """(usable, detail) for `twinframe doctor`: the library installed and the cameras connected."""
    try:
        import pyrealsense2 as rs
    except ImportError:
        return False, f"not installed (optional; Intel RealSense depth cameras: {EXTRA})"
    try:
        devices = list(rs.context().query_devices())
    except Exception as e:                            # the SDK talks to USB: any failure is reported, not raised
        return False, f"pyrealsense2 installed but cannot list cameras ({type(e).__name__}: {e})"
    if not devices:
        return False, "pyrealsense2 installed; no RealSense camera connected"
    names = [f"{d.get_info(rs.camera_info.name)} #{d.get_info(rs.camera_info.serial_number)}" for d in devices]
    return True, "connected: " + ", ".join(names)


def capture_frame(serial: Optional[str] = None, size: tuple[int, int] = (640, 480), fps: int = 30,
                  warmup_frames: int = 15, timeout_s: float = 5.0) -> RealSenseFrame:
    """One aligned depth + colour frame (after `warmup_frames` frames for auto-exposure) from the camera with
    `serial` (the first one when None). HardwareError when no camera answers."""
    try:
        import pyrealsense2 as rs
    except ImportError:
        raise ConfigError(f"capture realsense needs pyrealsense2; install it with {EXTRA}") from None
    pipeline, config = rs.pipeline(), rs.config()
    if serial:
        config.enable_device(serial)
    w, h = size
    config.enable_stream(rs.stream.depth, w, h, rs.format.z16, fps)
    config.enable_stream(rs.stream.color, w, h, rs.format.rgb8, fps)
    try:
        profile = pipeline.start(config)
    except RuntimeError as e:
        raise HardwareError(f"capture realsense: cannot start the camera{' ' + serial if serial else ''} at {w}x{h} "
                            f"{fps} fps ({e}); check it is connected (twinframe doctor) and supports that mode") from None
    try:
        device = profile.get_device()
        scale_m = float(device.first_depth_sensor().get_depth_scale())     # metres per raw unit
        align = rs.align(rs.stream.color)
        frames = None
        for _ in range(max(warmup_frames, 0) + 1):
            frames = align.process(pipeline.wait_for_frames(int(timeout_s * 1000)))
        depth, color = frames.get_depth_frame(), frames.get_color_frame()
        if not depth or not color:
            raise HardwareError("capture realsense: the camera sent no depth or colour frame; try again or reconnect it")
        i = color.profile.as_video_stream_profile().intrinsics
        return RealSenseFrame(np.asanyarray(depth.get_data()).astype(np.uint16).copy(),
                              np.asanyarray(color.get_data()).astype(np.uint8).copy(),
                              (float(i.fx), float(i.fy), float(i.ppx), float(i.ppy), int(i.width), int(i.height)),
                              1.0 / scale_m, str(device.get_info(rs.camera_info.serial_number)))
    except RuntimeError as e:
        raise HardwareError(f"capture realsense: no frame within {timeout_s:g} s ({e}); check the USB connection") from None
    finally:
        pipeline.stop()
