"""Builders of the hand tools that grip or cut (an open-end wrench, pliers, scissors) and the targets they work on (a
nut on its bolt, a wire or string), with named parts and labelled task features. Frames follow docs/design.md, Frame conventions:

- wrench `head_face` (plane): the flat face of the open-end head around the jaw opening; origin at the face's
  centre of area, z along the bolt axis out of the face, x from the handle towards the opening. A second frame,
  `jaw_opening`, marks where the nut's axis passes (the opening's centre on that face); the scene poses by it.
- pliers `jaw_tips` (vertex): the point where the closed jaws end, z along the pliers from the pivot out
  through the tips, x across the jaws (the way they open).
- scissors `blade_edge` (edge): the cutting edge of the lower blade of open scissors, the side that faces the upper
  blade (what a string or paper rests on in the V between the blades); as any edge: origin the edge point at half
  its length, x from the pivot towards the tip, z in the blades' plane from the blade's back towards its edge.
"""
from __future__ import annotations

import numpy as np

from twinframe.tasks.shapes.prims import Parts, cylinder_between, ellipse, frame, hull, lathe, tube

HAND_TOOL_PARAMS: dict[str, dict[str, float]] = {
    "wrench": dict(handle_length=0.15, handle_width=0.017, thickness=0.0065, opening=0.013, head_ratio=1.35,
                   head_angle_deg=15.0),
    "pliers": dict(handle_length=0.12, handle_spread=0.045, handle_radius=0.0055, pivot_radius=0.0095,
                   jaw_length=0.055, jaw_width=0.018, jaw_thickness=0.0095, tip_width=0.004),
    "scissors": dict(blade_length=0.1, blade_width=0.016, blade_thickness=0.0022, bevel_width=0.008,
                     open_deg=28.0, pivot_radius=0.0045, handle_length=0.07, loop_radius=0.014, loop_wire=0.0035),
}
HAND_TARGET_PARAMS: dict[str, dict[str, float]] = {
    "nut": dict(across_flats=0.013, height=0.0065, bolt_radius=0.004, bolt_length=0.04),
    "wire": dict(radius=0.0012, length=0.09),
}
HAND_TOOL_SPREAD: dict[str, dict[str, float]] = {
    "wrench": dict(handle_length=1.5, head_angle_deg=1.0, opening=0.4),
    "pliers": dict(handle_length=1.2, jaw_length=1.2, handle_spread=1.0),
    "scissors": dict(blade_length=1.3, blade_width=1.0, open_deg=0.6, loop_radius=1.0),
}


def wrench(p: dict[str, float], parts: Parts) -> None:
    """Open-end wrench lying in the xy plane (faces at z = +-t/2): handle along +x from the origin, the head at
    its end turned by head_angle_deg, its jaws either side of the opening (width `opening`, across flats)."""
    L, w, t, s = p["handle_length"], p["handle_width"], p["thickness"], p["opening"]
    th = 0.8 * t                                                   # the beam is thinner than the head
    parts.add("handle", hull(np.concatenate([ellipse((0, 0, 0), (0, 0.45 * w, 0), (0, 0, th / 2), 16),
                                             ellipse((L, 0, 0), (0, 0.55 * w, 0), (0, 0, th / 2), 16)])))
    R = p["head_ratio"] * s                                        # head disc about the nut's axis
    u0 = -0.58 * s                                                 # bottom of the slot: a nut's corner rests there
    a = np.radians(p["head_angle_deg"])
    u_dir, v_dir = np.array([np.cos(a), np.sin(a), 0.0]), np.array([-np.sin(a), np.cos(a), 0.0])
    centre = np.array([L, 0.0, 0.0]) + (R + u0 + 0.004) * u_dir     # the handle's end reaches 4 mm into the head

    def piece(uv: np.ndarray):
        pts = centre + uv[:, :1] * u_dir + uv[:, 1:] * v_dir
        return hull(np.concatenate([pts + [0, 0, t / 2], pts - [0, 0, t / 2]]))

    ang = np.linspace(0, 2 * np.pi, 96, endpoint=False)
    rim = R * np.stack([np.cos(ang), np.sin(ang)], 1)
    back = np.concatenate([rim[rim[:, 0] <= u0], [[u0, np.sqrt(R * R - u0 * u0)], [u0, -np.sqrt(R * R - u0 * u0)]]])
    parts.add("head", piece(back))
    tip_u = np.sqrt(R * R - s * s / 4)
    for side in (1, -1):
        arc = rim[(side * rim[:, 1] >= s / 2) & (rim[:, 0] >= u0)]
        corners = [[u0, side * s / 2], [u0, side * np.sqrt(R * R - u0 * u0)], [tip_u, side * s / 2]]
        parts.add("head", piece(np.concatenate([arc, corners])))
    # the face's centre of area: the head disc without the slot, on a fine grid (the face is flat)
    g = np.linspace(-R, R, 401)
    uu, vv = np.meshgrid(g, g)
    face = (uu ** 2 + vv ** 2 <= R * R) & ~((uu >= u0) & (np.abs(vv) < s / 2))
    cu, cv = float(uu[face].mean()), float(vv[face].mean())
    top = np.array([0.0, 0.0, t / 2])
    parts.feature("head_face", "plane", "head", frame(centre + cu * u_dir + cv * v_dir + top, (0, 0, 1), u_dir), 2 * R)
    parts.feature("jaw_opening", "plane", "head", frame(centre + top, (0, 0, 1), u_dir), s)


