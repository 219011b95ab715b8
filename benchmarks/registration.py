"""Registration benchmark: how often register + frame put the task frame where it belongs on a real-looking capture.

For every tool category and feature of the knowledge base, variants that differ from the canonical twin
(random proportions, scale 0.75-1.3) plus the real meshes in ../shared/data/real/ when present are
posed at random in front of a simulated depth camera (640x480, 60 deg, 1 mm depth noise, 2 % dropout,
2 % outliers) from viewpoints that see the feature, registered against the canonical twin, and the
fitted frame compared with the ground truth. Success: position error <= max(5 mm, 10 % of the
feature's size) and z-axis error <= 10 deg. Methods side by side: plain point-to-plane ICP, Open3D
FPFH + RANSAC + ICP, the paper's method as written, and the project's default. Views drawn anywhere
(the feature may be hidden) are reported apart, and register + frame is timed on 50k-point captures (each
category's view simulated at the resolution that gives about 50 000 points), in wall-clock seconds and in CPU
seconds of the process (the figure to compare on a shared machine).

    python benchmarks/registration.py            # 30 variants per feature, about 12 minutes on 2 cores
    python benchmarks/registration.py --quick    # 8 variants per feature
    python benchmarks/registration.py --variants 0 --hidden 0 --real-poses 0 --full-resolution
                                                 # register + frame on 2-million-point captures only
"""
from __future__ import annotations

import argparse
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
from twinframe.tasks.simulate.ground_truth import frame_matrix  # noqa: E402  (after the repo is on sys.path)

REAL_DIR = ROOT / ".." / "shared" / "data" / "real"
METHODS = ("icp", "fpfh", "paper", "default")
FEATURES = {"hammer": ["striking_face"], "mug": ["bottom", "opening"], "screwdriver": ["tip"],
            "knife": ["cutting_edge"], "spatula": ["blade"], "salt_shaker": ["dispensing_top"],
            "power_drill": ["chuck_tip"]}
REAL_MESHES = {"hammer_rawscan.ply": ("hammer", ["striking_face"]), "mug_red.ply": ("mug", ["bottom", "opening"]),
               "mug_white_yellow.ply": ("mug", ["bottom", "opening"]),
               "salt_pepper_shakers.ply": ("salt_shaker", ["dispensing_top"])}
