"""Builders of the tool categories (hammer, mug, ...) with named parts and labelled task features.

Each builder takes the category's parameters (lengths in metres, already scaled) and fills a `Parts`.
Frames follow docs/design.md: plane z = outward normal, edge x along the edge and z spine -> edge,
vertex z = outward axis of the feature.
"""
from __future__ import annotations

import numpy as np

from twinframe.tasks.shapes.prims import (
    Parts,
    box,
    cylinder_between,
    ellipse,
    frame,
    hull,
    lathe,
    lathe_between,
    rot_y,
    tube,
)

TOOL_PARAMS: dict[str, dict[str, float]] = {
    "hammer": dict(handle_length=0.30, handle_radius=0.0135, eye_length=0.030, head_width=0.024,
                   head_height=0.034, neck_length=0.035, face_radius=0.0145, face_thickness=0.006,
                   claw_length=0.055, claw_drop=0.024),
    "mug": dict(radius=0.041, height=0.096, wall=0.0045, foot_height=0.008, rim_height=0.009,
                handle_span=0.056, handle_reach=0.028, handle_thickness=0.0065),
    "screwdriver": dict(handle_length=0.10, handle_radius=0.0155, shaft_length=0.10, shaft_radius=0.003,
                        tip_length=0.015, tip_width=0.0068, tip_thickness=0.0009),
    "knife": dict(blade_length=0.17, blade_height=0.038, blade_thickness=0.0022, edge_height=0.0065,
                  handle_length=0.115, handle_height=0.024, handle_thickness=0.017, spine_frac=0.62),
    "spatula": dict(blade_length=0.095, blade_width=0.075, blade_thickness=0.0025, neck_length=0.05,
                    neck_rise=0.03, handle_length=0.14, handle_radius=0.011),
    "salt_shaker": dict(radius=0.021, body_height=0.07, cap_height=0.02, cap_radius=0.0215, waist_frac=0.85),
    "power_drill": dict(body_length=0.16, body_radius=0.032, chuck_length=0.045, chuck_radius=0.019,
                        grip_length=0.11, grip_width=0.032, grip_depth=0.045, battery_length=0.115,
                        battery_width=0.075, battery_height=0.042, grip_angle_deg=15.0),
}


def hammer(p: dict[str, float], parts: Parts) -> None:
    """Wooden handle along +z, steel head along x: neck and striking face at +x, claw at -x."""
    zt = p["handle_length"]
    r = p["handle_radius"]
    r_eye = min(0.8 * r, 0.42 * p["head_width"])             # the handle end wedged inside the head's eye
    z_eye = zt - 0.5 * p["head_height"]
    prof = [(0, 0), (1.05 * r, 0), (1.12 * r, 0.012), (1.15 * r, 0.2 * zt), (1.0 * r, 0.55 * zt),
            (0.8 * r, min(0.88 * zt, z_eye - 0.01)), (r_eye, z_eye), (r_eye, zt + 0.3 * p["head_height"]),
            (0, zt + 0.3 * p["head_height"])]
    parts.add("handle", lathe(prof, 24))
    ex = p["eye_length"]
    parts.add("head", box((ex, p["head_width"], p["head_height"]), (0, 0, zt)))
    x_neck = ex / 2 + p["neck_length"]
    parts.add("head", lathe_between((ex / 2 - 0.002, 0, zt), (x_neck, 0, zt),
                                    [(0, 0), (0.80 * p["face_radius"], 0), (0.72 * p["face_radius"], 0.5),
                                     (0.85 * p["face_radius"], 1.0), (0, 1.0)], 24))
    x_face = x_neck + p["face_thickness"]
    parts.add("face", lathe_between((x_neck - 0.0005, 0, zt), (x_face, 0, zt),
                                    [(0, 0), (p["face_radius"], 0), (p["face_radius"], 0.7),
                                     (0.93 * p["face_radius"], 1.0), (0, 1.0)], 32))
    t = np.linspace(0, 1, 14)[:, None]
    for side in (-1, 1):
        y = side * 0.24 * p["head_width"]
        start = np.array([-ex / 2 + 0.004, y, zt + 0.25 * p["head_height"]])
        ctrl = np.array([-ex / 2 - 0.7 * p["claw_length"], y, zt + 0.2 * p["head_height"]])
        end = np.array([-ex / 2 - p["claw_length"], 1.4 * y, zt - p["claw_drop"]])
        path = (1 - t) ** 2 * start + 2 * (1 - t) * t * ctrl + t ** 2 * end
        parts.add("claw", tube(path, np.linspace(0.26, 0.08, len(t)) * p["head_width"], 10))
    parts.feature("striking_face", "plane", "face", frame((x_face, 0, zt), (1, 0, 0), (0, 0, 1)),
                  2 * 0.93 * p["face_radius"])


