"""isolate: the task's object out of a tabletop scene: support plane removed, the rest split into objects, one chosen.

Steps: voxel-downsample; RANSAC for the dominant plane, refitted to its inliers; it is a *support* only when
the points off it lie on the sensor's side and the plane reaches past them on every side (a table under
objects; a plate's floor or a knife's blade is not); the support band is the plane's own noise, so what stands
a few millimetres over the table (a plate's floor, a pan's cooking surface) stays an object; the points above
it are split into objects by Euclidean clustering (DBSCAN-like: isolated points dropped, then connected
components at cluster_gap_m); the object is the cluster the twin fits best (a quick registration of the twin
onto each candidate, with a size prior on its scale and, weakly, the footprint and height against the twin's
resting poses), with the clusters near it that fit the twin with it (a part split off), or the one `pick`
names. A cloud without a support plane (an isolated object) passes through unchanged.
"""
from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Any, ClassVar, Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core import codec
from twinframe.core.artifacts import Artifact, JsonArtifact, PointCloud, TwinFeature, register_type
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.core.geometry import basis_across, frame_from_axes
from twinframe.core.lazy import lazy_import

o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it
trimesh = lazy_import("trimesh")


class IsolateConfig(BaseModel):
    """Settings of the isolate stage; distances in metres of the real cloud."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    voxel_size_m: float = Field(0.004, gt=0.0)        # working resolution of plane fit and clustering
    plane_distance_m: float = Field(0.004, gt=0.0)    # RANSAC inlier band, and the widest the support band may be
    band_sigmas: float = Field(3.5, gt=0.0)          # support band: this many times the plane fit's own noise ...
    min_band_m: float = Field(0.0015, gt=0.0)         # ... but never thinner than this
    min_plane_share: float = Field(0.2, gt=0.0, le=1.0)  # a support plane holds at least this share of points
    support_margin_m: float = Field(0.01, ge=0.0)     # the plane must reach this far past the objects on every side
    cluster_gap_m: float = Field(0.012, gt=0.0)       # points closer than this belong to one object
    min_object_size_m: float = Field(0.02, gt=0.0)    # smaller clusters are specks, not objects
    min_object_share: float = Field(0.01, gt=0.0, lt=1.0)  # ... and so are clusters with fewer of the points above
    min_match: float = Field(0.25, ge=0.0, le=1.0)    # best match below this: the tool is not in view (error)
    ambiguity_ratio: float = Field(0.8, gt=0.0, le=1.0)  # runner-up at or above this share of the best: error
    clear_floor: float = Field(0.2, ge=0.0, le=1.0)   # a best below min_match but above this is in view when ...
    clear_fit: float = Field(0.5, ge=0.0, le=1.0)     # ... the twin itself fits it this well (before the priors) ...
    clear_ratio: float = Field(0.5, gt=0.0, le=1.0)   # ... and the runner-up scores below this share of it
    n_registered: int = Field(6, ge=0)               # candidates checked by a quick registration of the twin
    tie_views: int = Field(32, ge=0)                 # a tie under the quick fit is refitted searching this many views ...
    tie_rolls: int = Field(10, ge=1)                 # ... at this many rolls each (0 views: ties are refused at once)
    shape_weight: float = Field(0.1, ge=0.0)         # exponent of the footprint-and-height match in the score
    scale_free: float = Field(1.1, ge=1.0)           # registration scales within this factor of 1 cost nothing ...
    scale_sigma: float = Field(0.8, gt=0.0)          # ... beyond it the size prior falls off with this log-scale width
    length_sigma: float = Field(0.2, gt=0.0)         # log width of the fall-off outside the tool's real length range
    merge_gap_m: float = Field(0.03, ge=0.0)          # clusters this close to a candidate may be parts of it
    n_merge_leaders: int = Field(2, ge=0)            # candidates (best first) that may take in such parts
    seed: int = 0


@dataclass(frozen=True)
class Pick:
    """How to choose the object: auto (best match to the twin), largest, nearest (to the sensor), the object
    nearest a point (3,) in the cloud's coordinates, or the one most inside a pixel box (u0, v0, u1, v1)."""

    kind: Literal["auto", "largest", "nearest", "point", "box"] = "auto"
    point: Optional[tuple[float, float, float]] = None
    box: Optional[tuple[int, int, int, int]] = None

    def describe(self) -> str:
        if self.kind == "point":
            return f"point {list(self.point)}"
        return f"box {list(self.box)}" if self.kind == "box" else self.kind


