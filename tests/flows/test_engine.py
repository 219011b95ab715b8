"""Engine: caching, early cutoff, forced re-runs, corrupt blobs, killed runs and concurrent runs."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from tests.flows.toyflow import TOY, counts
from twinframe.core.errors import ConfigError
from twinframe.flows.engine.runner import Run
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.pipelines.config import build_run_model

REPO = Path(__file__).resolve().parents[2]


def load_toy(**stages):
    model = build_run_model("toy", TOY.stages, {}, {})
    return model.model_validate({"flow": "toy", "task": "count", "stages": stages})


def run_toy(store, cfg, **kw):
    run = Run(TOY, cfg, store, config_id="toy.yaml", **kw)
    run.ingest()
    for s in run.selected():
        run.execute_stage(s)
    run.record("ok")
    return {r.name: r.status for r in run.reports}, run


@pytest.fixture
def store(tmp_path, monkeypatch):
    monkeypatch.setenv("TOY_COUNT_FILE", str(tmp_path / "count.txt"))
    return ArtifactStore(tmp_path / "store")


def test_second_run_is_fully_cached(store, tmp_path):
    assert run_toy(store, load_toy())[0] == {"a": "ran", "b": "ran", "c": "ran"}
    assert run_toy(store, load_toy())[0] == {"a": "cached", "b": "cached", "c": "cached"}
    assert counts(tmp_path / "count.txt") == {"a": 1, "b": 1, "c": 1}


def test_changed_setting_reruns_that_stage_and_downstream_only(store):
    run_toy(store, load_toy())
    statuses, run = run_toy(store, load_toy(b={"modulus": 1}))
    assert statuses == {"a": "cached", "b": "ran", "c": "ran"}
    assert "changed setting modulus" in run.reports[1].reason


def test_same_bytes_upstream_stops_there(store):
    """Early cutoff: b gives the same value for start=1 and start=101 (mod 100), so c stays cached."""
    run_toy(store, load_toy())
    statuses, _ = run_toy(store, load_toy(a={"start": 101}))
    assert statuses == {"a": "ran", "b": "ran", "c": "cached"}


def test_from_forces_the_stage_and_everything_after(store):
    run_toy(store, load_toy())
    statuses, run = run_toy(store, load_toy(), from_stage="b")
    assert statuses == {"a": "cached", "b": "ran", "c": "ran"}
    assert run.reports[1].reason == "forced (--from)"


def test_to_stops_after_the_stage(store):
    statuses, _ = run_toy(store, load_toy(), to_stage="b")
    assert statuses == {"a": "ran", "b": "ran"}


def test_status_says_why_without_running(store, tmp_path):
    run_toy(store, load_toy())
    before = counts(tmp_path / "count.txt")
    reports = Run(TOY, load_toy(c={"add": 2}), store, config_id="toy.yaml").status()
    assert [(r.name, r.status) for r in reports] == [("a", "cached"), ("b", "cached"), ("c", "would run")]
    assert "changed setting add" in reports[2].reason
    assert counts(tmp_path / "count.txt") == before


def test_corrupt_blob_is_detected_and_recomputed(store, tmp_path):
    cfg = load_toy(c={"add": 5})                                # c's bytes are its own (value 6)
    _, run = run_toy(store, cfg)
    tree = store.get_tree(run.reports[2].outputs["num"])
    blob = store.blob_path(next(iter(tree.parts.values())))
    blob.write_bytes(b'{"value": 999}\n')                       # same name, wrong bytes
    statuses, run2 = run_toy(store, cfg)
    assert statuses == {"a": "cached", "b": "cached", "c": "ran"}
    assert run2.get("c.num").value == 6                         # never the corrupt 999
    assert counts(tmp_path / "count.txt")["c"] == 2
    assert run_toy(store, cfg)[0]["c"] == "cached"              # the good copy is back


def test_missing_blob_is_recomputed(store):
    _, run = run_toy(store, load_toy())
    tree = store.get_tree(run.reports[0].outputs["num"])
    for d in tree.parts.values():
        store.blob_path(d).unlink()
    assert run_toy(store, load_toy())[0]["a"] == "ran"


def test_store_refuses_formats_it_does_not_keep(store):
    from twinframe.core.artifacts import Artifact
    from twinframe.core.errors import StoreError

    class Pickled(Artifact):
        type_name = "bad"

        def parts(self):
            return {"x.pkl": b"\x80\x04"}

    with pytest.raises(StoreError, match="allowed: .json, .png, .npz, .ply"):
        store.put_artifact(Pickled())


_CHILD = textwrap.dedent("""
    import sys
    from twinframe.flows.engine.store import ArtifactStore
    from tests.flows.test_engine import load_toy, run_toy
    store = ArtifactStore(sys.argv[1])
    run_toy(store, load_toy(a={"sleep_s": float(sys.argv[2])}))
""")


def _child(store_root: Path, sleep_s: float, env) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-c", _CHILD, str(store_root), str(sleep_s)], cwd=REPO, env=env)


def test_killed_run_leaves_a_usable_store(tmp_path):
    env = dict(os.environ, TOY_COUNT_FILE=str(tmp_path / "count.txt"))
    proc = _child(tmp_path / "store", 30, env)
    deadline = time.monotonic() + 30
    while counts(tmp_path / "count.txt").get("a", 0) < 1 and time.monotonic() < deadline:
        time.sleep(0.05)
    proc.send_signal(signal.SIGKILL)                             # dies while holding a's lock, mid-stage
    proc.wait()
    os.environ["TOY_COUNT_FILE"] = str(tmp_path / "count.txt")
    try:
        store = ArtifactStore(tmp_path / "store")
        statuses, run = run_toy(store, load_toy(a={"sleep_s": 30}).model_copy(
            update={"stages": load_toy(a={"sleep_s": 0.0}).stages}))
        assert statuses == {"a": "ran", "b": "ran", "c": "ran"}
        assert run.get("c.num").value == 1
        assert run_toy(store, load_toy())[0] == {"a": "cached", "b": "cached", "c": "cached"}
    finally:
        os.environ.pop("TOY_COUNT_FILE")


def test_two_runs_sharing_a_store_compute_each_stage_once(tmp_path):
    env = dict(os.environ, TOY_COUNT_FILE=str(tmp_path / "count.txt"))
    procs = [_child(tmp_path / "store", 1.0, env) for _ in range(2)]
    assert [p.wait(timeout=120) for p in procs] == [0, 0]
    assert counts(tmp_path / "count.txt") == {"a": 1, "b": 1, "c": 1}


def test_unknown_stage_is_a_config_error(store):
    with pytest.raises(ConfigError, match="unknown stage 'twim'.*its stages are a, b, c"):
        Run(TOY, load_toy(), store, config_id="x", from_stage="twim")


def test_gc_keeps_what_runs_reference(store):
    from twinframe.core.artifacts import TaskSpec
    from twinframe.flows import inspect
    _, run = run_toy(store, load_toy())
    orphan = store.put_blob(b'{"orphan": true}\n')
    out = inspect.gc(store)
    assert out["removed_blobs"] == 1 and not store.has_blob(orphan)
    assert run_toy(store, load_toy())[0] == {"a": "cached", "b": "cached", "c": "cached"}
    _ = TaskSpec