def mug(p: dict[str, float], parts: Parts) -> None:
    """Mug standing on its base at the origin, axis +z: base (foot and floor), wall, coloured rim band, handle at +x."""
    R, H, w = p["radius"], p["height"], p["wall"]
    fh, rh = p["foot_height"], p["rim_height"]
    parts.add("base", lathe([(0, 0), (R - 0.002, 0), (R, 0.002), (R, fh), (0, fh)], 40))
    parts.add("body", lathe([(R - w, fh), (R, fh), (R, H - rh), (R - w, H - rh), (R - w, fh)], 40))
    parts.add("rim", lathe([(R - w, H - rh), (R, H - rh), (R, H - 0.0012), (R - 0.0012, H), (R - w + 0.0012, H),
                            (R - w, H - 0.0012), (R - w, H - rh)], 40))
    t = np.linspace(np.radians(96), np.radians(-96), 24)
    zc = 0.53 * H
    path = np.stack([R - 0.4 * w + p["handle_reach"] * np.cos(t), np.zeros_like(t),
                     zc + 0.5 * p["handle_span"] * np.sin(t)], 1)
    parts.add("handle", tube(path, p["handle_thickness"], 12))
    parts.feature("bottom", "plane", "base", frame((0, 0, 0), (0, 0, -1), (1, 0, 0)), 2 * R)
    parts.feature("opening", "plane", "rim", frame((0, 0, H), (0, 0, 1), (1, 0, 0)), 2 * R - w)


def screwdriver(p: dict[str, float], parts: Parts) -> None:
    """Handle from the origin along +z, steel shaft, flat-blade tip ending at the tip vertex."""
    hl, R = p["handle_length"], p["handle_radius"]
    parts.add("handle", lathe([(0, 0), (0.8 * R, 0), (R, 0.01), (1.05 * R, 0.35 * hl), (R, 0.7 * hl),
                               (0.7 * R, 0.92 * hl), (0.5 * R, hl), (0, hl)], 24))
    z0 = hl + p["shaft_length"]
    parts.add("shaft", cylinder_between((0, 0, hl - 0.01), (0, 0, z0), p["shaft_radius"], 16))
    z1 = z0 + p["tip_length"]
    ring = ellipse((0, 0, z0 - 0.001), (p["shaft_radius"], 0, 0), (0, p["shaft_radius"], 0), 12)
    w, th = p["tip_width"] / 2, p["tip_thickness"] / 2
    blade = [(sx * w, sy * th, z1) for sx in (-1, 1) for sy in (-1, 1)]
    mid = [(sx * 0.95 * w, sy * 0.55 * p["shaft_radius"], z1 - 0.35 * p["tip_length"])
           for sx in (-1, 1) for sy in (-1, 1)]
    parts.add("tip", hull(np.concatenate([ring, blade, mid])))
    parts.feature("tip", "vertex", "tip", frame((0, 0, z1), (0, 0, 1), (1, 0, 0)), 0.0)


def knife(p: dict[str, float], parts: Parts) -> None:
    """Blade in the xz plane, cutting edge along +x at z = 0 from heel (x = 0) to tip, spine on top, handle at -x."""
    bl, bh, t, eh = p["blade_length"], p["blade_height"], p["blade_thickness"], p["edge_height"]
    xs = p["spine_frac"] * bl
    xe = bl - eh * (bl - xs) / bh
    thin = 0.00015
    corners = ((0, 0, thin), (bl, 0, thin), (xe, eh, t / 2), (0, eh, t / 2))     # (x, z, half thickness)
    parts.add("edge", hull([(x, s * hw, z) for (x, z, hw) in corners for s in (-1, 1)]))
    parts.add("blade", hull([(x, s * t / 2, z) for (x, z) in ((0, eh), (xe, eh), (xs, bh), (0, bh)) for s in (-1, 1)]))
    hl, hh, ht = p["handle_length"], p["handle_height"], p["handle_thickness"]
    zc = bh - 0.45 * hh
    rings = [ellipse((x, 0, zc), (0, ht / 2 * k, 0), (0, 0, hh / 2 * k), 16)
             for x, k in ((0.006, 0.92), (-0.2 * hl, 1.0), (-0.85 * hl, 1.0), (-hl, 0.8))]
    parts.add("handle", hull(np.concatenate(rings)))
    parts.feature("cutting_edge", "edge", "edge", frame((bl / 2, 0, 0), (0, 0, -1), (1, 0, 0)), bl)


