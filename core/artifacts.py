"""Typed artifacts that stages exchange, each with a deterministic byte form made of named parts.

An artifact encodes to `parts()`: file name -> bytes, the suffix telling the format (.json, .png,
.npz, .ply). The store keeps each part as a blob and the artifact as a small JSON tree of part
digests, so one digest names one artifact. Decoding runs no code (no pickle).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict

from twinframe.core import codec

FeatureType = Literal["plane", "edge", "vertex"]


class Artifact:
    """Base of every artifact: a type name, a schema version and a byte form."""

    type_name: ClassVar[str]
    schema_version: ClassVar[int] = 1

    def parts(self) -> dict[str, bytes]:
        raise NotImplementedError

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]):
        raise NotImplementedError


class JsonArtifact(BaseModel, Artifact):
    """An artifact that is one frozen pydantic model stored as canonical JSON."""

    model_config = ConfigDict(frozen=True, extra="forbid")

    def parts(self) -> dict[str, bytes]:
        return {f"{self.type_name}.json": codec.json_bytes(self.model_dump(mode="json"))}

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]):
        return cls.model_validate(codec.json_load(parts[f"{cls.type_name}.json"]))


# ---------------------------------------------------------------- interpret

class TaskSpec(JsonArtifact):
    """What the request asks for, in the terms later stages need (the feature paper, Figure 2 step 1)."""

    type_name: ClassVar[str] = "taskspec"
    request: str
    task_id: str
    tool: str                       # object category of the tool, e.g. "hammer"
    target: str                     # the other object of the relation, e.g. "nail"
    action: str                     # e.g. "hammering"
    feature: str                    # e.g. "striking face"
    feature_key: str                # machine name of the feature on the tool, e.g. "striking_face"
    feature_type: FeatureType
    image_prompt: str               # the text-to-image prompt for the four twins
    detection_query: str            # relation-based query (the feature paper, Figure 4)
    # (shortest, longest) longest extent in metres of real tools of this kind, from the knowledge base: how
    # large such a thing is in the world whatever the twin's size; None when not known
    tool_length_m: Optional[tuple[float, float]] = None
    match_score: float = 1.0        # how well the request matched (1 for a model's own answer)
    matched_phrase: str = ""
    backend: str = "knowledge"


# ---------------------------------------------------------------- twin

@dataclass(frozen=True)
class Mesh:
    """Triangle mesh with a part id per vertex. vertices (N, 3) float64 m, faces (M, 3) int, part (N,) int."""

    vertices: np.ndarray
    faces: np.ndarray
    part: np.ndarray

    def ply(self) -> bytes:
        v = np.asarray(self.vertices, dtype=np.float64)
        return codec.ply_bytes({"x": v[:, 0], "y": v[:, 1], "z": v[:, 2],
                                "label": np.asarray(self.part, dtype=np.int32)}, self.faces)

    @classmethod
    def from_ply(cls, data: bytes) -> "Mesh":
        vert, faces = codec.ply_load(data)
        xyz = np.stack([vert["x"], vert["y"], vert["z"]], axis=1).astype(np.float64)
        part = vert.get("label", np.zeros(len(xyz), np.int32)).astype(np.int64)
        return cls(xyz, faces if faces is not None else np.zeros((0, 3), np.int64), part)


@dataclass(frozen=True)
class Camera:
    """Pinhole camera: K (3, 3) intrinsics in pixels, cam2world (4, 4) OpenCV convention (+z forward)."""

    K: np.ndarray
    cam2world: np.ndarray
    width: int
    height: int


@dataclass(frozen=True)
class TwinView:
    """One twin image with the sidecars a renderer knows: depth (H, W) float32 m (0 = nothing hit),
    part_id (H, W) int16 (-1 = background)."""

    rgb: np.ndarray
    camera: Camera
    depth: Optional[np.ndarray] = None
    part_id: Optional[np.ndarray] = None


class TwinScene(BaseModel):
    """What the twin scene holds: named parts, which belong to the tool and which to the target."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    tool: str
    target: str
    part_names: dict[int, str]
    tool_parts: list[int]
    target_parts: list[int]
    feature_part: Optional[int] = None      # ground truth where the backend knows it
    tool2scene: Optional[list[list[float]]] = None   # (4, 4) pose of the tool's own frame in the scene
    seed: int = 0
    backend: str = "procedural"


