"""Pointing (the pointing paper) with the offline colour backend: success rate over procedural colour-wheel
pictures and the compute latency of one command.

Each picture: a 12-colour artist's wheel, a continuous hue wheel or the pointing paper's four flat colours,
turned at random, scaled and placed anywhere, seen slightly obliquely, under uneven light with a
colour cast, on a tinted background, blurred, noised and JPEG-compressed. The request names one of
the wheel's colours whose centre is at least --margin degrees from a quadrant boundary (a VLM shown
the same picture faces the same boundary ambiguity). A command counts as a success when the
backend's label is the picture's true quadrant. Latency per command, motion excluded: JPEG decode ->
quadrant -> centroid -> IK plan with safety checks -> encoded frames (a dry-run dispatch).
The paper measured 86.7 % with GPT-4o over 30 trials. Prints a table, then one RESULT line.

    .venv/bin/python benchmarks/pointing.py [--images 400] [--seed 0] [--margin 12]
"""
from __future__ import annotations

import argparse
import statistics
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from twinframe.hardware.arm.model import load_arm_model  # noqa: E402
from twinframe.hardware.camera import decode_image  # noqa: E402
from twinframe.hardware.dispatch import DispatchConfig, dispatch  # noqa: E402
from twinframe.tasks.models.offline.colour_quadrant import ColourQuadrant  # noqa: E402
from twinframe.tasks.motion import MotionConfig, plan_to_point  # noqa: E402
from twinframe.tasks.simulate.wheel_images import jpeg_bytes, random_params, render_wheel  # noqa: E402
from twinframe.tasks.wheel import QUADRANT_LABELS, WheelConfig, normalize_quadrant, quadrant_centroid  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--images", type=int, default=400)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--margin", type=float, default=12.0, help="degrees from a quadrant boundary")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    model, wheel, motion = load_arm_model(), WheelConfig(), MotionConfig()
    backend, dry = ColourQuadrant(), DispatchConfig()
    by_layout = defaultdict(lambda: [0, 0])
    latencies, quadrant_s, failures, unrecognized = [], [], [], 0
    n = 0
    while n < args.images:
        params = random_params(rng)
        img, truth = render_wheel(params)
        names = truth.unambiguous(args.margin)
        if not names:
            continue                       # a wheel turned so every colour sits on a boundary
        name = names[int(rng.integers(len(names)))]
        data = jpeg_bytes(img, 90) if params.jpeg_quality is None else jpeg_bytes(img, params.jpeg_quality)
        t0 = time.perf_counter()
        picture = decode_image(data)
        t1 = time.perf_counter()
        label = normalize_quadrant(backend.quadrant(picture, f"point to the {name} colour"))
        t2 = time.perf_counter()
        if label in QUADRANT_LABELS:
            plan = plan_to_point(quadrant_centroid(label, wheel), model, motion, normal_base=wheel.normal_base,
                                 standoff_m=wheel.standoff_m)
            dispatch(plan, model, dry)
        else:
            unrecognized += 1
        latencies.append(time.perf_counter() - t0)
        quadrant_s.append(t2 - t1)
        right = label == truth.quadrant(name)
        by_layout[params.layout][0] += right
        by_layout[params.layout][1] += 1
        if not right:
            failures.append((params.layout, name, truth.quadrant(name), label))
        n += 1
    ok = sum(v[0] for v in by_layout.values())
    print(f"pointing with the offline colour backend over {n} pictures (seed {args.seed}, margin {args.margin:g} deg)")
    print(f"{'layout':10s} {'pictures':>9s} {'success':>8s}")
    for layout, (r, t) in sorted(by_layout.items()):
        print(f"{layout:10s} {t:9d} {r / t:8.2%}")
    print(f"{'all':10s} {n:9d} {ok / n:8.2%}   (not recognized: {unrecognized})")
    lat = sorted(latencies)
    print(f"latency per command (decode + quadrant + centroid + plan + dry dispatch): median "
          f"{statistics.median(lat) * 1000:.1f} ms, p95 {lat[int(0.95 * (len(lat) - 1))] * 1000:.1f} ms, "
          f"max {lat[-1] * 1000:.1f} ms; quadrant alone median {statistics.median(quadrant_s) * 1000:.1f} ms")
    for f in failures[:10]:
        print("  miss: layout %s, asked %s, truth %s, answered %s" % f)
    print(f"RESULT pointing success={ok / n:.4f} latency_median_s={statistics.median(lat):.4f} images={n}")


if __name__ == "__main__":
    main()