class CameraInfo(JsonArtifact):
    """What is known of the camera that made the capture: the kind of input and its pinhole intrinsics
    (fx, fy, cx, cy, width, height in pixels) when given."""

    type_name: ClassVar[str] = "camerainfo"
    source: Literal["point_cloud", "depth_image"]
    intrinsics: Optional[tuple[float, float, float, float, int, int]] = None


@dataclass(frozen=True)
class Isolation(Artifact):
    """What isolate saw and chose. support: the plane (normal toward the sensor, offset: n . x + d = 0) and
    table2cloud (4, 4), a frame on it under the chosen object (z up, out of the table); clusters: one
    summary each (id, points, centroid, footprint and height, scores); scene: the working cloud with
    labels (0 plane, k >= 1 cluster k, -1 neither)."""

    type_name: ClassVar[str] = "isolation"
    summary: dict
    scene: PointCloud

    def parts(self) -> dict[str, bytes]:
        return {"isolation.json": codec.json_bytes(self.summary), "scene.ply": self.scene.ply()}

    @classmethod
    def from_parts(cls, parts: dict[str, bytes]) -> "Isolation":
        return cls(codec.json_load(parts["isolation.json"]), PointCloud.from_ply(parts["scene.ply"]))


register_type(CameraInfo)
register_type(Isolation)


def isolate(cloud: PointCloud, twin: TwinFeature, camera: CameraInfo, pick: Pick, cfg: IsolateConfig,
            sensor2cloud: Optional[np.ndarray] = None,
            tool_length_m: Optional[tuple[float, float]] = None) -> tuple[PointCloud, Isolation]:
    """(object cloud, isolation): the points of the task's object in `cloud` (cloud coordinates; the sensor
    at sensor2cloud (4, 4), identity when None), and what was seen. tool_length_m: (shortest, longest) longest
    extent of real tools of the twin's kind (TaskSpec.tool_length_m), None when not known: the size prior is
    then relative to the twin's size. Without a support plane the cloud passes through unchanged. Raises
    PipelineError when no object matches the twin or two match equally, ConfigError when a pick names no
    object."""
    S = np.eye(4) if sensor2cloud is None else np.asarray(sensor2cloud, np.float64)
    eye = S[:3, 3]
    full = np.asarray(cloud.points, np.float64)
    full = full[np.isfinite(full).all(axis=1)]
    work = _downsample(full, cfg.voxel_size_m)
    labels = -np.ones(len(work), np.int64)
    plane = _dominant_plane(work, eye, cfg) if len(work) >= 50 else None
    clusters: list[dict] = []
    if plane is not None:
        n, d, on_plane, above, band = plane
        labels[on_plane] = 0
        labels[above] = _clusters(work, above, cfg)
        clusters = _describe(work, labels, n, d, eye, cfg)
        if not any(_surrounds(work, on_plane, labels == c["id"], n, cfg.support_margin_m) for c in clusters):
            plane, clusters = None, []          # a face of the object itself (a plate's floor, a blade), not a table
    if plane is None:
        labels[:] = -1
        summary = {"support": None, "clusters": [], "chosen": None, "pick": pick.describe(), "passthrough": True,
                   "reason": "no support plane under the points: an isolated object, passed through unchanged"}
        return cloud, Isolation(summary, PointCloud(work, labels=labels.astype(np.int32)))
    try:
        chosen, method = _choose(clusters, work, labels, twin, camera, pick, S, cfg, (n, d, eye), tool_length_m)
    except _WholeObject as whole:
        labels[:] = -1
        summary = {"support": None, "clusters": [_jsonable(c) for c in clusters], "chosen": None,
                   "pick": pick.describe(), "passthrough": True, "reason": str(whole)}
        return cloud, Isolation(summary, PointCloud(work, labels=labels.astype(np.int32)))
    table2cloud = _table_frame(n, d, clusters[chosen])
    keep = _full_points_of(full, work, labels, clusters[chosen]["id"], n, d, band, cfg)
    summary = {"support": {"normal": [float(v) for v in n], "offset_m": float(d), "points": int(on_plane.sum()),
                           "band_m": round(band, 6),
                           "table2cloud": np.round(table2cloud, 10).tolist()},
               "clusters": [_jsonable(c) for c in clusters], "chosen": int(clusters[chosen]["id"]),
               "pick": pick.describe(), "method": method, "passthrough": False,
               "reason": f"object {clusters[chosen]['id']} of {len(clusters)} chosen by {method}"}
    obj = PointCloud(full[keep], None, None if cloud.colors is None else _colors_of(cloud, keep))
    return obj, Isolation(summary, PointCloud(work, labels=labels.astype(np.int32)))


# ---------------------------------------------------------------- plane and clusters