def pliers(p: dict[str, float], parts: Parts) -> None:
    """Closed pliers along +x: the two handles from the origin side to the pivot, the jaws tapering to the tips."""
    hl, spread, r = p["handle_length"], p["handle_spread"], p["handle_radius"]
    xp = hl                                                        # the pivot
    t = np.linspace(0, 1, 16)[:, None]
    for side in (1, -1):
        start = np.array([xp - 0.004, side * 0.3 * r, 0.0])
        ctrl = np.array([0.5 * hl, side * 0.55 * spread, 0.0])
        end = np.array([0.0, side * 0.5 * spread, 0.0])
        path = (1 - t) ** 2 * start + 2 * (1 - t) * t * ctrl + t ** 2 * end
        parts.add("grip", tube(path, np.linspace(0.8, 1.0, len(t)) * r, 12))
    parts.add("pivot", cylinder_between((xp, 0, -0.55 * p["jaw_thickness"]), (xp, 0, 0.55 * p["jaw_thickness"]),
                                        p["pivot_radius"], 24))
    jl, jw, jt, tw = p["jaw_length"], p["jaw_width"], p["jaw_thickness"], p["tip_width"]
    x_tip = xp + jl
    base = ellipse((xp + 0.004, 0, 0), (0, jw / 2, 0), (0, 0, jt / 2), 16)
    mid = ellipse((xp + 0.45 * jl, 0, 0), (0, 0.3 * jw, 0), (0, 0, 0.42 * jt), 16)
    tip = [(x_tip, sy * tw / 2, sz * 0.4 * jt) for sy in (-1, 1) for sz in (-1, 1)]
    parts.add("jaw", hull(np.concatenate([base, mid, tip])))
    parts.feature("jaw_tips", "vertex", "jaw", frame((x_tip, 0, 0), (1, 0, 0), (0, 1, 0)), 0.0)


