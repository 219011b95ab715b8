"""Reading run and batch records for the pages: one run by reference, a page of the run list, batches.

Everything the report pages and the UI read about runs goes through `find_run` and `list_runs`, so a
run-record index can replace the file scan here without touching the pages. Run ids begin with their
start time (`YYYYmmdd-HHMMSS-xxxxxx`), so the file names sort newest last and a page of the unfiltered
list reads only the records it shows; a filtered list asks the store's run index
(`twinframe.flows.engine.records`) which runs match and reads only the page's records.
"""
from __future__ import annotations

import contextlib
import json
import os
import tempfile
import threading
import time
from dataclasses import dataclass
from typing import Optional

from twinframe.core.errors import ConfigError
from twinframe.flows.engine.store import ArtifactStore

BATCHES = "batches"


@dataclass(frozen=True)
class RunPage:
    rows: list[dict]
    total: int            # runs that match the filter
    offset: int
    limit: int


def find_run(store: ArtifactStore, ref: str) -> dict:
    """The run record a reference names: `latest`, a run id, or a unique run-id prefix."""
    names = _run_names(store)
    if not names:
        raise ConfigError(f"the store at {store.root} holds no runs yet; run a config first "
                          "(twinframe run configs/hammer_nail.yaml)")
    if ref == "latest":
        return _read(store, names[-1]) or _newest_readable(store, names)
    matches = [n for n in names if n.startswith(ref)]
    if len(matches) != 1:
        what = f"{len(matches)} runs start with {ref!r}; give more of the run id" if matches else \
            f"no stored run starts with {ref!r} in {store.root}"
        raise ConfigError(f"{what}; list runs with `twinframe ui` or `twinframe artifacts ls`, or use `latest`")
    rec = _read(store, matches[0])
    if rec is None:
        raise ConfigError(f"the record of run {matches[0]} in {store.root} cannot be read (not JSON); "
                          "re-run its config")
    return rec


def list_runs(store: ArtifactStore, *, flow: str = "", status: str = "", config: str = "",
              offset: int = 0, limit: int = 50) -> RunPage:
    """Rows of the run list, newest first, filtered by flow, status and a config-path substring.

    The filter is answered by the store's run index; only the records of the page shown are read.
    """
    names = list(reversed(_run_names(store)))
    if not (flow or status or config):
        rows = [r for r in (_row_of(store, n) for n in names[offset: offset + limit]) if r is not None]
        return RunPage(rows, len(names), offset, limit)
    ids, total = store.records.page(flow=flow, status=status, config_contains=config, offset=offset, limit=limit)
    rows = [r for r in (_row_of(store, n) for n in ids) if r is not None]
    return RunPage(rows, total, offset, limit)


def previous_run(store: ArtifactStore, rec: dict) -> Optional[str]:
    """The run id of the newest run of the same config that started before `rec`, if any."""
    rows = store.records.runs(config=str(rec.get("config", "")))       # newest first, from the run index
    older = [r for r in rows if r["run_id"] != rec.get("run_id") and r["started"] <= rec.get("started", 0)]
    return older[0]["run_id"] if older else None


def catch_up(store: ArtifactStore) -> int:
    """Index the run records written without the store (copied in by hand, or by an older twinframe)."""
    return len(store.records.runs(limit=1))


def run_row(rec: dict) -> dict:
    """The few fields of a run record that a list or a table shows."""
    summary = rec.get("summary") or {}
    frame = summary.get("frame")
    task = summary.get("task") or {}
    if frame:
        result = f"{frame['feature_type']} at [{', '.join(f'{v:+.3f}' for v in frame['origin'])}]"
    elif summary.get("quadrant"):
        result = summary["quadrant"]
    else:
        result = ""
    stages = rec.get("stages", [])
    return {"run_id": rec.get("run_id", ""), "flow": rec.get("flow", ""), "config": rec.get("config", ""),
            "status": rec.get("status", ""), "started": rec.get("started", 0.0),
            "when": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(rec.get("started", 0))),
            "seconds": round(max(0.0, rec.get("finished", 0.0) - rec.get("started", 0.0)), 3),
            "request": task.get("request", ""), "result": result,
            "confidence": frame.get("confidence") if frame else None,
            "ran": sum(s.get("status") == "ran" for s in stages),
            "cached": sum(s.get("status") == "cached" for s in stages),
            "error": rec.get("error", "")}


