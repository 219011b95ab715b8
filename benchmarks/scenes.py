"""Scenes benchmark: the real-dev meshes in tabletop scenes, through the whole feature flow, against the same captures
without the scene.

Each annotated feature of ../shared/data/real-dev/ whose category and feature the knowledge base knows becomes a
scene: the object resting on a table in one of its stable poses (drawn by probability), two real-dev objects of
other kinds 3-10 cm from it, a camera 25-75 deg above the table at 0.4-0.65 m looking at the object, 480x480
pixels, 60 deg field of view, 1 mm depth noise, 5 % dropout, flying pixels at depth edges; poses are redrawn
until the camera sees the feature. Each scene runs the whole flow (offline backends) twice, as a 16-bit depth
PNG with intrinsics and as a cloud; the same camera over the object alone (no table, no distractors, the same
sensor errors) runs once as a cloud. Success: frame origin within max(5 mm, 10 % of the feature's size) and z
within 10 deg of the annotation (either way when sign_agnostic; alt_frames count). Pick accuracy: share of
scene runs whose isolate stage kept the object (most of its points on it); a refusal is not a pick. Seconds:
wall time of one depth-image run with the upstream stages of its task cached (a new capture for a known task).

    python benchmarks/scenes.py                 # every feature, 1 scene each
    python benchmarks/scenes.py --poses 3       # 3 scenes per feature
    python benchmarks/scenes.py --isolate-only  # only the isolate stage on each scene (seconds, not minutes)

--isolate-only runs the stages up to reconstruct once per task (cached), then the isolate stage alone on both
input forms of every scene, and reports the pick accuracy only (RESULT scenes_isolate ...): a quick loop for work
on the isolate stage; the RESULT scenes figure is the whole flow's.
"""
from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
REAL_DEV = ROOT / ".." / "shared" / "data" / "real-dev"
SAME_KIND = [{"mug", "cup", "glass"}, {"spoon", "ladle"}, {"frying_pan", "plate"}]
_MESHES: dict = {}


def main(argv: list[str] | None = None) -> int:
    global REAL_DEV
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--poses", type=int, default=1, help="scenes per annotated feature")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--only", default="", help="comma-separated categories")
    ap.add_argument("--failures", action="store_true", help="list the failed cases")
    ap.add_argument("--isolate-only", action="store_true", help="run only the isolate stage (pick accuracy)")
    ap.add_argument("--real-dev", type=Path, default=REAL_DEV, help="the real-dev folder (default ../shared/data/real-dev)")
    args = ap.parse_args(argv)
    REAL_DEV = args.real_dev
    if not (REAL_DEV / "frames.json").is_file():
        print(f"(no real-dev meshes: {REAL_DEV} is absent)")
        print("RESULT scenes success=nan isolated_success=nan pick_accuracy=nan seconds_median=nan cases=0")
        return 0
    entries = json.loads((REAL_DEV / "frames.json").read_text())
    tasks = _tasks()
    only = {c for c in args.only.split(",") if c}
    known = [e for e in entries if (e["category"], e["id"].split("__")[-1]) in tasks]
    usable = [e for e in known if not only or e["category"] in only]
    skipped = sorted({e["category"] for e in entries} - {e["category"] for e in known})
    print(f"{len(known)} of {len(entries)} annotated features have a task in the knowledge base, {len(usable)} used"
          + (f" (no task for: {', '.join(skipped)})" if skipped else ""))
    t0 = time.time()
    with tempfile.TemporaryDirectory(prefix="twinframe-scenes-") as root, \
            ProcessPoolExecutor(max_workers=args.workers) as pool:
        jobs = [(e["id"], i, root, str(REAL_DEV)) for e in usable for i in range(args.poses)]
        results = list(pool.map(_isolate_case if args.isolate_only else _case, jobs))
    if args.isolate_only:
        return _isolate_report([r for r in results if r is not None], len(results), t0, args)
    rows = [r for r in results if r is not None]
    _table(rows)
    if args.failures:
        for r in rows:
            for form in ("depth", "cloud", "isolated"):
                if not r[form]["ok"]:
                    print(f"  {r['id']} #{r['index']} {form}: {r[form]['why']}")
    scene_ok = [r[f]["ok"] for r in rows for f in ("depth", "cloud")]
    iso_ok = [r["isolated"]["ok"] for r in rows]
    picks = [r[f]["pick"] == "object" for r in rows for f in ("depth", "cloud")]
    wrong = [r[f]["pick"] == "other" for r in rows for f in ("depth", "cloud")]
    secs = [r["depth"]["seconds"] for r in rows if r["depth"]["seconds"] is not None]
    success, iso = _mean(scene_ok), _mean(iso_ok)
    print(f"\nscene success {success:.3f} (depth image {_mean([r['depth']['ok'] for r in rows]):.3f}, cloud "
          f"{_mean([r['cloud']['ok'] for r in rows]):.3f}); the same captures without the scene {iso:.3f}; pick accuracy "
          f"{_mean(picks):.3f}, wrong object kept {_mean(wrong):.3f}; one depth-image run {np.median(secs) if secs else float('nan'):.2f} s "
          f"median; {len(rows)} scenes ({len(results) - len(rows)} without a pose that shows the feature) in "
          f"{(time.time() - t0) / 60:.1f} min on {args.workers} workers")
    print(f"RESULT scenes success={success:.4f} isolated_success={iso:.4f} pick_accuracy={_mean(picks):.4f} "
          f"seconds_median={np.median(secs) if secs else float('nan'):.3f} cases={len(rows)}")
    return 0


