"""The procedural twin: task relations, four rendered views with consistent sidecars, determinism."""
import cv2
import numpy as np
import open3d as o3d
import pytest
import trimesh
from pydantic import ValidationError

from twinframe.core.artifacts import TaskSpec, TwinSet
from twinframe.core.errors import ConfigError
from twinframe.flows.pipelines.slots import default_backend
from twinframe.tasks.models.offline.procedural import ProceduralTwin
from twinframe.tasks.models.offline.procedural_scenes import RELATIONS
from twinframe.tasks.raycast import raycasting_scene
from twinframe.tasks.twin import TwinConfig, make_twins

FEATURE_TYPES = {"striking_face": "plane", "bottom": "plane", "opening": "plane", "tip": "vertex",
                 "cutting_edge": "edge", "blade": "plane", "dispensing_top": "plane", "chuck_tip": "vertex",
                 "spout": "vertex", "scoop": "plane", "cooking_surface": "plane", "serving_surface": "plane",
                 "head_face": "plane", "jaw_tips": "vertex", "blade_edge": "edge"}
CONTACT = {"nail", "table", "screw", "bread", "pancake", "wood_board", "egg", "wire"}   # relations where the feature touches


def spec_for(tool, target, feature_key):
    return TaskSpec(request=f"use the {tool} on the {target}", task_id=f"{tool}_{target}", tool=tool, target=target,
                    action="using", feature=feature_key.replace("_", " "), feature_key=feature_key,
                    feature_type=FEATURE_TYPES[feature_key], image_prompt="", detection_query="where?")


def test_config_fixes_four_views_and_is_frozen():
    with pytest.raises(ValidationError, match="four views"):
        TwinConfig(n_views=3)
    cfg = TwinConfig()
    with pytest.raises(ValidationError):
        cfg.seed = 2
    with pytest.raises(ValidationError, match=r"scale_range must be 0 < low <= high, got \(1\.2, 1\.0\)"):
        TwinConfig(scale_range=(1.2, 1.0))


@pytest.mark.parametrize("key", list(RELATIONS))
def test_views_carry_consistent_depth_parts_and_cameras(key):
    twins = make_twins(spec_for(*key), TwinConfig(image_size_px=128, seed=2), default_backend('twin'))
    assert len(twins.views) == 4
    sc = twins.scene
    assert sc.feature_part in sc.tool_parts and not set(sc.tool_parts) & set(sc.target_parts)
    assert sorted(sc.part_names) == sorted(sc.tool_parts + sc.target_parts)
    mesh = twins.scene_mesh
    scene = raycasting_scene(mesh.vertices, mesh.faces)
    seen = 0
    for v in twins.views:
        assert v.rgb.shape == (128, 128, 3) and v.rgb.dtype == np.uint8
        assert v.depth.dtype == np.float32 and v.part_id.dtype == np.int16
        hit = v.part_id >= 0
        assert np.array_equal(hit, v.depth > 0)
        near = cv2.dilate(hit.astype(np.uint8), np.ones((3, 3), np.uint8)).astype(bool)
        assert np.all(v.rgb[~near] == 255), "plain white background (antialiased borders aside)"
        assert np.all(v.rgb[hit].max(axis=1) < 255)
        feat = v.part_id == sc.feature_part
        seen += feat.sum() >= 20
        if feat.sum():
            d = scene.compute_distance(o3d.core.Tensor(_lift(v, feat).astype(np.float32))).numpy()
            assert np.percentile(d, 95) < 1e-3, "depth and camera put the pixels on the mesh"
    assert seen >= 2, "the feature is seen in most views"


@pytest.mark.parametrize("key", list(RELATIONS))
def test_tool_feature_meets_the_target(key):
    cfg = TwinConfig(image_size_px=64, seed=5)
    twins = make_twins(spec_for(*key), cfg, default_backend('twin'))
    mesh, sc = twins.scene_mesh, twins.scene
    on_target = np.isin(mesh.part, sc.target_parts)
    scene = raycasting_scene(mesh.vertices, mesh.faces[np.all(on_target[mesh.faces], axis=1)])

    def nearest(parts):
        keep = np.all(np.isin(mesh.part, parts)[mesh.faces], axis=1)
        pts, _ = trimesh.sample.sample_surface_even(trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=False),
                                                    3000, radius=0.0005, seed=0)
        return scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy().min()

    d_feat = nearest([sc.feature_part])
    if key[1] in CONTACT:
        assert d_feat < cfg.contact_gap_m + 2e-3
    assert d_feat < nearest([p for p in sc.tool_parts if p != sc.feature_part]), \
        "the feature part is the tool's part nearest the target"


def test_deterministic_for_a_seed_and_varies_between_seeds():
    spec = spec_for("hammer", "nail", "striking_face")
    a = make_twins(spec, TwinConfig(image_size_px=96, seed=7), default_backend('twin')).parts()
    b = make_twins(spec, TwinConfig(image_size_px=96, seed=7), default_backend('twin')).parts()
    c = make_twins(spec, TwinConfig(image_size_px=96, seed=8), default_backend('twin')).parts()
    assert a == b
    assert a["image_0.png"] != c["image_0.png"] and a["scene_mesh.ply"] != c["scene_mesh.ply"]


def test_twinset_round_trips_through_its_parts():
    twins = make_twins(spec_for("mug", "table", "bottom"), TwinConfig(image_size_px=64), default_backend('twin'))
    back = TwinSet.from_parts(twins.parts())
    assert back.parts() == twins.parts()
    assert np.array_equal(back.views[2].part_id, twins.views[2].part_id)


def test_unknown_relation_is_a_config_error_naming_known_ones():
    spec = spec_for("hammer", "nail", "striking_face").model_copy(update={"target": "nial"})
    with pytest.raises(ConfigError, match="Did you mean 'hammer / nail / striking_face'"):
        ProceduralTwin(ProceduralTwin.Settings()).make_twins(spec, TwinConfig())


def _lift(view, mask):
    v, u = np.nonzero(mask)
    z = view.depth[v, u].astype(np.float64)
    K, c2w = view.camera.K, view.camera.cam2world
    pc = np.stack([(u - K[0, 2]) / K[0, 0] * z, (v - K[1, 2]) / K[1, 1] * z, z], 1)
    return pc @ c2w[:3, :3].T + c2w[:3, 3]
