"""Real-object benchmark: the whole feature flow, as a new user runs it, on real meshes nobody tuned for.

For every annotated feature of ../shared/data/real-dev/frames.json (laser scans, photogrammetry and CAD
of household tools), several single-view captures are made by the simulated depth camera: a random
viewpoint with the feature facing the camera within 70 deg, a random roll, 1 mm noise along the ray,
5 % dropout and 1 % outliers, the cloud in the camera's own frame. Each capture goes through
`twinframe run CONFIG --json` with a request in plain words, phrased differently from the knowledge
base's own examples. A case succeeds when the run returns a frame of the right feature type whose
origin lies within max(5 mm, 10 % of the feature's size) and whose z axis lies within 10 deg of the
annotated frame or of one of its alt_frames (either sign of z when the entry is sign_agnostic). A run
that refuses (exit code 1) counts as a miss with the reason kept; refusals and wrong frames are
reported apart, because a refusal is what a robot can live with.

    python benchmarks/real_objects.py                              # 3 captures per feature
    python benchmarks/real_objects.py --captures 1 --categories mug,hammer --workers 2
    python benchmarks/real_objects.py --failures                   # list every miss and why
    python benchmarks/real_objects.py --data PATH/TO/real-dev      # the data kept somewhere else
    python benchmarks/real_objects.py --captures 1 --user-twin     # twin.mesh without points, see below

With --user-twin each run's twin is a user's twin mesh without marked points (`twin.mesh` alone, the feature
found from the mesh's geometry): a DIFFERENT mesh of the same category, the next real-dev mesh annotated with the
same feature (the procedural family exported to a file when there is no other). The RESULT line then also counts
the runs refused because the twin's feature could not be chosen (`twin_refused`). --finder-only measures that choice
alone: the feature found on each real-dev mesh itself, against its own annotation, in the mesh's coordinates (no
capture, no flow; RESULT real_objects_finder).

Skips (exit 0, a RESULT line with cases=0) when ../shared/data/real-dev is absent.
"""
from __future__ import annotations

import argparse
import hashlib
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
REAL_DEV = ROOT / ".." / "shared" / "data" / "real-dev"
VIEW_CONE_DEG = 70.0
NOISE_M, DROPOUT, OUTLIERS = 0.001, 0.05, 0.01
ANGLE_TOL_DEG = 10.0

