"""Reading user point clouds: formats, non-finite points dropped and counted, clear errors."""
from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from twinframe.core.artifacts import PointCloud
from twinframe.core.errors import ConfigError
from twinframe.tasks.cloud_io import load_point_cloud


def _points(n: int = 50, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-0.1, 0.1, (n, 3)) + [0.0, 0.0, 0.5]


def test_binary_ply_written_by_twinframe_keeps_colours_and_drops_nonfinite(tmp_path):
    pts = _points()
    pts[3] = np.nan
    pts[7, 2] = np.inf
    colors = np.full((len(pts), 3), 200, np.uint8)
    path = tmp_path / "capture.ply"
    path.write_bytes(PointCloud(pts, colors=colors, labels=np.zeros(len(pts), np.int32)).ply())
    cloud, dropped = load_point_cloud(path)
    assert dropped == 2
    assert cloud.points.shape == (48, 3)
    np.testing.assert_allclose(cloud.points, np.delete(pts, [3, 7], axis=0))
    assert cloud.colors is not None and (cloud.colors == 200).all()


def test_ascii_ply_with_nan_and_inf_and_big_endian_ply(tmp_path):
    text = ("ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n"
            "property float nx\nproperty float ny\nproperty float nz\nend_header\n"
            "0.1 0.2 0.3 0 0 1\nnan 1 1 0 0 1\ninf 1 2 0 0 1\n")
    (tmp_path / "a.ply").write_text(text)
    cloud, dropped = load_point_cloud(tmp_path / "a.ply")
    assert dropped == 2
    np.testing.assert_allclose(cloud.points, [[0.1, 0.2, 0.3]], rtol=1e-6)
    np.testing.assert_allclose(cloud.normals, [[0, 0, 1]])
    pts = _points(5).astype(">f4")
    header = b"ply\nformat binary_big_endian 1.0\nelement vertex 5\nproperty float x\nproperty float y\nproperty float z\nend_header\n"
    (tmp_path / "b.ply").write_bytes(header + pts.tobytes())
    cloud, dropped = load_point_cloud(tmp_path / "b.ply")
    assert dropped == 0
    np.testing.assert_allclose(cloud.points, pts.astype(np.float64), rtol=1e-6)


def test_pcd_xyz_and_npy(tmp_path):
    pts = _points()
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    o3d.io.write_point_cloud(str(tmp_path / "c.pcd"), pcd)
    cloud, dropped = load_point_cloud(tmp_path / "c.pcd")
    assert (len(cloud.points), dropped) == (50, 0)
    rgb = np.random.default_rng(1).integers(0, 255, (len(pts), 3))
    np.savetxt(tmp_path / "c.xyz", np.concatenate([pts, rgb], axis=1))
    cloud, dropped = load_point_cloud(tmp_path / "c.xyz")
    assert cloud.normals is None and cloud.colors is not None
    np.testing.assert_array_equal(cloud.colors, rgb)
    arr = pts.copy()
    arr[0] = np.nan
    np.save(tmp_path / "c.npy", arr)
    cloud, dropped = load_point_cloud(tmp_path / "c.npy")
    assert (len(cloud.points), dropped) == (49, 1)
    normals = np.tile([0.0, 0.0, 1.0], (len(pts), 1))
    np.save(tmp_path / "n.npy", np.concatenate([pts, normals], axis=1))
    cloud, _ = load_point_cloud(tmp_path / "n.npy")
    assert cloud.normals is not None and cloud.colors is None


@pytest.mark.parametrize("name, content, words", [
    ("missing.ply", None, "does not exist"),
    ("cloud.obj", "v 0 0 0\n", "suffix '.obj'"),
    ("empty.xyz", "", "holds 0 points"),
    ("nan.xyz", "nan nan nan\nnan 1 1\n", "none has finite"),
    ("bad.ply", "garbage", "not a PLY"),
    ("ragged.xyz", "1 2 3\n1 2\n", "same columns"),
    ("words.xyz", "1 2 x\n", "not a number"),
    ("five.xyz", "1 2 3 4 5\n", "has 5 columns"),
])
def test_bad_files_raise_config_error_naming_the_problem(tmp_path, name, content, words):
    path = tmp_path / name
    if content is not None:
        path.write_text(content)
    with pytest.raises(ConfigError, match=words):
        load_point_cloud(path)