VARIATION = 0.2                     # shapes.sample_params: 0.15 already gives clearly different variants
_TWINS: dict = {}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="8 variants per feature instead of 30")
    ap.add_argument("--variants", type=int, default=None, help="procedural variants per feature")
    ap.add_argument("--real-poses", type=int, default=None, help="random poses per real mesh and feature")
    ap.add_argument("--hidden", type=int, default=None, help="views drawn anywhere, per feature (default method)")
    ap.add_argument("--methods", default=",".join(METHODS), help="comma-separated subset of " + ",".join(METHODS))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--failures", action="store_true", help="list the default method's failed cases")
    ap.add_argument("--full-resolution", action="store_true",
                    help="also time register + frame on 2-million-point captures and compare their accuracy")
    args = ap.parse_args(argv)
    n_var = args.variants or (8 if args.quick else 30)
    n_real = args.real_poses or (3 if args.quick else 8)
    n_hidden = args.hidden if args.hidden is not None else (3 if args.quick else 8)
    methods = [m for m in args.methods.split(",") if m]
    cases = [("procedural", c, k, i, "seen") for c, keys in FEATURES.items() for k in keys for i in range(n_var)]
    if REAL_DIR.is_dir():
        cases += [("real", f, k, i, "seen") for f, (_, keys) in REAL_MESHES.items() if (REAL_DIR / f).is_file()
                  for k in keys for i in range(n_real)]
    else:
        print(f"(no real meshes: {REAL_DIR} is absent)")
    hidden = [("procedural", c, k, 500 + i, "any") for c, keys in FEATURES.items() for k in keys for i in range(n_hidden)]
    jobs = [(case, m) for m in methods for case in cases] + ([(case, "default") for case in hidden] if "default" in methods else [])
    t0 = time.time()
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        results = list(pool.map(_run, jobs, chunksize=4))
    sweep_s = time.time() - t0
    rows = {}
    for (case, method), r in zip(jobs, results):
        rows.setdefault((case[4], method), []).append((case, r))
    _table(rows, methods, cases)
    if args.failures:
        for case, r in rows.get(("seen", "default"), []):
            if not r["ok"]:
                print(f"  failed: {case} pos {r['pos'] * 1000:.1f} mm, axis {r['ang']:.1f} deg {r['error']}")
    hidden_summary = _hidden_table(rows.get(("any", "default"), []))
    seconds_50k, cpu_50k, points_50k = _time_50k() if "default" in methods else (float("nan"), float("nan"), 0)
    print(f"\nregister + frame on {points_50k:.0f}-point captures (median over categories, one process): "
          f"{seconds_50k:.2f} s, {cpu_50k:.2f} CPU s; sweep took {sweep_s / 60:.1f} min on {args.workers} workers")
    summary = {m: _summary([r for _, r in rows.get(("seen", m), [])]) for m in methods}
    d = summary.get("default", _summary([]))
    print(_goal_lines(rows, d, summary.get("icp"), seconds_50k))
    good = [r for _, r in rows.get(("seen", "default"), []) if r["ok"]]
    if good:
        fit = np.array([r["fitness"] for r in good])
        cov = np.array([r["coverage"] for r in good])
        print(f"default's successes: fitness 1st/5th percentile {np.percentile(fit, 1):.2f}/{np.percentile(fit, 5):.2f}, "
              f"coverage {np.percentile(cov, 1):.2f}/{np.percentile(cov, 5):.2f}")
    if hidden_summary:
        print(f"feature hidden from the sensor: default success {hidden_summary['hidden']:.2f} over "
              f"{hidden_summary['n_hidden']} views; feature seen in random views: {hidden_summary['seen']:.2f} over "
              f"{hidden_summary['n_seen']}")
    icp = summary.get("icp", {"success": float("nan")})["success"]
    full = ""
    if args.full_resolution:
        f = _time_full_resolution()
        full = (f" seconds_2m={f['seconds']:.3f} cpu_2m={f['cpu']:.3f} success_2m={f['success']:.4f} "
                f"success_2m_base={f['success_base']:.4f} position_median_2m_m={f['pos_med']:.5f} "
                f"seconds_2m_kept_50k={f['seconds_50k']:.3f} cpu_2m_kept_50k={f['cpu_50k']:.3f} "
                f"success_2m_kept_50k={f['success_50k']:.4f} seconds_2m_base={f['seconds_base']:.3f} "
                f"points_2m_base={f['points_base']:.0f}")
    print(f"RESULT registration success={d['success']:.4f} position_median_m={d['pos_med']:.5f} "
          f"angle_median_deg={d['ang_med']:.3f} icp_success={icp:.4f} seconds_50k={seconds_50k:.3f} "
          f"cpu_50k={cpu_50k:.3f} points_50k={points_50k:.0f}{full}")
    return 0


def make_case(kind: str, name: str, key: str, index: int, views: str, resolution=(640, 480), with_pose=False):
    """(twin, cloud, feature2cloud ground truth (4, 4), tolerance m, feature type, feature seen), and with
    with_pose also the mesh and its object2camera (4, 4)."""
    import open3d as o3d

    from twinframe.tasks.shapes import catalog as shapes
    from twinframe.tasks.simulate.capture import (
        CaptureConfig,
        feature_samples,
        look_at_object2camera,
        simulate_capture,
        twin_feature_from_shape,
        visible_fraction,
    )

    category = REAL_MESHES[name][0] if kind == "real" else name
    if (category, key) not in _TWINS:
        _TWINS[(category, key)] = twin_feature_from_shape(shapes.make_object(category), key)
    twin = _TWINS[(category, key)]
    seed = _stable_seed(kind, name, key, index)
    rng = np.random.default_rng(seed)
    if kind == "procedural":
        obj = shapes.make_object(category, shapes.sample_params(category, rng, (0.75, 1.3), VARIATION))
        gt = obj.features[key]
        mesh, f2o, extent, ftype = obj, gt.feature2object, gt.extent_m, gt.feature_type
    else:
        mesh, f2o, extent, ftype = real_mesh_truth(name, key)
    cfg = CaptureConfig(resolution_px=resolution, seed=int(rng.integers(2 ** 31)))
    probes = feature_samples(f2o, extent, ftype)
    if views == "seen":
        o2c = look_at_object2camera(mesh, f2o, rng, cfg, feature_points=probes)
        seen = True
    else:
        o2c = look_at_object2camera(mesh, None, rng, cfg.model_copy(update={"max_view_angle_deg": 180.0}))
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(np.asarray(mesh.vertices, np.float32)),
                            o3d.core.Tensor(np.asarray(mesh.faces, np.uint32)))
        seen = visible_fraction(scene, o2c, probes) >= cfg.min_feature_visible
    cloud = simulate_capture(mesh, o2c, cfg)
    if with_pose:
        return twin, cloud, o2c @ f2o, max(0.005, 0.1 * extent), ftype, seen, mesh, o2c
    return twin, cloud, o2c @ f2o, max(0.005, 0.1 * extent), ftype, seen