# Requests a user might type, per (category, feature), worded unlike the knowledge base's examples
# (configs/knowledge/*.yaml); a capture's index picks one, so every phrasing is exercised.
REQUESTS = {
    ("hammer", "striking_face"): ["hammer this nail into the fence post", "knock the nail into the wooden beam",
                                  "bang a nail into the timber"],
    ("mug", "bottom"): ["set my mug down on the kitchen table", "put the coffee mug back on the worktop",
                        "leave the mug on the bench"],
    ("mug", "opening"): ["pour some tea into the mug", "fill my mug with hot water", "refill the mug with juice"],
    ("cup", "bottom"): ["put the cup down on the counter", "set this cup on the table", "place the cup on the shelf"],
    ("cup", "opening"): ["pour some water into the cup", "fill this cup with milk", "refill the cup with juice"],
    ("screwdriver", "tip"): ["screw in the loose screw on the hinge", "tighten this bolt with the screwdriver",
                             "unscrew the screw from the cover"],
    ("knife", "cutting_edge"): ["slice the tomato", "cut the cake into pieces", "cut a piece off the baguette"],
    ("spatula", "blade"): ["turn the pancake over", "flip the burger patty with the spatula",
                           "slide the turner under the omelette"],
    ("power_drill", "chuck_tip"): ["use the drill to make a hole in this plank", "bore a hole into the timber",
                                   "drill through the wooden board"],
    ("bowl", "bottom"): ["set the bowl down on the counter", "put the bowl on the shelf",
                         "place the salad bowl on the table"],
    ("spoon", "scoop"): ["scoop some flour with the spoon", "take a spoonful of sugar",
                         "spoon some rice out of the pot"],
    ("frying_pan", "cooking_surface"): ["cook an egg in the frying pan", "fry the bacon in the pan",
                                        "put the pancake batter in the skillet"],
    ("plate", "serving_surface"): ["serve the salad on the plate", "put the sandwich on the plate",
                                   "place the cake on a plate"],
}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--captures", type=int, default=3, help="single-view captures per annotated feature (default 3)")
    ap.add_argument("--categories", default="", help="comma-separated subset of categories (default: all)")
    ap.add_argument("--workers", type=int, default=2, help="runs in parallel (default 2)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE",
                    help="passed to every `twinframe run` (e.g. stages.frame.min_confidence=0)")
    ap.add_argument("--store", type=Path, default=None,
                    help="artifact store shared by the runs (default: a temporary one, removed afterwards)")
    ap.add_argument("--failures", action="store_true", help="list every missed case and why")
    ap.add_argument("--data", type=Path, default=REAL_DEV,
                    help="the real-dev folder (frames.json and the meshes; default ../shared/data/real-dev)")
    ap.add_argument("--user-twin", action="store_true",
                    help="twin each case with another mesh of its category as twin.mesh, no feature points")
    ap.add_argument("--finder-only", action="store_true",
                    help="only the feature found on each mesh without points, against its own annotation")
    ap.add_argument("--json-out", type=Path, default=None, help="write every case's result to this JSON file")
    args = ap.parse_args(argv)
    frames_json = args.data / "frames.json"
    if not frames_json.is_file():
        print(f"(skipped: {args.data.resolve()} is absent; the real-dev meshes are development data outside the product)")
        print("RESULT real_objects success=nan worst_category=none position_median_m=nan angle_median_deg=nan "
              "seconds_median=nan cases=0")
        return 0
    entries = [{**e, "_dir": str(args.data)} for e in json.loads(frames_json.read_text())]
    wanted = {c.strip() for c in args.categories.split(",") if c.strip()}
    entries = [e for e in entries if not wanted or e["category"] in wanted]
    if args.finder_only:
        return _finder_only(entries)
    store = args.store or Path(tempfile.mkdtemp(prefix="twinframe-real-objects-"))
    work = Path(tempfile.mkdtemp(prefix="twinframe-real-captures-"))
    twins = {e["id"]: _twin_mesh(e, entries, work) for e in entries} if args.user_twin else {}
    jobs = [(e, i, str(store), str(work), tuple(args.set), twins.get(e["id"])) for e in entries
            for i in range(args.captures)]
    t0 = time.time()
    try:
        with ProcessPoolExecutor(max_workers=max(1, args.workers)) as pool:
            results = list(pool.map(run_case, jobs))
    finally:
        shutil.rmtree(work, ignore_errors=True)
        if args.store is None:
            shutil.rmtree(store, ignore_errors=True)
    sweep_s = time.time() - t0
    if args.json_out:
        args.json_out.write_text(json.dumps(results, indent=1))
    _table(results)
    if args.failures:
        print("\nmisses:")
        for r in results:
            if not r["ok"]:
                print(f"  {r['id']} #{r['capture']} ({r['request']!r} -> {r['tool']}/{r['feature_type']}): "
                      f"{_why(r)}")
    s = summary(results)
    per_cat = {c: summary([r for r in results if r["category"] == c]) for c in sorted({r["category"] for r in results})}
    worst = min(per_cat, key=lambda c: per_cat[c]["success"]) if per_cat else "none"
    cf = confidence_floor(results)
    print(f"\nconfidence floor: refused {cf['wrong_refused']:.2f} of {cf['n_wrong']} wrong frames, kept "
          f"{cf['right_kept']:.2f} of {cf['n_right']} right ones")
    print(f"{len(results)} runs in {sweep_s / 60:.1f} min on {args.workers} workers; goal: success >= 0.95 overall "
          f"and >= 0.90 in every category")
    print(f"RESULT real_objects success={s['success']:.4f} worst_category={worst} "
          f"position_median_m={s['pos_med']:.5f} angle_median_deg={s['ang_med']:.3f} "
          f"seconds_median={s['sec_med']:.3f} cases={len(results)} wrong_refused={cf['wrong_refused']:.4f} "
          f"right_kept={cf['right_kept']:.4f}" + (f" twin_refused={_twin_refused(results)}" if args.user_twin else ""))
    return 0


def _twin_mesh(entry: dict, entries: list[dict], work: Path) -> tuple[str, str]:
    """(path of a PLY in metres, what it is): the next other mesh of the entry's category annotated with the same
    feature, or the category's procedural family exported when there is none."""
    import trimesh

    key = feature_key(entry)
    same = [e for e in entries if e["category"] == entry["category"] and feature_key(e) == key]
    others = [e for e in same if e["local_path"] != entry["local_path"]]
    path = work / f"twin_of_{entry['id']}.ply"
    if others:
        twin = others[(same.index(entry)) % len(others)]
        load_mesh(twin).export(path)
        return str(path), twin["id"]
    from twinframe.tasks.shapes.catalog import make_object
    obj = make_object(entry["category"])
    trimesh.Trimesh(obj.vertices, obj.faces).export(path)
    return str(path), f"procedural {entry['category']}"


