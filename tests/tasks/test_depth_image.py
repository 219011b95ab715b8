"""Depth images in: a 16-bit PNG (and colour) with pinhole intrinsics becomes the same cloud as the depth says."""
from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from twinframe.core.errors import ConfigError
from twinframe.flows import api
from twinframe.tasks.depth_image import (
    PinholeIntrinsics,
    depth_png_bytes,
    intrinsics_from_mapping,
    load_depth_image,
    read_intrinsics,
)
from twinframe.tasks.simulate.scene import depth_to_points

INTR = PinholeIntrinsics(fx=180.0, fy=182.0, cx=63.5, cy=47.5, width=128, height=96)


def _depth(seed: int) -> np.ndarray:
    """(96, 128) metres: a tilted plane 0.5-0.9 m away with a box in front, holes where the sensor saw nothing."""
    rng = np.random.default_rng(seed)
    v, u = np.mgrid[0:96, 0:128]
    d = 0.5 + 0.003 * v + rng.uniform(0, 0.001, (96, 128))
    d[30:60, 40:80] -= 0.12
    d[rng.random(d.shape) < 0.05] = 0.0
    return d


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_depth_png_becomes_the_cloud_the_depth_gives(tmp_path, seed):
    depth = _depth(seed)
    path = tmp_path / "depth.png"
    path.write_bytes(depth_png_bytes(depth))
    cloud = load_depth_image(path, INTR)
    expected = depth_to_points(np.rint(depth * 1000) / 1000, INTR.matrix())
    assert cloud.points.shape == expected.shape
    got = cloud.points[np.lexsort(cloud.points.T)]
    want = expected[np.lexsort(expected.T)]
    assert np.abs(got - want).max() < 1e-6                      # millimetre depths, Open3D's own projection


def test_colour_is_carried_and_far_returns_are_truncated(tmp_path):
    depth = _depth(3)
    (tmp_path / "d.png").write_bytes(depth_png_bytes(depth))
    colour = np.zeros((96, 128, 3), np.uint8)
    colour[:, :, 2] = 200                                       # BGR on disk: red
    cv2.imwrite(str(tmp_path / "c.png"), colour)
    cloud = load_depth_image(tmp_path / "d.png", INTR, color_path=tmp_path / "c.png", depth_trunc_m=0.7)
    assert cloud.colors is not None and len(cloud.colors) == len(cloud.points)
    assert (cloud.colors[:, 0] == 200).all() and (cloud.colors[:, 1:] == 0).all()
    assert cloud.points[:, 2].max() <= 0.7 + 1e-9
    assert len(cloud.points) < (depth > 0).sum()


def test_open3d_intrinsics_json_is_read(tmp_path):
    import open3d as o3d

    pin = o3d.camera.PinholeCameraIntrinsic(128, 96, 180.0, 182.0, 63.5, 47.5)
    o3d.io.write_pinhole_camera_intrinsic(str(tmp_path / "intr.json"), pin)
    assert read_intrinsics(tmp_path / "intr.json") == INTR
    (tmp_path / "mine.json").write_text(json.dumps(INTR.open3d_dict()))
    assert read_intrinsics(tmp_path / "mine.json") == INTR


def test_eight_bit_depth_is_refused_naming_the_field(tmp_path):
    cv2.imwrite(str(tmp_path / "d8.png"), np.full((96, 128), 120, np.uint8))
    with pytest.raises(ConfigError, match=r"real_object.depth: .*uint8.*16-bit"):
        load_depth_image(tmp_path / "d8.png", INTR)


def test_all_zero_depth_is_refused(tmp_path):
    (tmp_path / "z.png").write_bytes(depth_png_bytes(np.zeros((96, 128))))
    with pytest.raises(ConfigError, match="real_object.depth: .*all zeros"):
        load_depth_image(tmp_path / "z.png", INTR)


def test_sizes_must_match(tmp_path):
    (tmp_path / "d.png").write_bytes(depth_png_bytes(_depth(0)))
    cv2.imwrite(str(tmp_path / "c.png"), np.zeros((48, 64, 3), np.uint8))
    with pytest.raises(ConfigError, match=r"real_object.color: .*64x48.*128x96"):
        load_depth_image(tmp_path / "d.png", INTR, color_path=tmp_path / "c.png")
    wrong = PinholeIntrinsics(180.0, 182.0, 63.5, 47.5, 640, 480)
    with pytest.raises(ConfigError, match=r"real_object.intrinsics: .*640x480.*128x96"):
        load_depth_image(tmp_path / "d.png", wrong)


def test_bad_intrinsics_are_refused():
    with pytest.raises(ConfigError, match="missing cy"):
        intrinsics_from_mapping({"fx": 1, "fy": 1, "cx": 0, "width": 4, "height": 4})


def _config(tmp_path, real_object: str):
    cfg = tmp_path / "run.yaml"
    cfg.write_text("flow: feature\ntask: please put a nail in the wall\nreal_object:\n" + real_object)
    return api.load(cfg)


def test_config_needs_intrinsics_with_a_depth_image(tmp_path):
    with pytest.raises(ConfigError, match="real_object.intrinsics is missing"):
        _config(tmp_path, "  depth: d.png\n")


def test_config_takes_exactly_one_capture(tmp_path):
    with pytest.raises(ConfigError, match="exactly one of real_object.point_cloud .* got both"):
        _config(tmp_path, "  depth: d.png\n  point_cloud: c.ply\n  intrinsics: i.json\n")
    with pytest.raises(ConfigError, match="got neither"):
        _config(tmp_path, "  depth_scale: 1000\n")


def test_config_resolves_depth_paths_and_reads_pick(tmp_path):
    loaded = _config(tmp_path, "  depth: data/d.png\n  intrinsics: data/i.json\n  pick: {point: [0.1, 0.0, 0.5]}\n")
    ro = loaded.cfg.real_object
    assert ro.depth == (tmp_path / "data" / "d.png").resolve() and ro.intrinsics == (tmp_path / "data" / "i.json").resolve()
    assert ro.pick.point == (0.1, 0.0, 0.5)
    inline = _config(tmp_path, "  depth: d.png\n  intrinsics: {fx: 1, fy: 1, cx: 0, cy: 0, width: 4, height: 4}\n"
                               "  pick: nearest\n").cfg.real_object
    assert inline.intrinsics.width == 4 and inline.pick == "nearest"
