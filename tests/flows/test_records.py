"""The run-record index answers as a scan of every record in runs/ would, and keeps up with runs/ by itself."""
from __future__ import annotations

import json
import random

import pytest

from twinframe.flows.engine.records import RunIndex
from twinframe.flows.engine.store import ArtifactStore


def _records(seed: int, n: int) -> list[dict]:
    rng = random.Random(seed)
    recs = []
    for i in range(n):
        stages = []
        for name in rng.sample(["interpret", "twin", "detect", "register"], rng.randint(0, 4)):
            stages.append({"name": name, "status": rng.choice(["ran", "cached", "failed", "not run"]),
                           "key_parts": {"stage": name, "settings": {"seed": rng.randint(0, 3)}} if rng.random() < 0.9 else {},
                           "outputs": {"out": f"sha256:{rng.getrandbits(64):016x}"}})
        recs.append({"run_id": f"2026{rng.randint(0, 10**6):06d}-{i:04x}", "flow": "feature",
                     "config": rng.choice(["/c/a.yaml", "/c/b.yaml", "/c/c.yaml"]),
                     "started": rng.uniform(0, 1000), "finished": 0, "status": "ok",
                     "inputs": {"input.cloud": f"sha256:{rng.getrandbits(32):08x}"}, "stages": stages})
    return recs


def _scan_latest(recs: list[dict], config: str) -> dict:
    latest = {}
    for rec in sorted(recs, key=lambda r: r["started"]):
        if rec["config"] == config:
            for s in rec["stages"]:
                if s["key_parts"] and s["status"] in ("ran", "cached"):
                    latest[s["name"]] = s["key_parts"]
    return latest


@pytest.mark.parametrize("seed", range(5))
def test_the_index_answers_as_a_scan_of_every_record(tmp_path, seed):
    store = ArtifactStore(tmp_path / "store")
    recs = _records(seed, 60)
    for rec in recs:                                  # saved in random start order, as parallel runs finish
        store.save_run(rec)
    fresh = RunIndex(store.root)
    for config in ("/c/a.yaml", "/c/b.yaml", "/c/c.yaml", "/c/none.yaml"):
        assert fresh.latest_key_parts(config) == _scan_latest(recs, config)
        assert store.records.latest_key_parts(config) == _scan_latest(recs, config)
    newest = max(recs, key=lambda r: (r["started"], r["run_id"]))
    assert fresh.find("latest")["run_id"] == newest["run_id"]
    some = random.Random(seed).choice(recs)
    assert fresh.find(some["run_id"][:12])["run_id"] == max(
        (r for r in recs if r["run_id"].startswith(some["run_id"][:12])), key=lambda r: r["started"])["run_id"]
    assert fresh.find("no-such-run") is None
    want = {d for r in recs for d in r["inputs"].values()} | {d for r in recs for s in r["stages"]
                                                               for d in s["outputs"].values()}
    assert fresh.referenced_digests() == want
    assert [r["run_id"] for r in fresh.runs(limit=3)] == [r["run_id"] for r in sorted(
        recs, key=lambda r: (r["started"], r["run_id"]), reverse=True)[:3]]


