"""The feature found on a user's twin mesh with no points marked (twin.mesh without twin.feature_points): on the
built-in families exported to a file, as a user would bring them, and on real-dev meshes when ../shared is here."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import trimesh

from twinframe.core.errors import ConfigError
from twinframe.tasks.mesh_io import load_twin_mesh
from twinframe.tasks.models.offline.user_twin import RegionSettings, user_tool
from twinframe.tasks.shapes.catalog import make_object

REGION = RegionSettings(max_point_offset_m=0.005, feature_radius_m=0.003, flat_angle_deg=10.0)
REAL_DEV = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real-dev"


def _angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


@pytest.mark.parametrize("category, key", [
    ("hammer", "striking_face"), ("mug", "opening"), ("mug", "bottom"), ("bowl", "opening"), ("cup", "bottom"),
    ("screwdriver", "tip"), ("knife", "cutting_edge"), ("frying_pan", "cooking_surface"),
    ("plate", "serving_surface"), ("salt_shaker", "dispensing_top"), ("pliers", "jaw_tips"),
])
def test_a_family_exported_to_a_file_gets_its_own_feature_frame_without_marked_points(tmp_path, category, key):
    obj = make_object(category)
    path = tmp_path / f"{category}.obj"
    trimesh.Trimesh(obj.vertices, obj.faces).export(path)
    truth = obj.features[key]
    tool = user_tool(load_twin_mesh(path), category, key, truth.feature_type, key, REGION)
    got = tool.features[key].feature2object
    assert np.linalg.norm(got[:3, 3] - truth.feature2object[:3, 3]) < max(0.005, 0.1 * truth.extent_m)
    assert _angle_deg(got[:3, 2], truth.feature2object[:3, 2]) < 10.0


@pytest.mark.parametrize("category, key", [("spatula", "blade"), ("wrench", "head_face")])
def test_a_flat_tool_whose_two_faces_are_alike_is_refused_with_the_candidates_centres(category, key):
    obj = make_object(category)
    from twinframe.core.artifacts import Mesh
    from twinframe.tasks.mesh_io import UserTwinMesh
    user = UserTwinMesh(Mesh(obj.vertices, obj.faces, np.zeros(len(obj.vertices), np.int64)), np.zeros((0, 3)),
                        f"{category}.ply", "mm")                    # centres listed in the file's units
    with pytest.raises(ConfigError, match=r"about equally likely .* at \[[-0-9.]+, [-0-9.]+, [-0-9.]+\] \(score .*"
                                          r"twin.feature_points") as err:
        user_tool(user, category, key, "plane", key, REGION)
    centres = [json.loads(m) for m in __import__("re").findall(r"at (\[[^\]]+\])", str(err.value))]
    assert max(abs(c) for c in np.ravel(centres)) > 1.0             # millimetres, not metres


def _real(category: str):
    if not (REAL_DEV / "frames.json").is_file():
        pytest.skip("the real-dev meshes of ../shared are not here")
    return [e for e in json.loads((REAL_DEV / "frames.json").read_text()) if e["category"] == category]


@pytest.mark.slow
@pytest.mark.parametrize("category", ["hammer", "mug", "screwdriver"])
def test_real_dev_meshes_get_the_annotated_feature_or_a_refusal_never_a_wrong_one(category):
    import open3d as o3d

    from twinframe.core.artifacts import Mesh
    from twinframe.tasks.mesh_io import UserTwinMesh
    right = 0
    for e in _real(category)[:6]:
        m = o3d.io.read_triangle_mesh(str(REAL_DEV / e["local_path"]))
        v = np.asarray(m.vertices, np.float64) * e["scale"]
        user = UserTwinMesh(Mesh(v, np.asarray(m.triangles, np.int64), np.zeros(len(v), np.int64)),
                            np.zeros((0, 3)), Path(e["local_path"]).name, "m")
        key = e["id"].split("__", 1)[1]
        try:
            tool = user_tool(user, category, key, e["feature_type"], key, REGION)
        except ConfigError as exc:
            assert "twin.feature_points" in str(exc)
            continue
        got = tool.features[key].feature2object
        frames = [e["frame"], *(e.get("alt_frames") or [])]
        assert any(np.linalg.norm(got[:3, 3] - f["origin"]) <= max(0.005, 0.1 * e["feature_size_m"])
                   and _angle_deg(got[:3, 2], f["z_axis"]) <= 10 for f in frames), e["id"]
        right += 1
    assert right >= 3
