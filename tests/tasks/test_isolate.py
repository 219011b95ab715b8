"""isolate: the support plane out, the scene split into objects, the task's object kept (or a refusal that says why)."""
from __future__ import annotations

from functools import lru_cache

import numpy as np
import pytest

from twinframe.core.artifacts import PointCloud
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.tasks.isolate import CameraInfo, IsolateConfig, Pick, isolate
from twinframe.tasks.shapes import catalog as shapes
from twinframe.tasks.shapes.stable import stable_faces
from twinframe.tasks.simulate.capture import (
    CaptureConfig,
    feature_samples,
    look_at_object2camera,
    simulate_capture,
    twin_feature_from_shape,
)
from twinframe.tasks.simulate.scene import SceneConfig, simulate_scene

CFG = IsolateConfig()
NO_CAMERA = CameraInfo(source="point_cloud")


@lru_cache(maxsize=4)
def twin(category: str, feature: str):
    return twin_feature_from_shape(shapes.make_object(category), feature)


@lru_cache(maxsize=8)
def scene(tool: str, feature: str, others: tuple[str, ...], seed: int):
    """A tabletop scene of a variant of `tool` with variants of `others` beside it (320x320 to stay quick)."""
    rng = np.random.default_rng(seed)
    obj = shapes.make_object(tool, shapes.sample_params(tool, rng, (0.9, 1.1), 0.15))
    gt = obj.features[feature]
    distractors = [(k, shapes.make_object(k, shapes.sample_params(k, rng, (0.9, 1.1), 0.15))) for k in others]
    return simulate_scene(obj, feature_samples(gt.feature2object, gt.extent_m, gt.feature_type), distractors,
                          SceneConfig(resolution_px=(320, 320), seed=seed))


def _object_share(obj: PointCloud, sc) -> tuple[float, float]:
    """(share of the kept points on the tool, share of the tool's pixels kept)."""
    K = sc.K
    p = obj.points
    u = np.rint(K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2]).astype(int)
    v = np.rint(K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]).astype(int)
    on_tool = sc.part[v, u] == 1
    return float(on_tool.mean()), float(on_tool.sum() / (sc.part == 1).sum())


@pytest.mark.slow
@pytest.mark.parametrize("tool,feature,others,seed", [
    ("hammer", "striking_face", ("mug", "salt_shaker"), 0),
    ("mug", "opening", ("screwdriver", "power_drill"), 1),
    ("screwdriver", "tip", ("bowl", "salt_shaker"), 2),
])
def test_scene_gives_the_tool_and_the_table(tool, feature, others, seed):
    sc = scene(tool, feature, others, seed)
    pts, _ = sc.cloud()
    obj, iso = isolate(PointCloud(pts), twin(tool, feature), NO_CAMERA, Pick(), CFG)
    precision, recall = _object_share(obj, sc)
    assert precision > 0.97 and recall > 0.85, (precision, recall, iso.summary["clusters"])
    assert iso.summary["method"] == "shape match to the twin" and not iso.summary["passthrough"]
    up = np.asarray(iso.summary["support"]["normal"])
    assert np.degrees(np.arccos(np.clip(up @ sc.table2camera[:3, 2], -1, 1))) < 1.0     # the table's own up
    table2cloud = np.asarray(iso.summary["support"]["table2cloud"])
    assert abs(table2cloud[:3, 3] @ sc.table2camera[:3, 2] - sc.table2camera[:3, 3] @ sc.table2camera[:3, 2]) < 0.002
    assert set(np.unique(iso.scene.labels)) >= {0, iso.summary["chosen"]}


