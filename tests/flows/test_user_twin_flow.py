"""The whole feature flow with a user's twin mesh (`twin.mesh`) in place of the built-in family, and the mesh
file's bytes in the twin stage's cache key."""
from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh

from twinframe.core.errors import ConfigError
from twinframe.flows import api
from twinframe.flows.engine.store import ArtifactStore
from twinframe.tasks.shapes.catalog import make_object

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "configs" / "data"
DEMO = REPO / "configs" / "tasks" / "hammer_nail_user_twin.yaml"


def _within_truth(frame: dict, truth_file: str, mm: float = 3.0, deg: float = 3.0) -> None:
    truth = json.loads((DATA / truth_file).read_text())["truth_frame"]
    assert np.linalg.norm(np.subtract(frame["origin"], truth["origin"])) < mm / 1000
    assert np.degrees(np.arccos(np.clip(np.dot(frame["z_axis"], truth["z_axis"]), -1, 1))) < deg


def _config(tmp_path: Path, mesh: Path, points, task="please put a nail in the wall",
            capture="hammer_nail_capture.ply") -> Path:
    p = tmp_path / "run.yaml"
    p.write_text(f"flow: feature\ntask: {task}\ntwin:\n  mesh: {mesh.name}\n  feature_points: {json.dumps(points)}\n"
                 f"real_object:\n  point_cloud: {DATA / capture}\n")
    return p


def _statuses(res) -> dict[str, str]:
    return {r.name: r.status for r in res.run.reports}


def test_the_demo_ball_peen_twin_finds_the_claw_hammers_face(tmp_path):
    res = api.execute(api.load(DEMO), store=ArtifactStore(tmp_path / "store"), use_prefect=False)
    assert res.error is None, res.error
    _within_truth(res.summary["frame"], "hammer_nail_truth.json")
    twins = res.run.get("twin.twins")
    assert twins.scene.backend == "procedural, twin.mesh ball_peen_hammer.obj"
    assert twins.scene.part_names[twins.scene.feature_part] == "user_feature"


@pytest.mark.parametrize("task, category, key, capture, truth", [
    ("please put a nail in the wall", "hammer", "striking_face", "hammer_nail_capture.ply", "hammer_nail_truth.json"),
    ("fill the mug with water", "mug", "opening", "mug_fill_capture.ply", "mug_fill_truth.json"),
])
def test_a_family_mesh_exported_to_a_file_runs_the_whole_flow_to_the_captures_frame(tmp_path, task, category, key,
                                                                                    capture, truth):
    obj = make_object(category)
    mesh = tmp_path / f"{category}.obj"
    trimesh.Trimesh(obj.vertices, obj.faces).export(mesh)
    f = obj.features[key]
    T = f.feature2object
    if key == "opening":                                   # six points round the rim
        a = np.linspace(0, 2 * np.pi, 6, endpoint=False)
        pts = T[:3, 3] + 0.5 * f.extent_m * (np.cos(a)[:, None] * T[:3, 0] + np.sin(a)[:, None] * T[:3, 1])
    else:                                                  # three points on the face
        pts = T[:3, 3] + 0.006 * np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]]) @ T[:3, :3].T
    cfg = api.load(_config(tmp_path, mesh, np.round(pts, 6).tolist(), task, capture))
    res = api.execute(cfg, store=ArtifactStore(tmp_path / "store"), use_prefect=False)
    assert res.error is None, res.error
    assert res.summary["task"]["tool"] == category
    _within_truth(res.summary["frame"], truth)


