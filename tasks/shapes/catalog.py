"""Parametric triangle meshes per object category, with named parts and labelled task features (metres).

Each category has canonical parameters; `sample_params` varies their proportions and overall scale so a
scene can show a different hammer (longer head, shorter handle) for every seed. Every part is a closed
mesh of its own (parts share no vertices). Feature frames follow the frame conventions of docs/design.md.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from twinframe.core.errors import ConfigError
from twinframe.core.lazy import lazy_import
from twinframe.tasks.shapes.hand_tools import (
    HAND_TARGET_BUILDERS,
    HAND_TARGET_PARAMS,
    HAND_TOOL_BUILDERS,
    HAND_TOOL_PARAMS,
    HAND_TOOL_SPREAD,
)
from twinframe.tasks.shapes.household import HOUSEHOLD_BUILDERS, HOUSEHOLD_PARAMS, HOUSEHOLD_SPREAD
from twinframe.tasks.shapes.prims import Parts
from twinframe.tasks.shapes.targets import TARGET_BUILDERS, TARGET_PARAMS
from twinframe.tasks.shapes.tools import TOOL_BUILDERS, TOOL_PARAMS

trimesh = lazy_import("trimesh")    # loaded on first use

TOOL_CATEGORIES = ("hammer", "mug", "screwdriver", "knife", "spatula", "salt_shaker", "power_drill",
                   "bowl", "cup", "glass", "pitcher", "spoon", "ladle", "frying_pan", "plate", "wrench", "pliers",
                   "scissors")
TARGET_CATEGORIES = ("nail", "table", "bottle", "bowl", "screw", "bread", "pancake", "plate", "wood_board", "egg",
                     "nut", "wire")

# How much each parameter varies relative to the others (1 = the `variation` amount itself).
_SPREAD: dict[str, dict[str, float]] = {
    "hammer": dict(handle_length=1.2, neck_length=2.0, claw_length=1.5, face_radius=0.8, head_height=0.8),
    "mug": dict(radius=1.2, height=1.3, handle_reach=1.2, handle_span=1.0, wall=0.3),
    "screwdriver": dict(shaft_length=2.0, handle_length=1.0, handle_radius=0.8, tip_width=0.5),
    "knife": dict(blade_length=1.5, blade_height=1.2, handle_length=1.0, spine_frac=0.4),
    "spatula": dict(blade_length=1.2, blade_width=1.2, neck_length=1.0, handle_length=1.0),
    "salt_shaker": dict(radius=1.0, body_height=1.5, cap_height=1.0, waist_frac=0.5),
    "power_drill": dict(body_length=1.0, chuck_length=1.2, grip_length=0.8, battery_length=0.8, grip_angle_deg=2.0),
    **HOUSEHOLD_SPREAD,
    **HAND_TOOL_SPREAD,
}
_ALL_PARAMS = {**TOOL_PARAMS, **TARGET_PARAMS, **HOUSEHOLD_PARAMS,      # a bowl or plate is a tool and a target
               **HAND_TOOL_PARAMS, **HAND_TARGET_PARAMS}
_BUILDERS = {**TOOL_BUILDERS, **TARGET_BUILDERS, **HOUSEHOLD_BUILDERS, **HAND_TOOL_BUILDERS, **HAND_TARGET_BUILDERS}


@dataclass(frozen=True)
class FeatureGT:
    """Ground truth of one named feature on an object; feature2object (4, 4) in the object's frame."""

    key: str
    feature_type: str
    part: int
    feature2object: np.ndarray
    extent_m: float


@dataclass(frozen=True)
class PartedMesh:
    """An object mesh with a part id per vertex. vertices (N, 3) float64 m, faces (M, 3) int64, part (N,) int64."""

    category: str
    vertices: np.ndarray
    faces: np.ndarray
    part: np.ndarray
    part_names: dict[int, str]
    features: dict[str, FeatureGT] = field(default_factory=dict)

    def to_trimesh(self) -> trimesh.Trimesh:
        return trimesh.Trimesh(self.vertices, self.faces, process=False)

    def part_id(self, name: str) -> int:
        """The id of the part called `name`."""
        for pid, pname in self.part_names.items():
            if pname == name:
                return pid
        raise ConfigError(f"shapes: {self.category} has no part {name!r}; "
                          f"its parts are {sorted(self.part_names.values())}.")

    def transformed(self, T: np.ndarray) -> "PartedMesh":
        """The same object moved by the rigid (4, 4) transform T (object -> new frame), feature frames included."""
        T = np.asarray(T, np.float64)
        v = self.vertices @ T[:3, :3].T + T[:3, 3]
        feats = {k: FeatureGT(f.key, f.feature_type, f.part, T @ f.feature2object, f.extent_m)
                 for k, f in self.features.items()}
        return PartedMesh(self.category, v, self.faces, self.part, dict(self.part_names), feats)


