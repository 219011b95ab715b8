"""Batch scale-out: a sweep of feature runs (tasks x twin seeds) cold serially, with --workers 2 and on a
--cluster local:2, then again fully cached, then the same items computed without Prefect in one process and in
two (the machine's own ceiling for the speedup), then a store holding 10,000 more run records.
Each batch is timed once the Prefect server has finished writing the one before (its recorders write in
batches, seconds behind, into the SQLite the next batch needs), and the cached batch also at once after
the cold ones, as a user re-running straight away meets it. Prints a table, then one RESULT line.

    .venv/bin/python benchmarks/batch.py [--tasks 4] [--seeds 4] [--workers 2] [--port 4200] [--records 10000]
                                         [--repeats 1]   (the fastest of N timings of each batch; the
                                                          figures move by a fifth from run to run on 2 cores)
"""
from __future__ import annotations

import argparse
import json
import os
import random
import secrets
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
TASKS = ("hammer_nail", "mug_fill", "screwdriver_screw", "knife_cut", "spatula_flip", "drill_hole",
         "mug_pour", "mug_place", "salt_dispense")


def batch_file(folder: Path, tasks: int, seeds: int) -> Path:
    lines = ["runs:"]
    for name in TASKS[:tasks]:
        for seed in range(1, seeds + 1):
            cfg = REPO / "configs" / "tasks" / f"{name}.yaml"
            lines.append(f"  - {{config: {cfg}, set: [stages.twin.seed={seed}], label: {name}-{seed}}}")
    path = folder / "sweep.yaml"
    path.write_text("\n".join(lines) + "\n")
    return path


CPU_S: dict[str, float] = {}      # CPU seconds of each batch's processes, and of the Prefect server meanwhile
SETTLE_S: dict[str, float] = {}   # how long the server took to finish writing the batch before each one


def settle(env: dict, quiet_cpu: float = 0.05, max_s: float = 180.0) -> float:
    """Wait until the Prefect server has written what the last batch sent it (its task-run recorder and event
    persister work in batches, seconds behind): under quiet_cpu CPU seconds in a second. Returns the wait.
    A batch timed while the server still works through the one before shares its SQLite with those writes."""
    pids, t0 = _server_pids(env), time.perf_counter()
    while time.perf_counter() - t0 < max_s:
        before = _cpu_seconds(pids)
        time.sleep(1.0)
        if _cpu_seconds(pids) - before < quiet_cpu:
            break
    return time.perf_counter() - t0


