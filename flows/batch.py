"""`twinframe batch FILE`: many runs (a list of configs and/or a sweep over --set values) in one Prefect flow."""
from __future__ import annotations

import itertools
import json
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Optional, Union

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from twinframe.core.errors import ConfigError, TwinframeError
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


class BatchFile(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    runs: list[Union[Path, BatchRun]] = []
    sweep: Optional[Sweep] = None


@dataclass
class Item:
    label: str
    config: Path
    overrides: list[str] = field(default_factory=list)
    to: Optional[str] = None


def expand(path: Path) -> list[Item]:
    try:
        spec = BatchFile.model_validate(read_yaml(path))
    except ValidationError as e:
        problems = "\n  ".join(f"{'.'.join(map(str, err['loc']))}: {err['msg']}" for err in e.errors())
        raise ConfigError(f"{path}: not a valid batch file:\n  {problems}\n"
                          "A batch file has `runs:` (config paths or {config, set, label}) and/or `sweep:` "
                          "({config, set: {key.path: [values]}}); see configs/batch_example.yaml") from None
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
    return items


def run_batch(path: Path, json_out: bool = False, store_override: Optional[Path] = None, quiet: bool = False) -> int:
    from twinframe.flows import api
    from twinframe.flows.engine import prefect_env

    items = expand(path)
    results: list[dict] = []
    out = sys.stderr

    def run_one(item: Item) -> dict:
        i = len(results) + 1
        t0 = time.perf_counter()
        row = {"label": item.label, "config": str(item.config), "set": item.overrides}
        if not quiet:
            print(f"[{i}/{len(items)}] {item.label}", file=out, flush=True)
        try:
            loaded = api.load(item.config, item.overrides)
            res = api.execute(loaded, store=api.open_store(loaded.cfg, store_override), to_stage=item.to)
            row |= {"status": "failed" if res.error else "ok", "run_id": res.run.run_id,
                    "ran": sum(r.status == "ran" for r in res.run.reports),
                    "cached": sum(r.status == "cached" for r in res.run.reports),
                    "error": str(res.error) if res.error else ""}
            row |= {k: res.summary[k] for k in ("frame", "quadrant") if k in res.summary}
        except TwinframeError as e:
            row |= {"status": "failed", "run_id": "", "ran": 0, "cached": 0, "error": str(e)}
        row["seconds"] = round(time.perf_counter() - t0, 3)
        results.append(row)
        return row

    first = _first_loadable(items)
    prefect_env.configure(first.cfg.prefect.mode if first else "server", first.cfg.prefect.port if first else 4200,
                          None, (lambda m: print(m, file=out)))
    from twinframe.flows.engine.prefect_flows import batch_flow
    batch_started = time.time()
    batch_flow(items, run_one, name=path.stem)
    from twinframe.flows.report.records import save_batch
    save_batch(api.open_store(first.cfg if first else None, store_override), path.stem, results, batch_started)
    failed = [r for r in results if r["status"] != "ok"]
    if json_out:
        print(json.dumps({"flow": "batch", "runs": results, "failed": len(failed)}, indent=1))
    else:
        print(f"\n{'#':>3}  {'status':<7} {'ran':>3} {'hit':>3} {'seconds':>8}  {'result':<34} run", file=out)
        for i, r in enumerate(results, 1):
            print(f"{i:>3}  {r['status']:<7} {r['ran']:>3} {r['cached']:>3} {r['seconds']:>8.2f}  "
                  f"{_result(r):<34} {r['label']}", file=out)
            if r["error"]:
                print(f"{'':>5}why: {r['error']}", file=out)
        print(f"{len(results) - len(failed)} of {len(results)} runs ok", file=out)
    return 1 if failed else 0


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