def test_every_pick_names_its_object():
    sc = scene("hammer", "striking_face", ("mug", "salt_shaker"), 0)
    pts, part = sc.cloud()
    cloud = PointCloud(pts)
    tool_centre = pts[part == 1].mean(0)
    obj, _ = isolate(cloud, twin("hammer", "striking_face"), NO_CAMERA, Pick("point", point=tuple(tool_centre)), CFG)
    assert _object_share(obj, sc)[0] > 0.97
    K = sc.K
    on = pts[part == 1]
    u, v = K[0, 0] * on[:, 0] / on[:, 2] + K[0, 2], K[1, 1] * on[:, 1] / on[:, 2] + K[1, 2]
    box = (int(u.min()) - 2, int(v.min()) - 2, int(u.max()) + 2, int(v.max()) + 2)
    camera = CameraInfo(source="depth_image", intrinsics=(K[0, 0], K[1, 1], K[0, 2], K[1, 2], 320, 320))
    obj, iso = isolate(cloud, twin("hammer", "striking_face"), camera, Pick("box", box=box), CFG)
    assert _object_share(obj, sc)[0] > 0.97 and iso.summary["pick"] == f"box {list(box)}"
    _, iso = isolate(cloud, twin("hammer", "striking_face"), NO_CAMERA, Pick("largest"), CFG)
    sizes = {c["id"]: c["points"] for c in iso.summary["clusters"]}
    assert iso.summary["chosen"] == max(sizes, key=sizes.get)
    _, iso = isolate(cloud, twin("hammer", "striking_face"), NO_CAMERA, Pick("nearest"), CFG)
    dist = {c["id"]: c["distance_m"] for c in iso.summary["clusters"]}
    assert iso.summary["chosen"] == min(dist, key=dist.get)


def test_a_point_off_every_object_is_refused_with_what_was_seen():
    sc = scene("hammer", "striking_face", ("mug", "salt_shaker"), 0)
    pts, _ = sc.cloud()
    with pytest.raises(ConfigError, match=r"pick point .* cm from the nearest object .* saw \d objects"):
        isolate(PointCloud(pts), twin("hammer", "striking_face"), NO_CAMERA, Pick("point", point=(5.0, 5.0, 5.0)), CFG)


def test_tool_not_in_view_is_refused_with_sizes_scores_and_pick():
    sc = scene("mug", "opening", ("bowl", "salt_shaker"), 3)          # the mug is removed below: a scene without it
    pts, part = sc.cloud()
    with pytest.raises(PipelineError, match=r"no object in the scene matches the twin .* saw \d objects .* cm .*score"
                                            r".*real_object.pick: largest"):
        isolate(PointCloud(pts[part != 1]), twin("hammer", "striking_face"), NO_CAMERA, Pick(), CFG)


def test_two_equal_candidates_are_refused():
    hammer = shapes.make_object("hammer")
    gt = hammer.features["striking_face"]
    sc = simulate_scene(hammer, feature_samples(gt.feature2object, gt.extent_m, "plane"), [("hammer", hammer)],
                        SceneConfig(resolution_px=(320, 320), seed=4))          # the same hammer twice
    pts, _ = sc.cloud()
    with pytest.raises(PipelineError, match=r"two objects match the twin about equally .* real_object.pick"):
        isolate(PointCloud(pts), twin("hammer", "striking_face"), NO_CAMERA, Pick(), CFG)


@pytest.mark.parametrize("category,feature", [("hammer", "striking_face"), ("knife", "cutting_edge")])
def test_an_isolated_object_passes_through_unchanged(category, feature):
    obj = shapes.make_object(category)
    gt = obj.features[feature]
    rng = np.random.default_rng(5)
    cfg = CaptureConfig(resolution_px=(320, 240))
    o2c = look_at_object2camera(obj, gt.feature2object, rng, cfg)
    cloud = simulate_capture(obj, o2c, cfg)
    out, iso = isolate(cloud, twin(category, feature), NO_CAMERA, Pick(), CFG)
    assert out is cloud and iso.summary["passthrough"] and iso.summary["support"] is None


def test_a_plate_alone_is_not_its_own_table():
    plate = shapes.make_object("plate")
    T = np.eye(4)
    T[:3, 3] = (0.0, 0.0, 0.45)
    T[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]                    # seen from above, face on
    cloud = simulate_capture(plate, T, CaptureConfig(resolution_px=(320, 240)))
    out, iso = isolate(cloud, twin("hammer", "striking_face"), NO_CAMERA, Pick(), CFG)
    assert out is cloud and iso.summary["passthrough"]


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_stable_faces_of_a_box_are_its_six_faces(seed):
    import trimesh

    rng = np.random.default_rng(seed)
    ext = rng.uniform(0.02, 0.2, 3)
    box = trimesh.creation.box(extents=ext)
    normals, probs = stable_faces(np.asarray(box.vertices), np.asarray(box.faces))
    assert len(normals) == 6 and abs(probs.sum() - 1) < 1e-9
    big = np.argsort(ext)[:1]                                       # the face across the shortest side is likeliest
    best = normals[np.argmax(probs)]
    assert abs(best[big[0]]) > 0.99


