"""A hostile or broken store: tampered trees, escaping names, a read-only store, a full disk."""
from __future__ import annotations

import errno
import hashlib
import json
import os
from pathlib import Path

import numpy as np
import pytest

from twinframe.core import codec
from twinframe.core.artifacts import PointCloud
from twinframe.core.errors import ConfigError, StoreError
from twinframe.flows import inspect
from twinframe.flows.engine import store as store_mod
from twinframe.flows.engine.store import TREE_KIND, ArtifactStore


@pytest.fixture
def store(tmp_path):
    return ArtifactStore(tmp_path / "store")


def cloud(seed: int = 0, n: int = 50) -> PointCloud:
    return PointCloud(np.random.default_rng(seed).normal(size=(n, 3)))


def forged_tree(store: ArtifactStore, part_name: str = "cloud.ply", stage: str = "input", output: str = "cloud",
                digest: str | None = None) -> str:
    """A tree blob as a tampered store could hold it: it hashes right because it was written with that content."""
    d = digest or store.put_blob(b"payload")
    tree = {"kind": TREE_KIND, "type": "pointcloud", "schema": 1, "parts": {part_name: d},
            "meta": {"stage": stage, "output": output}}
    return store.put_blob(codec.json_bytes(tree))


@pytest.mark.parametrize("field,value", [
    ("part_name", "../../x.json"), ("part_name", "/tmp/evil.json"), ("part_name", "a/b.json"),
    ("stage", "../.."), ("stage", "/etc"), ("output", "x/../../y"), ("part_name", "..json"),
])
def test_export_writes_only_below_to_and_names_are_checked_on_read(store, tmp_path, field, value):
    digest = forged_tree(store, **{field: value})
    out = tmp_path / "deep" / "out"
    with pytest.raises(StoreError, match="expected a plain name") as err:
        inspect.export(store, [digest], out)
    assert "artifacts gc" in str(err.value)
    written = [p for p in tmp_path.rglob("*") if p.is_file() and "store" not in p.parts]
    assert written == []                      # nothing at all outside the store, and nothing inside --to
    with pytest.raises(StoreError, match="expected a plain name"):
        store.get_tree(digest)                # every reader refuses it, not only export


def test_a_digest_naming_a_path_never_reads_outside_objects(store, tmp_path):
    secret = tmp_path / "secret.json"
    secret.write_text("{}")
    bad = "sha256:../../../" + str(secret)
    with pytest.raises(StoreError, match="expected sha256: and 64 hex digits"):
        store.get_blob(bad)
    with pytest.raises(StoreError, match="expected sha256: and 64 hex digits"):
        store.get_tree(forged_tree(store, digest=bad))


def test_a_symlink_in_the_export_folder_does_not_redirect_the_write(store, tmp_path):
    digest = store.put_artifact(cloud(), meta={"stage": "input", "output": "cloud"})
    out = tmp_path / "out"
    out.mkdir()
    target = tmp_path / "elsewhere.ply"
    (out / "input.cloud.cloud.ply").symlink_to(target)
    with pytest.raises(StoreError, match="outside"):
        inspect.export(store, [digest], out)
    assert not target.exists()


def test_export_of_a_good_artifact_round_trips(store, tmp_path):
    c = cloud(3)
    digest = store.put_artifact(c, meta={"stage": "input", "output": "cloud"})
    (path,) = inspect.export(store, [digest], tmp_path / "new" / "folder")
    assert path.parent == tmp_path / "new" / "folder"
    assert np.array_equal(PointCloud.from_ply(path.read_bytes()).points, c.points)


def test_export_to_an_existing_file_or_an_uncreatable_folder_is_a_config_error(store, tmp_path):
    digest = store.put_artifact(cloud(), meta={"stage": "input", "output": "cloud"})
    f = tmp_path / "file.txt"
    f.write_text("x")
    with pytest.raises(ConfigError, match="that is an existing file, expected a folder"):
        inspect.export(store, [digest], f)
    with pytest.raises(ConfigError, match="the folder cannot be created"):
        inspect.export(store, [digest], f / "sub")
    assert f.read_text() == "x"