def _downsample(points: np.ndarray, voxel_m: float) -> np.ndarray:
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    return np.asarray(pcd.voxel_down_sample(voxel_m).points, np.float64).copy()


def _dominant_plane(work: np.ndarray, eye: np.ndarray, cfg: IsolateConfig):
    """(normal toward the sensor, offset, on-plane mask, above-plane mask) of the dominant plane (RANSAC, then
    refitted to its inliers) when it holds min_plane_share of the points and some stand above it, else None.

    The support band is the plane's own noise (band_sigmas robust sigmas of the inliers' residuals, between
    min_band_m and plane_distance_m), not the RANSAC band: a fixed 4 mm band swallows a plate's floor, a
    frying pan's cooking surface or a blade lying flat, while a sensor's noise on the table is often 1 mm."""
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(work))
    o3d.utility.random.seed(cfg.seed)
    (a, b, c, d), inliers = pcd.segment_plane(cfg.plane_distance_m, 3, 500)
    if len(inliers) < cfg.min_plane_share * len(work):
        return None
    n = np.array([a, b, c], np.float64)
    scale = np.linalg.norm(n)
    n, d = n / scale, d / scale
    n, d = _refit(work[np.asarray(inliers, np.int64)], n, d)
    if n @ eye + d < 0:                          # the normal points to the sensor's side
        n, d = -n, -d
    dist = work @ n + d
    inl = np.abs(dist) <= cfg.plane_distance_m
    sigma = 1.4826 * float(np.median(np.abs(dist[inl])))
    band = float(np.clip(cfg.band_sigmas * sigma, cfg.min_band_m, cfg.plane_distance_m))
    on_plane = np.abs(dist) <= band
    above = dist > band
    if above.sum() < 20:
        return None
    return n, d, on_plane, above, band


def _refit(points: np.ndarray, n: np.ndarray, d: float) -> tuple[np.ndarray, float]:
    """The least-squares plane (unit normal on n's side, offset) through points: RANSAC's plane rests on three
    samples, so its tilt carries their noise, which a thin band would turn into a slope of false objects."""
    c = points.mean(0)
    _, _, vt = np.linalg.svd(points - c, full_matrices=False)
    m = vt[2] if vt[2] @ n >= 0 else -vt[2]
    return m, float(-m @ c)


def _surrounds(work: np.ndarray, on_plane: np.ndarray, obj: np.ndarray, n: np.ndarray, margin: float) -> bool:
    """True when plane points lie past the object's footprint (along its own principal axes) on all four sides:
    the plane is a support under it, not a face of it."""
    e1, e2 = basis_across(n)
    uv_obj = np.stack([work[obj] @ e1, work[obj] @ e2], 1)
    uv_plane = np.stack([work[on_plane] @ e1, work[on_plane] @ e2], 1)
    c = uv_obj.mean(0)
    _, vecs = np.linalg.eigh(np.cov((uv_obj - c).T))
    a_obj, a_pl = (uv_obj - c) @ vecs, (uv_plane - c) @ vecs
    lo, hi = np.percentile(a_obj, 2, axis=0), np.percentile(a_obj, 98, axis=0)
    need = 10
    for k in (0, 1):
        o = 1 - k
        band = (a_pl[:, o] >= lo[o]) & (a_pl[:, o] <= hi[o])
        if (band & (a_pl[:, k] < lo[k] - margin)).sum() < need or (band & (a_pl[:, k] > hi[k] + margin)).sum() < need:
            return False
    return True


