"""Task relations of the procedural twin: where the target stands, where the tool's feature meets it, camera hints.

Each relation places the target in the scene (Z up) and the tool's feature frame against the target's anchor
(the hammer's striking face on the nail head, the mug's bottom on the table top, ...). The tool pose follows as
tool2scene = feature2scene @ inv(feature2tool). Camera hints say from where the feature is best seen, as the
text-to-image prompt asks ("the flat striking face oriented towards the camera").
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Optional

import numpy as np

from twinframe.core.geometry import orthogonal_unit
from twinframe.core.lazy import lazy_import
from twinframe.tasks.shapes.catalog import PartedMesh
from twinframe.tasks.shapes.prims import frame, tube

trimesh = lazy_import("trimesh")    # loaded on first use

Placement = tuple[np.ndarray, np.ndarray]          # (target2scene, feature2scene), both (4, 4)
# What flows from one object to the other where they do not touch (water, coffee, salt): named part meshes
# made from the posed tool, the posed target and feature2scene.
Medium = Callable[[PartedMesh, PartedMesh, np.ndarray], list[tuple[str, "trimesh.Trimesh"]]]


@dataclass(frozen=True)
class Relation:
    """One task relation: the placement and where the four cameras gather."""

    tool: str
    target: str
    feature_key: str
    place: Callable[[PartedMesh, PartedMesh, float], Placement]   # (tool, target, gap_m) -> placement
    elevation_deg: float          # camera elevation above the look-at point's horizontal
    azimuth_deg: float            # centre of the four views' azimuths about +Z (0 = from +X)
    view_fraction: float          # radius shown around the look-at point, as a fraction of the tool's size
    look_bias: float              # look-at point from the feature origin (0) towards the tool's centre (1)
    medium: Optional[Medium] = None   # the stream or grains that link tool and target, part of the target side
    fit_target: bool = False      # shrink the target to about half the feature's width, so the feature stays in view


def _anchor(target: PartedMesh, key: str, target2scene: np.ndarray) -> np.ndarray:
    return target2scene @ target.features[key].feature2object


def _hammer_nail(tool, target, gap):
    t2s = np.eye(4)
    a = _anchor(target, "head_top", t2s)
    return t2s, frame(a[:3, 3] + gap * a[:3, 2], -a[:3, 2], (-1, 0, 0))


def _mug_table(tool, target, gap):
    t2s = np.eye(4)
    a = _anchor(target, "top", t2s)
    tw = 0.5 * np.ptp(target.vertices[:, 1])
    R = 0.5 * tool.features["bottom"].extent_m                     # the base's radius, whatever made the mug
    origin = a[:3, 3] + np.array([0.0, -(tw - 1.6 * R), gap])      # near the front edge (-Y) of the table
    return t2s, frame(origin, -a[:3, 2], (np.cos(np.radians(30)), np.sin(np.radians(30)), 0))


def _mug_bottle(tool, target, gap):
    f = tool.features["opening"]
    H = f.feature2object[2, 3]
    spout = target.features["spout"].feature2object
    tilt = np.radians(118)                                          # bottle axis from +Z towards +X
    spout2scene = frame((0.004, 0.0, H + gap + 0.025), (np.sin(tilt), 0, np.cos(tilt)), (0, 1, 0))
    t2s = spout2scene @ np.linalg.inv(spout)
    return t2s, frame((0, 0, H), (0, 0, 1), (0, 1, 0))


def _mug_bowl(tool, target, gap):
    t2s = np.eye(4)
    a = _anchor(target, "opening", t2s)
    rb = 0.5 * np.ptp(target.vertices[:, 0])
    tilt = np.radians(118)
    n = np.array([np.sin(tilt), 0, np.cos(tilt)])
    origin = a[:3, 3] + np.array([-0.35 * rb, 0.0, 0.045 + gap])
    return t2s, frame(origin, n, (0, 0, 1))


def _screwdriver_screw(tool, target, gap):
    t2s = np.eye(4)
    a = _anchor(target, "head_top", t2s)
    return t2s, frame(a[:3, 3] + gap * a[:3, 2], -a[:3, 2], (1, 0, 0))


def _knife_bread(tool, target, gap):
    t2s = np.eye(4)
    a = _anchor(target, "top", t2s)
    return t2s, frame(a[:3, 3] + gap * a[:3, 2], -a[:3, 2], (0, 1, 0))


def _spatula_pancake(tool, target, gap):
    t2s = np.eye(4)
    R = 0.5 * np.ptp(target.vertices[:, 0])
    return t2s, frame((-R, 0.0, -gap), (0, 0, 1), (1, 0, 0))


def _salt_plate(tool, target, gap):
    t2s = np.eye(4)
    a = _anchor(target, "top", t2s)
    tilt = np.radians(45)                                           # top tipped towards the -Y cameras
    n = np.array([0.0, -np.sin(tilt), -np.cos(tilt)])
    return t2s, frame(a[:3, 3] + np.array([0, 0, 0.075 + gap]), n, (1, 0, 0))


def _drill_board(tool, target, gap):
    t2s = np.eye(4)                                                 # board lying flat, drilled from above
    a = _anchor(target, "face", t2s)
    return t2s, frame(a[:3, 3] + gap * a[:3, 2], -a[:3, 2], (-1, 0, 0))


def _stand_on_table(tool, target, gap):
    """A vessel's bottom on the table top, near its front edge (-Y), as a person sets it down."""
    t2s = np.eye(4)
    a = _anchor(target, "top", t2s)
    tw = 0.5 * np.ptp(target.vertices[:, 1])
    R = 0.5 * tool.features["bottom"].extent_m
    origin = a[:3, 3] + np.array([0.0, -(tw - 1.6 * R), gap])
    return t2s, frame(origin, -a[:3, 2], (np.cos(np.radians(30)), np.sin(np.radians(30)), 0))


