"""A user's twin mesh (twin.mesh): reading PLY/OBJ/STL/GLB, the feature region from marked points and its frame,
and the errors that name the field and what to do."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from twinframe.core.artifacts import Mesh
from twinframe.core.errors import ConfigError
from twinframe.tasks.mesh_io import UserTwinMesh, load_twin_mesh
from twinframe.tasks.models.offline.user_twin import RegionSettings, user_tool
from twinframe.tasks.shapes.catalog import make_object

REGION = RegionSettings(max_point_offset_m=0.005, feature_radius_m=0.003, flat_angle_deg=10.0)


def _angle_deg(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1.0, 1.0))))


def _marked_points(obj, key: str) -> np.ndarray:
    """Points a person would mark on a family's feature: on its face, round its rim, along its edge, at its tip."""
    f = obj.features[key]
    T = f.feature2object
    if f.feature_type == "vertex":
        return T[:3, 3][None, :]
    tm = trimesh.Trimesh(obj.vertices, obj.faces, process=False)
    on_part = np.all(obj.part[obj.faces] == f.part, axis=1)
    if f.feature_type == "edge":                      # the outermost of the edge part's surface, along its line
        pts, _ = trimesh.sample.sample_surface(trimesh.Trimesh(obj.vertices, obj.faces[on_part]), 400, seed=0)
        return pts[np.argsort(-(pts - T[:3, 3]) @ T[:3, 2])[:8]]
    if key == "opening":                              # round the rim, in the air-side plane
        a = np.linspace(0, 2 * np.pi, 6, endpoint=False)
        r = f.extent_m / 2
        return T[:3, 3] + r * (np.cos(a)[:, None] * T[:3, 0] + np.sin(a)[:, None] * T[:3, 1])
    facing = on_part & (tm.face_normals @ T[:3, 2] > np.cos(np.radians(20)))
    pts, _ = trimesh.sample.sample_surface(trimesh.Trimesh(obj.vertices, obj.faces[facing]), 6, seed=0)
    return pts


def _user(obj, points, name="tool.ply") -> UserTwinMesh:
    return UserTwinMesh(Mesh(obj.vertices, obj.faces, np.zeros(len(obj.vertices), np.int64)),
                        np.asarray(points, np.float64), name, "m")


@pytest.mark.parametrize("category, key", [("hammer", "striking_face"), ("mug", "opening"), ("mug", "bottom"),
                                           ("screwdriver", "tip"), ("knife", "cutting_edge"),
                                           ("power_drill", "chuck_tip"), ("spatula", "blade")])
def test_marked_points_on_a_family_mesh_give_the_familys_own_feature_frame(category, key):
    obj = make_object(category)
    truth = obj.features[key]
    tool = user_tool(_user(obj, _marked_points(obj, key)), category, key, truth.feature_type, key, REGION)
    got = tool.features[key].feature2object
    assert np.linalg.norm(got[:3, 3] - truth.feature2object[:3, 3]) < 0.0015
    assert _angle_deg(got[:3, 2], truth.feature2object[:3, 2]) < 3.0
    assert tool.part_names == {0: "user_body", 1: "user_feature"} and tool.features[key].part == 1
    feature_faces = np.all(tool.part[tool.faces] == 1, axis=1)
    assert 0 < feature_faces.sum() < len(tool.faces)
    assert not np.any(np.all(tool.part[tool.faces] == 0, axis=1) & feature_faces)   # parts share no vertices


def test_a_rim_is_an_opening_with_its_origin_in_the_air_at_the_circle_centre():
    mug = make_object("mug")
    tool = user_tool(_user(mug, _marked_points(mug, "opening")), "mug", "opening", "plane", "opening", REGION)
    f = tool.features["opening"]
    assert np.allclose(f.feature2object[:3, 3], [0, 0, mug.features["opening"].feature2object[2, 3]], atol=1e-3)
    assert f.feature2object[2, 2] > 0.999                                   # z out of the opening, up
    assert abs(f.extent_m - mug.features["opening"].extent_m) < 0.002


@pytest.mark.parametrize("suffix", [".ply", ".obj", ".stl", ".glb"])
def test_every_mesh_format_reads_to_the_same_surface(tmp_path, suffix):
    hammer = make_object("hammer")
    path = tmp_path / f"hammer{suffix}"
    trimesh.Trimesh(hammer.vertices, hammer.faces).export(path)
    user = load_twin_mesh(path, "m", [[0.056, 0.0, 0.3]])
    area = trimesh.Trimesh(user.mesh.vertices, user.mesh.faces).area
    assert abs(area - trimesh.Trimesh(hammer.vertices, hammer.faces).area) < 1e-6
    assert user.source == path.name and user.feature_points.shape == (1, 3)


def test_a_glb_scene_of_several_pieces_is_concatenated_with_its_node_transforms(tmp_path):
    head, handle = trimesh.creation.box((0.1, 0.03, 0.03)), trimesh.creation.cylinder(0.012, 0.3)
    scene = trimesh.Scene()
    scene.add_geometry(handle, node_name="handle")
    scene.add_geometry(head, node_name="head", transform=trimesh.transformations.translation_matrix((0, 0, 0.15)))
    path = tmp_path / "hammer.glb"
    scene.export(path)
    user = load_twin_mesh(path)
    assert len(user.mesh.faces) == len(head.faces) + len(handle.faces)
    assert np.isclose(user.mesh.vertices[:, 2].max(), 0.165, atol=1e-6)      # the head moved up by its node


