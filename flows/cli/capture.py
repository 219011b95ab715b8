"""`twinframe capture simulate`: sample captures from a simulated depth camera (one object, or a tabletop scene);
`twinframe capture realsense`: one depth + colour frame from an Intel RealSense camera."""
from __future__ import annotations

import json
import sys
from pathlib import Path

from twinframe.core.errors import ConfigError


def add_command(sub) -> None:
    c = sub.add_parser("capture", help="make sample point clouds with a simulated depth camera, or take a frame "
                                       "from an Intel RealSense camera")
    c.add_argument("action", choices=["simulate", "realsense"])
    c.add_argument("--task", help="a knowledge-base task id (sets --category and --feature), e.g. hammer_nail")
    c.add_argument("--category", help="object category, e.g. hammer, mug, screwdriver")
    c.add_argument("--feature", help="feature the viewpoint must see, e.g. striking_face")
    c.add_argument("--seed", type=int, default=0, help="which random variant, pose and noise (default 0)")
    c.add_argument("--resolution", default="640x480", help="depth image WIDTHxHEIGHT in pixels (default 640x480)")
    c.add_argument("--noise-mm", type=float, default=1.0, help="depth noise standard deviation (default 1 mm)")
    c.add_argument("--dropout", type=float, default=0.02, help="fraction of pixels lost at random (default 0.02)")
    c.add_argument("--outliers", type=float, default=0.02, help="outliers added, fraction of points (default 0.02)")
    c.add_argument("--scene", action="store_true",
                   help="a tabletop scene: the object resting on a table in a stable pose, two objects of other "
                        "kinds beside it, a 480x480 camera 25-75 deg above the table (5%% dropout, flying pixels)")
    c.add_argument("--out", type=Path, help="simulate: where to write the cloud (.ply, .npy, .xyz or .pcd)")
    c.add_argument("--depth-out", type=Path, default=None,
                   help="with --scene: also write the frame as a 16-bit depth PNG (millimetres) and, beside it, "
                        "NAME_intrinsics.json (Open3D PinholeCameraIntrinsic); realsense: where to write the "
                        "camera's depth frame (required)")
    c.add_argument("--color-out", type=Path, default=None, help="realsense: also write the colour frame (PNG)")
    c.add_argument("--serial", default=None, help="realsense: the camera's serial number (default: the first)")
    c.add_argument("--json", action="store_true", help="print the ground-truth frame as JSON")
    c.set_defaults(func=_capture)


def _capture(args) -> int:
    if args.action == "realsense":
        return _realsense(args)
    if args.out is None:
        raise ConfigError("capture simulate needs --out FILE (.ply, .npy, .xyz or .pcd)")
    return _simulate(args)


def _realsense(args) -> int:
    from twinframe.hardware.realsense import capture_frame

    if args.depth_out is None:
        raise ConfigError("capture realsense needs --depth-out FILE.png (the 16-bit depth frame)")
    frame = capture_frame(args.serial)
    intr = frame.save(args.depth_out, args.color_out)
    info = {"depth": str(args.depth_out), "color": str(args.color_out) if args.color_out else None,
            "intrinsics": str(intr), "depth_scale": frame.depth_scale, "serial": frame.serial}
    if args.json:
        print(json.dumps(info, indent=1))
    else:
        print(f"wrote {args.depth_out} ({frame.depth.shape[1]}x{frame.depth.shape[0]}, depth_scale "
              f"{frame.depth_scale:g}) and {intr} from RealSense #{frame.serial}; use them as real_object.depth, "
              f"real_object.intrinsics and real_object.depth_scale", file=sys.stderr)
    return 0


