"""An index of the run records in `runs/`: the latest key parts per config, runs by id, and every digest they use.

The JSON records in `<store>/runs/` stay the truth (one file per run, format unchanged); this
SQLite table (`<store>/runs.sqlite`) answers the questions a run start, `status`, `artifacts ls
--run` and `gc` ask without reading them all. It catches up by itself: whenever the number of
records on disk differs from the number indexed, the missing ones are read (records written by an
older twinframe, or copied in by hand), and when a record file was removed the table is rebuilt.
If the database cannot be written (a read-only store), the same answers come from an in-memory
table built by one scan.

Module API (used by the runner, `twinframe.flows.inspect` and reports):
    RunIndex(root).latest_key_parts(config_id) -> {stage: key_parts}
    RunIndex(root).find(prefix_or_latest) -> the record (dict) of the newest matching run, or None
    RunIndex(root).runs(config=None, limit=None) -> [{run_id, flow, config, started, finished, status}], newest first
    RunIndex(root).page(flow, status, config_contains, offset, limit) -> ([run_id], total), newest id first
    RunIndex(root).referenced_digests() -> set of every input and output digest of every stored run
"""
from __future__ import annotations

import contextlib
import functools
import json
import os
import sqlite3
import threading
from pathlib import Path
from typing import Iterator, Optional

DB_NAME = "runs.sqlite"
SCHEMA = 1

_TABLES = """
CREATE TABLE IF NOT EXISTS meta (k TEXT PRIMARY KEY, v TEXT);
CREATE TABLE IF NOT EXISTS runs (run_id TEXT PRIMARY KEY, flow TEXT, config TEXT, started REAL,
                                 finished REAL, status TEXT);
CREATE INDEX IF NOT EXISTS runs_started ON runs (started);
CREATE TABLE IF NOT EXISTS latest (config TEXT, stage TEXT, started REAL, run_id TEXT, key_parts TEXT,
                                   PRIMARY KEY (config, stage));
CREATE TABLE IF NOT EXISTS refs (digest TEXT PRIMARY KEY);
"""


def _locked(method):
    """One thread at a time on the connection (the UI's server answers requests on many threads)."""
    @functools.wraps(method)
    def wrapper(self, *args, **kwargs):
        with self._lock:
            return method(self, *args, **kwargs)
    return wrapper