def _on_food(tool, target, gap):
    """A pan's cooking surface or a plate's serving surface under the food lying at the origin."""
    return np.eye(4), frame((0.0, 0.0, -gap), (0, 0, 1), (1, 0, 0))


def _scoop_in_bowl(tilt_deg: float):
    """A spoon's or ladle's scoop in a bowl, just above its floor, tipped by tilt_deg so that the handle
    rises over the bowl's rim on the -X side."""
    def place(tool, target, gap):
        t = np.radians(tilt_deg)
        f = tool.features["scoop"]
        depth = float(f.feature2object[2, 3] - tool.vertices[tool.part == f.part][:, 2].min())
        floor = float(target.features["bottom"].feature2object[2, 3]) + 0.006
        half = 0.5 * float(np.ptp(tool.vertices[tool.part == f.part][:, 0]))
        origin = (0.0, 0.0, floor + depth + half * np.sin(t) + 0.006 + gap)
        return np.eye(4), frame(origin, (np.sin(t), 0, np.cos(t)), (np.cos(t), 0, -np.sin(t)))
    return place


def _pitcher_mug(tool, target, gap):
    """The pitcher tipped forward over the mug, its spout's lip above and behind the mug's opening."""
    H = float(target.features["opening"].feature2object[2, 3])
    phi = np.radians(35)
    lip = (-0.02 - gap, 0.0, H + 0.05)
    return np.eye(4), frame(lip, (np.cos(phi), 0, -np.sin(phi)), (np.sin(phi), 0, np.cos(phi)))


def _water_from_spout(tool_s, target_s, feature2scene):
    """A stream leaving the spout's lip along the pouring direction and falling into the target's opening."""
    p0, d0 = feature2scene[:3, 3], feature2scene[:3, 2]
    p1 = target_s.features["opening"].feature2object[:3, 3] + np.array([0.0, 0.0, 0.002])
    c = p0 + d0 * 0.5 * np.linalg.norm(p1 - p0)
    return [("water", tube(_bezier(p0, c, p1), np.linspace(0.0028, 0.002, 16), 10))]


def _bezier(p0, c, p1, n: int = 16) -> np.ndarray:
    t = np.linspace(0, 1, n)[:, None]
    return (1 - t) ** 2 * p0 + 2 * (1 - t) * t * c + t ** 2 * p1