def real_mesh_truth(name: str, key: str):
    """The real mesh and the feature's frame on it, derived from its geometry (PROVENANCE.md gives none)."""
    import trimesh

    mesh = trimesh.load(REAL_DIR / name, process=False)
    v = np.asarray(mesh.vertices, np.float64)
    if name.startswith("hammer"):
        # head along x at the top of the handle; the end of constant height is the striking face, the
        # tapering end the claw
        x_min = v[:, 0].min()
        face = v[v[:, 0] < x_min + 0.0015]
        c = np.array([x_min, 0.5 * (face[:, 1].min() + face[:, 1].max()), 0.5 * (face[:, 2].min() + face[:, 2].max())])
        extent = float(max(np.ptp(face[:, 1]), np.ptp(face[:, 2])))
        return mesh, frame_matrix(c, [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]), extent, "plane"
    if name.startswith("mug"):
        if key == "opening":
            ring = v[v[:, 2] > v[:, 2].max() - 0.002]
            cx, cy, r = _circle(ring[:, :2])
            return mesh, frame_matrix([cx, cy, v[:, 2].max()], [0, 0, 1.0], [1.0, 0, 0]), 2 * r, "plane"
        foot = v[v[:, 2] < v[:, 2].min() + 0.002]
        rim = v[v[:, 2] > v[:, 2].max() - 0.002]
        cx, cy, _ = _circle(rim[:, :2])             # the axis; the footprint's centre lies under it
        r = float(np.percentile(np.hypot(foot[:, 0] - cx, foot[:, 1] - cy), 98))
        return mesh, frame_matrix([cx, cy, v[:, 2].min()], [0, 0, -1.0], [1.0, 0, 0]), 2 * r, "plane"
    # salt shaker: one shaker standing on z = 0, its cap's slightly domed top facing +z; the plane
    # touches the dome's apex, as the other real features' planes touch their outermost points
    top = v[v[:, 2] > v[:, 2].max() - 0.004]
    c = 0.5 * (v[:, :2].max(0) + v[:, :2].min(0))
    extent = float(2 * np.percentile(np.hypot(top[:, 0] - c[0], top[:, 1] - c[1]), 95))
    return mesh, frame_matrix([c[0], c[1], v[:, 2].max()], [0, 0, 1.0], [1.0, 0, 0]), extent, "plane"


def _run(job):
    (kind, name, key, index, views), method = job
    from twinframe.tasks.frame import FrameConfig, fit_frame
    from twinframe.tasks.register.stage import RegisterConfig, register

    twin, cloud, G, tol, ftype, seen = make_case(kind, name, key, index, views)
    t_cpu, t_wall = time.process_time(), time.perf_counter()
    try:
        reg = register(twin, cloud, RegisterConfig(method=method))
        frame = fit_frame(reg, ftype, FrameConfig())
        coverage = next((d["coverage"] for d in reg.diagnostics if d.get("step") == "agreement"), float("nan"))
        fitness = reg.fitness
        F = frame.matrix()
        pos = float(np.linalg.norm(F[:3, 3] - G[:3, 3]))
        ang = float(np.degrees(np.arccos(np.clip(F[:3, 2] @ G[:3, 2], -1.0, 1.0))))
        error = ""
    except Exception as exc:                          # a refusal (fitness floor) counts as a failure
        pos, ang, error = 1.0, 180.0, type(exc).__name__     # counted as 1 m and 180 deg off
        fitness = coverage = float("nan")
    return {"ok": pos <= tol and ang <= 10.0, "pos": pos, "ang": ang, "cpu": time.process_time() - t_cpu,
            "wall": time.perf_counter() - t_wall, "error": error, "seen": seen, "n": len(cloud.points),
            "fitness": fitness, "coverage": coverage}