def _simulate(args) -> int:
    from twinframe.tasks.simulate.capture import CaptureConfig, make_demo_capture

    category, feature = args.category, args.feature
    if args.task:
        from twinframe.tasks.models.offline.knowledge import DEFAULT_KNOWLEDGE_DIR, KnowledgeBase
        tasks = {t.id: t for t in KnowledgeBase.load(DEFAULT_KNOWLEDGE_DIR).tasks}
        if args.task not in tasks:
            raise ConfigError(f"capture: unknown task {args.task!r}; known: {', '.join(sorted(tasks))}")
        category, feature = tasks[args.task].tool, tasks[args.task].feature_key
    if not category or not feature:
        raise ConfigError("capture simulate needs --task, or --category and --feature "
                          "(e.g. --category hammer --feature striking_face)")
    try:
        w, h = (int(x) for x in args.resolution.lower().split("x"))
    except ValueError:
        raise ConfigError(f"--resolution {args.resolution!r}: expected WIDTHxHEIGHT, e.g. 640x480") from None
    if args.scene:
        info = _scene(args, category, feature)
        truth = None
    else:
        if args.depth_out is not None:
            raise ConfigError("--depth-out needs --scene (a depth image of a tabletop scene)")
        cfg = CaptureConfig(resolution_px=(w, h), noise_m=args.noise_mm / 1000.0, dropout=args.dropout,
                            outlier_fraction=args.outliers, seed=args.seed)
        cloud, truth = make_demo_capture(category, feature, args.seed, cfg)
        write_cloud(cloud.points, args.out)
        info = {"out": str(args.out), "points": int(len(cloud.points)), "category": category, "feature": feature,
                "seed": args.seed, "truth_frame": truth.model_dump(mode="json")}
    if args.json:
        print(json.dumps(info, indent=1))
    else:
        o = info["truth_frame"]["origin"]
        what = f"a {category} variant" + (f" on a table beside {' and '.join(info['distractors'])}" if truth is None else "")
        print(f"wrote {info['points']} points of {what} to {args.out}; ground-truth "
              f"{feature} frame origin [{o[0]:+.4f}, {o[1]:+.4f}, {o[2]:+.4f}] m", file=sys.stderr)
    return 0


def _scene(args, category: str, feature: str) -> dict:
    from twinframe.tasks.simulate.scene import SceneConfig, make_demo_scene

    if args.resolution != "640x480":
        w, h = (int(x) for x in args.resolution.lower().split("x"))
    else:
        w, h = 480, 480
    cfg = SceneConfig(resolution_px=(w, h), noise_m=args.noise_mm / 1000.0, dropout=args.dropout, seed=args.seed)
    scene, truth = make_demo_scene(category, feature, args.seed, cfg)
    import numpy as np

    from twinframe.tasks.simulate.scene import depth_to_points
    depth_mm = np.rint(scene.depth_m * 1000.0) / 1000.0         # as the depth image holds it: whole millimetres
    points = np.round(depth_to_points(depth_mm, scene.K), 4)
    write_cloud(points, args.out)
    info = {"out": str(args.out), "points": int(len(points)), "category": category, "feature": feature,
            "seed": args.seed, "distractors": list(scene.distractors), "truth_frame": truth.model_dump(mode="json"),
            "table2camera": scene.table2camera.round(10).tolist()}
    if args.depth_out is not None:
        from twinframe.tasks.depth_image import PinholeIntrinsics, depth_png_bytes

        args.depth_out.parent.mkdir(parents=True, exist_ok=True)
        args.depth_out.write_bytes(depth_png_bytes(scene.depth_m))
        K = scene.K
        intr = PinholeIntrinsics(K[0, 0], K[1, 1], K[0, 2], K[1, 2], w, h)
        intr_path = args.depth_out.with_name(args.depth_out.stem + "_intrinsics.json")
        intr_path.write_text(json.dumps(intr.open3d_dict(), indent=1) + "\n")
        info |= {"depth_out": str(args.depth_out), "intrinsics_out": str(intr_path), "depth_scale": 1000}
    return info


def write_cloud(points, path: Path) -> None:
    """Points (N, 3) in metres to PLY (binary), NPY, XYZ text or PCD, by the file's suffix."""
    import numpy as np

    path.parent.mkdir(parents=True, exist_ok=True)
    suffix = path.suffix.lower()
    pts = np.asarray(points, np.float32)
    if suffix == ".ply":
        from twinframe.core import codec
        path.write_bytes(codec.ply_bytes({"x": pts[:, 0], "y": pts[:, 1], "z": pts[:, 2]}))
    elif suffix == ".npy":
        np.save(path, pts)
    elif suffix in (".xyz", ".txt"):
        np.savetxt(path, pts, fmt="%.6f")
    elif suffix == ".pcd":
        import open3d as o3d
        pc = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts.astype(np.float64)))
        o3d.io.write_point_cloud(str(path), pc, compressed=True)      # binary, LZF: scenes hold 200k points
    else:
        raise ConfigError(f"--out {path}: unknown suffix {suffix!r}; use .ply, .npy, .xyz or .pcd")
