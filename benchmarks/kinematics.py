"""DOFBOT kinematics: batched analytic IK throughput and the FK(IK(x)) round-trip error.

Seeded random joint vectors inside the limits -> FK -> tool point, tool direction and tool x axis ->
IK (all four branches, nearest to the home pose) -> FK again. Throughput counts IK solves per second
of wall time over the whole batch (best of the repeats); round-trip error is the largest tool-point
distance over the solved targets. A second batch of random points in a box (mostly unreachable)
measures the failure path. Prints a table, then one RESULT line.

    .venv/bin/python benchmarks/kinematics.py [--n 1000000] [--repeats 3]
"""
from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from twinframe.hardware.arm.kinematics import fk, ik  # noqa: E402
from twinframe.hardware.arm.model import load_arm_model  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    model = load_arm_model()
    rng = np.random.default_rng(args.seed)
    lim = model.limits_rad
    q = rng.uniform(lim[:, 0], lim[:, 1], (args.n, 5))
    T = fk(model, q)
    pos, zdir, xdir = T[:, :3, 3].copy(), T[:, :3, 2].copy(), T[:, :3, 0].copy()
    box = rng.uniform([-0.35, -0.35, 0.0], [0.35, 0.35, 0.45], (args.n, 3))
    dirs = rng.normal(size=(args.n, 3))

    rows = []
    for name, p, d, x in (("reachable, position + direction", pos, zdir, None),
                          ("reachable, + roll (tool x)", pos, zdir, xdir),
                          ("random box, random direction", box, dirs, None)):
        best, res = np.inf, None
        for _ in range(args.repeats):
            t0 = time.perf_counter()
            res = ik(model, p, d, tool_x=x)
            best = min(best, time.perf_counter() - t0)
        ok = res.success
        err = np.linalg.norm(fk(model, res.q[ok])[:, :3, 3] - p[ok], axis=1) if ok.any() else np.array([np.nan])
        rows.append((name, args.n / best, ok.mean(), float(err.max()), best))
    t0 = time.perf_counter()
    fk(model, q)
    fk_rate = args.n / (time.perf_counter() - t0)

    print(f"DOFBOT analytic IK, batch of {args.n} targets, best of {args.repeats} (numpy, {model.name})")
    print(f"{'targets':36s} {'solves/s':>12s} {'solved':>8s} {'max FK(IK) err m':>17s} {'batch s':>8s}")
    for name, rate, succ, err, secs in rows:
        print(f"{name:36s} {rate:12.3e} {succ:8.2%} {err:17.3e} {secs:8.3f}")
    print(f"{'FK alone':36s} {fk_rate:12.3e}")
    rate = rows[0][1]
    roundtrip = max(rows[0][3], rows[1][3])
    print(f"RESULT kinematics solves_per_s={rate:.4g} roundtrip_max_m={roundtrip:.3g} solved={rows[0][2]:.4f} n={args.n}")


if __name__ == "__main__":
    main()