def _table(rows, methods, cases) -> None:
    groups = sorted({(c[0], c[1], c[2]) for c in cases}, key=lambda g: (g[0] != "procedural", g[1], g[2]))
    print(f"{'object':28s} {'feature':15s} {'n':>3s} | " + " | ".join(f"{m:^33s}" for m in methods))
    print(f"{'':28s} {'':15s} {'':>3s} | " + " | ".join(f"{'succ':>5s} {'pos50':>6s} {'pos90':>6s} {'ang50':>5s} {'ang90':>5s} {'s':>4s}"
                                                     for _ in methods))
    for g in groups + [("all", "", "")]:
        cells, n = [], 0
        for m in methods:
            rs = [r for c, r in rows.get(("seen", m), []) if g[0] == "all" or (c[0], c[1], c[2]) == g]
            n = len(rs)
            s = _summary(rs)
            cells.append(f"{s['success']:5.2f} {s['pos_med'] * 1000:6.1f} {s['pos_p90'] * 1000:6.1f} "
                         f"{s['ang_med']:5.1f} {s['ang_p90']:5.1f} {s['cpu']:4.2f}")
        label = g[1] if g[0] == "procedural" else (f"real {g[1]}" if g[0] == "real" else "ALL (seen feature)")
        print(f"{label[:28]:28s} {g[2]:15s} {n:3d} | " + " | ".join(cells))
    print("pos in mm, ang in deg (50th and 90th percentiles), s = CPU seconds of register + frame per case")


def _hidden_table(rs):
    if not rs:
        return None
    seen = [r for _, r in rs if r["seen"]]
    hid = [r for _, r in rs if not r["seen"]]
    return {"seen": _summary(seen)["success"], "n_seen": len(seen), "hidden": _summary(hid)["success"], "n_hidden": len(hid)}


def _summary(rs) -> dict:
    if not rs:
        nan = float("nan")
        return {"success": nan, "pos_med": nan, "pos_p90": nan, "ang_med": nan, "ang_p90": nan, "cpu": nan}
    pos = np.array([r["pos"] for r in rs])
    ang = np.array([r["ang"] for r in rs])
    return {"success": float(np.mean([r["ok"] for r in rs])), "pos_med": float(np.median(pos)),
            "pos_p90": float(np.percentile(pos, 90)), "ang_med": float(np.median(ang)),
            "ang_p90": float(np.percentile(ang, 90)), "cpu": float(np.mean([r["cpu"] for r in rs]))}


def _goal_lines(rows, d, icp, seconds_50k) -> str:
    per_cat = {}
    for c, r in rows.get(("seen", "default"), []):
        cat = REAL_MESHES[c[1]][0] if c[0] == "real" else c[1]
        per_cat.setdefault(cat, []).append(r)
    worst = min(per_cat.items(), key=lambda kv: _summary(kv[1])["success"]) if per_cat else ("-", [])
    lines = ["\ngoals (default): success >= 0.95 in every category, median position <= 3 mm, median axis <= 3 deg, "
             ">= 25 points above plain ICP, <= 1 s on 50k points",
             f"  worst category {worst[0]}: {_summary(worst[1])['success']:.2f}; median position {d['pos_med'] * 1000:.1f} mm; "
             f"median axis {d['ang_med']:.1f} deg; "
             f"{(d['success'] - icp['success']) * 100 if icp else float('nan'):.0f} points above plain ICP; {seconds_50k:.2f} s on 50k"]
    return "\n".join(lines)


def _time_50k(target: int = 50000, repeats: int = 3) -> tuple[float, float, float]:
    """register + frame (with the registration's byte round trip, as between two stages) on each category's
    view simulated at the resolution that gives about `target` points: median over categories of the best
    of `repeats` wall-clock and CPU seconds, and the median point count."""
    per_cat, per_cat_cpu, sizes = [], [], []
    for cat, keys in FEATURES.items():
        twin, cloud, *_ = make_case("procedural", cat, keys[0], 900, "seen")
        k = np.sqrt(target / max(len(cloud.points), 1))
        twin, cloud, G, tol, ftype, _ = make_case("procedural", cat, keys[0], 900, "seen",
                                                 (int(round(640 * k)), int(round(480 * k))))
        times = [_timed(twin, cloud, ftype)[:2] for _ in range(repeats)]
        per_cat.append(min(t[0] for t in times))
        per_cat_cpu.append(min(t[1] for t in times))
        sizes.append(len(cloud.points))
        print(f"  50k timing {cat:12s} {len(cloud.points):6d} points: {per_cat[-1]:.2f} s, {per_cat_cpu[-1]:.2f} CPU s")
    return float(np.median(per_cat)), float(np.median(per_cat_cpu)), float(np.median(sizes))


def _timed(twin, cloud, ftype):
    """Wall-clock and CPU seconds of register + frame with the registration's byte round trip (as between
    two stages, under the stages' thread budget), and the frame (4, 4)."""
    from twinframe.flows.engine.numeric import fixed_numeric_threads
    from twinframe.tasks.frame import FrameConfig, fit_frame
    from twinframe.tasks.register.stage import RegisterConfig, Registration, register

    with fixed_numeric_threads():
        t, c = time.perf_counter(), time.process_time()
        reg = Registration.from_parts(register(twin, cloud, RegisterConfig()).parts())
        F = fit_frame(reg, ftype, FrameConfig()).matrix()
        return time.perf_counter() - t, time.process_time() - c, F