def _tasks() -> dict:
    from twinframe.tasks.models.offline.knowledge import DEFAULT_KNOWLEDGE_DIR, KnowledgeBase

    return {(t.tool, t.feature_key): t for t in KnowledgeBase.load(DEFAULT_KNOWLEDGE_DIR).tasks}


def _mean(xs) -> float:
    return float(np.mean(xs)) if len(xs) else float("nan")


def load_entry(entry_id: str):
    """(entry, mesh with vertices and faces in metres)."""
    import trimesh

    entries = {e["id"]: e for e in json.loads((REAL_DEV / "frames.json").read_text())}
    e = entries[entry_id]
    key = e["local_path"]
    if key not in _MESHES:
        vs, fs, n = [], [], 0
        for path in [e["local_path"], *e.get("extra_local_paths", [])]:
            for v, f in _geometry(trimesh.load(REAL_DEV / path, process=False)):
                vs.append(v)
                fs.append(f + n)
                n += len(v)
        _MESHES[key] = trimesh.Trimesh(np.concatenate(vs) * e["scale"], np.concatenate(fs), process=False)
    return e, _MESHES[key]


def _geometry(loaded):
    """(vertices, faces) of each mesh in a loaded file, placed by the scene graph (no texture is decoded)."""
    import trimesh

    if isinstance(loaded, trimesh.Trimesh):
        return [(np.asarray(loaded.vertices, np.float64), np.asarray(loaded.faces, np.int64))]
    out = []
    for node in loaded.graph.nodes_geometry:
        T, name = loaded.graph[node]
        g = loaded.geometry[name]
        if isinstance(g, trimesh.Trimesh):
            out.append((trimesh.transform_points(np.asarray(g.vertices, np.float64), T), np.asarray(g.faces, np.int64)))
    return out


def _frame(f: dict) -> np.ndarray:
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = f["x_axis"], f["y_axis"], f["z_axis"], f["origin"]
    return T


def _case(job):
    """One scene: the depth-image run, the cloud run and the isolated run, each with its result."""
    built = _job_scene(job)
    if built is None:
        return None
    (entry, picked, scene, truths, sizes, task), out, root = built
    store = Path(root) / f"store-{_worker_id()}"          # one per worker: its task's upstream stages cache
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _write_inputs(scene, tmp)
        for form, ro in (("depth", {"depth": str(tmp / "depth.png"), "intrinsics": str(tmp / "intrinsics.json")}),
                         ("cloud", {"point_cloud": str(tmp / "scene.npy")}),
                         ("isolated", {"point_cloud": str(tmp / "isolated.npy")})):
            out[form] = _run(_request(task), ro, store, scene,
                             truths, sizes, entry.get("sign_agnostic", False))
    return out


def _job_scene(job):
    """(_build_scene's tuple, the case's result row so far, the store root) of a worker's job, or None."""
    global REAL_DEV
    entry_id, index, root, real_dev = job
    REAL_DEV = Path(real_dev)
    built = _build_scene(entry_id, index)
    if built is None:
        return None
    entry, picked = built[0], built[1]
    out = {"id": entry_id, "index": index, "category": entry["category"], "distractors": [e["category"] for e in picked]}
    return built, out, root