@dataclass(frozen=True)
class TwinSet(Artifact):
    """The four digital-twin images of the tool in its task context, plus the scene when known."""

    type_name: ClassVar[str] = "twinset"
    views: tuple[TwinView, ...]
    scene: TwinScene
    scene_mesh: Optional[Mesh] = None        # tool and target in the scene frame, part id per vertex

    def parts(self) -> dict[str, bytes]:
        out = {"scene.json": codec.json_bytes(self.scene.model_dump(mode="json"))}
        sidecar: dict[str, np.ndarray] = {}
        for i, v in enumerate(self.views):
            out[f"image_{i}.png"] = codec.png_bytes(v.rgb)
            sidecar[f"K_{i}"] = np.asarray(v.camera.K, np.float64)
            sidecar[f"cam2world_{i}"] = np.asarray(v.camera.cam2world, np.float64)
            if v.depth is not None:
                sidecar[f"depth_{i}"] = np.asarray(v.depth, np.float32)
            if v.part_id is not None:
                sidecar[f"part_id_{i}"] = np.asarray(v.part_id, np.int16)
        out["views.npz"] = codec.npz_bytes(sidecar)
        if self.scene_mesh is not None:
            out["scene_mesh.ply"] = self.scene_mesh.ply()
        return out

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]) -> "TwinSet":
        scene = TwinScene.model_validate(codec.json_load(parts["scene.json"]))
        side = codec.npz_load(parts["views.npz"])
        views = []
        i = 0
        while f"image_{i}.png" in parts:
            rgb = codec.png_load(parts[f"image_{i}.png"])
            cam = Camera(side[f"K_{i}"], side[f"cam2world_{i}"], rgb.shape[1], rgb.shape[0])
            views.append(TwinView(rgb, cam, side.get(f"depth_{i}"), side.get(f"part_id_{i}")))
            i += 1
        mesh = Mesh.from_ply(parts["scene_mesh.ply"]) if "scene_mesh.ply" in parts else None
        return cls(tuple(views), scene, mesh)


# ---------------------------------------------------------------- detect / segment / score

class ViewBox(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    view: int
    box_xyxy: Optional[tuple[float, float, float, float]] = None   # pixels; None = not found
    confidence: float = 0.0
    reason: str = ""


class Detections(JsonArtifact):
    type_name: ClassVar[str] = "detections"
    query: str
    boxes: list[ViewBox]
    backend: str = ""


@dataclass(frozen=True)
class Masks(Artifact):
    """One binary mask per view ((H, W) bool), None where that view had no usable box."""

    type_name: ClassVar[str] = "masks"
    masks: tuple[Optional[np.ndarray], ...]
    reasons: tuple[str, ...]
    backend: str = ""

    def parts(self) -> dict[str, bytes]:
        meta = {"reasons": list(self.reasons), "backend": self.backend,
                "present": [m is not None for m in self.masks], "schema": self.schema_version}
        arrays = {f"mask_{i}": np.asarray(m, np.uint8) for i, m in enumerate(self.masks) if m is not None}
        return {"masks.json": codec.json_bytes(meta), "masks.npz": codec.npz_bytes(arrays)}

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]) -> "Masks":
        meta = codec.json_load(parts["masks.json"])
        arrays = codec.npz_load(parts["masks.npz"])
        masks = tuple(arrays[f"mask_{i}"].astype(bool) if present else None
                      for i, present in enumerate(meta["present"]))
        return cls(masks, tuple(meta["reasons"]), meta["backend"])


class CandidateScore(BaseModel):
    model_config = ConfigDict(frozen=True, extra="forbid")
    view: int
    score: float                   # [0, 1]
    reason: str
    components: dict[str, float] = {}


class Scores(JsonArtifact):
    type_name: ClassVar[str] = "scores"
    candidates: list[CandidateScore]
    chosen: int                    # view index of the best candidate
    backend: str = ""
    feature_type: Optional[FeatureType] = None   # what the candidates were judged as (reconstruct passes it on)


# ---------------------------------------------------------------- reconstruct / register / frame

@dataclass(frozen=True)
class PointCloud(Artifact):
    """points (N, 3) float64 m; optional normals (N, 3), colors (N, 3) uint8, labels (N,) int32."""

    type_name: ClassVar[str] = "pointcloud"
    points: np.ndarray
    normals: Optional[np.ndarray] = None
    colors: Optional[np.ndarray] = None
    labels: Optional[np.ndarray] = None

    def ply(self) -> bytes:
        p = np.asarray(self.points, np.float64)
        props: dict[str, np.ndarray] = {"x": p[:, 0], "y": p[:, 1], "z": p[:, 2]}
        if self.normals is not None:
            n = np.asarray(self.normals, np.float64)
            props |= {"nx": n[:, 0], "ny": n[:, 1], "nz": n[:, 2]}
        if self.colors is not None:
            c = np.asarray(self.colors, np.uint8)
            props |= {"red": c[:, 0], "green": c[:, 1], "blue": c[:, 2]}
        if self.labels is not None:
            props["label"] = np.asarray(self.labels, np.int32)
        return codec.ply_bytes(props)

    @classmethod
    def from_ply(cls, data: bytes) -> "PointCloud":
        v, _ = codec.ply_load(data)
        pts = np.stack([v["x"], v["y"], v["z"]], 1).astype(np.float64)
        normals = np.stack([v["nx"], v["ny"], v["nz"]], 1).astype(np.float64) if "nx" in v else None
        colors = np.stack([v["red"], v["green"], v["blue"]], 1).astype(np.uint8) if "red" in v else None
        labels = v["label"].astype(np.int32) if "label" in v else None
        return cls(pts, normals, colors, labels)

    def parts(self) -> dict[str, bytes]:
        return {"cloud.ply": self.ply()}

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]) -> "PointCloud":
        return cls.from_ply(parts["cloud.ply"])