def test_editing_the_mesh_file_reruns_twin_and_moving_the_config_does_not(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    shutil.copy(DATA / "ball_peen_hammer.obj", tmp_path / "ball_peen_hammer.obj")
    points = [[0.062, 0.0, 0.315], [0.062, 0.008, 0.315]]
    cfg_path = _config(tmp_path, tmp_path / "ball_peen_hammer.obj", points)
    first = api.execute(api.load(cfg_path), store=store, use_prefect=False, to_stage="twin")
    assert _statuses(first) == {"interpret": "ran", "twin": "ran"}
    again = api.execute(api.load(cfg_path), store=store, use_prefect=False, to_stage="twin")
    assert _statuses(again) == {"interpret": "cached", "twin": "cached"}
    elsewhere = tmp_path / "copy"
    elsewhere.mkdir()
    shutil.copy(tmp_path / "ball_peen_hammer.obj", elsewhere / "ball_peen_hammer.obj")
    moved = api.execute(api.load(_config(elsewhere, elsewhere / "ball_peen_hammer.obj", points)), store=store,
                        use_prefect=False, to_stage="twin")
    assert _statuses(moved)["twin"] == "cached"                 # the bytes count, not where the file lies
    mesh = trimesh.load(tmp_path / "ball_peen_hammer.obj", force="mesh")
    mesh.vertices[:, 1] *= 1.1                                  # a wider hammer
    mesh.export(tmp_path / "ball_peen_hammer.obj")
    edited = api.execute(api.load(cfg_path), store=store, use_prefect=False, to_stage="twin")
    assert _statuses(edited) == {"interpret": "cached", "twin": "ran"}
    key = next(r.key_parts for r in edited.run.reports if r.name == "twin")
    assert set(key["inputs"]) == {"interpret.taskspec", "input.twin_mesh"}


def test_config_errors_name_the_twin_field(tmp_path):
    p = tmp_path / "run.yaml"
    p.write_text(f"flow: feature\ntask: hammer a nail\ntwin:\n  mesh: hammer.obj\n  feature_points: []\n"
                 f"  mesh_unit: mm\nreal_object:\n  point_cloud: {DATA / 'hammer_nail_capture.ply'}\n")
    with pytest.raises(ConfigError) as e:
        api.load(p)
    msg = str(e.value)
    assert "twin.feature_points: Value error, the list is empty" in msg
    assert "twin.mesh_unit: unknown field; did you mean 'mesh_units'?" in msg


def test_a_missing_mesh_fails_before_any_stage_runs(tmp_path):
    cfg = api.load(_config(tmp_path, tmp_path / "gone.ply", [[0, 0, 0]]))
    with pytest.raises(ConfigError, match=r"twin.mesh: file .*gone.ply.* does not exist"):
        api.execute(cfg, store=ArtifactStore(tmp_path / "store"), use_prefect=False)
    assert not list((tmp_path / "store").glob("runs/*"))


def test_a_new_tool_with_a_knowledge_entry_and_a_twin_mesh_runs_without_a_family(tmp_path):
    """No procedural family and no written relation for a mallet: its twin mesh is posed with the feature on the
    target's upward face, and the frame lands on the captured face."""
    kb = tmp_path / "knowledge"
    shutil.copytree(REPO / "configs" / "knowledge", kb)
    (kb / "mallet.yaml").write_text("""tasks:
  - id: mallet_board
    tool: mallet
    target: wood_board
    action: tapping
    feature: striking face
    feature_key: striking_face
    feature_type: plane
    examples: [tap the board with the mallet, knock the plank with a mallet]
    image_prompt: Show only a mallet and a board.
    detection_query: Where is 'the mallet surface which touches the board' in the image?
synonyms:
  mallet: [mallet]
""")
    shutil.copy(DATA / "ball_peen_hammer.obj", tmp_path / "mallet.obj")
    p = _config(tmp_path, tmp_path / "mallet.obj", [[0.062, 0.0, 0.315], [0.062, 0.008, 0.315]],
                task="tap the board with the mallet")
    res = api.execute(api.load(p, [f"backends.interpret.path={kb}"]), store=ArtifactStore(tmp_path / "store"),
                      use_prefect=False)
    assert res.error is None, res.error
    assert res.summary["task"]["tool"] == "mallet"
    _within_truth(res.summary["frame"], "hammer_nail_truth.json")