def _box_with_part(part_extents, part_centre):
    """(twin, capture) of a 20 x 15 x 5 cm box with a smaller box standing on its top face, the top toward the
    camera: the twin is the object itself, so only the whole cloud is it."""
    import trimesh

    from twinframe.core.artifacts import Mesh, TwinFeature

    body = trimesh.creation.box(extents=(0.20, 0.15, 0.05))
    part = trimesh.creation.box(extents=part_extents)
    part.apply_translation(part_centre)
    mesh = trimesh.util.concatenate([body, part])
    twin_mesh = TwinFeature(Mesh(np.asarray(mesh.vertices), np.asarray(mesh.faces), np.zeros(len(mesh.vertices), np.int64)),
                            np.asarray(mesh.vertices)[:8], "plane")
    T = np.eye(4)
    T[:3, :3] = [[1, 0, 0], [0, -1, 0], [0, 0, -1]]                    # the top face toward the camera
    T[:3, 3] = (0.0, 0.0, 0.45)
    return twin_mesh, simulate_capture(mesh, T, CaptureConfig(resolution_px=(320, 240), outlier_fraction=0.0))


def test_a_face_of_the_object_with_a_bump_on_it_is_not_a_table():
    """A broad flat face with a small part standing on it (a drill's flank, a lid on a box): the plane surrounds
    the part, but the whole cloud, not the part, matches the twin, so the cloud passes through."""
    twin_mesh, cloud = _box_with_part((0.03, 0.03, 0.012), (0.02, 0.01, 0.031))
    out, iso = isolate(cloud, twin_mesh, NO_CAMERA, Pick(), CFG)
    assert out is cloud and iso.summary["passthrough"] and "face of the object" in iso.summary["reason"]


def test_a_part_on_a_face_of_the_object_is_not_chosen_though_the_twin_fits_it_scaled_down():
    """A real length range wide enough for the part standing on the object's flat face (a drill alone, cut at its
    flank): the twin fits the part scaled down, but the whole cloud about as well, so the cloud passes through."""
    twin_mesh, cloud = _box_with_part((0.05, 0.04, 0.02), (0.02, 0.01, 0.035))
    out, iso = isolate(cloud, twin_mesh, NO_CAMERA, Pick(), CFG, None, (0.01, 1.0))
    assert out is cloud and iso.summary["passthrough"] and "face of the object" in iso.summary["reason"]


def test_the_support_band_follows_the_sensor_noise_and_keeps_a_plate_floor():
    """A plate's floor stands a few millimetres over the table: a band set by the plane fit's own noise keeps it,
    where a fixed RANSAC band would take it for table."""
    sc = scene("plate", "serving_surface", ("mug", "screwdriver"), 6)
    pts, _ = sc.cloud()
    obj, iso = isolate(PointCloud(pts), twin("plate", "serving_surface"), NO_CAMERA, Pick(), CFG)
    precision, recall = _object_share(obj, sc)
    assert iso.summary["support"]["band_m"] < CFG.plane_distance_m
    assert precision > 0.95 and recall > 0.9, (precision, recall, iso.summary["clusters"])


def test_an_object_of_the_twins_size_beats_a_smaller_one_of_its_shape():
    """The same hammer at 0.55 of its size beside it fits the twin as well once scaled, so the size prior on the
    registration's scale decides (a knife beside a spatula)."""
    import trimesh

    hammer = shapes.make_object("hammer")
    small = trimesh.Trimesh(np.asarray(hammer.vertices) * 0.55, np.asarray(hammer.faces), process=False)
    gt = hammer.features["striking_face"]
    sc = simulate_scene(hammer, feature_samples(gt.feature2object, gt.extent_m, "plane"), [("hammer", small)],
                        SceneConfig(resolution_px=(320, 320), seed=4))
    pts, _ = sc.cloud()
    obj, iso = isolate(PointCloud(pts), twin("hammer", "striking_face"), NO_CAMERA, Pick(), CFG)
    assert _object_share(obj, sc)[0] > 0.97, iso.summary["clusters"]
    chosen = next(c for c in iso.summary["clusters"] if c["id"] == iso.summary["chosen"])
    other = max((c for c in iso.summary["clusters"] if c["id"] != chosen["id"]), key=lambda c: c["score"])
    assert chosen["size_prior"] > 0.9 > other["size_prior"]