@dataclass(frozen=True)
class TwinFeature(Artifact):
    """The twin tool with its feature labelled, ready for registration (all in the twin's frame).

    mesh: the tool only, part = 1 on vertices of the feature, 0 elsewhere; feature_points (K, 3) m.
    """

    type_name: ClassVar[str] = "twinfeature"
    mesh: Mesh
    feature_points: np.ndarray
    feature_type: FeatureType
    view: int = -1                 # the twin image the feature was taken from
    backend: str = ""

    def parts(self) -> dict[str, bytes]:
        meta = {"feature_type": self.feature_type, "view": self.view, "backend": self.backend,
                "frame": "twin", "schema": self.schema_version}
        return {"twinfeature.json": codec.json_bytes(meta), "twin_mesh.ply": self.mesh.ply(),
                "feature_points.ply": PointCloud(np.asarray(self.feature_points, np.float64)).ply()}

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]) -> "TwinFeature":
        meta = codec.json_load(parts["twinfeature.json"])
        pts = PointCloud.from_ply(parts["feature_points.ply"]).points
        return cls(Mesh.from_ply(parts["twin_mesh.ply"]), pts, meta["feature_type"], meta["view"], meta["backend"])


class FeatureFrame(JsonArtifact):
    """A task coordinate frame on the feature, in the real cloud's coordinates (frame conventions: docs/design.md)."""

    type_name: ClassVar[str] = "frame"
    feature_type: FeatureType
    origin: tuple[float, float, float]
    x_axis: tuple[float, float, float]
    y_axis: tuple[float, float, float]
    z_axis: tuple[float, float, float]
    units: Literal["m"] = "m"
    confidence: float
    frame_name: str = "cloud"      # the coordinates the axes are given in
    n_points: int = 0
    fit_residual_m: float = 0.0
    extent_m: float = 0.0          # size of the feature: plane diameter, edge length, 0 for a vertex

    def matrix(self) -> np.ndarray:
        """(4, 4) feature2<frame_name> transform."""
        T = np.eye(4)
        T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = self.x_axis, self.y_axis, self.z_axis, self.origin
        return T


@dataclass(frozen=True)
class Picture(Artifact):
    """A picture for people (overlay, contact sheet, frame view): (H, W, 3) uint8 RGB."""

    type_name: ClassVar[str] = "picture"
    rgb: np.ndarray
    name: str = "picture"

    def parts(self) -> dict[str, bytes]:
        return {f"{self.name}.png": codec.png_bytes(self.rgb)}

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]) -> "Picture":
        (name, data), = parts.items()
        return cls(codec.png_load(data), name.rsplit(".", 1)[0])


@dataclass(frozen=True)
class Pictures(Artifact):
    """Several pictures stored together, e.g. each twin image with its box, mask and score drawn."""

    type_name: ClassVar[str] = "pictures"
    pictures: tuple[Picture, ...]

    def parts(self) -> dict[str, bytes]:
        out: dict[str, bytes] = {}
        for p in self.pictures:
            out |= p.parts()
        return out

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]) -> "Pictures":
        return cls(tuple(Picture.from_parts({k: v}) for k, v in sorted(parts.items())))


class ModelLog(JsonArtifact):
    """Every request a model backend sent and the reply it got, with secrets removed.

    Each exchange: {"backend", "url", "attempt", "status", "seconds", "request", "reply", "error"};
    images in requests are replaced by their SHA-256 and size. Offline backends leave it empty.
    """

    type_name: ClassVar[str] = "modellog"
    backend: str
    exchanges: list[dict] = []


ARTIFACT_TYPES: dict[str, type] = {}


def register_type(cls: type) -> type:
    """Make an artifact type known to the store so `artifacts show` and decoding can find it."""
    ARTIFACT_TYPES[cls.type_name] = cls
    return cls


for _cls in (TaskSpec, TwinSet, Detections, Masks, Scores, TwinFeature, PointCloud, FeatureFrame, Picture,
             Pictures, ModelLog):
    register_type(_cls)

__all__ = ["Artifact", "JsonArtifact", "TaskSpec", "Mesh", "Camera", "TwinView", "TwinScene", "TwinSet",
           "ViewBox", "Detections", "Masks", "CandidateScore", "Scores", "PointCloud", "FeatureFrame",
           "TwinFeature", "Picture", "Pictures", "ModelLog", "FeatureType", "register_type", "ARTIFACT_TYPES"]