def _clusters(work: np.ndarray, above: np.ndarray, cfg: IsolateConfig) -> np.ndarray:
    """(M,) cluster id per above-plane point: 1, 2, ... by size, -1 for isolated points (DBSCAN-like)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    pts = work[above]
    tree = cKDTree(pts)
    neighbours = np.asarray([len(x) for x in tree.query_ball_point(pts, cfg.cluster_gap_m / 2.0, workers=-1)])
    core = neighbours >= 4                       # flying pixels and specks have almost no neighbours
    idx = np.flatnonzero(core)
    out = -np.ones(len(pts), np.int64)
    if len(idx) == 0:
        return out
    pairs = cKDTree(pts[idx]).query_pairs(cfg.cluster_gap_m, output_type="ndarray")
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(len(idx), len(idx)))
    _, comp = connected_components(graph, directed=False)
    order = np.argsort(-np.bincount(comp), kind="stable")
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    out[idx] = rank[comp] + 1
    return out


def _describe(work: np.ndarray, labels: np.ndarray, n: np.ndarray, d: float, eye: np.ndarray,
              cfg: IsolateConfig) -> list[dict]:
    """One summary per object-sized cluster: id, points, centroid, footprint (long, short) and height (m)."""
    n_above = max(int((labels > 0).sum()), 1)
    out = []
    for k in range(1, int(labels.max()) + 1 if len(labels) and labels.max() > 0 else 1):
        sel = labels == k
        if sel.sum() < max(10, cfg.min_object_share * n_above):
            labels[sel] = -1
            continue
        c = _summary(work[sel], k, n, d, eye)
        if max(c["footprint_m"][0], c["height_m"]) < cfg.min_object_size_m:
            labels[sel] = -1
            continue
        out.append(c)
    return out


def _summary(pts: np.ndarray, k: int, n: np.ndarray, d: float, eye: np.ndarray) -> dict:
    """id, points, centroid, footprint (long, short, along the footprint's principal axes, 2nd to 98th
    percentile), height over the plane (98th percentile), long axis and distance to the sensor of one cluster."""
    e1, e2 = basis_across(n)
    uv = np.stack([pts @ e1, pts @ e2], 1)
    uv -= uv.mean(0)
    _, vecs = np.linalg.eigh(np.cov(uv.T))
    span = np.percentile(uv @ vecs, 98, axis=0) - np.percentile(uv @ vecs, 2, axis=0)
    height = float(np.percentile(pts @ n + d, 98))
    axis2 = vecs[:, int(np.argmax(span))]
    centroid = pts.mean(0)
    return {"id": k, "points": int(len(pts)), "centroid": centroid, "footprint_m": (float(span.max()), float(span.min())),
            "height_m": max(height, 0.0), "long_axis": axis2[0] * e1 + axis2[1] * e2,
            "distance_m": float(np.linalg.norm(centroid - eye))}


# ---------------------------------------------------------------- choosing the object

def _choose(clusters, work, labels, twin, camera, pick: Pick, S, cfg, plane, tool_length_m=None) -> tuple[int, str]:
    """Index into clusters of the object, and how it was chosen."""
    if pick.kind == "largest":
        return int(np.argmax([c["points"] for c in clusters])), "largest"
    if pick.kind == "nearest":
        return int(np.argmin([c["distance_m"] for c in clusters])), "nearest (to the sensor)"
    if pick.kind == "point":
        p = np.asarray(pick.point, np.float64)
        gaps = [float(np.min(np.linalg.norm(work[labels == c["id"]] - p, axis=1))) for c in clusters]
        best = int(np.argmin(gaps))
        if gaps[best] > 0.05:
            raise ConfigError(f"isolate: real_object.pick point {list(pick.point)} is {gaps[best] * 100:.1f} cm from "
                              f"the nearest object (expected within 5 cm); {_seen(clusters)}; give a point on the object")
        return best, f"point {list(pick.point)}"
    if pick.kind == "box":
        return _pick_box(clusters, work, labels, camera, pick, S)
    return _match(clusters, work, labels, twin, cfg, plane, tool_length_m)


def _pick_box(clusters, work, labels, camera: CameraInfo, pick: Pick, S) -> tuple[int, str]:
    if camera.intrinsics is None:
        raise ConfigError("isolate: real_object.pick box needs real_object.intrinsics to know the pixels; give them, "
                          "or pick by point [x, y, z]")
    fx, fy, cx, cy, _, _ = camera.intrinsics
    u0, v0, u1, v1 = pick.box
    inv = np.linalg.inv(S)
    shares = []
    for c in clusters:
        p = work[labels == c["id"]] @ inv[:3, :3].T + inv[:3, 3]
        z = np.maximum(p[:, 2], 1e-9)
        u, v = fx * p[:, 0] / z + cx, fy * p[:, 1] / z + cy
        shares.append(float(np.mean((u >= u0) & (u < u1) & (v >= v0) & (v < v1) & (p[:, 2] > 0))))
    best = int(np.argmax(shares))
    if shares[best] < 0.3:
        raise ConfigError(f"isolate: real_object.pick box {list(pick.box)} holds at most {shares[best]:.0%} of any "
                          f"object (expected 30% or more); {_seen(clusters)}; draw the box around the tool")
    return best, f"box {list(pick.box)}"


def _match(clusters, work, labels, twin: TwinFeature, cfg: IsolateConfig, plane,
           tool_length_m: Optional[tuple[float, float]] = None) -> tuple[int, str]:
    """The cluster that best matches the twin. Every candidate (at most n_registered, the likeliest shapes first)
    gets a quick registration of the twin; its score is the registration's fitness x coverage, times a size prior
    on the scale the registration found and, softly, the footprint-and-height match to the twin's resting poses.

    The registration decides because it sees the shape itself: a measuring cup's handle makes its footprint long
    where the twin's cup is round, yet the twin fits it; a knife's footprint is a spatula's, scaled down. The
    footprint match weighs little (shape_weight) for that reason, and the size prior is what tells the knife from
    the spatula. When the knowledge base says how long real tools of the kind are (tool_length_m), the prior is on
    the candidate's length in the world: the twin fitted onto a 20 cm knife is a spatula too short to exist, while
    a small mug the twin fits at 0.7 of its size is still a mug. Otherwise it is on the registration's scale: the
    twin has its category's usual size, and another make rarely differs from it by far."""
    poses = _resting_dims(np.asarray(twin.mesh.vertices, np.float64), np.asarray(twin.mesh.faces, np.int64),
                          cfg.seed)
    sizing = _Sizing(max(float(p.max()) for p in poses), tool_length_m)
    for c in clusters:
        c["shape_score"] = _shape_score(c, poses)
        c["score"] = c["shape_score"]
    order = sorted(range(len(clusters)), key=lambda i: (-clusters[i]["shape_score"], -clusters[i]["points"]))
    fitter = None
    if cfg.n_registered > 0:
        fitter = _QuickFit(twin, cfg)
        for i in order[:cfg.n_registered]:
            c = clusters[i]
            _score(c, fitter.fit(work[labels == c["id"]]), sizing, cfg)
        for i in order[cfg.n_registered:]:
            clusters[i]["score"] = 0.0                  # not registered: no evidence that it is the tool
        _merge_split(clusters, work, labels, fitter, poses, sizing, cfg, plane)
        if cfg.tie_views > 0:
            _refit_ties(clusters, work, labels, fitter, sizing, cfg)
    ranked = sorted(range(len(clusters)), key=lambda i: -clusters[i]["score"])
    best = ranked[0]
    top = clusters[best]["score"]
    if top < cfg.min_match and not _clearly_best(clusters, ranked, cfg):
        whole = (fitter if cfg.n_registered > 0 else _QuickFit(twin, cfg)).fit(work)[0]
        if whole >= cfg.min_match:            # the "plane" is a face of the object itself (a drill's flank)
            raise _WholeObject(f"no object on the plane matches the twin (best {top:.2f}) but the whole cloud does "
                               f"(fit {whole:.2f}): the plane is a face of the object, passed through unchanged")
        raise PipelineError(f"isolate: no object in the scene matches the twin (best score {top:.2f} < min_match "
                            f"{cfg.min_match:.2f}); {_seen(clusters)}; check that the tool named in the task is in "
                            f"view, or choose it with real_object.pick: largest | nearest | {{point: [x, y, z]}} | "
                            f"{{box: [u0, v0, u1, v1]}}")
    # A "plane" that is a face of the object itself (a drill's flat flank in a capture of the drill alone) leaves
    # part of the object as a candidate: the whole cloud, plane included, then fits the twin about as well as that
    # part or better (a part the twin fits scaled down, a box's lid, fits it well too). On a table the whole cloud
    # fits far worse: the table's points are not the twin's.
    whole = (fitter if fitter is not None else _QuickFit(twin, cfg)).fit(work)[0]
    part = float(clusters[best].get("fit_score", 0.0))
    if whole >= cfg.min_match and whole >= cfg.ambiguity_ratio * part:
        raise _WholeObject(f"the whole cloud fits the twin (fit {whole:.2f}) about as well as the best object on the "
                           f"plane or better (fit {part:.2f}): the plane is a face of the object, passed through unchanged")
    if len(ranked) > 1 and clusters[ranked[1]]["score"] >= cfg.ambiguity_ratio * top:
        a, b = clusters[best], clusters[ranked[1]]
        raise PipelineError(f"isolate: two objects match the twin about equally (object {a['id']} score "
                            f"{a['score']:.2f}, object {b['id']} score {b['score']:.2f}; a choice needs the runner-up "
                            f"below {cfg.ambiguity_ratio:.0%} of the best); {_seen(clusters)}; choose with "
                            f"real_object.pick: {{point: [x, y, z]}} (a point on the tool, cloud coordinates) or "
                            f"{{box: [u0, v0, u1, v1]}} (pixels), or largest | nearest")
    return best, "shape match to the twin" + (" (a tie broken by a broad refit)" if "refit" in clusters[best] else "")


