"""The whole feature flow on every task's demo capture (configs/tasks/*.yaml), against the capture's
ground truth: position and z-axis error of the frame, and seconds per stage. Offline defaults.

    .venv/bin/python benchmarks/end_to_end.py [--seeds 0 1 2]   (twin seeds; each a fresh twin)
"""
from __future__ import annotations

import argparse
import json
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(REPO))


def errors(frame: dict, truth: dict) -> tuple[float, float]:
    pos = float(np.linalg.norm(np.subtract(frame["origin"], truth["origin"])))
    cos = float(np.clip(np.dot(frame["z_axis"], truth["z_axis"]), -1, 1))
    return pos, float(np.degrees(np.arccos(cos)))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, nargs="+", default=[0, 1, 2])
    args = ap.parse_args()

    from twinframe.flows import api
    from twinframe.flows.engine.store import ArtifactStore

    store = ArtifactStore(Path(tempfile.mkdtemp(prefix="twinframe-e2e-")))
    rows, ok = [], []
    print(f"end-to-end on {len(list((REPO / 'configs' / 'tasks').glob('*.yaml')))} tasks x {len(args.seeds)} twin seeds")
    print(f"{'task':<20} {'seed':>4} {'pos mm':>8} {'z deg':>7} {'conf':>5} {'ok':>3} {'seconds':>8}  note")
    for cfg_path in sorted((REPO / "configs" / "tasks").glob("*.yaml")):
        truth_all = json.loads((REPO / "configs" / "data" / f"{cfg_path.stem}_truth.json").read_text())
        truth = truth_all["truth_frame"]
        size = truth.get("extent_m", 0.0)
        for seed in args.seeds:
            t0 = time.perf_counter()
            res = api.execute(api.load(cfg_path, [f"stages.twin.seed={seed}"]), store=store, use_prefect=False)
            dt = time.perf_counter() - t0
            if res.error is not None or "frame" not in res.summary:
                rows.append((cfg_path.stem, seed, np.nan, np.nan, dt))
                ok.append(False)
                print(f"{cfg_path.stem:<20} {seed:>4} {'-':>8} {'-':>7} {'-':>5} {'no':>3} {dt:8.2f}  {str(res.error)[:70]}")
                continue
            pos, ang = errors(res.summary["frame"], truth)
            good = pos <= max(0.005, 0.1 * size) and ang <= 10.0
            ok.append(good)
            rows.append((cfg_path.stem, seed, pos, ang, dt))
            print(f"{cfg_path.stem:<20} {seed:>4} {pos * 1000:8.1f} {ang:7.1f} {res.summary['frame']['confidence']:5.2f} "
                  f"{'yes' if good else 'no':>3} {dt:8.2f}")
    pos = [r[2] for r in rows if np.isfinite(r[2])]
    ang = [r[3] for r in rows if np.isfinite(r[3])]
    secs = [r[4] for r in rows]
    print(f"success {sum(ok)}/{len(ok)} (position <= max(5 mm, 10% of the feature), z within 10 deg)")
    print(f"RESULT end_to_end success={sum(ok) / len(ok):.4f} position_median_m={statistics.median(pos):.4f} "
          f"angle_median_deg={statistics.median(ang):.2f} seconds_median={statistics.median(secs):.2f} runs={len(ok)}")


if __name__ == "__main__":
    main()
