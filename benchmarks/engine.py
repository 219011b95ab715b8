"""Engine costs: cold run, fully cached re-run, a bare Prefect flow of the same shape, per-stage hit
overhead, and the twin and interpret stages alone. Prints a table, then one RESULT line.

    .venv/bin/python benchmarks/engine.py [--config configs/hammer_nail.yaml] [--repeats 3]
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import textwrap
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def timed_cli(args: list[str], env: dict) -> tuple[float, dict]:
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "twinframe.flows.cli.main", *args, "--json"], cwd=REPO, env=env,
                       capture_output=True, text=True)
    dt = time.perf_counter() - t0
    if r.returncode != 0:
        sys.exit(f"benchmark run failed ({r.returncode}): {r.stderr.strip()[-2000:]}")
    return dt, json.loads(r.stdout)


BARE = textwrap.dedent("""
    import sys
    from twinframe.flows.engine import prefect_env
    prefect_env.configure("server", int(sys.argv[2]))
    from prefect import flow, task
    from prefect.cache_policies import NO_CACHE
    @task(cache_policy=NO_CACHE, persist_result=False)
    def stage(i):
        return i
    @flow(persist_result=False)
    def bare():
        for i in range(int(sys.argv[1])):
            stage.with_options(name=f"s{i}")(i)
    bare()
""")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=str(REPO / "configs" / "hammer_nail.yaml"))
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--port", type=int, default=4200)
    args = ap.parse_args()

    from twinframe.flows import api
    from twinframe.flows.engine import prefect_env
    from twinframe.flows.engine.runner import Run

    store_dir = Path(tempfile.mkdtemp(prefix="twinframe-bench-"))
    env = dict(os.environ, TWINFRAME_STORE=str(store_dir))
    prefect_env.ensure_server(args.port, lambda m: print(m, file=sys.stderr))
    env["PREFECT_API_URL"] = f"http://127.0.0.1:{args.port}/api"
    cfg_args = ["run", args.config, "--set", f"prefect.port={args.port}"]

    cold_s, out = timed_cli(cfg_args, env)
    n_tasks = len(out["stages"]) + 1                       # + the ingest task
    cached = [timed_cli(cfg_args, env)[0] for _ in range(args.repeats)]
    bare = []
    for _ in range(args.repeats):
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-c", BARE, str(n_tasks), str(args.port)], cwd=REPO, env=env, check=True)
        bare.append(time.perf_counter() - t0)

    # In-process: cache-hit overhead per stage, and the twin and interpret stages computed alone.
    loaded = api.load(args.config)
    store = api.open_store(None, store_dir)
    hits = []
    for _ in range(args.repeats):
        run = Run(loaded.flow, loaded.cfg, store, config_id="bench")
        run.ingest()
        for s in run.selected():
            rep = run.execute_stage(s)
            assert rep.status == "cached", rep
            hits.append(rep.seconds)
    stage_s: dict[str, list[float]] = {"interpret": [], "twin": []}
    for i in range(args.repeats):
        run = Run(loaded.flow, loaded.cfg.model_copy(), store, config_id="bench", from_stage="interpret")
        run.ingest()
        for s in run.selected():
            rep = run.execute_stage(s)
            if s.name in stage_s:
                stage_s[s.name].append(rep.seconds)
            if s.name == "twin":
                break
    med = statistics.median
    rows = [("cold run (CLI, fresh store)", cold_s), ("fully cached re-run (CLI)", med(cached)),
            (f"bare Prefect flow, {n_tasks} tasks (process)", med(bare)),
            ("cache-hit overhead per stage", med(hits)),
            ("interpret computed (in process, median)", med(stage_s["interpret"][1:] or stage_s["interpret"])),
            ("twin computed, four 512x512 views", med(stage_s["twin"]))]
    print(f"engine benchmark on {os.cpu_count()} cores; config {Path(args.config).name}; {args.repeats} repeats")
    for name, v in rows:
        print(f"  {name:<44} {v:8.3f} s")
    print(f"  cached re-run minus bare Prefect flow      {med(cached) - med(bare):8.3f} s (goal <= 1 s)")
    print(f"RESULT engine cold_s={cold_s:.3f} cached_s={med(cached):.3f} prefect_bare_s={med(bare):.3f} "
          f"hit_overhead_s={med(hits):.4f} twin_s={med(stage_s['twin']):.3f} "
          f"interpret_s={med(stage_s['interpret'][1:] or stage_s['interpret']):.4f}")


if __name__ == "__main__":
    main()
