"""Scenes through the feature flow: the demo depth image and its cloud give the frame of the tool on the table, the
isolate stage is cached like every stage, and `capture simulate --scene` writes both forms with their truth."""
from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from twinframe.flows import api
from twinframe.flows.cli.main import main as cli_main
from twinframe.flows.engine.store import ArtifactStore

REPO = Path(__file__).resolve().parents[2]
DATA = REPO / "configs" / "data"


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1, 1))))


@pytest.mark.slow
@pytest.mark.parametrize("form", ["depth", "cloud"])
def test_demo_scene_gives_the_hammer_frame_in_both_forms(tmp_path, form):
    store = ArtifactStore(tmp_path / "store")
    overrides = [] if form == "depth" else ["real_object.depth=null", "real_object.intrinsics=null",
                                            "real_object.point_cloud=data/hammer_nail_scene.pcd"]
    res = api.execute(api.load(REPO / "configs" / "hammer_nail_scene.yaml", overrides), store=store, use_prefect=False)
    assert res.error is None, res.error
    truth = json.loads((DATA / "hammer_nail_scene_truth.json").read_text())["truth_frame"]
    f = res.summary["frame"]
    assert np.linalg.norm(np.subtract(f["origin"], truth["origin"])) < 0.005
    assert _angle(f["z_axis"], truth["z_axis"]) < 5.0
    iso = store.get_artifact(res.run.digests["isolate.isolation"])
    assert not iso.summary["passthrough"] and iso.summary["method"] == "shape match to the twin"
    table = np.asarray(json.loads((DATA / "hammer_nail_scene_truth.json").read_text())["table2camera"])
    assert _angle(iso.summary["support"]["normal"], table[:3, 2]) < 1.0
    again = api.execute(api.load(REPO / "configs" / "hammer_nail_scene.yaml", overrides), store=store, use_prefect=False)
    assert {r.name: r.status for r in again.run.reports}["isolate"] == "cached"


def test_an_isolated_capture_passes_isolate_unchanged(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    res = api.execute(api.load(REPO / "configs" / "hammer_nail.yaml"), store=store, use_prefect=False, to_stage="isolate")
    assert res.error is None, res.error
    kept, given = (store.get_artifact(res.run.digests[k]) for k in ("isolate.object", "input.cloud"))
    assert kept.ply() == given.ply()                                                  # the same bytes, unchanged
    assert store.get_artifact(res.run.digests["isolate.isolation"]).summary["passthrough"]


@pytest.mark.slow
def test_pick_change_reruns_isolate_and_after_only(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    cfg = REPO / "configs" / "hammer_nail_scene.yaml"
    api.execute(api.load(cfg), store=store, use_prefect=False, to_stage="isolate")
    res = api.execute(api.load(cfg, ["real_object.pick=largest"]), store=store, use_prefect=False, to_stage="isolate")
    status = {r.name: r.status for r in res.run.reports}
    assert status["isolate"] == "ran" and status["reconstruct"] == "cached" and status["twin"] == "cached"


def test_capture_simulate_scene_writes_cloud_depth_intrinsics_and_truth(tmp_path, capsys):
    code = cli_main(["capture", "simulate", "--task", "hammer_nail", "--scene", "--seed", "3", "--resolution", "160x160",
                     "--out", str(tmp_path / "s.ply"), "--depth-out", str(tmp_path / "d.png"), "--json"])
    assert code == 0
    info = json.loads(capsys.readouterr().out)
    assert info["points"] > 5000 and len(info["distractors"]) == 2 and "hammer" not in info["distractors"]
    from twinframe.tasks.cloud_io import load_point_cloud
    from twinframe.tasks.depth_image import load_depth_image, read_intrinsics

    cloud, _ = load_point_cloud(tmp_path / "s.ply")
    from_depth = load_depth_image(tmp_path / "d.png", read_intrinsics(tmp_path / "d_intrinsics.json"))
    assert len(cloud.points) == len(from_depth.points) == info["points"]
    o = np.asarray(info["truth_frame"]["origin"])
    assert np.min(np.linalg.norm(cloud.points - o, axis=1)) < 0.005                  # the truth lies on the points