def _finder_only(entries: list[dict]) -> int:
    """The twin stage's choice of feature on each mesh with no points marked, judged in the mesh's coordinates."""
    from twinframe.core.artifacts import Mesh
    from twinframe.core.errors import ConfigError
    from twinframe.tasks.mesh_io import UserTwinMesh
    from twinframe.tasks.models.offline.user_twin import RegionSettings, user_tool
    from twinframe.tasks.twin import TwinConfig

    c = TwinConfig()
    region = RegionSettings(c.max_point_offset_m, c.feature_radius_m, c.flat_angle_deg)
    rows = []
    for e in entries:
        tm, key = load_mesh(e), feature_key(e)
        v = np.asarray(tm.vertices)
        user = UserTwinMesh(Mesh(v, np.asarray(tm.faces), np.zeros(len(v), np.int64)), np.zeros((0, 3)), e["id"], "m")
        truths = [(frame_matrix(e["frame"]), max(0.005, 0.1 * e["feature_size_m"]))]
        sizes = e.get("alt_feature_size_m") or []
        truths += [(frame_matrix(a), max(0.005, 0.1 * (sizes[k] if k < len(sizes) else e["feature_size_m"])))
                   for k, a in enumerate(e.get("alt_frames") or [])]
        t = time.perf_counter()
        try:
            T = user_tool(user, e["category"], key, e["feature_type"], key, region).features[key].feature2object
            right, pos, ang, _ = _judge({"origin": T[:3, 3], "z_axis": T[:3, 2], "feature_type": e["feature_type"]},
                                        e, truths)
            rows.append((e, "right" if right else "wrong", pos, ang, time.perf_counter() - t))
        except ConfigError as exc:
            rows.append((e, "refused", np.nan, np.nan, time.perf_counter() - t))
            print(f"  refused {e['id']}: {str(exc)[:160]}")
    print(f"{'category':12s} {'n':>3s} {'right':>5s} {'wrong':>5s} {'refus':>5s}")
    for cat in sorted({e["category"] for e, *_ in rows}):
        rs = [r for r in rows if r[0]["category"] == cat]
        print(f"{cat:12s} {len(rs):3d} " + " ".join(f"{sum(r[1] == k for r in rs):5d}" for k in ("right", "wrong",
                                                                                                  "refused")))
    for e, verdict, pos, ang, _ in rows:
        if verdict == "wrong":
            print(f"  wrong {e['id']}: {pos * 1000:.1f} mm, {ang:.1f} deg")
    n = max(len(rows), 1)
    count = {k: sum(r[1] == k for r in rows) for k in ("right", "wrong", "refused")}
    print(f"RESULT real_objects_finder success={count['right'] / n:.4f} wrong={count['wrong'] / n:.4f} "
          f"refused={count['refused'] / n:.4f} cases={len(rows)} "
          f"seconds_median={float(np.median([r[4] for r in rows])) if rows else float('nan'):.3f}")
    return 0


def _twin_refused(results: list[dict]) -> int:
    return sum(1 for r in results if r["error"].startswith("ConfigError: twin"))


def load_mesh(entry: dict):
    """The entry's mesh in metres (its parts concatenated), as a trimesh.Trimesh (read by Open3D, which
    needs no image library for textured files)."""
    import open3d as o3d
    import trimesh

    verts, faces, offset = [], [], 0
    for rel in [entry["local_path"], *(entry.get("extra_local_paths") or [])]:
        m = o3d.io.read_triangle_mesh(str(Path(entry["_dir"]) / rel))
        v, f = np.asarray(m.vertices, np.float64), np.asarray(m.triangles, np.int64)
        if len(f) == 0:
            raise SystemExit(f"real_objects: {rel} has no triangles")
        verts.append(v)
        faces.append(f + offset)
        offset += len(v)
    return trimesh.Trimesh(np.concatenate(verts) * float(entry["scale"]), np.concatenate(faces), process=False)


def frame_matrix(frame: dict) -> np.ndarray:
    """(4, 4) feature2mesh from an annotation's origin and axes."""
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = frame["x_axis"], frame["y_axis"], frame["z_axis"]
    T[:3, 3] = frame["origin"]
    return T


def feature_key(entry: dict) -> str:
    """The feature's name, as the annotation id spells it after its '__'."""
    return entry["id"].split("__", 1)[1]


