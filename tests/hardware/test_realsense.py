"""The RealSense backend: against a stand-in SDK (the conversion of frames, intrinsics and depth scale), and against a
real camera when one is connected (skipped otherwise)."""
from __future__ import annotations

import sys
import types

import numpy as np
import pytest

from twinframe.core.errors import ConfigError, HardwareError
from twinframe.hardware import realsense
from twinframe.tasks.depth_image import load_depth_image, read_intrinsics


def _fake_sdk(depth: np.ndarray, color: np.ndarray, devices=1, start_error=None):
    """A module with the parts of pyrealsense2 the backend uses, serving one fixed frame."""
    rs = types.ModuleType("pyrealsense2")
    rs.stream = types.SimpleNamespace(depth="depth", color="color")
    rs.format = types.SimpleNamespace(z16="z16", rgb8="rgb8")
    rs.camera_info = types.SimpleNamespace(name="name", serial_number="serial")
    h, w = depth.shape
    intr = types.SimpleNamespace(fx=600.0, fy=601.0, ppx=319.5, ppy=239.5, width=w, height=h)

    class Frame:
        def __init__(self, data):
            self.data = data
            self.profile = types.SimpleNamespace(as_video_stream_profile=lambda: types.SimpleNamespace(intrinsics=intr))

        def get_data(self):
            return self.data

        def __bool__(self):
            return True

    class Device:
        def get_info(self, what):
            return {"name": "Intel RealSense D435", "serial": "123456"}[what]

        def first_depth_sensor(self):
            return types.SimpleNamespace(get_depth_scale=lambda: 0.001)

    class Pipeline:
        stopped = False

        def start(self, config):
            if start_error:
                raise RuntimeError(start_error)
            return types.SimpleNamespace(get_device=Device)

        def wait_for_frames(self, timeout_ms):
            return "frames"

        def stop(self):
            Pipeline.stopped = True

    rs.pipeline = Pipeline
    rs.config = lambda: types.SimpleNamespace(enable_stream=lambda *a: None, enable_device=lambda s: None)
    rs.align = lambda to: types.SimpleNamespace(process=lambda f: types.SimpleNamespace(
        get_depth_frame=lambda: Frame(depth), get_color_frame=lambda: Frame(color)))
    rs.context = lambda: types.SimpleNamespace(query_devices=lambda: [Device()] * devices)
    return rs, Pipeline


def test_a_frame_becomes_files_the_depth_input_reads(tmp_path, monkeypatch):
    rng = np.random.default_rng(0)
    depth = rng.integers(400, 900, (48, 64)).astype(np.uint16)
    depth[:5] = 0
    color = rng.integers(0, 255, (48, 64, 3)).astype(np.uint8)
    rs, pipeline = _fake_sdk(depth, color)
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    frame = realsense.capture_frame()
    assert frame.depth_scale == pytest.approx(1000.0) and frame.serial == "123456" and pipeline.stopped
    intr_path = frame.save(tmp_path / "d.png", tmp_path / "c.png")
    intr = read_intrinsics(intr_path)
    assert (intr.fx, intr.fy, intr.cx, intr.cy, intr.width, intr.height) == (600.0, 601.0, 319.5, 239.5, 64, 48)
    cloud = load_depth_image(tmp_path / "d.png", intr, color_path=tmp_path / "c.png", depth_scale=frame.depth_scale)
    assert len(cloud.points) == int((depth > 0).sum())
    assert cloud.points[:, 2].min() == pytest.approx(depth[depth > 0].min() / 1000.0)
    assert sorted(map(tuple, cloud.colors))[:3] == sorted(map(tuple, color[depth > 0]))[:3]


def test_status_names_the_camera_or_says_none(monkeypatch):
    rs, _ = _fake_sdk(np.zeros((2, 2), np.uint16), np.zeros((2, 2, 3), np.uint8))
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    ok, detail = realsense.status()
    assert ok and "D435 #123456" in detail
    rs, _ = _fake_sdk(np.zeros((2, 2), np.uint16), np.zeros((2, 2, 3), np.uint8), devices=0)
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    assert realsense.status() == (False, "pyrealsense2 installed; no RealSense camera connected")


def test_a_camera_that_does_not_start_is_a_hardware_error(monkeypatch):
    rs, _ = _fake_sdk(np.zeros((2, 2), np.uint16), np.zeros((2, 2, 3), np.uint8), start_error="No device connected")
    monkeypatch.setitem(sys.modules, "pyrealsense2", rs)
    with pytest.raises(HardwareError, match=r"cannot start the camera .*\(No device connected\); check it is connected \(twinframe doctor\)"):
        realsense.capture_frame()


def test_without_the_sdk_the_extra_is_named(monkeypatch):
    monkeypatch.setitem(sys.modules, "pyrealsense2", None)              # import fails as when not installed
    assert realsense.status()[0] is False and "twinframe[realsense]" in realsense.status()[1]
    with pytest.raises(ConfigError, match=r"pip install 'twinframe\[realsense\]'"):
        realsense.capture_frame()


def test_a_real_camera_gives_one_aligned_frame(tmp_path):
    pytest.importorskip("pyrealsense2")
    ok, detail = realsense.status()
    if not ok:
        pytest.skip(f"no RealSense camera: {detail}")
    frame = realsense.capture_frame()
    assert frame.depth.dtype == np.uint16 and frame.depth.shape == frame.color.shape[:2]
    assert (frame.depth > 0).mean() > 0.1 and frame.depth_scale > 0