def _build_scene(entry_id: str, index: int):
    """(entry, distractor entries, scene, truth frames, feature sizes, task) of one case, or None when no pose
    shows the feature."""
    from twinframe.core.errors import PipelineError
    from twinframe.tasks.simulate.capture import feature_samples
    from twinframe.tasks.simulate.scene import SceneConfig, simulate_scene

    entry, mesh = load_entry(entry_id)
    rng = np.random.default_rng(_seed(entry_id, index))
    entries = json.loads((REAL_DEV / "frames.json").read_text())
    kinds = next((g for g in SAME_KIND if entry["category"] in g), {entry["category"]})
    others = sorted({e["local_path"]: e for e in entries if e["category"] not in kinds}.values(), key=lambda e: e["id"])
    picked = [others[i] for i in rng.choice(len(others), 2, replace=False)]
    distractors = [(e["category"], load_entry(e["id"])[1]) for e in picked]
    f2o = _frame(entry["frame"])
    probes = feature_samples(f2o, entry["feature_size_m"], entry["feature_type"])
    try:
        scene = simulate_scene(mesh, probes, distractors, SceneConfig(seed=int(rng.integers(2 ** 31))),
                               feature_axis=f2o[:3, 2])
    except PipelineError:
        return None
    truths = [scene.object2camera @ f2o] + [scene.object2camera @ _frame(a) for a in entry.get("alt_frames", [])]
    sizes = [entry["feature_size_m"]] + list(entry.get("alt_feature_size_m", []))
    task = _tasks()[(entry["category"], entry["id"].split("__")[-1])]
    return entry, picked, scene, truths, sizes, task


def _isolate_case(job):
    """One scene through the isolate stage alone, in both input forms: its pick and the stage's seconds."""
    from twinframe.core.errors import TwinframeError
    from twinframe.flows import api
    from twinframe.flows.engine.store import ArtifactStore
    from twinframe.flows.pipelines.capture_input import pick_of, read_capture
    from twinframe.flows.pipelines.config import RealObject
    from twinframe.tasks.isolate import isolate

    built = _job_scene(job)
    if built is None:
        return None
    (entry, picked, scene, _, _, task), out, root = built
    store = ArtifactStore(Path(root) / f"store-{_worker_id()}")
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        _write_inputs(scene, tmp)
        data = {"flow": "feature", "task": _request(task), "real_object": {"point_cloud": str(tmp / "isolated.npy")}}
        loaded = api.load(None, data=data)
        res = api.execute(loaded, store=store, to_stage="reconstruct", use_prefect=False)
        if res.error is not None:
            raise res.error
        twin = store.get_artifact(res.run.digests["reconstruct.twin_feature"])
        length = store.get_artifact(res.run.digests["interpret.taskspec"]).tool_length_m
        cfg = loaded.cfg.stages.isolate
        for form, ro in (("depth", {"depth": tmp / "depth.png", "intrinsics": tmp / "intrinsics.json"}),
                         ("cloud", {"point_cloud": tmp / "scene.npy"})):
            ro = RealObject(**ro)
            cloud, camera = read_capture(ro)
            t0 = time.perf_counter()
            try:
                obj, iso = isolate(cloud, twin, camera, pick_of(ro), cfg, tool_length_m=length)
                pick, why = _share_pick(obj.points, scene), iso.summary.get("reason", "")
                if iso.summary.get("passthrough"):
                    pick = "none"
            except TwinframeError as e:
                pick, why = "none", str(e)
            out[form] = {"pick": pick, "why": why[:400], "seconds": time.perf_counter() - t0}
    return out


def _isolate_report(rows: list[dict], n_jobs: int, t0: float, args) -> int:
    for c in sorted({r["category"] for r in rows}):
        picks = [r[f]["pick"] for r in rows if r["category"] == c for f in ("depth", "cloud")]
        print(f"{c:<12} {len(picks) // 2:>4} scenes  pick ok {_mean([p == 'object' for p in picks]):.2f}  "
              f"wrong {_mean([p == 'other' for p in picks]):.2f}")
    for r in rows:
        for form in ("depth", "cloud"):
            if r[form]["pick"] != "object" and (args.failures or r[form]["pick"] == "other"):
                print(f"  {r['id']} #{r['index']} {form} (beside {', '.join(r['distractors'])}): {r[form]['pick']}: "
                      f"{r[form]['why']}")
    picks = [r[f]["pick"] for r in rows for f in ("depth", "cloud")]
    secs = [r[f]["seconds"] for r in rows for f in ("depth", "cloud")]
    print(f"\npick accuracy {_mean([p == 'object' for p in picks]):.3f}, wrong object kept "
          f"{_mean([p == 'other' for p in picks]):.3f}; isolate {np.median(secs):.2f} s median; {len(rows)} scenes "
          f"({n_jobs - len(rows)} without a pose that shows the feature) in {(time.time() - t0) / 60:.1f} min")
    print(f"RESULT scenes_isolate pick_accuracy={_mean([p == 'object' for p in picks]):.4f} "
          f"wrong={_mean([p == 'other' for p in picks]):.4f} seconds_median={np.median(secs):.3f} cases={len(rows)}")
    return 0


def _request(task) -> str:
    for name in ("requests", "examples", "phrases"):
        v = getattr(task, name, None)
        if v:
            return v[0]
    return task.id


