"""Builders of household categories: vessels (bowl, cup, glass, pitcher), scoops (spoon, ladle) and flat ware
(frying pan, plate), with named parts and labelled task features.

Each builder takes the category's parameters (lengths in metres) and fills a `Parts`. Frames follow
docs/design.md: an opening is the plane of its rim (origin at the rim circle's centre, z out of the opening);
a bottom is the footprint on the support plane (z out of the object, down when it stands); a scoop is the
plane of its bowl's rim (origin at the rim's centre, z out of the concave side); a cooking or serving surface
is the plane of the inner surface (origin at its centre, z up out of it); a pitcher's spout is a vertex at
the spout's lip with z along the pouring direction, level with the rim. Part names carry their category
(`bowl_rim`, `plate_well`) where a target of another task could meet a tool's part of the same name.
"""
from __future__ import annotations

import numpy as np

from twinframe.tasks.shapes.prims import Parts, ellipse, frame, hull, lathe, lathe_between, tube

HOUSEHOLD_PARAMS: dict[str, dict[str, float]] = {
    "bowl": dict(radius=0.085, height=0.06, wall=0.005, foot_radius=0.04, foot_height=0.008, rim_height=0.014),
    "cup": dict(top_radius=0.040, bottom_radius=0.031, height=0.085, wall=0.003, foot_height=0.006,
                rim_height=0.008),
    "glass": dict(top_radius=0.036, bottom_radius=0.030, height=0.12, wall=0.0025, foot_height=0.008,
                  rim_height=0.008),
    "pitcher": dict(radius=0.058, height=0.19, wall=0.004, spout_length=0.03, spout_width=0.032,
                    handle_span=0.11, handle_reach=0.045, handle_thickness=0.009),
    "spoon": dict(bowl_length=0.062, bowl_width=0.042, bowl_depth=0.011, shell=0.0018, handle_length=0.17,
                  handle_width=0.012, handle_rise_deg=10.0),
    "ladle": dict(bowl_length=0.085, bowl_width=0.085, bowl_depth=0.038, shell=0.0022, handle_length=0.26,
                  handle_width=0.014, handle_rise_deg=62.0),
    "frying_pan": dict(radius=0.125, floor_radius=0.098, height=0.045, thickness=0.004, handle_length=0.19,
                       handle_radius=0.012),
    "plate": dict(radius=0.12, height=0.018, well_radius=0.08, thickness=0.005),
}

HOUSEHOLD_SPREAD: dict[str, dict[str, float]] = {
    "bowl": dict(radius=1.0, height=1.5, foot_radius=1.2, wall=0.5),
    "cup": dict(top_radius=1.0, bottom_radius=1.2, height=1.4, wall=0.4),
    "glass": dict(top_radius=1.0, bottom_radius=1.2, height=1.4, wall=0.4),
    "pitcher": dict(radius=1.0, height=1.2, spout_length=1.2, handle_span=0.8),
    "spoon": dict(bowl_length=1.2, bowl_width=1.2, bowl_depth=1.5, handle_length=1.0, handle_rise_deg=2.0),
    "ladle": dict(bowl_length=1.0, bowl_width=1.0, bowl_depth=1.2, handle_length=1.0, handle_rise_deg=0.5),
    "frying_pan": dict(radius=1.0, floor_radius=1.0, height=1.2, handle_length=1.0),
    "plate": dict(radius=1.0, height=1.2, well_radius=1.2),
}


def bowl(p: dict[str, float], parts: Parts) -> None:
    """Bowl standing at the origin, axis +z, open at the top: a foot ring (the base), a curved wall, a rim band."""
    R, H, w, fr, rh, fh = p["radius"], p["height"], p["wall"], p["foot_radius"], p["rim_height"], p["foot_height"]

    def outer(v):
        return fr + (R - fr) * np.sin(v), fh + (H - fh) * (1 - np.cos(v))

    def inner(v):
        return fr - w + (R - fr) * np.sin(v), fh + (H - fh) * (1 - np.cos(v))
    v_rim = float(np.arccos(1.0 - (H - rh - fh) / (H - fh)))
    top = fh - 0.0004                     # the wall stands on the foot; no faces coincide
    parts.add("bowl_foot", lathe([(0, 0), (fr - 0.001, 0), (fr, 0.001), (fr, top), (0, top)], 48))
    for name, (v0, v1) in (("bowl_wall", (0.0, v_rim - 0.004)), ("bowl_rim", (v_rim, 0.5 * np.pi))):
        vs = np.linspace(v0, v1, 10)
        ring = [outer(v) for v in vs] + [inner(v) for v in vs[::-1]]
        parts.add(name, lathe(ring + [ring[0]], 48))
    parts.feature("bottom", "plane", "bowl_foot", frame((0, 0, 0), (0, 0, -1), (1, 0, 0)), 2 * fr)
    parts.feature("opening", "plane", "bowl_rim", frame((0, 0, H), (0, 0, 1), (1, 0, 0)), 2 * R - w)