def test_units_scale_the_mesh_and_the_points_alike(tmp_path):
    hammer = make_object("hammer")
    path = tmp_path / "hammer_mm.stl"
    trimesh.Trimesh(hammer.vertices * 1000, hammer.faces).export(path)
    user = load_twin_mesh(path, "mm", [[56.0, 0.0, 300.0]])
    assert np.allclose(user.feature_points, [[0.056, 0.0, 0.3]])
    assert np.isclose(np.ptp(user.mesh.vertices[:, 2]), np.ptp(hammer.vertices[:, 2]), atol=1e-6)
    as_metres = load_twin_mesh(path, "m", [[56.0, 0.0, 300.0]])
    with pytest.raises(ConfigError, match=r"looks like millimetres: set twin.mesh_units: mm"):
        user_tool(as_metres, "hammer", "striking_face", "plane", "striking face", REGION)


def test_feature_points_from_a_file(tmp_path):
    hammer = make_object("hammer")
    mesh_path = tmp_path / "hammer.ply"
    trimesh.Trimesh(hammer.vertices, hammer.faces).export(mesh_path)
    (tmp_path / "face.json").write_text('{"feature_points": [[0.056, 0.0, 0.3], [0.056, 0.008, 0.3]]}')
    (tmp_path / "face.xyz").write_text("0.056 0.0 0.3\n0.056 0.008 0.3\n")
    for name in ("face.json", "face.xyz"):
        assert load_twin_mesh(mesh_path, "m", tmp_path / name).feature_points.shape == (2, 3)
    (tmp_path / "broken.yaml").write_text("feature_points: [[0.056, 0.0\n")
    with pytest.raises(ConfigError, match=r"twin.feature_points: could not read 'broken.yaml'"):
        load_twin_mesh(mesh_path, "m", tmp_path / "broken.yaml")


def test_a_missing_file_names_twin_mesh(tmp_path):
    with pytest.raises(ConfigError, match=r"twin.mesh: file .*nope.obj.* does not exist"):
        load_twin_mesh(tmp_path / "nope.obj")


def test_a_file_that_is_not_a_mesh_is_refused_naming_the_field(tmp_path):
    text = tmp_path / "notes.obj"
    text.write_text("this is a shopping list, not a mesh\n")
    with pytest.raises(ConfigError, match=r"twin.mesh: 'notes.obj' is not a triangle mesh"):
        load_twin_mesh(text)
    cloud = tmp_path / "cloud.ply"                        # a point cloud: vertices but no faces
    trimesh.PointCloud(np.random.default_rng(0).normal(size=(100, 3))).export(cloud)
    with pytest.raises(ConfigError, match=r"a point cloud is not a twin"):
        load_twin_mesh(cloud)
    with pytest.raises(ConfigError, match=r"twin.mesh: 'hammer.fbx' has suffix '.fbx'"):
        (tmp_path / "hammer.fbx").write_bytes(b"x")
        load_twin_mesh(tmp_path / "hammer.fbx")


def test_points_far_from_the_mesh_are_refused_with_the_point_and_the_distance():
    hammer = make_object("hammer")
    user = _user(hammer, [[0.056, 0.0, 0.3], [0.056, 0.0, 0.35]])
    with pytest.raises(ConfigError, match=r"twin.feature_points: point 1 \[0.056, 0.0, 0.35\] lies [0-9.]+ mm from "
                                          r"the surface .*max_point_offset_m.*twin.mesh_units: m"):
        user_tool(user, "hammer", "striking_face", "plane", "striking face", REGION)


def test_no_points_marked_on_a_mesh_whose_feature_geometry_cannot_tell_asks_for_twin_feature_points():
    mallet = trimesh.util.concatenate([trimesh.creation.box((0.02, 0.02, 0.25)),        # a handle along z and a
                                       trimesh.creation.box((0.1, 0.03, 0.03)).apply_translation((0, 0, 0.14))])
    user = UserTwinMesh(Mesh(mallet.vertices, mallet.faces, np.zeros(len(mallet.vertices), np.int64)),
                        np.zeros((0, 3)), "mallet.stl", "m")        # head with two equal faces across it
    with pytest.raises(ConfigError, match=r"cannot tell the striking face \(plane\) on 'mallet.stl' .* about equally "
                                          r"likely .* at \[-?0.05, .*Mark the right one with twin.feature_points"):
        user_tool(user, "hammer", "striking_face", "plane", "striking face", REGION)


