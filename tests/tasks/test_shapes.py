"""Category meshes: right-handed feature frames on their parts, outward z, variants that differ, determinism."""
import numpy as np
import open3d as o3d
import pytest

from twinframe.core.errors import ConfigError
from twinframe.tasks.shapes.catalog import (
    TARGET_CATEGORIES,
    TOOL_CATEGORIES,
    canonical_params,
    make_object,
    sample_params,
)

TOOL_FEATURES = {"hammer": ["striking_face"], "mug": ["bottom", "opening"], "screwdriver": ["tip"],
                 "knife": ["cutting_edge"], "spatula": ["blade"], "salt_shaker": ["dispensing_top"],
                 "power_drill": ["chuck_tip"], "bowl": ["bottom", "opening"], "cup": ["bottom", "opening"],
                 "glass": ["bottom", "opening"], "pitcher": ["spout"], "spoon": ["scoop"], "ladle": ["scoop"],
                 "frying_pan": ["cooking_surface"], "plate": ["serving_surface", "top"],
                 "wrench": ["head_face", "jaw_opening"], "pliers": ["jaw_tips"],
                 "scissors": ["blade_edge"]}
# feature origins that sit in the air by convention: a rim circle's centre, a wrench's opening (its head disc's
# centre) and the centre of area of the head's face round it, which falls in the opening too
AIR_ORIGINS = {"opening", "scoop", "jaw_opening", "head_face"}
CIRCLE_CENTRES = {"opening", "scoop", "jaw_opening"}


def _part_scene(mesh, part):
    keep = np.all(mesh.part[mesh.faces] == part, axis=1)
    t = o3d.t.geometry.TriangleMesh()
    t.vertex.positions = o3d.core.Tensor(mesh.vertices.astype(np.float32))
    t.triangle.indices = o3d.core.Tensor(mesh.faces[keep].astype(np.int32))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(t)
    return scene


def _all_scene(mesh):
    t = o3d.t.geometry.TriangleMesh()
    t.vertex.positions = o3d.core.Tensor(mesh.vertices.astype(np.float32))
    t.triangle.indices = o3d.core.Tensor(mesh.faces.astype(np.int32))
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(t)
    return scene


def _circle_centre(uv):
    """The centre of the circle through the outermost of (K, 2) points (those within 2% of the farthest from their
    mean), by a least-squares (Kasa) fit: a rim's ring, or a wrench head's disc round its slot."""
    r = np.linalg.norm(uv - uv.mean(0), axis=1)
    rim = uv[r >= 0.98 * r.max()] if (r >= 0.98 * r.max()).sum() >= 8 else uv
    A = np.column_stack([2 * rim, np.ones(len(rim))])
    return np.linalg.lstsq(A, (rim ** 2).sum(1), rcond=None)[0][:2]


def _occupied(scene, pts):
    return scene.compute_occupancy(o3d.core.Tensor(np.asarray(pts, np.float32))).numpy() > 0.5


@pytest.mark.parametrize("category", TOOL_CATEGORIES)
def test_tool_features_are_labelled_right_handed_and_on_their_part(category):
    mesh = make_object(category)
    assert sorted(mesh.features) == sorted(TOOL_FEATURES[category])
    for key, f in mesh.features.items():
        T = f.feature2object
        R = T[:3, :3]
        assert np.allclose(R.T @ R, np.eye(3), atol=1e-9) and np.isclose(np.linalg.det(R), 1.0)
        origin, z = T[:3, 3], T[:3, 2]
        if key in AIR_ORIGINS:
            local = (mesh.vertices[mesh.part == f.part] - origin) @ R
            ring = local[np.abs(local[:, 2]) < 1e-6]
            assert len(ring) >= 16, "the rim plane passes through the rim part"
            if key in CIRCLE_CENTRES:
                assert np.linalg.norm(_circle_centre(ring[:, :2])) < 1e-3, "origin at the rim circle centre"
            assert not _occupied(_all_scene(mesh), [origin + 0.01 * z])[0]
            continue
        d = _part_scene(mesh, f.part).compute_distance(o3d.core.Tensor(origin[None].astype(np.float32))).numpy()[0]
        assert d < 1e-4, f"{key} origin {d * 1000:.2f} mm from its part"
        scene = _all_scene(mesh)
        outside, inside = _occupied(scene, [origin + 0.002 * z, origin - 0.0008 * z])
        assert not outside and inside, f"{key}: z must point out of the material"


