"""The feature flow end to end on the offline defaults: caching per stage, early re-run boundaries."""
from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from twinframe.core.errors import ConfigError
from twinframe.flows import api
from twinframe.flows.engine.store import ArtifactStore

REPO = Path(__file__).resolve().parents[2]
DEMO = REPO / "configs" / "hammer_nail.yaml"


def statuses(result) -> dict[str, str]:
    return {r.name: r.status for r in result.run.reports}


@pytest.fixture
def store(tmp_path):
    return ArtifactStore(tmp_path / "store")


def run(store, overrides=(), **kw):
    res = api.execute(api.load(DEMO, list(overrides)), store=store, use_prefect=False, **kw)
    assert res.error is None, res.error
    return res


def test_demo_runs_to_a_frame_then_is_fully_cached(store):
    first = run(store)
    assert set(statuses(first).values()) == {"ran"}
    f = first.summary["frame"]
    assert f["feature_type"] == "plane" and f["units"] == "m" and 0 <= f["confidence"] <= 1
    second = run(store)
    assert set(statuses(second).values()) == {"cached"}
    assert second.summary["frame"] == f


def test_twin_setting_reruns_twin_and_after_but_not_interpret(store):
    run(store, to_stage="detect")
    res = run(store, ["stages.twin.seed=5"], to_stage="detect")
    assert statuses(res) == {"interpret": "cached", "twin": "ran", "detect": "ran"}


def test_segment_setting_reruns_segment_score_reconstruct_only(store):
    run(store, to_stage="reconstruct")
    res = run(store, ["backends.segment.iterations=3"], to_stage="reconstruct")
    assert statuses(res) == {"interpret": "cached", "twin": "cached", "detect": "cached",
                             "segment": "ran", "score": "ran", "reconstruct": "ran"}


def test_missing_capture_is_a_config_error_naming_the_file(store, tmp_path):
    cfg = tmp_path / "run.yaml"
    cfg.write_text("flow: feature\ntask: please put a nail in the wall\nreal_object:\n  point_cloud: nope.ply\n")
    with pytest.raises(ConfigError, match="nope.ply"):
        api.execute(api.load(cfg), store=store, use_prefect=False)


def test_no_capture_is_a_config_error_before_anything_runs(store, tmp_path):
    cfg = tmp_path / "run.yaml"
    cfg.write_text("flow: feature\ntask: please put a nail in the wall\n")
    with pytest.raises(ConfigError, match="register needs real_object.point_cloud"):
        api.execute(api.load(cfg), store=store, use_prefect=False)
    assert not any(store.objects.iterdir())


def test_config_copied_elsewhere_finds_its_capture_relative_to_itself(store, tmp_path):
    (tmp_path / "data").mkdir()
    shutil.copy(REPO / "configs" / "data" / "hammer_nail_capture.ply", tmp_path / "data")
    shutil.copy(DEMO, tmp_path / "demo.yaml")
    loaded = api.load(tmp_path / "demo.yaml")
    assert loaded.cfg.real_object.point_cloud == (tmp_path / "data" / "hammer_nail_capture.ply").resolve()