def _clearly_best(clusters: list[dict], ranked: list[int], cfg: IsolateConfig) -> bool:
    """True when the best candidate, though its score is below min_match, is the tool in view: the twin itself fits
    it well (fit_score >= clear_fit: the score is low only through the size and footprint priors, as for a make
    much smaller or larger than the twin) and nothing else comes near it (runner-up below clear_ratio of it). A
    relative floor: an absent tool leaves neighbours that fit the twin poorly or about equally, never one clear
    winner that the twin fits."""
    best = clusters[ranked[0]]
    if best["score"] < cfg.clear_floor or best.get("fit_score", 0.0) < cfg.clear_fit:
        return False
    return len(ranked) == 1 or clusters[ranked[1]]["score"] < cfg.clear_ratio * best["score"]


@dataclass(frozen=True)
class _Sizing:
    """What the size prior knows: the twin's longest extent (m, measured as the clusters' are) and the range of
    real tools' longest extent (m) when the knowledge base gives one."""

    twin_length_m: float
    tool_length_m: Optional[tuple[float, float]] = None


def _score(c: dict, fitted: tuple[float, float], sizing: _Sizing, cfg: IsolateConfig) -> None:
    c["fit_score"], c["fit_scale"] = fitted
    if sizing.tool_length_m is None:
        c["size_prior"] = _size_prior(c["fit_scale"], cfg)
    else:
        # the twin scaled onto the candidate says how long it is whole; what is seen of it is at least that long
        c["length_m"] = max(c["fit_scale"] * sizing.twin_length_m, c["footprint_m"][0], c["height_m"])
        c["size_prior"] = _length_prior(c["length_m"], sizing.tool_length_m, cfg)
    c["score"] = float(c["fit_score"] * c["size_prior"] * c["shape_score"] ** cfg.shape_weight)