def _water_into_mug(tool_s, target_s, feature2scene):
    """A stream from the bottle's spout into the mug's opening, ending just above the rim plane."""
    spout = target_s.features["spout"].feature2object
    p0, d0 = spout[:3, 3], spout[:3, 2]
    o = feature2scene[:3, 3]
    h = orthogonal_unit(d0, feature2scene[:3, 2])
    p1 = o + 0.2 * tool_s.features["opening"].extent_m * h + 0.002 * feature2scene[:3, 2]
    c = p0 + d0 * 0.5 * np.linalg.norm(p1 - p0)
    return [("water", tube(_bezier(p0, c, p1), np.linspace(0.0028, 0.002, 16), 10))]


def _coffee_into_bowl(tool_s, target_s, feature2scene):
    """Coffee leaving the mug's lip (the lowest point of the rim) and falling into the bowl."""
    o, n = feature2scene[:3, 3], feature2scene[:3, 2]
    down = orthogonal_unit((0.0, 0.0, -1.0), n)
    p0 = o + 0.5 * tool_s.features["opening"].extent_m * down + 0.002 * n
    floor = target_s.vertices[:, 2].min() + 0.02
    p1 = np.array([p0[0] + 0.012 * np.sign(n[0] + 1e-9), p0[1], floor])
    c = p0 + 0.4 * (p0[2] - floor) * (0.5 * n + np.array([0, 0, -0.5]))
    return [("coffee", tube(_bezier(p0, c, p1), np.linspace(0.0028, 0.0022, 16), 10))]


def _salt_onto_plate(tool_s, target_s, feature2scene):
    """Salt grains falling from the shaker's top down to the plate."""
    o, n = feature2scene[:3, 3], feature2scene[:3, 2]
    r = 0.35 * tool_s.features["dispensing_top"].extent_m
    a, b = feature2scene[:3, 0], feature2scene[:3, 1]
    top = target_s.features["top"].feature2object[2, 3]
    rng = np.random.default_rng(11)                     # the same grain pattern for every seed
    grains = []
    for i in range(28):
        ang, rad = rng.uniform(0, 2 * np.pi), r * np.sqrt(rng.uniform())
        fall = (o[2] - top) * (i / 27.0) ** 1.5
        spread = 1.0 + 8.0 * fall
        p = o + 0.003 * n + spread * rad * (np.cos(ang) * a + np.sin(ang) * b) - np.array([0, 0, fall])
        p[2] = max(p[2], top + 0.001)
        g = trimesh.creation.icosphere(subdivisions=1, radius=0.0009)
        g.apply_translation(p)
        grains.append(("salt", g))
    return grains


def _wrench_nut(tool, target, gap):
    """The open end round the nut, the wrench's face level with the nut's top, the handle towards -X."""
    t2s = np.eye(4)
    a = _anchor(target, "top", t2s)
    opening2scene = frame(a[:3, 3], a[:3, 2], (1, 0, 0))
    opening2tool = tool.features["jaw_opening"].feature2object
    return t2s, opening2scene @ np.linalg.inv(opening2tool) @ tool.features["head_face"].feature2object


def _pliers_wire(tool, target, gap):
    """The closed jaws' tips against the wire's side, the pliers level and pointing at it (+X)."""
    t2s = np.eye(4)
    a = _anchor(target, "grip", t2s)
    return t2s, frame(a[:3, 3] + gap * a[:3, 2], -a[:3, 2], (0, 1, 0))


def _scissors_wire(tool, target, gap):
    """The lower blade's edge against the string's side in the V between the blades, the blades level (their plane
    across the string), pointing at it (+X) as the pliers do."""
    t2s = np.eye(4)
    a = _anchor(target, "grip", t2s)
    return t2s, frame(a[:3, 3] + gap * a[:3, 2], -a[:3, 2], (0, 1, 0))


def _feature_on_target(tool, target, gap):
    """The tool's feature pressed down on the target's upward face (its anchor that faces up most, else the top of
    its box), the body rising away from it: how a tool meets the thing it works on, as the hammer meets the nail."""
    t2s = np.eye(4)
    up = [f.feature2object for f in target.features.values() if f.feature2object[2, 2] > 0.5]
    if up:
        a = max(up, key=lambda T: T[2, 2])
        origin, z = a[:3, 3], a[:3, 2]
    else:
        lo, hi = target.vertices.min(0), target.vertices.max(0)
        origin, z = np.array([0.5 * (lo[0] + hi[0]), 0.5 * (lo[1] + hi[1]), hi[2]]), np.array([0.0, 0.0, 1.0])
    return t2s, frame(origin + gap * z, -z, (1, 0, 0))