def _vessel(p: dict[str, float], parts: Parts, prefix: str) -> None:
    """A tapered handle-less vessel standing at the origin, axis +z: base, wall, rim band."""
    Rt, Rb, H, w = p["top_radius"], p["bottom_radius"], p["height"], p["wall"]
    fh, rh = p["foot_height"], p["rim_height"]

    def r(z):
        return Rb + (Rt - Rb) * z / H
    parts.add(f"{prefix}_base", lathe([(0, 0), (Rb - 0.002, 0), (Rb, 0.002), (r(fh), fh), (0, fh)], 40))
    for name, (z0, z1) in ((f"{prefix}_wall", (fh, H - rh)), (f"{prefix}_rim", (H - rh, H))):
        parts.add(name, lathe([(r(z0) - w, z0), (r(z0), z0), (r(z1), z1), (r(z1) - w, z1), (r(z0) - w, z0)], 40))
    parts.feature("bottom", "plane", f"{prefix}_base", frame((0, 0, 0), (0, 0, -1), (1, 0, 0)), 2 * Rb)
    parts.feature("opening", "plane", f"{prefix}_rim", frame((0, 0, H), (0, 0, 1), (1, 0, 0)), 2 * Rt - w)


def cup(p: dict[str, float], parts: Parts) -> None:
    """A handle-less cup (tumbler, stacking or paper cup) standing at the origin, axis +z."""
    _vessel(p, parts, "cup")


def glass(p: dict[str, float], parts: Parts) -> None:
    """A drinking glass standing at the origin, axis +z: taller and thinner-walled than a cup."""
    _vessel(p, parts, "glass")


def pitcher(p: dict[str, float], parts: Parts) -> None:
    """Pitcher standing at the origin, axis +z, the spout at +x on the rim, the handle at -x."""
    R, H, w = p["radius"], p["height"], p["wall"]
    sl, sw = p["spout_length"], p["spout_width"]
    parts.add("pitcher_body", lathe([(0, 0), (0.9 * R, 0), (R, 0.01), (1.04 * R, 0.45 * H), (R, H - 0.004), (R, H),
                                     (R - w, H), (R - w, 0.01 + w), (0, 0.01 + w)], 48))
    # the spout: a lip flaring out of the rim at +x, its front edge level with the rim
    back = [(R - w, y, z) for y in (-0.5 * sw, 0.5 * sw) for z in (H - 0.035, H)]
    front = [(R + sl, y, z) for y in (-0.12 * sw, 0.12 * sw) for z in (H + 0.001, H - 0.004)] + [(R + 0.4 * sl, 0, H - 0.03)]
    parts.add("spout", hull(np.array(back + front, np.float64)))
    t = np.linspace(np.radians(80), np.radians(-80), 20)
    zc = 0.55 * H
    path = np.stack([-(R - 0.3 * w) - p["handle_reach"] * np.cos(t), np.zeros_like(t),
                     zc + 0.5 * p["handle_span"] * np.sin(t)], 1)
    parts.add("pitcher_handle", tube(path, p["handle_thickness"], 12))
    parts.feature("spout", "vertex", "spout", frame((R + sl, 0, H), (1, 0, 0), (0, 0, 1)), 0.0)