def canonical_params(category: str) -> dict[str, float]:
    """The category's canonical proportions (lengths in m) plus `scale` = 1."""
    return {**_known(category), "scale": 1.0}


def sample_params(category: str, rng: np.random.Generator, scale_range=(1.0, 1.0),
                  variation: float = 0.0) -> dict[str, float]:
    """A variant: each parameter times (1 + variation * spread * U(-1, 1)), overall scale from U(scale_range)."""
    base = _known(category)
    if variation < 0 or variation >= 0.6:
        raise ConfigError(f"shapes: variation must be in [0, 0.6), got {variation}; "
                          "0.15 gives clearly different variants.")
    lo, hi = float(scale_range[0]), float(scale_range[1])
    if not 0 < lo <= hi:
        raise ConfigError(f"shapes: scale_range must be 0 < low <= high, got {scale_range!r}.")
    spread = _SPREAD.get(category, {})
    out: dict[str, float] = {}
    for name in sorted(base):
        k = variation * spread.get(name, 1.0)
        out[name] = float(base[name] * (1.0 + k * rng.uniform(-1.0, 1.0)))
    out["scale"] = float(rng.uniform(lo, hi)) if hi > lo else lo
    return out


def make_object(category: str, params: dict[str, float] | None = None) -> PartedMesh:
    """Build the category's mesh from params (None = canonical), then scale the whole object by params['scale']."""
    base = _known(category)
    params = canonical_params(category) if params is None else dict(params)
    unknown = sorted(set(params) - set(base) - {"scale"})
    if unknown:
        raise ConfigError(f"shapes: unknown parameters {unknown} for {category}; known: {sorted(base)}.")
    scale = float(params.get("scale", 1.0))
    if not scale > 0:
        raise ConfigError(f"shapes: scale must be > 0, got {scale}.")
    parts = Parts()
    _BUILDERS[category]({k: float(params.get(k, v)) for k, v in base.items()}, parts)
    return _assemble(category, parts, scale)


def _known(category: str) -> dict[str, float]:
    if category not in _ALL_PARAMS:
        import difflib
        close = difflib.get_close_matches(category, list(_ALL_PARAMS), n=1)
        hint = f"; did you mean {close[0]!r}?" if close else ""
        raise ConfigError(f"shapes: unknown object category {category!r}{hint} Known: {sorted(_ALL_PARAMS)}.")
    return dict(_ALL_PARAMS[category])


def _assemble(category: str, parts: Parts, scale: float) -> PartedMesh:
    names: list[str] = []
    verts, faces, labels = [], [], []
    offset = 0
    for name, mesh in parts.meshes:
        if name not in names:
            names.append(name)
        pid = names.index(name)
        verts.append(np.asarray(mesh.vertices, np.float64))
        faces.append(np.asarray(mesh.faces, np.int64) + offset)
        labels.append(np.full(len(mesh.vertices), pid, np.int64))
        offset += len(mesh.vertices)
    part_names = {i: n for i, n in enumerate(names)}
    feats = {}
    for key, ftype, pname, T, extent in parts.features:
        T = np.array(T, np.float64)
        T[:3, 3] *= scale
        feats[key] = FeatureGT(key, ftype, names.index(pname), T, extent * scale)
    return PartedMesh(category, np.concatenate(verts) * scale, np.concatenate(faces), np.concatenate(labels),
                      part_names, feats)


__all__ = ["TOOL_CATEGORIES", "TARGET_CATEGORIES", "FeatureGT", "PartedMesh", "sample_params", "canonical_params",
           "make_object"]