def contact_relation(tool: str, target: str, feature_key: str) -> Relation:
    """The relation of a task none is written for (a user's twin mesh of a tool without a family): the feature on
    the target's upward face, the target no wider than about half the feature (a board under a mallet's face would
    hide it), seen from below the feature's plane as the hammer's face is seen on the nail."""
    return Relation(tool, target, feature_key, _feature_on_target, -40.0, -90.0, 0.32, 0.35, fit_target=True)


def fitted_target_scale(tool, target, feature_key: str) -> float:
    """The factor that makes the target about half as wide as the tool's feature (a tip: a tenth of the tool)."""
    f = tool.features[feature_key]
    width = max(f.extent_m, 0.1 * float(np.linalg.norm(np.ptp(tool.vertices, axis=0))))
    across = float(np.max(np.ptp(target.vertices[:, :2], axis=0)))
    return min(1.0, 0.5 * width / across)


RELATIONS: dict[tuple[str, str, str], Relation] = {
    (r.tool, r.target, r.feature_key): r for r in (
        Relation("hammer", "nail", "striking_face", _hammer_nail, -40.0, -90.0, 0.32, 0.35),
        Relation("mug", "table", "bottom", _mug_table, 9.0, -90.0, 0.75, 0.9),
        Relation("mug", "bottle", "opening", _mug_bottle, 42.0, -90.0, 0.95, 0.3, _water_into_mug),
        Relation("mug", "bowl", "opening", _mug_bowl, 12.0, 0.0, 0.95, 0.3, _coffee_into_bowl),
        Relation("screwdriver", "screw", "tip", _screwdriver_screw, 18.0, -90.0, 0.32, 0.2),
        Relation("knife", "bread", "cutting_edge", _knife_bread, 22.0, 0.0, 0.42, 0.35),
        Relation("spatula", "pancake", "blade", _spatula_pancake, 38.0, -90.0, 0.45, 0.3),
        Relation("salt_shaker", "plate", "dispensing_top", _salt_plate, 4.0, -90.0, 1.0, 0.3, _salt_onto_plate),
        Relation("power_drill", "wood_board", "chuck_tip", _drill_board, 15.0, -90.0, 0.45, 0.3),
        Relation("bowl", "table", "bottom", _stand_on_table, 9.0, -90.0, 0.75, 0.9),
        Relation("bowl", "bottle", "opening", _mug_bottle, 8.0, -90.0, 0.95, 0.3, _water_into_mug),
        Relation("cup", "table", "bottom", _stand_on_table, 9.0, -90.0, 0.75, 0.9),
        Relation("cup", "bottle", "opening", _mug_bottle, 22.0, -90.0, 0.95, 0.3, _water_into_mug),
        Relation("glass", "table", "bottom", _stand_on_table, 9.0, -90.0, 0.75, 0.9),
        Relation("glass", "bottle", "opening", _mug_bottle, 22.0, -90.0, 0.95, 0.3, _water_into_mug),
        Relation("pitcher", "mug", "spout", _pitcher_mug, 15.0, -90.0, 0.4, 0.2, _water_from_spout),
        Relation("spoon", "bowl", "scoop", _scoop_in_bowl(30.0), 55.0, 0.0, 0.5, 0.2),
        Relation("ladle", "bowl", "scoop", _scoop_in_bowl(10.0), 55.0, 0.0, 0.5, 0.2),
        Relation("frying_pan", "egg", "cooking_surface", _on_food, 50.0, -90.0, 0.6, 0.2),
        Relation("plate", "egg", "serving_surface", _on_food, 50.0, -90.0, 0.7, 0.2),
        Relation("wrench", "nut", "head_face", _wrench_nut, 45.0, -90.0, 0.4, 0.25),
        Relation("pliers", "wire", "jaw_tips", _pliers_wire, 25.0, -90.0, 0.35, 0.3),
        Relation("scissors", "wire", "blade_edge", _scissors_wire, 35.0, -90.0, 0.4, 0.3),
    )
}