def _seed(entry_id: str, index: int) -> int:
    import hashlib
    return int.from_bytes(hashlib.sha256(f"{entry_id}/{index}".encode()).digest()[:4], "little")


def _worker_id() -> int:
    import os
    return os.getpid()


def _write_inputs(scene, tmp: Path) -> None:
    from twinframe.tasks.depth_image import PinholeIntrinsics, depth_png_bytes
    from twinframe.tasks.simulate.scene import depth_to_points

    K = scene.K
    h, w = scene.depth_m.shape
    (tmp / "depth.png").write_bytes(depth_png_bytes(scene.depth_m))
    (tmp / "intrinsics.json").write_text(json.dumps(PinholeIntrinsics(K[0, 0], K[1, 1], K[0, 2], K[1, 2], w, h).open3d_dict()))
    np.save(tmp / "scene.npy", depth_to_points(scene.depth_m, K).astype(np.float32))
    np.save(tmp / "isolated.npy", depth_to_points(scene.isolated_depth_m, K).astype(np.float32))


def _run(request: str, real_object: dict, store: Path, scene, truths, sizes, sign_agnostic: bool) -> dict:
    from twinframe.core.errors import TwinframeError
    from twinframe.flows import api
    from twinframe.flows.engine.store import ArtifactStore

    data = {"flow": "feature", "task": request, "real_object": real_object}
    t0 = time.perf_counter()
    try:
        res = api.execute(api.load(None, data=data), store=ArtifactStore(store), use_prefect=False)
        err = res.error
    except TwinframeError as e:
        res, err = None, e
    seconds = time.perf_counter() - t0
    pick = _pick(res, store, scene) if res is not None else "none"
    if err is not None or res is None or "frame" not in res.summary:
        return {"ok": False, "why": str(err)[:300], "seconds": None, "pick": pick}
    f = res.summary["frame"]
    o, z = np.asarray(f["origin"]), np.asarray(f["z_axis"])
    best = (np.inf, np.inf, False)
    for T, size in zip(truths, sizes):
        pos = float(np.linalg.norm(o - T[:3, 3]))
        c = float(np.clip(z @ T[:3, 2], -1, 1))
        ang = float(np.degrees(np.arccos(abs(c) if sign_agnostic else c)))
        ok = pos <= max(0.005, 0.1 * size) and ang <= 10.0
        if ok or pos < best[0]:
            best = (pos, ang, ok)
    return {"ok": best[2], "why": f"position {best[0] * 1000:.1f} mm, z {best[1]:.1f} deg", "seconds": seconds,
            "pick": pick, "pos": best[0], "ang": best[1]}


def _pick(res, store: Path, scene) -> str:
    """"object" when the isolate stage's object cloud is mostly the object's pixels, "other" when mostly not,
    "none" when isolate did not run or passed the cloud through (an isolated capture)."""
    from twinframe.flows.engine.store import ArtifactStore

    digest = res.run.digests.get("isolate.object")
    iso = res.run.digests.get("isolate.isolation")
    if digest is None or iso is None:
        return "none"
    st = ArtifactStore(store)
    if st.get_artifact(iso).summary.get("passthrough"):
        return "none"
    return _share_pick(st.get_artifact(digest).points, scene)


def _share_pick(pts: np.ndarray, scene) -> str:
    """"object" when most of the points (camera frame) fall on the object's pixels, else "other"."""
    K = scene.K
    u = np.rint(K[0, 0] * pts[:, 0] / pts[:, 2] + K[0, 2]).astype(int)
    v = np.rint(K[1, 1] * pts[:, 1] / pts[:, 2] + K[1, 2]).astype(int)
    h, w = scene.part.shape
    ok = (u >= 0) & (u < w) & (v >= 0) & (v < h)
    share = float(np.mean(scene.part[v[ok], u[ok]] == 1)) if ok.any() else 0.0
    return "object" if share >= 0.5 else "other"


def _table(rows) -> None:
    cats = sorted({r["category"] for r in rows})
    print(f"\n{'category':<12} {'scenes':>6} {'depth ok':>9} {'cloud ok':>9} {'isolated ok':>12} {'pick ok':>8} {'wrong':>6}")
    for c in cats:
        rs = [r for r in rows if r["category"] == c]
        picks = [r[f]["pick"] for r in rs for f in ("depth", "cloud")]
        print(f"{c:<12} {len(rs):>6} {_mean([r['depth']['ok'] for r in rs]):>9.2f} {_mean([r['cloud']['ok'] for r in rs]):>9.2f} "
              f"{_mean([r['isolated']['ok'] for r in rs]):>12.2f} {_mean([p == 'object' for p in picks]):>8.2f} "
              f"{_mean([p == 'other' for p in picks]):>6.2f}")


if __name__ == "__main__":
    raise SystemExit(main())