def test_an_object_split_in_two_is_joined_again():
    """A gap across the hammer's handle (a part lost to the sensor) makes two clusters; the twin fits their union
    better than either, so both are kept as one object."""
    sc = scene("hammer", "striking_face", ("mug", "salt_shaker"), 0)
    pts, part = sc.cloud()
    on = pts[part == 1]
    axis = np.linalg.svd(on - on.mean(0), full_matrices=False)[2][0]
    t = (pts - on.mean(0)) @ axis
    gap = (part == 1) & (np.abs(t - np.percentile(t[part == 1], 30)) < 0.009)    # an 18 mm slab across the handle
    obj, iso = isolate(PointCloud(pts[~gap]), twin("hammer", "striking_face"), NO_CAMERA, Pick(), CFG)
    chosen = next(c for c in iso.summary["clusters"] if c["id"] == iso.summary["chosen"])
    assert chosen.get("merged"), iso.summary["clusters"]
    K = sc.K
    p = obj.points
    u = np.rint(K[0, 0] * p[:, 0] / p[:, 2] + K[0, 2]).astype(int)
    v = np.rint(K[1, 1] * p[:, 1] / p[:, 2] + K[1, 2]).astype(int)
    assert np.mean(sc.part[v, u] == 1) > 0.97 and np.sum(sc.part[v, u] == 1) > 0.85 * (part[~gap] == 1).sum()


def test_a_low_score_is_in_view_only_when_the_twin_fits_it_and_nothing_comes_near():
    """The relative floor: a make much smaller than the twin scores under min_match through the size prior alone;
    it is the tool when the twin itself fits it well and the runner-up is far behind, never otherwise."""
    from twinframe.tasks.isolate import _clearly_best

    def cands(*scored):
        return [{"score": s, "fit_score": f} for s, f in scored]

    assert _clearly_best(cands((0.24, 0.74), (0.04, 0.15)), [0, 1], CFG)
    assert not _clearly_best(cands((0.24, 0.74), (0.15, 0.60)), [0, 1], CFG)      # a neighbour comes near it
    assert not _clearly_best(cands((0.24, 0.40), (0.02, 0.10)), [0, 1], CFG)      # the twin fits it poorly
    assert not _clearly_best(cands((0.15, 0.85), (0.01, 0.10)), [0, 1], CFG)      # below the relative floor too


def test_the_size_prior_is_on_the_tools_real_length_when_the_knowledge_base_gives_it():
    """With the length range of real tools of the kind, a candidate the twin fits scaled to a length outside it
    (a spatula twin on a 20 cm knife) is penalised, while one inside it is not, however far from the twin's own
    size (a small mug the twin fits at 0.67 of its size)."""
    from twinframe.tasks.isolate import _length_prior, _score, _Sizing

    assert _length_prior(0.30, (0.24, 0.50), CFG) == 1.0
    assert _length_prior(0.20, (0.24, 0.50), CFG) < 0.5 and _length_prior(0.70, (0.24, 0.50), CFG) < 0.5
    assert _length_prior(0.22, (0.24, 0.50), CFG) > _length_prior(0.20, (0.24, 0.50), CFG)
    mug = {"footprint_m": (0.10, 0.07), "height_m": 0.066, "shape_score": 1.0}
    _score(mug, (0.74, 0.67), _Sizing(0.14), CFG)                    # relative to the twin: penalised
    relative = mug["size_prior"]
    _score(mug, (0.74, 0.67), _Sizing(0.14, (0.07, 0.18)), CFG)      # a 10 cm mug is a mug
    assert relative < 0.9 and mug["size_prior"] == 1.0 and mug["length_m"] == pytest.approx(0.10)   # as seen
    knife = {"footprint_m": (0.20, 0.013), "height_m": 0.039, "shape_score": 1.0}
    _score(knife, (0.67, 0.66), _Sizing(0.30, (0.24, 0.50)), CFG)    # seen 20 cm long: too short for a spatula
    assert knife["length_m"] == pytest.approx(0.20) and knife["score"] < 0.67 * 0.5


