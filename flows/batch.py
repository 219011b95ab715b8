"""`twinframe batch FILE`: many runs (a list of configs and/or a sweep over --set values) in one Prefect flow.

Items run N at once in worker processes here (`--workers N`), or on a dask.distributed cluster
(`--cluster tcp://HOST:PORT` or `local:N`) through prefect-dask; see `twinframe.flows.engine.parallel`.
"""
from __future__ import annotations

import itertools
import json
import os
import socket
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from twinframe.core.errors import ConfigError, TwinframeError
from twinframe.flows.engine import parallel
from twinframe.flows.pipelines.config import read_yaml


class BatchRun(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    config: Path
    set: list[str] = []
    label: Optional[str] = None
    to: Optional[str] = None            # stop after this stage, like `twinframe run --to`


class Sweep(BaseModel):
    """Every combination of the listed values, each applied as --set KEY=VALUE to one config."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    config: Path
    set: dict[str, list] = Field(min_length=1)
    to: Optional[str] = None


class BatchSettings(BaseModel):
    """How a batch runs: how many items at once on this machine, or on which Dask cluster, and retries."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    workers: Optional[int] = Field(None, ge=1)   # default: the cores this machine has
    cluster: Optional[str] = None                # tcp://HOST:PORT of a running scheduler, or local:N
    retries: int = Field(1, ge=0, le=10)         # re-runs of an item whose worker process died


class BatchFile(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    runs: list[Union[Path, BatchRun]] = []
    sweep: Optional[Sweep] = None
    batch: BatchSettings = BatchSettings()


@dataclass
class Item:
    label: str
    config: Path
    overrides: list[str] = field(default_factory=list)
    to: Optional[str] = None


def read_batch(path: Path) -> tuple[list[Item], BatchSettings]:
    """The items of a batch file, in order, and its `batch:` settings (ConfigError on a bad file)."""
    try:
        spec = BatchFile.model_validate(read_yaml(path))
    except ValidationError as e:
        problems = "\n  ".join(f"{'.'.join(map(str, err['loc']))}: {err['msg']}" for err in e.errors())
        raise ConfigError(f"{path}: not a valid batch file:\n  {problems}\n"
                          "A batch file has `runs:` (config paths or {config, set, label}) and/or `sweep:` "
                          "({config, set: {key.path: [values]}}), and optionally `batch:` ({workers, cluster, "
                          "retries}); see configs/batch_example.yaml") from None
    base = path.resolve().parent
    items: list[Item] = []
    for r in spec.runs:
        r = r if isinstance(r, BatchRun) else BatchRun(config=r)
        cfg = r.config if r.config.is_absolute() else base / r.config
        items.append(Item(r.label or (cfg.stem + (" " + " ".join(r.set) if r.set else "")), cfg, list(r.set), r.to))
    if spec.sweep:
        cfg = spec.sweep.config if spec.sweep.config.is_absolute() else base / spec.sweep.config
        keys = list(spec.sweep.set)
        for combo in itertools.product(*(spec.sweep.set[k] for k in keys)):
            sets = [f"{k}={json.dumps(v) if not isinstance(v, str) else v}" for k, v in zip(keys, combo)]
            items.append(Item(f"{cfg.stem} " + " ".join(sets), cfg, sets, spec.sweep.to))
    if not items:
        raise ConfigError(f"{path}: the batch lists no runs; add `runs:` or `sweep:`")
    return items, spec.batch


def expand(path: Path) -> list[Item]:
    return read_batch(path)[0]


def run_item(item: Item, store_root: Optional[str] = None, prefect_api: Optional[str] = None,
             default_store: Optional[str] = None) -> dict:
    """Run one batch item as its own Prefect flow run; returns its summary row (failures included, never raised).

    Module-level and picklable on purpose: worker processes and Dask workers import it by name.
    """
    from twinframe.flows import api

    if prefect_api and not os.environ.get("PREFECT_API_URL"):
        os.environ["PREFECT_API_URL"] = prefect_api     # a worker reports to the batch's server, never starts one
    t0 = time.perf_counter()
    row = {"label": item.label, "config": str(item.config), "set": item.overrides}
    try:
        loaded = api.load(item.config, item.overrides)
        res = api.execute(loaded, store=_item_store(loaded, store_root, default_store), to_stage=item.to)
        row |= {"status": "failed" if res.error else "ok", "run_id": res.run.run_id,
                "ran": sum(r.status == "ran" for r in res.run.reports),
                "cached": sum(r.status == "cached" for r in res.run.reports),
                "error": str(res.error) if res.error else ""}
        row |= {k: res.summary[k] for k in ("frame", "quadrant") if k in res.summary}
        res.run.store.close()
    except TwinframeError as e:
        row |= {"status": "failed", "run_id": "", "ran": 0, "cached": 0, "error": str(e)}
    row["seconds"] = round(time.perf_counter() - t0, 3)
    row["worker"] = f"{socket.gethostname()}:{os.getpid()}"
    return row


def _item_store(loaded, store_root: Optional[str], default_store: Optional[str]):
    from twinframe.flows import api
    root = store_root or (None if loaded.cfg.store.root else default_store)
    return api.open_store(loaded.cfg, Path(root) if root else None)


def nothing_to_compute(items: list[Item], store_root: Optional[str], default_store: Optional[str]) -> frozenset[int]:
    """The items whose every stage is already stored, or whose config does not load (they fail at once):
    running them takes milliseconds in this process, and a worker would only add its start-up."""
    from twinframe.flows import api

    stores: dict = {}
    here = set()
    try:
        for i, item in enumerate(items):
            try:
                loaded = api.load(item.config, item.overrides)
                store = _item_store(loaded, store_root, default_store)
                store = stores.setdefault(store.root, store)
                if all(r.status == "cached" for r in api.status(loaded, store=store, to_stage=item.to)):
                    here.add(i)
            except TwinframeError:
                here.add(i)
    finally:
        for store in stores.values():
            store.close()
    return frozenset(here)


def run_batch(path: Path, json_out: bool = False, store_override: Optional[Path] = None, quiet: bool = False,
              workers: Optional[int] = None, cluster: Optional[str] = None, retries: Optional[int] = None) -> int:
    """Run every item of a batch file, `workers` at once here or on a Dask `cluster`; exit code 1 if any failed."""
    from twinframe.flows.engine import prefect_env

    items, settings = read_batch(path)
    plan = plan_for(len(items), settings, workers=workers, cluster=cluster, retries=retries)
    out = sys.stderr
    first = _first_loadable(items)
    # Stores are named absolutely, so a worker in another folder (or on another machine) finds the same one.
    store_root = str(Path(store_override).resolve()) if store_override else None
    default_store = str(Path(os.environ.get("TWINFRAME_STORE", "artifacts")).resolve())
    prefect_env.configure(first.cfg.prefect.mode if first else "server", first.cfg.prefect.port if first else 4200,
                          None, (lambda m: print(m, file=out)))
    if not quiet:
        print(f"batch {path.name}: {len(items)} runs, {plan.describe()}", file=out, flush=True)
    done = [0]

    def progress(row: dict) -> None:            # sys.stderr looked up here: Prefect pickles the flow's closure
        done[0] += 1
        if not quiet:
            print(f"[{done[0]}/{len(items)}] {row['status']:<6} {row['seconds']:6.2f} s  {row['label']}",
                  file=sys.stderr, flush=True)

    t0, batch_started = time.perf_counter(), time.time()
    here = frozenset() if plan.kind == "serial" else nothing_to_compute(items, store_root, default_store)
    if here and not quiet:
        print(f"{len(here)} of {len(items)} runs have every stage stored; they run in this process", file=out,
              flush=True)
    if len(here) < len(items):
        parallel.start_workers_early(plan)      # the workers' fork server imports while Prefect starts here
    from twinframe.flows.engine.prefect_flows import batch_flow
    results = batch_flow(items, run_item, name=path.stem, plan=plan, progress=progress, failed=_failed_row,
                         kwargs={"store_root": store_root, "default_store": default_store,
                                 "prefect_api": os.environ.get("PREFECT_API_URL")}, here=here,
                         stored_at_once=stored_at_once(os.environ.get("PREFECT_API_URL", "")))
    wall = time.perf_counter() - t0
    from twinframe.flows import api
    from twinframe.flows.report.records import save_batch
    save_batch(api.open_store(first.cfg if first else None, store_override), path.stem, results, batch_started)
    failed = [r for r in results if r["status"] != "ok"]
    if json_out:
        print(json.dumps({"flow": "batch", "runs": results, "failed": len(failed), "seconds": round(wall, 3),
                          "runner": plan.describe()}, indent=1))
    else:
        print(f"\n{'#':>3}  {'status':<7} {'ran':>3} {'hit':>3} {'seconds':>8}  {'result':<34} run", file=out)
        for i, r in enumerate(results, 1):
            print(f"{i:>3}  {r['status']:<7} {r['ran']:>3} {r['cached']:>3} {r['seconds']:>8.2f}  "
                  f"{_result(r):<34} {r['label']}", file=out)
            if r["error"]:
                print(f"{'':>5}why: {r['error']}", file=out)
        print(f"{len(results) - len(failed)} of {len(results)} runs ok in {wall:.1f} s ({plan.describe()})", file=out)
    return 1 if failed else 0


# Runs with every stage stored, run at once in threads of the batch process: such a run mostly waits for
# the API (about ten calls to create, name, start and end its flow run and publish its artifact). A fully
# cached 16-item batch on 2 cores took 6.3-6.4 s one at a time and 5.1-6.2 s four at once on the local
# server twinframe starts; on a plain `prefect server start`, whose SQLite answers concurrent writers 503
# (retried 2 s later), 6.5-8.3 s one at a time and 9.3-9.5 s four at once.
STORED_AT_ONCE = 4


def stored_at_once(api_url: str) -> int:
    """How many runs with nothing to compute go at once: STORED_AT_ONCE against the local server twinframe
    started, one against any other (its database may not take concurrent writers)."""
    from twinframe.flows.engine import prefect_env
    return STORED_AT_ONCE if prefect_env.runs_our_server(api_url) else 1


def plan_for(n_items: int, settings: BatchSettings, workers: Optional[int] = None, cluster: Optional[str] = None,
             retries: Optional[int] = None) -> parallel.Plan:
    """Where the items run: the command line first, then the batch file, then TWINFRAME_DASK_SCHEDULER,
    then the cores here."""
    if cluster or workers:
        where = {"cluster": cluster, "workers": workers}
    elif settings.cluster or settings.workers:
        where = {"cluster": settings.cluster, "workers": settings.workers}
    else:
        where = {"cluster": os.environ.get("TWINFRAME_DASK_SCHEDULER") or None, "workers": None}
    return parallel.plan(items=n_items, retries=settings.retries if retries is None else retries, **where)


def _failed_row(item: Item, reason: str) -> dict:
    return {"label": item.label, "config": str(item.config), "set": item.overrides, "status": "failed",
            "run_id": "", "ran": 0, "cached": 0, "error": reason, "seconds": 0.0, "worker": ""}


def _result(row: dict) -> str:
    if "frame" in row:
        f = row["frame"]
        return f"{f['feature_type']} at [{', '.join(f'{v:+.3f}' for v in f['origin'])}] c={f['confidence']:.2f}"
    if "quadrant" in row:
        return row["quadrant"]
    return "-"


def _first_loadable(items: list[Item]):
    from twinframe.flows import api
    for item in items:
        try:
            return api.load(item.config, item.overrides)
        except TwinframeError:
            continue
    return None