def make_capture(entry: dict, index: int):
    """(cloud (N, 3) camera frame, [(feature2camera (4, 4), tolerance m)] for the frame and its alt_frames)."""
    from twinframe.tasks.simulate.capture import (
        CaptureConfig,
        feature_samples,
        look_at_object2camera,
        simulate_capture,
    )

    rng = np.random.default_rng(_stable_seed(entry["id"], index))
    mesh = load_mesh(entry)
    f2o = frame_matrix(entry["frame"])
    size = float(entry["feature_size_m"])
    cfg = CaptureConfig(noise_m=NOISE_M, dropout=DROPOUT, outlier_fraction=OUTLIERS,
                        max_view_angle_deg=VIEW_CONE_DEG, seed=int(rng.integers(2 ** 31)))
    probes = feature_samples(f2o, size, entry["feature_type"])
    o2c = look_at_object2camera(mesh, f2o, rng, cfg, feature_points=probes)
    cloud = simulate_capture(mesh, o2c, cfg)
    alt_sizes = entry.get("alt_feature_size_m") or []
    truths = [(o2c @ f2o, max(0.005, 0.1 * size))]
    for k, alt in enumerate(entry.get("alt_frames") or []):
        alt_size = float(alt_sizes[k]) if k < len(alt_sizes) else size
        truths.append((o2c @ frame_matrix(alt), max(0.005, 0.1 * alt_size)))
    return cloud.points, truths


def run_case(job) -> dict:
    """Capture, run the CLI on it, and compare the frame it returns with the annotation."""
    entry, index, store, work, overrides, twin = job
    from twinframe.flows.cli.capture import write_cloud

    requests = REQUESTS.get((entry["category"], feature_key(entry)), [entry["task"]])
    request = requests[index % len(requests)]
    points, truths = make_capture(entry, index)
    stem = Path(work) / f"{entry['id']}_{index}"
    write_cloud(points, stem.with_suffix(".ply"))
    config = stem.with_suffix(".yaml")
    run_config = {"flow": "feature", "task": request, "real_object": {"point_cloud": str(stem.with_suffix(".ply"))}}
    if twin is not None:
        run_config["twin"] = {"mesh": twin[0]}
    config.write_text(json.dumps(run_config))
    cmd = [str(_twinframe()), "run", str(config), "--json", "--quiet", "--store", store]
    for o in overrides:
        cmd += ["--set", o]
    t = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=work)
    seconds = time.perf_counter() - t
    out = {"id": entry["id"], "category": entry["category"], "capture": index, "request": request,
           "points": int(len(points)), "seconds": seconds, "exit": proc.returncode, "tool": None,
           "feature_type": None, "confidence": None, "pos": 1.0, "ang": 180.0, "type_ok": False, "ok": False,
           "error": ""}
    try:
        result = json.loads(proc.stdout[proc.stdout.index("{"):]) if "{" in proc.stdout else {}
    except json.JSONDecodeError:
        result = {}
    task = result.get("task") or {}
    out["tool"] = task.get("tool")
    if "error" in result:
        out["error"] = f"{result['error']['type']}: {result['error']['message']}"
    elif proc.returncode != 0:
        out["error"] = (proc.stderr.strip().splitlines() or [f"exit {proc.returncode}"])[-1]
    refused = ((result.get("error") or {}).get("details") or {}).get("refused_frame")
    if refused is not None:                   # a frame the confidence floor held back: was it right?
        out["refused_confidence"] = refused.get("confidence")
        out["refused_right"] = _judge(refused, entry, truths)[0]
    frame = result.get("frame")
    if frame is None:
        return out
    out["feature_type"], out["confidence"] = frame["feature_type"], frame.get("confidence")
    right, out["pos"], out["ang"], out["tol"] = _judge(frame, entry, truths)
    out["type_ok"] = frame["feature_type"] == entry["feature_type"]
    out["ok"] = bool(right and proc.returncode == 0)
    return out


def _judge(frame: dict, entry: dict, truths) -> tuple[bool, float, float, float]:
    """(right, position error m, z error deg, tolerance m) of a JSON frame against the nearest of the
    annotated frame and its alt_frames."""
    origin, z = np.asarray(frame["origin"], float), np.asarray(frame["z_axis"], float)
    best = None
    for G, tol in truths:
        pos = float(np.linalg.norm(origin - G[:3, 3]))
        cos = float(np.clip(z @ G[:3, 2] / max(np.linalg.norm(z), 1e-12), -1.0, 1.0))
        ang = float(np.degrees(np.arccos(abs(cos) if entry.get("sign_agnostic") else cos)))
        score = max(pos / tol, ang / ANGLE_TOL_DEG)          # the nearest of the equally right frames
        if best is None or score < best[0]:
            best = (score, pos, ang, tol)
    _, pos, ang, tol = best
    right = frame["feature_type"] == entry["feature_type"] and pos <= tol and ang <= ANGLE_TOL_DEG
    return bool(right), pos, ang, tol