def timed_batch(label: str, path: Path, store: Path, env: dict, *extra: str, settled: bool = True) -> tuple[float, dict]:
    SETTLE_S[label] = settle(env) if settled else 0.0
    server0 = _cpu_seconds(_server_pids(env))
    t0 = time.perf_counter()
    proc = subprocess.Popen([sys.executable, "-m", "twinframe.flows.cli.main", "batch", str(path), "--store",
                             str(store), "--json", "--quiet", *extra], cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    seen: dict[int, float] = {}
    stdout, stderr = _watch(proc, seen)
    dt = time.perf_counter() - t0
    CPU_S[label] = sum(seen.values())
    CPU_S[label + " server"] = _cpu_seconds(_server_pids(env)) - server0
    try:
        out = json.loads(stdout)
    except ValueError:
        sys.exit(f"batch {' '.join(extra)} failed ({proc.returncode}): {stderr.strip()[-2000:]}")
    if proc.returncode != 0:
        bad = [(x["label"], x["error"]) for x in out["runs"] if x["status"] != "ok"]
        print(f"  note: {len(bad)} runs failed with {' '.join(extra)}: {bad[:3]}", file=sys.stderr)
    return dt, out


def _watch(proc: subprocess.Popen, seen: dict[int, float]) -> tuple[str, str]:
    """Wait for the batch, noting the CPU seconds of every process of its session (its workers, a fork
    server, a LocalCluster's) as last seen: they are not all its waited-for children. Linux only (/proc)."""
    import threading
    out: dict[str, str] = {}
    reader = threading.Thread(target=lambda: out.update(zip(("out", "err"), proc.communicate())), daemon=True)
    reader.start()
    while reader.is_alive():
        for pid in _session(proc.pid):
            seen[pid] = _cpu_seconds([pid])
        reader.join(0.1)
    return out.get("out", ""), out.get("err", "")


def _session(sid: int) -> list[int]:
    pids = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            if int((entry / "stat").read_text().rsplit(")", 1)[1].split()[3]) == sid:
                pids.append(int(entry.name))
        except (OSError, ValueError, IndexError):
            pass
    return pids


def _server_pids(env: dict) -> list[int]:
    port = env.get("PREFECT_API_URL", "").rsplit(":", 1)[-1].split("/")[0]
    pids = []
    for entry in Path("/proc").glob("[0-9]*"):
        try:
            words = (entry / "cmdline").read_bytes().split(b"\0")
        except OSError:
            continue
        if b"server" in words and b"start" in words and port.encode() in words:
            pids.append(int(entry.name))
            pids += [int(c) for c in (entry / "task" / entry.name / "children").read_text().split()
                     if (entry / "task" / entry.name / "children").exists()]
    return pids


def _cpu_seconds(pids: list[int]) -> float:
    total = 0.0
    for pid in pids:
        try:
            fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
            total += (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")
        except (OSError, ValueError, IndexError):
            pass
    return total


_SHARE = """
import sys
from pathlib import Path
from twinframe.flows import api, batch
items = batch.read_batch(Path(sys.argv[1]))[0][int(sys.argv[3])::int(sys.argv[4])]
for it in items:
    loaded = api.load(it.config, it.overrides)
    res = api.execute(loaded, store=api.open_store(loaded.cfg, Path(sys.argv[2])), use_prefect=False)
    assert res.error is None, res.error
"""


def without_prefect(path: Path, store: Path, processes: int) -> float:
    """Seconds to compute the batch's items without Prefect, split over `processes` processes started at once:
    what this machine gives the stages themselves, the ceiling of any speedup of the batch."""
    t0 = time.perf_counter()
    procs = [subprocess.Popen([sys.executable, "-c", _SHARE, str(path), str(store), str(i), str(processes)], cwd=REPO)
             for i in range(processes)]
    if any(p.wait() for p in procs):
        sys.exit("computing the items without Prefect failed")
    return time.perf_counter() - t0


def store_costs(store_root: Path, config: Path, repeats: int = 5) -> dict[str, float]:
    """In-process seconds (best of `repeats`) of what a run start, status, ls --run latest and gc --dry-run read."""
    from twinframe.flows import api, inspect
    from twinframe.flows.engine.runner import Run
    from twinframe.flows.engine.store import ArtifactStore

    loaded = api.load(config, ["stages.twin.seed=1"])

    def best(fn) -> float:
        times = []
        for _ in range(repeats):
            store = ArtifactStore(store_root)
            t0 = time.perf_counter()
            fn(store)
            times.append(time.perf_counter() - t0)
            store.close()
        return min(times)

    return {
        "run start": best(lambda s: Run(loaded.flow, loaded.cfg, s, config_id=loaded.config_id)),
        "status": best(lambda s: api.status(loaded, store=s)),
        "artifacts ls --run latest": best(lambda s: inspect.list_artifacts(s, "latest")),
        "artifacts gc --dry-run": best(lambda s: inspect.gc(s, dry_run=True)),
    }


def add_records(store_root: Path, n: int, seed: int = 0) -> float:
    """Write n synthetic run records shaped like the stored ones (other configs, same blobs); seconds to index them."""
    from twinframe.flows.engine.records import RunIndex

    runs = store_root / "runs"
    templates = [json.loads(p.read_text()) for p in sorted(runs.glob("*.json"))]
    rng = random.Random(seed)
    for i in range(n):
        rec = dict(rng.choice(templates))
        rec["run_id"] = f"20200101-{i:06d}-{secrets.token_hex(3)}"
        rec["started"] = rec["finished"] = 1.6e9 + i
        rec["config"] = f"/elsewhere/config-{i % 500}.yaml"
        (runs / f"{rec['run_id']}.json").write_text(json.dumps(rec))
    t0 = time.perf_counter()
    RunIndex(store_root).runs(limit=1)            # the first question indexes what it has not seen
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", type=int, default=4)
    ap.add_argument("--seeds", type=int, default=4)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--port", type=int, default=4200)
    ap.add_argument("--records", type=int, default=10000)
    ap.add_argument("--repeats", type=int, default=1, help="time each batch this many times and keep the fastest")
    args = ap.parse_args()
    sys.path.insert(0, str(REPO))
    from twinframe.flows.engine import prefect_env

    work = Path(tempfile.mkdtemp(prefix="twinframe-bench-batch-"))
    env = dict(os.environ)
    if not env.get("PREFECT_API_URL"):
        prefect_env.ensure_server(args.port, lambda m: print(m, file=sys.stderr))
        env["PREFECT_API_URL"] = f"http://127.0.0.1:{args.port}/api"
    os.environ["PREFECT_API_URL"] = env["PREFECT_API_URL"]
    path = batch_file(work, args.tasks, args.seeds)
    n = args.tasks * args.seeds
    w = str(args.workers)

    def best(label: str, store: str, *extra: str, cold: bool = True, settled: bool = True) -> tuple[float, dict]:
        """The fastest of --repeats timings (a cold one on a fresh store each time), as the other benchmarks."""
        runs = []
        for k in range(args.repeats):
            dt, out = timed_batch(label, path, work / (f"{store}{k}" if cold and k else store), env, *extra,
                                  settled=settled)
            runs.append((dt, out, CPU_S[label], CPU_S[label + " server"]))
        dt, out, CPU_S[label], CPU_S[label + " server"] = min(runs, key=lambda r: r[0])
        return dt, out

    serial_s, serial = best("serial", "serial", "--workers", "1")
    workers_s, _ = best("workers", "workers", "--workers", w)
    cluster_s, _ = best("cluster", "cluster", "--cluster", f"local:{w}")
    # right after the cold batches, as a user re-running at once meets it: the server still writes their records
    hot_s, _ = timed_batch("cached at once", path, work / "serial", env, settled=False)
    cached_s, cached = best("cached", "serial", cold=False)                            # default: the cores here
    cached_serial_s, cached_serial = best("cached serial", "serial", "--workers", "1", cold=False)
    hits = [(r["ran"], r["cached"]) for r in cached["runs"] + cached_serial["runs"]]
    if any(ran for ran, _ in hits):
        print(f"  note: the cached re-runs computed stages: {hits}", file=sys.stderr)
    per_item_s = sum(r["seconds"] for r in cached_serial["runs"]) / n

    bare1_s = without_prefect(path, work / "bare1", 1)
    bare2_s = without_prefect(path, work / f"bare{w}", args.workers)

    config = REPO / "configs" / "tasks" / f"{TASKS[0]}.yaml"
    before = store_costs(work / "serial", config)
    index_s = add_records(work / "serial", args.records)
    after = store_costs(work / "serial", config)
    overhead = {k: after[k] - before[k] for k in before}

    ok = sum(r["status"] == "ok" for r in serial["runs"])
    print(f"batch benchmark on {os.cpu_count()} cores: {n} feature runs ({args.tasks} tasks x {args.seeds} twin seeds), "
          f"{ok} ok")
    rows = [("cold, serially (--workers 1)", serial_s), (f"cold, --workers {w}", workers_s),
            (f"cold, --cluster local:{w}", cluster_s),
            (f"fully cached, at once after the cold batches (--workers {os.cpu_count()})", hot_s),
            (f"fully cached, default (--workers {os.cpu_count()})", cached_s),
            ("fully cached, --workers 1", cached_serial_s), ("engine time per cached item (serial)", per_item_s)]
    for name, v in rows:
        print(f"  {name:<66} {v:8.2f} s")
    print("  each timed once the Prefect server had written the batch before (waits: " + ", ".join(
        f"{k} {v:.0f} s" for k, v in SETTLE_S.items() if v > 0) + "), except the one 'at once'")
    print(f"  speedup with --workers {w}: {serial_s / workers_s:.2f} (goal >= 1.7); cluster / workers "
          f"{cluster_s / workers_s:.2f} (goal <= 1.15)")
    print(f"  the stages alone, without Prefect: {bare1_s:.2f} s in one process, {bare2_s:.2f} s in {w} "
          f"(the machine's own speedup for this work: {bare1_s / bare2_s:.2f})")
    if Path("/proc/self/stat").exists():
        print("  CPU seconds (the batch's processes + the Prefect server meanwhile): " + ", ".join(
            f"{k} {CPU_S[k]:.1f} + {CPU_S[k + ' server']:.1f}" for k in ("serial", "workers", "cluster", "cached")))
    print(f"  store with {args.records} more run records (indexed once in {index_s:.2f} s):")
    for k in before:
        print(f"    {k:<30} {before[k] * 1000:8.1f} ms -> {after[k] * 1000:8.1f} ms (+{overhead[k] * 1000:.1f} ms)")
    print(f"RESULT batch serial_s={serial_s:.2f} workers2_s={workers_s:.2f} speedup={serial_s / workers_s:.3f} "
          f"cluster2_s={cluster_s:.2f} cached_s={cached_s:.2f} cached_at_once_s={hot_s:.2f} cached_serial_s={cached_serial_s:.2f} "
          f"per_item_overhead_s={per_item_s:.3f} runs10k_start_overhead_s={overhead['run start']:.4f} "
          f"runs10k_status_overhead_s={overhead['status']:.4f} runs10k_ls_overhead_s={overhead['artifacts ls --run latest']:.4f} "
          f"runs10k_gc_overhead_s={overhead['artifacts gc --dry-run']:.4f} bare_speedup={bare1_s / bare2_s:.3f} items={n}")
    shutil.rmtree(work, ignore_errors=True)


if __name__ == "__main__":
    main()