def _merge_split(clusters: list[dict], work, labels, fitter: "_QuickFit", poses, sizing: _Sizing, cfg: IsolateConfig,
                 plane) -> None:
    """Join to each leading candidate the clusters near it (within merge_gap_m) whose union with it matches the
    twin at least as well: a thin part seen edge-on or lost in the band (a mug's or measuring cup's handle, a
    drill's grip) splits one object in two, and the twin, which has that part, fits the union better. A
    neighbouring object does not: its points lie off the twin. clusters and labels are changed in place."""
    from scipy.spatial import cKDTree

    n, d, eye = plane
    top = max(c["score"] for c in clusters)
    leaders = [c for c in sorted(clusters, key=lambda c: -c["score"]) if c["score"] >= 0.5 * top][:cfg.n_merge_leaders]
    for lead in leaders:
        if lead not in clusters:
            continue                                 # already joined to a better leader
        for other in sorted(clusters, key=lambda c: -c["points"]):
            if other is lead or other["score"] > lead["score"]:
                continue                             # a better candidate is never swallowed
            a, b = work[labels == lead["id"]], work[labels == other["id"]]
            if cKDTree(a).query(b, distance_upper_bound=cfg.merge_gap_m)[0].min() > cfg.merge_gap_m:
                continue
            union = _summary(np.concatenate([a, b]), lead["id"], n, d, eye)
            union["shape_score"] = _shape_score(union, poses)
            _score(union, fitter.fit(np.concatenate([a, b])), sizing, cfg)
            if union["score"] < lead["score"]:
                continue
            labels[labels == other["id"]] = lead["id"]
            union["merged"] = sorted(lead.get("merged", []) + [other["id"]] + other.get("merged", []))
            clusters.remove(other)
            lead.clear()
            lead.update(union)


def _refit_ties(clusters: list[dict], work, labels, fitter: "_QuickFit", sizing: _Sizing, cfg: IsolateConfig) -> None:
    """When the runner-up comes within ambiguity_ratio of the best, refit the twin onto every such contender with
    a broad search (tie_views x tie_rolls starting poses, more of them refined) and score them again on that
    registration and the size prior alone. The quick fit tries 12 x 4 starting poses, enough to find the tool in
    most scenes but not always the pose that explains it best: a measuring cup lying on its side, handle and all,
    beside an upright drill that a handle-less cup twin fits about as well when seen coarsely. The footprint
    term, a cue to the twin's own proportions, is the one another make breaks first (the cup's handle makes its
    footprint long where the twin's is round) and has had its say in the quick scores that tied; the broad fit,
    which sees the shape itself, decides. A tie that it also leaves is refused as before; candidates outside the
    tie keep their scores (a choice still needs them below ambiguity_ratio of the best). clusters are changed in
    place."""
    top = max(c["score"] for c in clusters)
    tied = [c for c in clusters if "fit_score" in c and c["score"] >= cfg.ambiguity_ratio * top]
    if top <= 0.0 or len(tied) < 2:
        return
    broad = fitter.broadened((cfg.tie_views, cfg.tie_rolls, 6, 3))
    for c in tied:
        _score(c, broad.fit(work[labels == c["id"]]), sizing, cfg)
        c["quick_score"], c["score"] = c["score"], float(c["fit_score"] * c["size_prior"])
        c["refit"] = "broad"