def test_a_region_that_is_the_whole_mesh_leaves_no_feature_to_tell_apart():
    box = trimesh.creation.box((0.05, 0.05, 0.05))
    user = UserTwinMesh(Mesh(box.vertices, box.faces, np.zeros(len(box.vertices), np.int64)),
                        np.array([[0.025, 0.0, 0.0]]), "box.stl", "m")
    wide = RegionSettings(max_point_offset_m=0.005, feature_radius_m=0.2, flat_angle_deg=10.0)
    with pytest.raises(ConfigError, match=r"covers all 12 faces .* mark only the tip"):
        user_tool(user, "thing", "tip", "vertex", "tip", wide)


def test_the_artifact_round_trips_through_its_bytes():
    hammer = make_object("hammer")
    user = _user(hammer, [[0.056, 0.0, 0.3]])
    back = UserTwinMesh.from_parts(user.parts())
    assert back.parts() == user.parts() and back.source == "tool.ply"


def test_a_twin_backend_that_draws_its_own_images_refuses_a_twin_mesh():
    from types import SimpleNamespace

    from twinframe.core.artifacts import TaskSpec
    from twinframe.tasks.twin import TwinConfig, make_twins

    spec = TaskSpec(request="r", task_id="hammer_nail", tool="hammer", target="nail", action="hammering",
                    feature="striking face", feature_key="striking_face", feature_type="plane", image_prompt="p",
                    detection_query="q")
    drawing = SimpleNamespace(settings=SimpleNamespace(kind="openai"), make_twins=lambda spec, cfg: None)
    with pytest.raises(ConfigError, match=r"twin.mesh: the openai twin backend draws its own images.*procedural"):
        make_twins(spec, TwinConfig(), drawing, user=_user(make_object("hammer"), [[0.056, 0.0, 0.3]]))


def _coarse_cup(domed_double_bottom: bool = False) -> trimesh.Trimesh:
    """An open cup 90 mm tall whose wall is one strip of faces from its rim to its foot (as coarse CAD and
    low-poly meshes are); with domed_double_bottom its underside bulges 0.6 mm and its faces are doubled with the
    other winding (a mesh of double-sided faces)."""
    wall = trimesh.creation.annulus(r_min=0.036, r_max=0.04, height=0.09, sections=32)
    wall.apply_translation([0, 0, 0.045])
    base = trimesh.creation.cylinder(radius=0.04, height=0.006, sections=32)
    base.apply_translation([0, 0, 0.003])
    parts = [wall, base]
    if domed_double_bottom:
        base = trimesh.Trimesh(*trimesh.remesh.subdivide_to_size(base.vertices, base.faces, 0.004), process=False)
        v = np.array(base.vertices)
        bot = v[:, 2] < 1e-6
        v[bot, 2] = -0.0006 * (1 - (np.linalg.norm(v[bot, :2], axis=1) / 0.04) ** 2)
        base = trimesh.Trimesh(v, base.faces, process=False)
        under = base.faces[base.triangles_center[:, 2] < 1e-6]
        parts = [wall, base, trimesh.Trimesh(base.vertices, under[:, ::-1], process=False)]
    return trimesh.util.concatenate(parts)


def _mesh_user(tm: trimesh.Trimesh, points=()) -> UserTwinMesh:
    v = np.asarray(tm.vertices, np.float64)
    return UserTwinMesh(Mesh(v, np.asarray(tm.faces), np.zeros(len(v), np.int64)),
                        np.asarray(points, np.float64).reshape(-1, 3), "cup.stl", "m")


@pytest.mark.parametrize("marked", [True, False])
def test_a_rim_on_a_coarse_wall_is_a_band_at_the_rim_not_the_whole_wall(marked):
    # a wall face that reaches from the rim to the foot touches the rim's band; were it the opening's part, the
    # twin images would show the whole wall as the opening and its frame would be fitted to the wall
    a = np.linspace(0, 2 * np.pi, 8, endpoint=False)
    rim = np.stack([0.038 * np.cos(a), 0.038 * np.sin(a), np.full_like(a, 0.09)], 1) if marked else ()
    tool = user_tool(_mesh_user(_coarse_cup(), rim), "cup", "opening", "plane", "opening", REGION)
    T = tool.features["opening"].feature2object
    assert np.allclose(T[:3, 3], [0, 0, 0.09], atol=1e-3) and T[2, 2] > 0.999
    depth = (T[:3, 3] - tool.vertices[tool.part == 1]) @ T[:3, 2]
    assert depth.max() < 0.012                        # a band of about twice feature_radius_m below the rim
    assert np.any(tool.part == 0) and ((T[:3, 3] - tool.vertices[tool.part == 0]) @ T[:3, 2]).max() > 0.08


def test_a_doubled_underside_is_the_foot_not_body_at_the_level_it_stands_on():
    # the faces doubled under a slightly domed bottom lie a little beyond the support plane's centre; as body they
    # would be the tool's surface nearest the table, and the twin images would show the body as the bottom
    tool = user_tool(_mesh_user(_coarse_cup(domed_double_bottom=True)), "cup", "bottom", "plane", "bottom", REGION)
    T = tool.features["bottom"].feature2object
    assert T[2, 2] < -0.999 and np.linalg.norm(T[:2, 3]) < 0.002
    height = (tool.vertices - T[:3, 3]) @ -T[:3, 2]
    assert height[tool.part == 0].min() > 0.003       # no body at the level it stands on
