"""Hostile inputs, measured: how fast and how small an alias bomb and a binary file are refused, and
whether the demo's register and frame digests stay the same under several BLAS thread counts.
Prints a table, then one RESULT line.

    .venv/bin/python benchmarks/hostile.py [--config configs/hammer_nail.yaml]
"""
from __future__ import annotations

import argparse
import sys
import tempfile
import time
import tracemalloc
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def alias_bomb(levels: int = 9, width: int = 10) -> str:
    lines = ['flow: feature', 'task: "please put a nail in the wall"', "a0: &a0 [" + ", ".join(['"lol"'] * width) + "]"]
    lines += [f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * width) + "]" for i in range(1, levels + 1)]
    return "\n".join(lines) + "\n"


def refusal(path: Path) -> tuple[float, int, str]:
    from twinframe.core.errors import ConfigError
    from twinframe.flows.pipelines.config import read_yaml

    tracemalloc.start()
    t0 = time.perf_counter()
    try:
        read_yaml(path)
        message = "accepted"
    except ConfigError as e:
        message = str(e)
    dt = time.perf_counter() - t0
    peak = tracemalloc.get_traced_memory()[1]
    tracemalloc.stop()
    return dt, peak, message


def digests_by_threads(config: Path, threads: list[int]) -> dict[int, dict[str, str]]:
    from threadpoolctl import threadpool_limits

    from twinframe.flows import api
    from twinframe.flows.engine.store import ArtifactStore

    loaded = api.load(config)
    out = {}
    with tempfile.TemporaryDirectory() as tmp:
        store = ArtifactStore(Path(tmp))
        api.execute(loaded, store=store, use_prefect=False)
        for n in threads:
            with threadpool_limits(limits=n, user_api="blas"):          # what OMP_NUM_THREADS=n would set
                res = api.execute(loaded, store=store, from_stage="register", use_prefect=False)
            if res.error is not None:
                sys.exit(f"benchmark run failed: {res.error}")
            out[n] = {f"{r.name}.{k}": v for r in res.run.reports if r.name in ("register", "frame")
                      for k, v in r.outputs.items()}
        store.close()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", type=Path, default=REPO / "configs" / "hammer_nail.yaml")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        bomb, binary = Path(tmp) / "bomb.yaml", Path(tmp) / "binary.yaml"
        bomb.write_text(alias_bomb())
        binary.write_bytes(bytes(range(256)) * 64)
        rows = [("alias bomb, 1e9 values once expanded", *refusal(bomb)),
                ("binary file, 16 KiB", *refusal(binary))]
    print(f"{'input':<40} {'seconds':>9} {'peak MB':>8}  message")
    for name, dt, peak, msg in rows:
        print(f"{name:<40} {dt:9.4f} {peak / 1e6:8.3f}  {msg[:90]}")
    threads = [1, 2, 4]
    digests = digests_by_threads(args.config, threads)
    same = all(d == digests[threads[0]] for d in digests.values())
    print()
    print(f"{'BLAS threads':<14} {'register.registration':<24} {'frame.frame':<24}")
    for n, d in digests.items():
        print(f"{n:<14} {d['register.registration'][7:23]:<24} {d['frame.frame'][7:23]:<24}")
    print(f"RESULT hostile bomb_refusal_s={rows[0][1]:.4f} bomb_peak_bytes={rows[0][2]} "
          f"binary_refusal_s={rows[1][1]:.4f} digests_equal_across_threads={1.0 if same else 0.0:.1f}")


if __name__ == "__main__":
    main()