def _size_prior(scale: float, cfg: IsolateConfig) -> float:
    """1 for a registration scale within a factor scale_free of the twin's size, falling off as a Gaussian of
    width scale_sigma in log scale beyond it."""
    excess = max(0.0, abs(float(np.log(max(scale, 1e-6)))) - float(np.log(cfg.scale_free)))
    return float(np.exp(-(excess / cfg.scale_sigma) ** 2))


def _length_prior(length_m: float, tool_length_m: tuple[float, float], cfg: IsolateConfig) -> float:
    """1 for a candidate whose length lies in the range real tools of the kind have, falling off as a Gaussian of
    width length_sigma in log length outside it. The range spans every make, so what lies outside is most likely
    another kind of thing: the fall-off is steeper than the twin-relative prior's."""
    lo, hi = tool_length_m
    length = max(length_m, 1e-6)
    excess = max(0.0, float(np.log(lo / length)), float(np.log(length / hi)))
    return float(np.exp(-(excess / cfg.length_sigma) ** 2))


class _WholeObject(Exception):
    """Raised inside the choice when the whole cloud, not one object on the plane, is the twin's match."""


class _QuickFit:
    """A quick, coarse registration of the twin onto one cluster; the twin is sampled once for all clusters.
    search: (viewing directions, rolls each, hypotheses refined coarsely, finalists refined finely)."""

    def __init__(self, twin: TwinFeature, cfg: IsolateConfig, search: tuple[int, int, int, int] = (12, 4, 2, 1)):
        from twinframe.tasks.register.stage import RegisterConfig
        from twinframe.tasks.register.twin import sample_twin

        self.vox = max(cfg.voxel_size_m, 0.005)
        views, rolls, candidates, finalists = search
        self.cfg = RegisterConfig(voxel_size_m=self.vox, n_views=views, n_rolls=rolls, n_candidates=candidates,
                                  n_finalists=finalists, local_refine=False, min_points=50, seed=cfg.seed)
        self.tw = sample_twin(twin, self.vox, cfg.seed, max_points=3000)

    def broadened(self, search: tuple[int, int, int, int]) -> "_QuickFit":
        """The same fit on the same twin sample with another search breadth (see __init__)."""
        views, rolls, candidates, finalists = search
        out = copy.copy(self)
        out.cfg = self.cfg.model_copy(update={"n_views": views, "n_rolls": rolls, "n_candidates": candidates,
                                              "n_finalists": finalists})
        return out

    def fit(self, points: np.ndarray) -> tuple[float, float]:
        """(fitness x coverage in [0, 1], the scale of the twin's fitted similarity); (0, 1) when it fails."""
        from twinframe.tasks.register.align import Side, agreement
        from twinframe.tasks.register.default import align_default
        from twinframe.tasks.register.prep import prepare_cloud

        try:
            prepared = prepare_cloud(points, self.vox, self.cfg.min_points)
        except PipelineError:
            return 0.0, 1.0
        if len(prepared.points) < 30:
            return 0.0, 1.0
        pose, _ = align_default(self.tw, prepared, np.eye(4), 0.0, self.cfg, [])
        twin, cloud = Side(self.tw.points, self.tw.normals, self.tw.tree), Side(prepared.points, prepared.normals,
                                                                              prepared.tree)
        # fitness x coverage at a coarse and at a sharper inlier distance, averaged: the coarse one forgives another
        # make's proportions, the sharper one tells a mug from a bowl of its size
        fc = [float(f[0] * c[0]) for f, c, _ in (agreement(pose, twin, self.tw.scene, cloud, k * self.vox)
                                                 for k in (1.5, 1.0))]
        return float(np.clip(np.mean(fc), 0.0, 1.0)), float(pose.s[0])


def _resting_dims(vertices: np.ndarray, faces: np.ndarray, seed: int = 0) -> list[np.ndarray]:
    """(footprint long, footprint short, height) in metres of the twin resting in each of its likelier stable
    poses, measured as the clusters are: spans along the footprint's principal axes, 2nd to 98th percentile."""
    from twinframe.core.geometry import look_rotation
    from twinframe.tasks.shapes.stable import stable_faces

    tm = trimesh.Trimesh(vertices, faces, process=False)
    pts = np.asarray(trimesh.sample.sample_surface(tm, 4000, seed=seed)[0], np.float64)
    normals, probs = stable_faces(vertices, faces)
    out = []
    for k in np.argsort(-probs)[:24]:
        if (probs[k] < 0.01 and out) or len(out) == 8:
            break
        R = look_rotation(normals[k], (1.0, 0.0, 0.0) if abs(normals[k][0]) < 0.9 else (0.0, 1.0, 0.0))
        q = pts @ R.T                             # z along the resting face's outward normal (down)
        uv = q[:, :2] - q[:, :2].mean(0)
        _, vecs = np.linalg.eigh(np.cov(uv.T))
        span = np.percentile(uv @ vecs, 98, axis=0) - np.percentile(uv @ vecs, 2, axis=0)
        height = float(q[:, 2].max() - np.percentile(q[:, 2], 2))
        dims = np.array([span.max(), span.min(), height])
        if not any(np.all(np.abs(np.log(dims / o)) < 0.1) for o in out):
            out.append(dims)
    return out