def _scoop_tool(p: dict[str, float], parts: Parts, prefix: str) -> None:
    """A spoon or ladle: the bowl centred at +x (concave side up, its rim at z = 0), the handle leaving
    its back end along -x and rising by handle_rise_deg."""
    bl, bw, bd, s = p["bowl_length"], p["bowl_width"], p["bowl_depth"], p["shell"]
    r = np.linspace(0.0, 1.0, 12)
    prof = [(ri, bd * (ri ** 2 - 1.0) - s) for ri in r] + [(ri, bd * (ri ** 2 - 1.0)) for ri in r[::-1]]
    dish = lathe(prof, 40)
    dish.apply_transform(np.diag([0.5 * bl, 0.5 * bw, 1.0, 1.0]))
    dish.apply_translation((0.5 * bl, 0.0, 0.0))
    parts.add("scoop", dish)
    a = np.radians(p["handle_rise_deg"])
    d = np.array([-np.cos(a), 0.0, np.sin(a)])
    p0 = np.array([0.004, 0.0, -0.5 * s])
    hw = p["handle_width"]
    parts.add(f"{prefix}_handle", hull(np.concatenate([
        ellipse(p0, (0, 0.35 * hw, 0), (0, 0, 0.5 * s + 0.001), 10),
        ellipse(p0 + 0.35 * p["handle_length"] * d, (0, 0.4 * hw, 0), (0, 0, 0.0025), 10)])))
    parts.add(f"{prefix}_handle", hull(np.concatenate([
        ellipse(p0 + 0.33 * p["handle_length"] * d, (0, 0.4 * hw, 0), (0, 0, 0.0025), 10),
        ellipse(p0 + p["handle_length"] * d, (0, 0.5 * hw, 0), (0, 0, 0.003), 10)])))
    parts.feature("scoop", "plane", "scoop", frame((0.5 * bl, 0, 0), (0, 0, 1), (1, 0, 0)), float(np.sqrt(bl * bw)))


def spoon(p: dict[str, float], parts: Parts) -> None:
    """A serving or table spoon: shallow oval bowl, long flat handle."""
    _scoop_tool(p, parts, "spoon")


def ladle(p: dict[str, float], parts: Parts) -> None:
    """A ladle: deep round bowl, long handle rising steeply."""
    _scoop_tool(p, parts, "ladle")


def frying_pan(p: dict[str, float], parts: Parts) -> None:
    """Frying pan standing at the origin, axis +z: flat floor (the cooking surface on top), flared wall, handle at -x."""
    R, Rf, H, t = p["radius"], p["floor_radius"], p["height"], p["thickness"]
    parts.add("pan_floor", lathe([(0, 0), (Rf, 0), (Rf, t), (0, t)], 48))
    parts.add("pan_wall", lathe([(Rf, 0), (R, H), (R - t, H), (Rf - 0.001, t), (Rf - 0.001, 0.0005), (Rf, 0)], 48))
    a = np.radians(12)
    d = np.array([-np.cos(a), 0.0, np.sin(a)])
    start = np.array([-(R - 0.01), 0.0, 0.7 * H])
    rh = p["handle_radius"]
    parts.add("pan_handle", lathe_between(start, start + p["handle_length"] * d,
                                          [(0, 0), (0.7 * rh, 0), (0.8 * rh, 0.1), (rh, 0.85), (0.8 * rh, 1.0),
                                           (0, 1.0)], 20))
    parts.feature("cooking_surface", "plane", "pan_floor", frame((0, 0, t), (0, 0, 1), (1, 0, 0)), 2 * 0.9 * Rf)


def plate(p: dict[str, float], parts: Parts) -> None:
    """Plate standing at the origin: a foot, the flat well (the serving surface on top), a rim rising outward."""
    R, H, wr, t = p["radius"], p["height"], p["well_radius"], p["thickness"]
    parts.add("plate_foot", lathe([(0, 0), (0.6 * wr, 0), (0.62 * wr, 0.003), (0, 0.003)], 48))
    parts.add("plate_well", lathe([(0, 0.003), (wr, 0.003), (wr, 0.003 + t), (0, 0.003 + t)], 48))
    parts.add("plate_rim", lathe([(wr, 0.003), (R, H - 0.2 * t), (R, H), (R - 0.004, H), (wr - 0.0005, 0.003 + t),
                                  (wr - 0.0005, 0.0035), (wr, 0.003)], 48))
    top = frame((0, 0, 0.003 + t), (0, 0, 1), (1, 0, 0))
    parts.feature("serving_surface", "plane", "plate_well", top, 2 * wr)
    parts.feature("top", "plane", "plate_well", top, 2 * wr)      # where another task's tool meets the plate


HOUSEHOLD_BUILDERS = {"bowl": bowl, "cup": cup, "glass": glass, "pitcher": pitcher, "spoon": spoon, "ladle": ladle,
                      "frying_pan": frying_pan, "plate": plate}