@pytest.mark.slow
def test_a_make_far_from_the_twins_size_is_kept_when_its_length_is_a_real_tools():
    """A hammer at 0.6 of the twin's size beside one at 1.6, the range of real hammers' lengths (here set round the
    small one) given: the small one is kept without a size penalty (relative to the twin it would get about 0.75),
    and the large one, longer than any real hammer, is penalised."""
    import trimesh

    hammer = shapes.make_object("hammer")
    v = np.asarray(hammer.vertices)
    small = trimesh.Trimesh(v * 0.6, np.asarray(hammer.faces), process=False)
    big = trimesh.Trimesh(v * 1.6, np.asarray(hammer.faces), process=False)
    gt = hammer.features["striking_face"]
    sc = simulate_scene(small, feature_samples(_scaled(gt.feature2object, 0.6), 0.6 * gt.extent_m, "plane"),
                        [("hammer", big)], SceneConfig(resolution_px=(320, 320), seed=5))
    pts, _ = sc.cloud()
    length = float(np.ptp(v, axis=0).max())
    obj, iso = isolate(PointCloud(pts), twin("hammer", "striking_face"), NO_CAMERA, Pick(), CFG,
                       tool_length_m=(0.4 * length, 1.2 * length))
    assert _object_share(obj, sc)[0] > 0.97, iso.summary["clusters"]
    chosen = next(c for c in iso.summary["clusters"] if c["id"] == iso.summary["chosen"])
    other = next(c for c in iso.summary["clusters"] if c["id"] != chosen["id"])
    assert chosen["size_prior"] > 0.9 and other["size_prior"] < 0.5, iso.summary["clusters"]


def _scaled(feature2object: np.ndarray, s: float) -> np.ndarray:
    T = np.array(feature2object, np.float64)
    T[:3, 3] *= s
    return T


class _FakeFit:
    """A stand-in for the twin's quick registration: (fit, scale) per cluster, told apart by the first coordinate
    of the cluster's points; broadened() gives the broad search's answers."""

    def __init__(self, fits: dict[int, float], broad: dict[int, float] | None = None):
        self.fits, self.broad, self.calls, self.child = fits, broad, [], None

    def broadened(self, search):
        assert search[0] > 12 and search[1] > 4                       # a broader search than the quick one
        self.child = _FakeFit(self.broad, None)
        return self.child

    def fit(self, points):
        k = int(round(points[0, 0]))
        self.calls.append(k)
        return self.fits[k], 1.0


def _candidates():
    """Clusters as _match leaves them: a measuring cup on its side (the twin fits it best, but its handle spoils the
    footprint match) tied with an upright drill, and a screwdriver far behind."""
    from twinframe.tasks.isolate import _score, _Sizing

    out = []
    for k, fit, shape in ((1, 0.46, 0.79), (2, 0.53, 0.07), (3, 0.10, 0.0)):
        c = {"id": k, "footprint_m": (0.12, 0.08), "height_m": 0.1, "shape_score": shape}
        _score(c, (fit, 1.0), _Sizing(0.1, (0.05, 0.22)), CFG)
        out.append(c)
    work = np.repeat(np.array([[1.0, 0, 0], [2.0, 0, 0], [3.0, 0, 0]]), 5, axis=0)
    return out, work, np.repeat([1, 2, 3], 5)


def test_a_tie_under_the_quick_fit_is_decided_by_a_broad_refit():
    """Two candidates within ambiguity_ratio under the quick fit are registered again with a broad search and
    scored on that fit and the size prior: the one the twin explains clearly better wins; one outside the tie is not
    refitted; a tie that the broad fit leaves stays a tie (and is refused)."""
    from twinframe.tasks.isolate import _refit_ties, _Sizing

    sizing = _Sizing(0.1, (0.05, 0.22))
    clusters, work, labels = _candidates()
    assert clusters[1]["score"] >= CFG.ambiguity_ratio * clusters[0]["score"]        # tied as the quick fit saw it
    fitter = _FakeFit({}, {1: 0.40, 2: 0.56, 3: 0.9})
    _refit_ties(clusters, work, labels, fitter, sizing, CFG)
    drill, cup, screwdriver = clusters
    assert sorted(fitter.child.calls) == [1, 2] and screwdriver["score"] < 0.1         # only the tied ones refitted
    assert drill["score"] < CFG.ambiguity_ratio * cup["score"] and cup["refit"] == "broad"

    clusters, work, labels = _candidates()
    _refit_ties(clusters, work, labels, _FakeFit({}, {1: 0.50, 2: 0.53, 3: 0.1}), sizing, CFG)
    assert clusters[0]["score"] >= CFG.ambiguity_ratio * clusters[1]["score"]        # still a tie


def test_no_broad_refit_without_a_tie():
    from twinframe.tasks.isolate import _refit_ties, _Sizing

    clusters, work, labels = _candidates()
    clusters[0]["score"] = 0.1                                                       # the drill far behind
    before = [dict(c) for c in clusters]
    _refit_ties(clusters, work, labels, _FakeFit({}, None), _Sizing(0.1, (0.05, 0.22)), CFG)
    assert clusters == before