def _shape_score(cluster: dict, poses: list[np.ndarray]) -> float:
    """1 for a cluster of the twin's proportions in one of its resting poses at a plausible scale, toward 0
    otherwise. The visible height of a low object is noisy, so it weighs half."""
    seen = np.array([*cluster["footprint_m"], max(cluster["height_m"], 0.005)])
    best = 0.0
    for dims in poses:
        r = np.log(seen / np.maximum(dims, 0.005))
        w = np.array([1.0, 1.0, 0.5])
        s = float(np.sum(w * r) / w.sum())                      # log of the fitted scale
        shape = float(np.sqrt(np.sum(w * (r - s) ** 2) / w.sum()))
        scale_pen = max(0.0, abs(s) - np.log(1.6))
        best = max(best, float(np.exp(-(shape / 0.3) ** 2 - (scale_pen / 0.3) ** 2)))
    return best


def _seen(clusters: list[dict]) -> str:
    parts = []
    for c in clusters[:6]:
        fp = c["footprint_m"]
        score = f", score {c['score']:.2f}" if "score" in c else ""
        if "length_m" in c:               # the length the twin fitted onto it says it has, whole
            score += f" as a {c['length_m'] * 100:.0f} cm tool"
        parts.append(f"object {c['id']}: {fp[0] * 100:.0f} x {fp[1] * 100:.0f} cm, {c['height_m'] * 100:.0f} cm high, "
                     f"{c['distance_m']:.2f} m away{score}")
    more = f" and {len(clusters) - 6} more" if len(clusters) > 6 else ""
    return f"saw {len(clusters)} object{'s' if len(clusters) != 1 else ''} on the support plane ({'; '.join(parts)}{more})"


# ---------------------------------------------------------------- outputs

def _table_frame(n: np.ndarray, d: float, cluster: dict) -> np.ndarray:
    """(4, 4) table2cloud: origin under the object's centroid on the plane, z up (toward the sensor's side),
    x along the object's footprint."""
    c = np.asarray(cluster["centroid"], np.float64)
    origin = c - (c @ n + d) * n
    return frame_from_axes(origin, n, cluster["long_axis"], z_is_unit=True)


def _full_points_of(full, work, labels, cid, n, d, band, cfg) -> np.ndarray:
    """(N,) bool over the full-resolution cloud: above the support band and within a voxel of the cluster. The
    full-resolution points are noisier than the voxel means the band was measured on, so their own band is
    measured again on them (the same rule), or the table round the object's foot would come along."""
    from scipy.spatial import cKDTree

    sel = labels == cid
    h = full @ n + d
    near_plane = np.abs(h) <= cfg.plane_distance_m
    if near_plane.sum() >= 50:
        sigma = 1.4826 * float(np.median(np.abs(h[near_plane])))
        band = max(band, float(np.clip(cfg.band_sigmas * sigma, cfg.min_band_m, cfg.plane_distance_m)))
    near = np.flatnonzero(h > band)
    dist, _ = cKDTree(work[sel]).query(full[near], distance_upper_bound=1.5 * cfg.voxel_size_m, workers=-1)
    keep = np.zeros(len(full), bool)
    keep[near[np.isfinite(dist)]] = True
    return keep


def _colors_of(cloud: PointCloud, keep: np.ndarray) -> Optional[np.ndarray]:
    pts = np.asarray(cloud.points, np.float64)
    finite = np.isfinite(pts).all(axis=1)
    return np.asarray(cloud.colors)[finite][keep]


def _jsonable(c: dict[str, Any]) -> dict:
    out = {}
    for k, v in c.items():
        if k == "long_axis":
            continue
        if isinstance(v, np.ndarray):
            out[k] = [round(float(x), 6) for x in v]
        elif isinstance(v, tuple):
            out[k] = [round(float(x), 6) for x in v]
        elif isinstance(v, float):
            out[k] = round(v, 6)
        else:
            out[k] = v
    return out