def spatula(p: dict[str, float], parts: Parts) -> None:
    """Flat blade in the xy plane with its working face up at z = 0, neck rising to a handle along -x."""
    bl, bw, t = p["blade_length"], p["blade_width"], p["blade_thickness"]
    c = 0.12 * bw
    poly = [(0, -0.4 * bw), (bl - c, -bw / 2), (bl, -bw / 2 + c), (bl, bw / 2 - c), (bl - c, bw / 2), (0, 0.4 * bw)]
    parts.add("blade", hull([(x, y, z) for x, y in poly for z in (-t, 0.0)]))
    p0 = np.array([0.012, 0, -t / 2])
    p1 = np.array([-p["neck_length"], 0, p["neck_rise"]])
    parts.add("neck", hull(np.concatenate([ellipse(p0, (0, 0.008, 0), (0, 0, t / 2), 10),
                                           ellipse(p1, (0, 0.006, 0), (0, 0, 0.004), 10)])))
    d = np.array([-np.cos(np.radians(10)), 0, np.sin(np.radians(10))])
    r = p["handle_radius"]
    parts.add("handle", lathe_between(p1 - 0.01 * d, p1 + p["handle_length"] * d,
                                      [(0, 0), (0.6 * r, 0), (0.9 * r, 0.15), (r, 0.8), (0.85 * r, 1.0), (0, 1.0)], 20))
    area = bl * bw * 0.9 - 2 * c * c
    parts.feature("blade", "plane", "blade", frame((bl / 2, 0, 0), (0, 0, 1), (1, 0, 0)), 2 * np.sqrt(area / np.pi))


def salt_shaker(p: dict[str, float], parts: Parts) -> None:
    """Glass body standing at the origin, axis +z, metal cap whose flat top (with the holes) faces +z."""
    R, H, ch, Rc = p["radius"], p["body_height"], p["cap_height"], p["cap_radius"]
    wf = p["waist_frac"]
    parts.add("body", lathe([(0, 0), (0.95 * R, 0), (R, 0.004), (R, 0.3 * H), (wf * R, 0.65 * H),
                             (0.95 * R, H - 0.003), (0.92 * R, H), (0, H)], 32))
    parts.add("cap", lathe([(0, H - 0.004), (Rc, H - 0.004), (Rc, H + ch - 0.003), (Rc - 0.003, H + ch),
                            (0, H + ch)], 32))
    parts.feature("dispensing_top", "plane", "cap", frame((0, 0, H + ch), (0, 0, 1), (1, 0, 0)), 2 * (Rc - 0.003))


def power_drill(p: dict[str, float], parts: Parts) -> None:
    """Motor body along +x from the origin, chuck at the front, pistol grip and battery below."""
    bl, R = p["body_length"], p["body_radius"]
    parts.add("body", lathe_between((0, 0, 0), (bl, 0, 0),
                                    [(0, 0), (0.75 * R, 0), (R, 0.12), (R, 0.6), (0.78 * R, 0.95), (0.72 * R, 1.0),
                                     (0, 1.0)], 32))
    cl, cr = p["chuck_length"], p["chuck_radius"]
    parts.add("chuck", lathe_between((bl - 0.004, 0, 0), (bl + cl, 0, 0),
                                     [(0, 0), (cr, 0), (cr, 0.55), (0.8 * cr, 0.8), (0.62 * cr, 1.0), (0, 1.0)], 32))
    a = np.radians(p["grip_angle_deg"])
    gx = 0.42 * bl
    gl = p["grip_length"]
    grip_T = rot_y(a)
    grip_T[:3, 3] = (gx, 0, -0.5 * R)
    grip = box((p["grip_depth"], p["grip_width"], gl + 0.5 * R), (0, 0, -(gl + 0.5 * R) / 2), grip_T)
    trigger = box((0.014, 0.012, 0.022), (0.6 * p["grip_depth"], 0, -0.5 * R - 0.018), grip_T)
    parts.add("grip", grip, trigger)
    foot = grip_T @ np.array([0, 0, -(gl + 0.5 * R), 1.0])
    bh = p["battery_height"]
    parts.add("battery", box((p["battery_length"], p["battery_width"], bh),
                             (foot[0] + 0.01, 0, foot[2] - bh / 2 + 0.004)))
    parts.feature("chuck_tip", "vertex", "chuck", frame((bl + cl, 0, 0), (1, 0, 0), (0, 0, 1)), 0.0)


TOOL_BUILDERS = {"hammer": hammer, "mug": mug, "screwdriver": screwdriver, "knife": knife, "spatula": spatula,
                 "salt_shaker": salt_shaker, "power_drill": power_drill}
