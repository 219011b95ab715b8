"""Feature detection on the procedural twins: mask IoU against the part-id map, lifted-point precision, seconds.

For each of the nine task relations and each twin seed: twin -> detect -> segment -> score -> reconstruct with the
offline backends. IoU compares the chosen view's mask with that view's pixels of the feature part; precision is the
fraction of the lifted feature points whose nearest tool surface belongs to the feature part. Prints a table per
task, then one RESULT line (medians over all runs; seconds = detect + segment + score + reconstruct).

    .venv/bin/python benchmarks/detection.py [--seeds 10] [--size 512]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from twinframe.core.artifacts import TaskSpec  # noqa: E402
from twinframe.flows.pipelines.slots import default_backend
from twinframe.tasks.detect import DetectConfig, detect  # noqa: E402
from twinframe.tasks.reconstruct import ReconstructConfig, reconstruct  # noqa: E402
from twinframe.tasks.score import ScoreConfig, score  # noqa: E402
from twinframe.tasks.segment import SegmentConfig, segment  # noqa: E402
from twinframe.tasks.simulate.ground_truth import lifted_point_precision, mask_iou  # noqa: E402
from twinframe.tasks.twin import TwinConfig, make_twins  # noqa: E402

TASKS = [
    ("hammer_nail", "hammer", "nail", "striking_face", "plane", "the hammer surface which touches the nail"),
    ("mug_place", "mug", "table", "bottom", "plane", "the mug surface which touches the table"),
    ("mug_fill", "mug", "bottle", "opening", "plane", "the part of the mug that the water flows into"),
    ("mug_pour", "mug", "bowl", "opening", "plane", "the part of the mug the liquid leaves through"),
    ("screwdriver_screw", "screwdriver", "screw", "tip", "vertex", "the end of the screwdriver in the screw head"),
    ("knife_cut", "knife", "bread", "cutting_edge", "edge", "the part of the knife that touches the bread"),
    ("spatula_flip", "spatula", "pancake", "blade", "plane", "the part of the spatula under the pancake"),
    ("salt_dispense", "salt_shaker", "plate", "dispensing_top", "plane", "the part the salt falls out of"),
    ("drill_hole", "power_drill", "wood_board", "chuck_tip", "vertex", "the part of the drill closest to the board"),
]


def task_spec(task_id, tool, target, feature_key, feature_type, query) -> TaskSpec:
    return TaskSpec(request=f"{tool} and {target}", task_id=task_id, tool=tool, target=target, action=task_id,
                    feature=feature_key.replace("_", " "), feature_key=feature_key, feature_type=feature_type,
                    image_prompt="", detection_query=f"Where is '{query}' in the image?")


def run_one(spec: TaskSpec, seed: int, size: int) -> dict:
    t = {}
    t0 = time.perf_counter()
    twins = make_twins(spec, TwinConfig(seed=seed, image_size_px=size), default_backend('twin'))
    t["twin"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    dets = detect(twins, spec, DetectConfig(), default_backend('detect'))
    t["detect"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    masks = segment(twins, dets, SegmentConfig(), default_backend('segment'))
    t["segment"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    scores = score(twins, masks, spec, ScoreConfig(), default_backend('score'))
    t["score"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    feat = reconstruct(twins, masks, scores, ReconstructConfig(), default_backend('reconstruct'))
    t["reconstruct"] = time.perf_counter() - t0
    i = scores.chosen
    gt = twins.views[i].part_id == twins.scene.feature_part
    m = masks.masks[i]
    iou = mask_iou(m, gt)
    best_iou = max(mask_iou(mm, g)
                   for mm, g in ((mm, v.part_id == twins.scene.feature_part)
                                 for mm, v in zip(masks.masks, twins.views)) if mm is not None)
    return {"iou": iou, "best_iou": best_iou, "precision": lifted_point_precision(twins, feat), "times": t,
            "boxes": sum(b.box_xyxy is not None for b in dets.boxes), "chosen": i}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--seeds", type=int, default=10, help="twin seeds per task (0..N-1)")
    ap.add_argument("--size", type=int, default=512, help="twin image size in pixels")
    args = ap.parse_args()
    run_one(task_spec(*TASKS[0]), 0, 128)                   # warm up imports and Open3D
    rows, all_runs = [], []
    for task in TASKS:
        spec = task_spec(*task)
        runs = [run_one(spec, seed, args.size) for seed in range(args.seeds)]
        all_runs += runs
        rows.append((task[0], runs))
    stages = ["twin", "detect", "segment", "score", "reconstruct"]
    head = (f"{'task':18s} {'IoU med':>7s} {'IoU min':>7s} {'best med':>8s} {'prec med':>8s} {'prec min':>8s} "
            f"{'boxes':>5s} " + " ".join(f"{s[:7]:>7s}" for s in stages) + f" {'d+s+s+r':>7s}")
    print(f"detection benchmark: {args.seeds} twin seeds per task, {args.size}x{args.size} px, seconds are medians")
    print(head)
    print("-" * len(head))
    for name, runs in rows:
        ious = [r["iou"] for r in runs]
        precs = [r["precision"] for r in runs]
        secs = {s: statistics.median(r["times"][s] for r in runs) for s in stages}
        four = statistics.median(sum(r["times"][s] for s in stages[1:]) for r in runs)
        print(f"{name:18s} {statistics.median(ious):7.3f} {min(ious):7.3f} "
              f"{statistics.median(r['best_iou'] for r in runs):8.3f} {statistics.median(precs):8.3f} "
              f"{min(precs):8.3f} {statistics.mean(r['boxes'] for r in runs):5.2f} "
              + " ".join(f"{secs[s]:7.3f}" for s in stages) + f" {four:7.3f}")
    iou_med = statistics.median(r["iou"] for r in all_runs)
    prec_med = statistics.median(r["precision"] for r in all_runs)
    prec_mean = statistics.mean(r["precision"] for r in all_runs)
    four = statistics.median(sum(r["times"][s] for s in stages[1:]) for r in all_runs)
    twin = statistics.median(r["times"]["twin"] for r in all_runs)
    print("-" * len(head))
    print(f"all {len(all_runs)} runs: IoU median {iou_med:.3f} (goal >= 0.85), IoU >= 0.7 in "
          f"{100 * np.mean([r['iou'] >= 0.7 for r in all_runs]):.0f}% of runs, precision median {prec_med:.3f} / "
          f"mean {prec_mean:.3f} (goal >= 0.97), detect+segment+score+reconstruct {four:.2f} s (goal <= 3 s), "
          f"twin {twin:.2f} s (goal <= 2 s)")
    print(f"RESULT detection iou_median={iou_med:.4f} precision={prec_med:.4f} precision_mean={prec_mean:.4f} "
          f"seconds={four:.3f} twin_seconds={twin:.3f} runs={len(all_runs)}")


if __name__ == "__main__":
    main()