def test_records_written_without_the_index_are_picked_up_and_a_removed_one_is_forgotten(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    recs = _records(7, 10)
    for rec in recs[:5]:
        store.save_run(rec)
    for rec in recs[5:]:                              # as an older twinframe wrote them: JSON files only
        (store.runs / f"{rec['run_id']}.json").write_text(json.dumps(rec))
    index = RunIndex(store.root)
    assert len(index.runs()) == 10
    assert index.latest_key_parts("/c/a.yaml") == _scan_latest(recs, "/c/a.yaml")
    gone = recs[0]
    (store.runs / f"{gone['run_id']}.json").unlink()
    assert {r["run_id"] for r in index.runs()} == {r["run_id"] for r in recs[1:]}
    only_gone = set(gone["inputs"].values()) - {d for r in recs[1:] for d in r["inputs"].values()}
    assert not only_gone & index.referenced_digests()
    assert index.latest_key_parts("/c/b.yaml") == _scan_latest(recs[1:], "/c/b.yaml")


def test_a_store_whose_index_cannot_be_written_still_answers_from_memory(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    recs = _records(3, 8)
    for rec in recs:
        (store.runs / f"{rec['run_id']}.json").write_text(json.dumps(rec))
    (store.root / "runs.sqlite").mkdir()              # not a database: as unwritable as a read-only store
    index = RunIndex(store.root)
    assert index.latest_key_parts("/c/c.yaml") == _scan_latest(recs, "/c/c.yaml")
    assert index.find("latest")["run_id"] == max(recs, key=lambda r: (r["started"], r["run_id"]))["run_id"]


def test_answers_come_from_the_database_not_from_reading_the_records_again(tmp_path):
    store = ArtifactStore(tmp_path / "store")
    recs = _records(11, 12)
    for rec in recs:
        store.save_run(rec)
    want = _scan_latest(recs, "/c/a.yaml")
    for path in store.runs.glob("*.json"):            # same number of records, none of them readable now
        path.write_text("{not json")
    assert RunIndex(store.root).latest_key_parts("/c/a.yaml") == want


def test_a_store_on_a_network_filesystem_keeps_no_wal_its_machines_could_not_share(tmp_path, monkeypatch):
    """WAL needs shared memory across every process that opens a database; on a store shared by the
    machines of a Dask cluster those processes are on different hosts, so there the stage index uses a
    rollback journal (as the run index always does), and a WAL index made on a local disk is switched."""
    from twinframe.flows.engine import store as store_module

    local = ArtifactStore(tmp_path)
    local.commit("k", {"outputs": {}})
    local.close()
    assert _journal(tmp_path / "index" / "cache.db") == "wal"          # a local disk: the cheap journal
    monkeypatch.setattr(store_module, "is_network_filesystem", lambda path: True)
    shared = ArtifactStore(tmp_path)
    shared.commit("k2", {"outputs": {}})
    shared.save_run({"run_id": "20260101-000000-abcdef", "flow": "feature", "config": "/c.yaml", "started": 1.0,
                     "finished": 2.0, "status": "ok", "stages": []})
    assert shared.lookup("k") == {"outputs": {}}
    shared.close()
    for db in (tmp_path / "index" / "cache.db", *tmp_path.glob("*.sqlite")):
        assert _journal(db) == "delete", db
    assert not list(tmp_path.rglob("*-wal")) and not list(tmp_path.rglob("*-shm"))


def _journal(db) -> str:
    import contextlib
    import sqlite3

    with contextlib.closing(sqlite3.connect(db)) as conn:      # closed: an open connection would hold the file
        return conn.execute("PRAGMA journal_mode").fetchone()[0]


MOUNTS = """/dev/vda1 / ext4 rw,relatime 0 0
server:/export /shared nfs4 rw,vers=4.2 0 0
/dev/vdb1 /shared/local-scratch xfs rw 0 0
me@host:/data /mnt/my\\040data fuse.sshfs rw 0 0
tmpfs /tmp tmpfs rw 0 0
"""


@pytest.mark.parametrize("path, network", [("/home/me/store", False), ("/shared/store", True), ("/shared", True),
                                           ("/shared/local-scratch/store", False), ("/sharedother", False),
                                           ("/mnt/my data/store", True), ("/tmp/x", False)])
def test_the_filesystem_of_a_path_is_its_longest_mount_point(path, network):
    from twinframe.flows.engine.filesystems import is_network_filesystem

    assert is_network_filesystem(path, MOUNTS) is network


def test_an_index_database_that_refuses_is_a_store_error_that_says_what_to_do(tmp_path, monkeypatch):
    import sqlite3

    from twinframe.core.errors import StoreError
    from twinframe.flows.engine import store as store_module

    def locked(self):
        raise sqlite3.OperationalError("database is locked")
    monkeypatch.setattr(store_module.ArtifactStore, "_open_index", locked)
    with pytest.raises(StoreError, match="database is locked; if another twinframe process is using the store"):
        ArtifactStore(tmp_path)
