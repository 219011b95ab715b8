"""Capture from a file and from an image server on loopback; clear failures."""
import numpy as np
import pytest

from twinframe.core.errors import ConfigError, HardwareError
from twinframe.hardware.camera import capture_image, read_image_server
from twinframe.hardware.simulator import ImageServer
from twinframe.tasks.simulate.wheel_images import WheelImageParams, jpeg_bytes, render_wheel


@pytest.fixture(scope="module")
def picture():
    img, _ = render_wheel(WheelImageParams(width=160, height=120, centre_px=(80, 60), radius_px=50))
    return img


def test_file_and_server_give_the_same_picture(picture, tmp_path):
    data = jpeg_bytes(picture, 90)
    path = tmp_path / "wheel.jpg"
    path.write_bytes(data)
    from_file = capture_image(str(path))
    with ImageServer(data) as srv:
        host, port = srv.address
        from_server = capture_image(f"{host}:{port}", timeout_s=2)
    assert from_file.shape == (120, 160, 3) and np.array_equal(from_file, from_server)
    assert np.abs(from_file.astype(int) - picture).mean() < 8        # JPEG


def test_missing_file_and_bad_bytes(tmp_path):
    with pytest.raises(ConfigError, match="does not exist"):
        capture_image(tmp_path / "none.jpg")
    bad = tmp_path / "bad.jpg"
    bad.write_bytes(b"not a picture")
    with pytest.raises(ConfigError, match="not a picture"):
        capture_image(bad)


def test_server_failures_are_hardware_errors():
    with ImageServer(b"") as srv:
        host, port = srv.address
        with pytest.raises(HardwareError, match="closed without sending"):
            read_image_server(host, port, timeout_s=2)
    with pytest.raises(HardwareError, match="cannot connect"):
        read_image_server(host, port, timeout_s=1)