def scissors(p: dict[str, float], parts: Parts) -> None:
    """Open scissors lying in the xy plane, the pivot at the origin: the lower blade along +x (z from -t to 0) with
    its cutting edge on its +y side, the upper blade (z from 0 to t) turned open by open_deg about the pivot, its edge
    facing the lower one, and a finger loop behind each blade on -x."""
    L, w, t, bev = p["blade_length"], p["blade_width"], p["blade_thickness"], p["bevel_width"]
    thin = 0.0001                                                  # half thickness at the very edge
    x0 = p["pivot_radius"]                                         # the cutting edge starts at the pivot's rim

    def blade(z0: float, side: float, turn: float, L: float) -> tuple:
        """(edge strip, body) of one blade: its edge on the `side` (+-y) of its own axis, before turning."""
        c, s_ = np.cos(turn), np.sin(turn)
        rot = np.array([[c, -s_, 0], [s_, c, 0], [0, 0, 1.0]])
        zc = z0 + t / 2
        edge = [(x, side * y, zc + sz * h) for x, y, h in ((x0, 0.0, thin), (L, 0.0, thin),
                                                          (x0, -bev, t / 2), (L - 0.1 * L, -bev, t / 2))
                for sz in (-1, 1)]
        body = [(x, side * y, zc + sz * t / 2) for x, y in ((x0, -bev), (L - 0.1 * L, -bev), (0.0, -w),
                                                            (0.85 * L, -0.35 * w)) for sz in (-1, 1)]
        return hull(np.asarray(edge) @ rot.T), hull(np.asarray(body) @ rot.T), rot

    # as most scissors are, the two halves differ (what tells the blade of the convention from the other): the
    # lower blade is the longer, pointed one with the large finger loop, the upper one shorter with the thumb loop
    lower_edge, lower_body, _ = blade(-t, 1.0, 0.0, L)
    upper_edge, upper_body, rot_up = blade(0.0, -1.0, np.radians(p["open_deg"]), 0.8 * L)
    parts.add("edge", lower_edge)
    parts.add("blade", lower_body)
    parts.add("upper_blade", upper_edge)
    parts.add("upper_blade", upper_body)
    parts.add("pivot", cylinder_between((0, 0, -t - 0.0008), (0, 0, t + 0.0008), p["pivot_radius"], 20))
    hl, r = p["handle_length"], p["loop_wire"]
    for side, z0, rot, k in ((-1.0, -t / 2, np.eye(3), 1.3), (1.0, t / 2, rot_up, 0.75)):
        R = k * p["loop_radius"]
        centre = np.array([-hl, side * 0.6 * R, z0])
        ang = np.linspace(0, 2 * np.pi, 25)
        loop = centre + np.stack([R * np.cos(ang), 0.75 * R * np.sin(ang), np.zeros_like(ang)], 1)
        shank = np.linspace([0.0, side * 0.3 * w, z0], centre + [R, 0, 0], 8)
        parts.add("handle", tube(loop[:-1] @ rot.T, r, 10))
        parts.add("handle", tube(shank @ rot.T, 0.8 * r, 10))
    parts.feature("blade_edge", "edge", "edge", frame(((x0 + L) / 2, 0, -t / 2), (0, 1, 0), (1, 0, 0)), L - x0)


def nut(p: dict[str, float], parts: Parts) -> None:
    """A hex nut on a bolt standing along +z: the nut from z = 0 to `height`, flats facing +-y."""
    s, h, br, bl = p["across_flats"], p["height"], p["bolt_radius"], p["bolt_length"]
    ang = np.radians(30 + 60 * np.arange(6))
    hexagon = (s / 2 / np.cos(np.radians(30))) * np.stack([np.cos(ang), np.sin(ang)], 1)
    parts.add("nut", hull([(x, y, z) for x, y in hexagon for z in (0.0, h)]))
    parts.add("bolt", lathe([(0, -0.75 * bl), (br, -0.75 * bl), (br, h + 0.25 * bl), (0, h + 0.25 * bl)], 20))
    parts.feature("top", "plane", "nut", frame((0, 0, h), (0, 0, 1), (1, 0, 0)), s)


def wire(p: dict[str, float], parts: Parts) -> None:
    """A straight wire standing along +z from the origin; `grip` is the point of its side that faces -x, 2/3 up."""
    r, L = p["radius"], p["length"]
    parts.add("wire", cylinder_between((0, 0, 0), (0, 0, L), r, 12))
    parts.feature("grip", "vertex", "wire", frame((-r, 0, 2 * L / 3), (-1, 0, 0), (0, 0, 1)), 0.0)


HAND_TOOL_BUILDERS = {"wrench": wrench, "pliers": pliers, "scissors": scissors}
HAND_TARGET_BUILDERS = {"nut": nut, "wire": wire}