@pytest.mark.parametrize("category", TOOL_CATEGORIES + TARGET_CATEGORIES)
def test_parts_are_closed_and_share_no_vertices(category):
    mesh = make_object(category)
    assert mesh.vertices.shape[1] == 3 and mesh.faces.dtype == np.int64
    assert len(mesh.part) == len(mesh.vertices)
    same_part = mesh.part[mesh.faces]
    assert np.all(same_part == same_part[:, :1]), "a face spans two parts"
    for pid in mesh.part_names:
        keep = np.all(mesh.part[mesh.faces] == pid, axis=1)
        edges = np.sort(np.concatenate([mesh.faces[keep][:, [0, 1]], mesh.faces[keep][:, [1, 2]],
                                        mesh.faces[keep][:, [2, 0]]]), axis=1)
        _, counts = np.unique(edges, axis=0, return_counts=True)
        assert np.all(counts == 2), f"{category} part {mesh.part_names[pid]} is not closed"


@pytest.mark.parametrize("category", TOOL_CATEGORIES)
def test_variants_differ_and_are_deterministic(category):
    a = sample_params(category, np.random.default_rng(3), scale_range=(0.9, 1.1), variation=0.15)
    b = sample_params(category, np.random.default_rng(3), scale_range=(0.9, 1.1), variation=0.15)
    c = sample_params(category, np.random.default_rng(4), scale_range=(0.9, 1.1), variation=0.15)
    assert a == b and a != c
    ma, mc = make_object(category, a), make_object(category, c)
    assert np.array_equal(ma.vertices, make_object(category, b).vertices)
    ext_a = np.ptp(ma.vertices, axis=0)
    ext_c = np.ptp(mc.vertices, axis=0)
    assert np.max(np.abs(ext_a / ext_c - 1)) > 0.03, "variants should change the proportions visibly"


def test_hammer_head_length_varies():
    lengths = []
    for seed in range(6):
        m = make_object("hammer", sample_params("hammer", np.random.default_rng(seed), variation=0.15))
        head = m.vertices[m.part != m.part_id("handle")]
        lengths.append(np.ptp(head[:, 0]))
    assert np.ptp(lengths) / np.mean(lengths) > 0.1


def test_transformed_moves_features_with_vertices():
    mesh = make_object("mug")
    T = np.eye(4)
    T[:3, :3] = np.array([[0, -1, 0], [1, 0, 0], [0, 0, 1.0]])
    T[:3, 3] = [0.1, 0.2, 0.3]
    moved = mesh.transformed(T)
    assert np.allclose(moved.vertices, mesh.vertices @ T[:3, :3].T + T[:3, 3])
    assert np.allclose(moved.features["opening"].feature2object, T @ mesh.features["opening"].feature2object)


def test_scale_multiplies_lengths_only():
    p = canonical_params("power_drill") | {"scale": 2.0}
    big, small = make_object("power_drill", p), make_object("power_drill")
    assert np.allclose(np.ptp(big.vertices, axis=0), 2 * np.ptp(small.vertices, axis=0))


def test_unknown_category_and_parameter_are_clear_errors():
    with pytest.raises(ConfigError, match="did you mean 'hammer'"):
        make_object("hamer")
    with pytest.raises(ConfigError, match="unknown parameters"):
        make_object("mug", {"radius": 0.04, "colour": 1.0})
