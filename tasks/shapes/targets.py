"""Builders of the target categories (nail, table, bottle, ...): the other object of each task relation.

Each target labels the anchor its tool meets (nail `head_top`, table `top`, bottle `spout`, ...),
so a scene can pose the tool's feature frame against it.
"""
from __future__ import annotations

import numpy as np

from twinframe.core.lazy import lazy_import
from twinframe.tasks.shapes.prims import Parts, box, frame, lathe

trimesh = lazy_import("trimesh")    # loaded on first use

TARGET_PARAMS: dict[str, dict[str, float]] = {
    "nail": dict(length=0.07, shank_radius=0.0017, head_radius=0.0045, head_thickness=0.0016),
    "table": dict(top_length=0.55, top_width=0.38, top_thickness=0.025, leg_height=0.40, leg_width=0.035),
    "bottle": dict(radius=0.034, body_height=0.16, shoulder_height=0.045, neck_radius=0.012, neck_length=0.04),
    "screw": dict(length=0.04, shank_radius=0.0022, head_radius=0.0048, head_height=0.0028, pitch=0.0016),
    "bread": dict(length=0.24, width=0.11, height=0.09),
    "pancake": dict(radius=0.065, thickness=0.008),
    "wood_board": dict(length=0.25, width=0.20, thickness=0.018),
    "egg": dict(radius=0.034, white_thickness=0.004, yolk_radius=0.013),
}


def nail(p: dict[str, float], parts: Parts) -> None:
    """Nail along +z: point at the origin, flat head on top."""
    L, r, hr, ht = p["length"], p["shank_radius"], p["head_radius"], p["head_thickness"]
    parts.add("nail_shank", lathe([(0, 0), (r, 4 * r), (r, L - ht + 0.0003), (0, L - ht + 0.0003)], 12))
    parts.add("nail_head", lathe([(0, L - ht), (0.6 * hr, L - ht), (hr, L - 0.4 * ht), (hr, L), (0, L)], 24))
    parts.feature("head_top", "plane", "nail_head", frame((0, 0, L), (0, 0, 1), (1, 0, 0)), 2 * hr)


def table(p: dict[str, float], parts: Parts) -> None:
    """Table with the centre of its top surface at the origin, legs down to the floor."""
    tl, tw, tt, lh, lw = p["top_length"], p["top_width"], p["top_thickness"], p["leg_height"], p["leg_width"]
    parts.add("tabletop", box((tl, tw, tt), (0, 0, -tt / 2)))
    for sx in (-1, 1):
        for sy in (-1, 1):
            centre = (sx * (tl / 2 - 1.5 * lw), sy * (tw / 2 - 1.5 * lw), -tt - lh / 2 + 0.001)
            parts.add("legs", box((lw, lw, lh), centre))
    parts.feature("top", "plane", "tabletop", frame((0, 0, 0), (0, 0, 1), (1, 0, 0)), min(tl, tw))


def bottle(p: dict[str, float], parts: Parts) -> None:
    """Bottle standing at the origin, axis +z, the spout (mouth) at the top."""
    R, bh, sh, nr, nl = p["radius"], p["body_height"], p["shoulder_height"], p["neck_radius"], p["neck_length"]
    parts.add("bottle_body", lathe([(0, 0), (0.94 * R, 0), (R, 0.006), (R, bh), (0.8 * R, bh + 0.4 * sh),
                                    (nr, bh + sh), (0, bh + sh)], 32))
    top = bh + sh + nl
    parts.add("bottle_neck", lathe([(0, bh + sh - 0.004), (nr, bh + sh - 0.004), (nr, top - 0.006),
                                    (1.15 * nr, top - 0.005),
                                    (1.15 * nr, top - 0.001), (0.8 * nr, top), (0, top)], 24))
    parts.feature("spout", "vertex", "bottle_neck", frame((0, 0, top), (0, 0, 1), (1, 0, 0)), 0.0)