class RunIndex:
    """The run-record index of one store root; safe to use from many processes, and threads, at once."""

    def __init__(self, root: Path):
        self.root = Path(root)
        self.runs_dir = self.root / "runs"
        self._db: Optional[sqlite3.Connection] = None
        self._in_memory = False
        self._lock = threading.RLock()

    # ------------------------------------------------------------------ writing
    @_locked
    def add(self, record: dict) -> None:
        """Index one record that was just saved as `runs/<run_id>.json`."""
        db = self._open()
        with _write(db):
            _insert(db, record)

    # ------------------------------------------------------------------ questions
    @_locked
    def latest_key_parts(self, config_id: str) -> dict[str, dict]:
        """Key parts of each stage's latest ran-or-cached run for this config (what `status` compares with)."""
        db = self._synced()
        rows = db.execute("SELECT stage, key_parts FROM latest WHERE config = ?", (config_id,)).fetchall()
        return {stage: json.loads(parts) for stage, parts in rows}

    @_locked
    def find(self, ref: str) -> Optional[dict]:
        """The newest run whose id starts with `ref` (`latest`: the newest run), read from its JSON file."""
        db = self._synced()
        if ref == "latest":
            rows = db.execute("SELECT run_id FROM runs ORDER BY started DESC, run_id DESC").fetchall()
        else:
            rows = db.execute("SELECT run_id FROM runs WHERE substr(run_id, 1, ?) = ? "
                              "ORDER BY started DESC, run_id DESC", (len(ref), ref)).fetchall()
        for (run_id,) in rows:
            rec = _read(self.runs_dir / f"{run_id}.json")
            if rec is not None:
                return rec
        return None

    @_locked
    def runs(self, config: Optional[str] = None, limit: Optional[int] = None) -> list[dict]:
        """Summaries of stored runs, newest first (no stage details: read the record with `find`)."""
        db = self._synced()
        sql = "SELECT run_id, flow, config, started, finished, status FROM runs"
        args: tuple = ()
        if config is not None:
            sql, args = sql + " WHERE config = ?", (config,)
        sql += " ORDER BY started DESC, run_id DESC" + (f" LIMIT {int(limit)}" if limit else "")
        cols = ("run_id", "flow", "config", "started", "finished", "status")
        return [dict(zip(cols, row)) for row in db.execute(sql, args)]

    @_locked
    def page(self, flow: str = "", status: str = "", config_contains: str = "", offset: int = 0,
             limit: int = 50) -> tuple[list[str], int]:
        """Run ids of one page of the runs that match (newest run id first), and how many match in all."""
        db = self._synced()
        where, args = [], []
        for column, value in (("flow", flow), ("status", status)):
            if value:
                where.append(f"{column} = ?")
                args.append(value)
        if config_contains:
            where.append("instr(config, ?) > 0")          # a plain substring: no LIKE wildcards to escape
            args.append(config_contains)
        cond = (" WHERE " + " AND ".join(where)) if where else ""
        total = db.execute("SELECT count(*) FROM runs" + cond, args).fetchone()[0]
        ids = [r for (r,) in db.execute(f"SELECT run_id FROM runs{cond} ORDER BY run_id DESC LIMIT ? OFFSET ?",
                                        [*args, int(limit), int(offset)])]
        return ids, total

    @_locked
    def referenced_digests(self) -> set[str]:
        db = self._synced()
        return {d for (d,) in db.execute("SELECT digest FROM refs")}

    @_locked
    def close(self) -> None:
        if self._db is not None:
            self._db.close()
            self._db = None

    # ------------------------------------------------------------------ keeping up with runs/
    def _synced(self) -> sqlite3.Connection:
        db = self._open()
        names = _record_names(self.runs_dir)
        (count,) = db.execute("SELECT COUNT(*) FROM runs").fetchone()
        if count != len(names):
            with _write(db):
                known = {r for (r,) in db.execute("SELECT run_id FROM runs")}
                on_disk = {n[:-5] for n in names}
                if known - on_disk:                   # a record was removed: what it referenced may go
                    for table in ("runs", "latest", "refs"):
                        db.execute(f"DELETE FROM {table}")
                    known = set()
                for run_id in sorted(on_disk - known):
                    rec = _read(self.runs_dir / f"{run_id}.json")
                    _insert(db, rec if rec is not None else {"run_id": run_id, "status": "unreadable"})
        return db

    def _open(self) -> sqlite3.Connection:
        if self._db is not None:
            return self._db
        path = self.root / DB_NAME
        try:
            db = sqlite3.connect(str(path), timeout=60.0, isolation_level=None, check_same_thread=False)
            # Rollback journal, not WAL: WAL needs shared memory, which a store on a network filesystem lacks.
            db.execute("PRAGMA busy_timeout = 60000")
            with _write(db):
                for statement in _TABLES.split(";"):
                    db.execute(statement)
                db.execute("INSERT OR IGNORE INTO meta VALUES ('schema', ?)", (str(SCHEMA),))
        except sqlite3.Error:
            db = sqlite3.connect(":memory:", isolation_level=None, check_same_thread=False)   # read-only store: index in memory
            for statement in _TABLES.split(";"):
                db.execute(statement)
            self._in_memory = True
        self._db = db
        return db


@contextlib.contextmanager
def _write(db: sqlite3.Connection) -> Iterator[None]:
    db.execute("BEGIN IMMEDIATE")
    try:
        yield
    except BaseException:
        db.execute("ROLLBACK")
        raise
    db.execute("COMMIT")


def _insert(db: sqlite3.Connection, rec: dict) -> None:
    run_id, started = rec["run_id"], float(rec.get("started") or 0.0)
    config = str(rec.get("config", ""))
    db.execute("INSERT OR REPLACE INTO runs VALUES (?, ?, ?, ?, ?, ?)",
               (run_id, rec.get("flow", ""), config, started, rec.get("finished"), rec.get("status", "")))
    digests = set((rec.get("inputs") or {}).values())
    for s in rec.get("stages") or []:
        digests |= set((s.get("outputs") or {}).values())
        if s.get("key_parts") and s.get("status") in ("ran", "cached"):
            db.execute("INSERT INTO latest VALUES (?, ?, ?, ?, ?) ON CONFLICT (config, stage) DO UPDATE SET "
                       "started = excluded.started, run_id = excluded.run_id, key_parts = excluded.key_parts "
                       "WHERE excluded.started >= latest.started",
                       (config, s["name"], started, run_id, json.dumps(s["key_parts"], sort_keys=True)))
    db.executemany("INSERT OR IGNORE INTO refs VALUES (?)", [(d,) for d in digests if isinstance(d, str)])


def _record_names(runs_dir: Path) -> list[str]:
    try:
        return [n for n in os.listdir(runs_dir) if n.endswith(".json") and not n.startswith(".")]
    except FileNotFoundError:
        return []


def _read(path: Path) -> Optional[dict]:
    try:
        rec = json.loads(path.read_text())
    except (ValueError, OSError):
        return None
    return rec if isinstance(rec, dict) and "run_id" in rec else None