def _time_full_resolution(target: int = 2_000_000, seeds=(901,), kept: int = 50_000) -> dict:
    """register + frame (with the registration's byte round trip, as between two stages) on captures of
    `target` points: each a normal capture's view sampled again and again at sub-pixel offsets (the
    camera turned by under a pixel, its noise and dropout drawn afresh), as a full-resolution sensor sees
    it. Reports the median seconds (wall and CPU) and the success on these captures, on the same clouds
    kept down to an even share of `kept` points (the 50k goal on the same views), and on the
    normal-resolution capture of the same view (accuracy must not change)."""
    from twinframe.core.artifacts import PointCloud
    from twinframe.tasks.simulate.capture import CaptureConfig, simulate_capture

    runs: dict[str, dict[str, list]] = {k: {"wall": [], "cpu": [], "ok": [], "pos": [], "n": []}
                                        for k in ("base", "2m", "50k")}
    print(f"\nregister + frame on {target / 1e6:.0f}M-point captures")
    for cat, keys in FEATURES.items():
        for seed in seeds:
            twin, cloud, G, tol, ftype, _, mesh, o2c = make_case("procedural", cat, keys[0], seed, "seen",
                                                                  (1280, 960), with_pose=True)
            rng = np.random.default_rng(seed)
            f_px = 0.5 * 2560 / np.tan(np.radians(30.0))
            parts = [np.asarray(cloud.points)]
            while sum(len(p) for p in parts) < target:
                turn = _small_rotation(rng.normal(0, 0.5 / f_px, 3))      # under a pixel
                J = np.eye(4)
                J[:3, :3] = turn
                c = simulate_capture(mesh, J @ o2c, CaptureConfig(resolution_px=(2560, 1920),
                                                                  seed=int(rng.integers(2 ** 31))))
                parts.append(np.asarray(c.points) @ turn)               # back into the first camera's frame
            dense = np.concatenate(parts)[:target]
            step = int(np.ceil(target / kept))
            for key, pc in (("base", cloud), ("2m", PointCloud(dense)), ("50k", PointCloud(dense[::step]))):
                wall, cpu, F = _timed(twin, pc, ftype)
                pos = float(np.linalg.norm(F[:3, 3] - G[:3, 3]))
                ang = float(np.degrees(np.arccos(np.clip(F[:3, 2] @ G[:3, 2], -1.0, 1.0))))
                r = runs[key]
                for name, v in (("wall", wall), ("cpu", cpu), ("ok", pos <= tol and ang <= 10.0), ("pos", pos),
                                ("n", len(pc.points))):
                    r[name].append(v)
                print(f"  {cat:12s} {seed} {len(pc.points):8d} points: {wall:5.2f} s, {cpu:5.2f} CPU s, position "
                      f"{pos * 1000:5.1f} mm, axis {ang:4.1f} deg {'ok' if r['ok'][-1] else 'MISS'}")
    med = {k: {n: float(np.median(v)) for n, v in r.items()} for k, r in runs.items()}
    return {"seconds": med["2m"]["wall"], "cpu": med["2m"]["cpu"], "success": float(np.mean(runs["2m"]["ok"])),
            "success_base": float(np.mean(runs["base"]["ok"])), "pos_med": med["2m"]["pos"],
            "seconds_50k": med["50k"]["wall"], "cpu_50k": med["50k"]["cpu"],
            "success_50k": float(np.mean(runs["50k"]["ok"])), "seconds_base": med["base"]["wall"],
            "points_base": med["base"]["n"]}


def _small_rotation(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    K = np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]]) / max(th, 1e-12)
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def _circle(xy: np.ndarray) -> tuple[float, float, float]:
    """Least-squares circle through (N, 2) points: centre x, y and radius."""
    A = np.column_stack([2 * xy[:, 0], 2 * xy[:, 1], np.ones(len(xy))])
    b = (xy ** 2).sum(1)
    cx, cy, c = np.linalg.lstsq(A, b, rcond=None)[0]
    return float(cx), float(cy), float(np.sqrt(c + cx * cx + cy * cy))


def _stable_seed(*parts) -> int:
    import zlib
    return zlib.crc32("/".join(str(p) for p in parts).encode())


if __name__ == "__main__":
    sys.exit(main())