# ---------------------------------------------------------------------- batches

def save_batch(store: ArtifactStore, name: str, rows: list[dict], started: float) -> str:
    """Keep what a batch ran (its table rows, each with its run id) as `batches/<batch_id>.json`."""
    batch_id = time.strftime("%Y%m%d-%H%M%S", time.localtime(started)) + "-" + os.urandom(3).hex()
    folder = store.root / BATCHES
    folder.mkdir(parents=True, exist_ok=True)
    rec = {"batch_id": batch_id, "name": name, "started": started, "finished": time.time(), "runs": rows}
    fd, tmp = tempfile.mkstemp(dir=folder, prefix=".tmp-")
    with os.fdopen(fd, "w") as f:
        json.dump(rec, f, indent=1, sort_keys=True)
    os.replace(tmp, folder / f"{batch_id}.json")
    return batch_id


def find_batch(store: ArtifactStore, ref: str) -> dict:
    """A batch record by batch id (or prefix, or `latest`), or the batch that holds a given run."""
    names = sorted(p.stem for p in (store.root / BATCHES).glob("*.json")) if (store.root / BATCHES).is_dir() else []
    if not names:
        raise ConfigError(f"the store at {store.root} holds no batch yet; run one with "
                          "`twinframe batch configs/batch_example.yaml`")
    direct = names[-1:] if ref == "latest" else [n for n in names if n.startswith(ref)]
    if len(direct) == 1:
        return json.loads((store.root / BATCHES / f"{direct[0]}.json").read_text())
    for n in reversed(names):
        rec = json.loads((store.root / BATCHES / f"{n}.json").read_text())
        if any(r.get("run_id") and r["run_id"].startswith(ref) for r in rec.get("runs", [])):
            return rec
    raise ConfigError(f"no batch or batch run matches {ref!r} in {store.root} (batches: {', '.join(names[-3:])}"
                      f"{' ...' if len(names) > 3 else ''}); give a batch id, a run id of a batch, or `latest`")


def list_batches(store: ArtifactStore, limit: int = 20) -> list[dict]:
    folder = store.root / BATCHES
    out = []
    for p in sorted(folder.glob("*.json"), reverse=True)[:limit] if folder.is_dir() else []:
        with contextlib.suppress(ValueError, OSError):
            rec = json.loads(p.read_text())
            out.append({"batch_id": rec["batch_id"], "name": rec.get("name", ""), "runs": len(rec.get("runs", [])),
                        "failed": sum(r.get("status") != "ok" for r in rec.get("runs", [])),
                        "when": time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(rec.get("started", 0)))})
    return out


# ---------------------------------------------------------------------- private

_ROWS: dict[tuple[str, str], tuple[float, Optional[dict]]] = {}
_ROWS_LOCK = threading.Lock()


def _run_names(store: ArtifactStore) -> list[str]:
    """Run ids, oldest first (their names start with the start time)."""
    with os.scandir(store.runs) as it:
        return sorted(e.name[:-5] for e in it if e.name.endswith(".json") and not e.name.startswith("."))


def _read(store: ArtifactStore, name: str) -> Optional[dict]:
    try:
        return json.loads((store.runs / f"{name}.json").read_text())
    except (ValueError, OSError):
        return None


def _newest_readable(store: ArtifactStore, names: list[str]) -> dict:
    for n in reversed(names):
        rec = _read(store, n)
        if rec is not None:
            return rec
    raise ConfigError(f"no run record in {store.root / 'runs'} can be read; re-run a config")


def _row_of(store: ArtifactStore, name: str) -> Optional[dict]:
    path = store.runs / f"{name}.json"
    try:
        mtime = path.stat().st_mtime
    except OSError:
        return None
    key = (str(store.root), name)
    with _ROWS_LOCK:
        hit = _ROWS.get(key)
    if hit is not None and hit[0] == mtime:
        return hit[1]
    rec = _read(store, name)
    row = run_row(rec) if rec is not None else None
    with _ROWS_LOCK:
        _ROWS[key] = (mtime, row)
    return row