def confidence_floor(results: list[dict]) -> dict:
    """How the frame stage's confidence floor sorted the frames it saw: the share of wrong frames it
    refused and of right frames it kept (frames it returned, and frames it refused, judged alike)."""
    right = [r["ok"] for r in results if r["feature_type"] is not None] + \
        [r["refused_right"] for r in results if "refused_right" in r]
    kept = [True] * sum(r["feature_type"] is not None for r in results) + \
        [False] * sum("refused_right" in r for r in results)
    pairs = list(zip(right, kept))
    n_wrong = sum(not a for a, _ in pairs)
    n_right = sum(a for a, _ in pairs)
    return {"wrong_refused": sum((not a) and not k for a, k in pairs) / n_wrong if n_wrong else float("nan"),
            "right_kept": sum(a and k for a, k in pairs) / n_right if n_right else float("nan"),
            "n_wrong": n_wrong, "n_right": n_right}


def summary(rs: list[dict]) -> dict:
    nan = float("nan")
    if not rs:
        return {"success": nan, "pos_med": nan, "ang_med": nan, "sec_med": nan, "refused": nan, "wrong": nan}
    framed = [r for r in rs if r["feature_type"] is not None]
    return {"success": float(np.mean([r["ok"] for r in rs])),
            "pos_med": float(np.median([r["pos"] for r in framed])) if framed else nan,
            "ang_med": float(np.median([r["ang"] for r in framed])) if framed else nan,
            "sec_med": float(np.median([r["seconds"] for r in rs])),
            "refused": float(np.mean([r["feature_type"] is None for r in rs])),
            "wrong": float(np.mean([r["feature_type"] is not None and not r["ok"] for r in rs]))}


def _table(results: list[dict]) -> None:
    cats = sorted({r["category"] for r in results})
    print(f"{'category':12s} {'meshes':>6s} {'cases':>5s} {'ok':>4s} {'succ':>5s} {'wrong':>5s} {'refus':>5s} "
          f"{'pos50':>6s} {'pos90':>6s} {'ang50':>5s} {'ang90':>5s} {'s50':>5s}")
    for c in [*cats, None]:
        rs = [r for r in results if c is None or r["category"] == c]
        s = summary(rs)
        framed = [r for r in rs if r["feature_type"] is not None]
        p90 = np.percentile([r["pos"] for r in framed], 90) * 1000 if framed else float("nan")
        a90 = np.percentile([r["ang"] for r in framed], 90) if framed else float("nan")
        print(f"{(c or 'ALL'):12s} {len({r['id'] for r in rs}):6d} {len(rs):5d} {sum(r['ok'] for r in rs):4d} "
              f"{s['success']:5.2f} {s['wrong']:5.2f} {s['refused']:5.2f} {s['pos_med'] * 1000:6.1f} {p90:6.1f} "
              f"{s['ang_med']:5.1f} {a90:5.1f} {s['sec_med']:5.1f}")
    print("succ = right frame; wrong = a frame outside tolerance (or of the wrong type); refus = the run refused "
          "(exit 1, no frame);\npos in mm and ang in deg over the runs that returned a frame (50th/90th "
          "percentiles); s50 = median seconds of one `twinframe run`")


def _why(r: dict) -> str:
    if r["feature_type"] is None:
        return f"refused: {r['error'][:160]}"
    if not r["type_ok"]:
        return f"wrong feature type {r['feature_type']}"
    return (f"pos {r['pos'] * 1000:.1f} mm (tol {r['tol'] * 1000:.1f}), ang {r['ang']:.1f} deg, "
            f"confidence {r['confidence']:.2f}")


def _twinframe() -> Path:
    exe = Path(sys.executable).with_name("twinframe")
    found = exe if exe.exists() else shutil.which("twinframe")
    if not found:
        raise SystemExit("real_objects: the `twinframe` command is not installed next to this Python; "
                         "run `make setup` and use .venv/bin/python")
    return Path(found)


def _stable_seed(*parts) -> int:
    return int.from_bytes(hashlib.sha256("/".join(map(str, parts)).encode()).digest()[:4], "little")


if __name__ == "__main__":
    os.environ.setdefault("PYTHONHASHSEED", "0")
    sys.exit(main())