def screw(p: dict[str, float], parts: Parts) -> None:
    """Wood screw along +z: point at the origin, threaded shank, pan head on top."""
    L, r, hr, hh, pitch = p["length"], p["shank_radius"], p["head_radius"], p["head_height"], p["pitch"]
    zs = L - hh
    prof = [(0, 0), (0.5 * r, 2 * r)]
    z = 2 * r
    while z + pitch < zs:
        prof += [(r, z + 0.5 * pitch), (0.72 * r, z + pitch)]
        z += pitch
    prof += [(0.72 * r, zs + 0.0003), (0, zs + 0.0003)]
    parts.add("screw_shank", lathe(prof, 16))
    parts.add("screw_head", lathe([(0, zs), (hr, zs), (hr, zs + 0.45 * hh), (0.8 * hr, zs + 0.85 * hh), (0.45 * hr, L),
                                   (0, L)], 24))
    parts.feature("head_top", "plane", "screw_head", frame((0, 0, L), (0, 0, 1), (1, 0, 0)), 0.9 * hr)


def bread(p: dict[str, float], parts: Parts) -> None:
    """Loaf along x standing on a flat bottom at z = 0, domed crust on top."""
    L, W, H = p["length"], p["width"], p["height"]
    mesh = trimesh.creation.capsule(height=1.0, radius=0.5, count=[24, 24])
    v = mesh.vertices.copy()
    v = v[:, [2, 1, 0]]                                        # capsule axis onto x
    v *= [L / 2.0, W, 1.6 * H]
    v[:, 2] = np.maximum(v[:, 2] + 0.2 * H, 0.0)              # flat bottom, top at z = H
    parts.add("crust", trimesh.Trimesh(v, mesh.faces[:, ::-1], process=True))
    parts.feature("top", "plane", "crust", frame((0, 0, H), (0, 0, 1), (1, 0, 0)), W)


def pancake(p: dict[str, float], parts: Parts) -> None:
    """Pancake lying at z = 0, rounded rim."""
    R, t = p["radius"], p["thickness"]
    parts.add("pancake", lathe([(0, 0), (R - 0.6 * t, 0), (R - 0.1 * t, 0.25 * t), (R, 0.55 * t),
                                (R - 0.25 * t, 0.9 * t),
                                (R - 0.8 * t, t), (0, t)], 40))
    parts.feature("bottom", "plane", "pancake", frame((0, 0, 0), (0, 0, -1), (1, 0, 0)), 2 * R)
    parts.feature("top", "plane", "pancake", frame((0, 0, t), (0, 0, 1), (1, 0, 0)), 2 * R)


def wood_board(p: dict[str, float], parts: Parts) -> None:
    """Board lying on z = 0 with its top face up."""
    L, W, t = p["length"], p["width"], p["thickness"]
    parts.add("board", box((L, W, t), (0, 0, t / 2)))
    parts.feature("face", "plane", "board", frame((0, 0, t), (0, 0, 1), (1, 0, 0)), min(L, W))


def egg(p: dict[str, float], parts: Parts) -> None:
    """A fried egg lying at z = 0: a flat white with a domed yolk in the middle."""
    R, t, ry = p["radius"], p["white_thickness"], p["yolk_radius"]
    parts.add("egg_white", lathe([(0, 0), (R - t, 0), (R, 0.5 * t), (R - 0.5 * t, t), (0, t)], 32))
    parts.add("egg_yolk", lathe([(0, t - 0.001), (ry, t - 0.001), (0.8 * ry, t + 0.5 * ry), (0, t + 0.6 * ry)], 24))
    parts.feature("bottom", "plane", "egg_white", frame((0, 0, 0), (0, 0, -1), (1, 0, 0)), 2 * R)


TARGET_BUILDERS = {"nail": nail, "table": table, "bottle": bottle, "screw": screw, "bread": bread,
                   "pancake": pancake, "wood_board": wood_board,
                   "egg": egg}      # bowl and plate: tasks/shapes/household.py