def test_full_disk_while_writing_a_blob_leaves_no_partial_blob_and_the_index_untouched(store, monkeypatch):
    before = store.put_artifact(cloud(1), meta={"stage": "s", "output": "o"})
    store.commit("k1", {"outputs": {"o": before}})
    objects_before = sorted(p.relative_to(store.objects) for p in store.objects.rglob("*") if p.is_file())
    real_fdopen = os.fdopen

    class HalfWriter:
        """Writes half of what it is given, then the disk is full."""

        def __init__(self, f):
            self.f = f

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            self.f.close()

        def write(self, data):
            self.f.write(data[: len(data) // 2])
            self.f.flush()
            raise OSError(errno.ENOSPC, "No space left on device")

        def __getattr__(self, name):
            return getattr(self.f, name)

    monkeypatch.setattr(store_mod.os, "fdopen", lambda fd, mode: HalfWriter(real_fdopen(fd, mode)))
    with pytest.raises(StoreError, match="the disk is full") as err:
        store.put_artifact(cloud(2), meta={"stage": "s", "output": "o"})
    assert "nothing was half-written and the index is unchanged" in str(err.value)
    monkeypatch.setattr(store_mod.os, "fdopen", real_fdopen)
    assert sorted(p.relative_to(store.objects) for p in store.objects.rglob("*") if p.is_file()) == objects_before
    assert list(store.index.iterkeys()) == ["k1"] and store.lookup("k1") == {"outputs": {"o": before}}
    assert store.get_artifact(before).points.shape == (50, 3)


def test_full_disk_on_fsync_is_reported_the_same(store, monkeypatch):
    def no_space(fd):
        raise OSError(errno.ENOSPC, "No space left on device")
    monkeypatch.setattr(store_mod.os, "fsync", no_space)
    with pytest.raises(StoreError, match="the disk is full"):
        store.put_blob(b"abc")
    digest = "sha256:" + hashlib.sha256(b"abc").hexdigest()
    assert not store.has_blob(digest)
    assert not [p for p in store.objects.rglob(".tmp-*")]


def test_a_read_only_store_says_so(tmp_path, monkeypatch):
    root = tmp_path / "store"
    ArtifactStore(root).close()
    real_access = os.access
    monkeypatch.setattr(store_mod.os, "access", lambda p, mode: False if str(p).startswith(str(root)) else
                        real_access(p, mode))       # as chmod a-w would, also when the tests run as root
    with pytest.raises(StoreError, match="the store is not writable") as err:
        ArtifactStore(root)
    assert "--store" in str(err.value)


def test_a_store_on_a_read_only_filesystem_says_so(store, monkeypatch):
    def erofs(*a, **k):
        raise OSError(errno.EROFS, "Read-only file system", str(store.objects))
    monkeypatch.setattr(store_mod.tempfile, "mkstemp", erofs)
    with pytest.raises(StoreError, match="the store is not writable"):
        store.put_blob(b"new bytes")
    with pytest.raises(StoreError, match="the store is not writable"):
        store.save_run({"run_id": "r1"})


def test_a_store_root_that_is_a_file(tmp_path):
    f = tmp_path / "store"
    f.write_text("not a folder")
    with pytest.raises(StoreError, match="opening the store"):
        ArtifactStore(f)


def test_gc_and_ls_skip_nothing_good_when_a_tree_is_forged(store, tmp_path):
    good = store.put_artifact(cloud(), meta={"stage": "input", "output": "cloud"})
    bad = forged_tree(store, part_name="../../x.json")
    store.save_run({"run_id": "r1", "started": 1, "stages": [{"name": "input", "outputs": {"cloud": good,
                                                                                            "evil": bad}}]})
    rows = inspect.list_artifacts(store)
    assert [r["digest"] for r in rows] == [good]
    json.dumps(inspect.gc(store, dry_run=True))
    assert Path(store.blob_path(good)).exists()


def _toy_run(store, tmp_path, monkeypatch):
    from tests.flows.test_engine import load_toy, run_toy
    monkeypatch.setenv("TOY_COUNT_FILE", str(tmp_path / "count.txt"))
    return load_toy, run_toy


def test_a_rerun_over_a_corrupt_blob_says_found_corrupt(store, tmp_path, monkeypatch):
    load_toy, run_toy = _toy_run(store, tmp_path, monkeypatch)
    cfg = load_toy(c={"add": 5})
    _, run = run_toy(store, cfg)
    digest = run.reports[2].outputs["num"]
    store.blob_path(next(iter(store.get_tree(digest).parts.values()))).write_bytes(b'{"value": 999}\n')
    statuses, run2 = run_toy(store, cfg)
    assert statuses["c"] == "ran"
    assert run2.reports[2].reason == f"output {digest[7:19]} found corrupt in the store (moved aside)"


def test_a_rerun_over_a_removed_blob_says_missing(store, tmp_path, monkeypatch):
    load_toy, run_toy = _toy_run(store, tmp_path, monkeypatch)
    cfg = load_toy(c={"add": 5})
    _, run = run_toy(store, cfg)
    digest = run.reports[2].outputs["num"]
    store.blob_path(next(iter(store.get_tree(digest).parts.values()))).unlink()
    _, run2 = run_toy(store, cfg)
    assert run2.reports[2].reason == f"output {digest[7:19]} missing from the store (removed by gc or by hand)"


def test_a_read_only_store_can_still_be_listed_shown_and_exported(tmp_path, monkeypatch):
    root = tmp_path / "store"
    s = ArtifactStore(root)
    good = s.put_artifact(cloud(4), meta={"stage": "input", "output": "cloud"})
    s.save_run({"run_id": "r1", "started": 1, "stages": [{"name": "input", "outputs": {"cloud": good}}]})
    s.close()
    real_access = os.access
    monkeypatch.setattr(store_mod.os, "access", lambda p, mode: False if str(p).startswith(str(root)) else
                        real_access(p, mode))
    ro = ArtifactStore(root, writable=False)
    assert [r["digest"] for r in inspect.list_artifacts(ro)] == [good]
    assert inspect.show(ro, good)["type"] == "pointcloud"
    (path,) = inspect.export(ro, [good], tmp_path / "out")
    assert path.name == "input.cloud.cloud.ply"
    with pytest.raises(StoreError, match="no store at"):
        ArtifactStore(tmp_path / "nothing-here", writable=False)
