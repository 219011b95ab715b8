"""register: recover a known pose and scale from a partial capture, carry the feature onto a variant, keep the
byte form deterministic, honour the sensor pose, and refuse bad clouds with the value named."""
from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from twinframe.core.artifacts import ARTIFACT_TYPES, PointCloud
from twinframe.core.errors import PipelineError
from twinframe.tasks.frame import FrameConfig, fit_frame
from twinframe.tasks.register.stage import RegisterConfig, Registration, register
from twinframe.tasks.shapes import catalog as shapes
from twinframe.tasks.simulate.capture import (
    CaptureConfig,
    feature_samples,
    look_at_object2camera,
    simulate_capture,
    twin_feature_from_shape,
)

CAPTURE = CaptureConfig(resolution_px=(480, 360))


def _scaled(category, s):
    return shapes.make_object(category, {**shapes.canonical_params(category), "scale": s})


def _capture(obj, key, seed):
    rng = np.random.default_rng(seed)
    gt = obj.features[key]
    o2c = look_at_object2camera(obj, gt.feature2object, rng, CAPTURE,
                                feature_points=feature_samples(gt.feature2object, gt.extent_m, gt.feature_type))
    return simulate_capture(obj, o2c, CAPTURE.model_copy(update={"seed": seed})), o2c


@pytest.fixture(scope="module")
def mug_case():
    canon = shapes.make_object("mug")
    twin = twin_feature_from_shape(canon, "opening")
    cloud, o2c = _capture(_scaled("mug", 1.15), "opening", 11)
    return twin, cloud, o2c, register(twin, cloud, RegisterConfig())


def test_known_pose_and_scale_are_recovered(mug_case):
    _, _, o2c, reg = mug_case
    T = reg.transforms["twin2cloud"]
    s = np.cbrt(np.linalg.det(T[:3, :3]))
    assert abs(s - 1.15) < 0.03
    R = T[:3, :3] / s
    angle = np.degrees(np.arccos(np.clip((np.trace(R.T @ o2c[:3, :3]) - 1) / 2, -1, 1)))
    assert angle < 3.0
    probe = np.array([0.0, 0.0, 0.05, 1.0])                                # a point on the twin's axis
    assert np.linalg.norm((T @ probe)[:3] - (o2c @ (probe * [1.15, 1.15, 1.15, 1]))[:3]) < 0.004
    np.testing.assert_allclose(reg.transforms["cloud2twin"] @ T, np.eye(4), atol=1e-9)
    assert reg.fitness > 0.8 and reg.inlier_rmse_m < 0.003
    steps = [d["step"] for d in reg.diagnostics]
    assert steps[:2] == ["prepare_cloud", "prepare_twin"] and "transfer_labels" in steps


def test_labelled_cloud_marks_the_rim_and_the_frame_sits_on_it(mug_case):
    _, cloud, o2c, reg = mug_case
    lc = reg.labelled_cloud
    assert lc.labels is not None and set(np.unique(lc.labels)) <= {0, 1} and lc.labels.sum() > 50
    assert lc.normals is not None and len(lc.points) <= len(cloud.points)
    gt = o2c @ _scaled("mug", 1.15).features["opening"].feature2object
    rim = lc.points[lc.labels == 1]
    assert np.abs((rim - gt[:3, 3]) @ gt[:3, 2]).max() < 0.02           # labels on the rim band (10 mm tall)
    frame = fit_frame(reg, "plane", FrameConfig())
    assert np.linalg.norm(np.array(frame.origin) - gt[:3, 3]) < 0.004
    assert np.degrees(np.arccos(np.dot(frame.z_axis, gt[:3, 2]))) < 3.0


def test_byte_form_round_trips_and_repeats(mug_case):
    twin, cloud, _, reg = mug_case
    parts = reg.parts()
    back = Registration.from_parts(parts)
    assert back.parts() == parts
    assert ARTIFACT_TYPES["registration"] is Registration
    assert register(twin, cloud, RegisterConfig()).parts() == parts


def test_a_variant_hammer_gets_its_striking_face():
    canon = shapes.make_object("hammer")
    twin = twin_feature_from_shape(canon, "striking_face")
    variant = shapes.make_object("hammer", shapes.sample_params("hammer", np.random.default_rng(5), (0.8, 1.2), 0.2))
    cloud, o2c = _capture(variant, "striking_face", 5)
    frame = fit_frame(register(twin, cloud, RegisterConfig()), "plane", FrameConfig())
    gt = o2c @ variant.features["striking_face"].feature2object
    assert np.linalg.norm(np.array(frame.origin) - gt[:3, 3]) < 0.005
    assert np.degrees(np.arccos(np.dot(frame.z_axis, gt[:3, 2]))) < 5.0


def test_sensor_pose_gives_results_in_the_cloud_coordinates(mug_case):
    twin, cloud, _, reg = mug_case
    a = np.radians(30)
    sensor2world = np.array([[np.cos(a), -np.sin(a), 0, 0.2], [np.sin(a), np.cos(a), 0, -0.1], [0, 0, 1, 0.7], [0, 0, 0, 1]])
    world = PointCloud(cloud.points @ sensor2world[:3, :3].T + sensor2world[:3, 3])
    cfg = RegisterConfig(sensor2cloud=tuple(tuple(r) for r in sensor2world))
    moved = register(twin, world, cfg)
    np.testing.assert_allclose(moved.transforms["twin2cloud"], sensor2world @ reg.transforms["twin2cloud"], atol=2e-3)


def test_bad_clouds_and_weak_fits_are_refused_with_the_value_named(mug_case):
    twin = mug_case[0]
    rng = np.random.default_rng(0)
    with pytest.raises(PipelineError, match="has 50 finite points, fewer than min_points 200"):
        register(twin, PointCloud(rng.uniform(-0.05, 0.05, (50, 3)) + [0, 0, 0.5]), RegisterConfig())
    grid = np.stack(np.meshgrid(np.linspace(-0.05, 0.05, 30), np.linspace(-0.05, 0.05, 30)), -1).reshape(-1, 2)
    flat = np.column_stack([grid, np.full(len(grid), 0.5)])
    with pytest.raises(PipelineError, match="flat"):
        register(twin, PointCloud(flat), RegisterConfig())
    cloud = mug_case[1].points
    blob = rng.normal(0.0, 0.008, (len(cloud) // 4, 3)) + cloud.mean(0) + [0.15, 0.0, 0.0]   # clutter the twin cannot explain
    with pytest.raises(PipelineError, match=r"fitness 0\.[0-8]\d < min_fitness 0\.90"):
        register(twin, PointCloud(np.concatenate([cloud, blob])), RegisterConfig(min_fitness=0.9))


def test_a_cloud_of_another_tool_is_refused():
    twin = twin_feature_from_shape(shapes.make_object("mug"), "opening")
    knife = shapes.make_object("knife", shapes.sample_params("knife", np.random.default_rng(1), (0.9, 1.1), 0.2))
    cloud, _ = _capture(knife, "cutting_edge", 1)
    with pytest.raises(PipelineError, match=r"(fitness|coverage) 0\.[0-4]\d < min_(fitness|coverage) 0\.50"):
        register(twin, cloud, RegisterConfig())


@pytest.fixture(scope="module")
def moved_mug():
    """The mug twin's own surface, resampled (another seed than register's), turned 20 degrees about an oblique
    axis, moved 45 cm in front of the sensor, with 0.3 mm of noise: a cloud whose twin2cloud is known exactly.
    Complete and rigid, so the local baselines (centroid start, no scale or a spread-ratio scale) can find it."""
    from scipy.spatial.transform import Rotation

    from twinframe.tasks.register.twin import sample_twin

    twin = twin_feature_from_shape(shapes.make_object("mug"), "opening")
    rng = np.random.default_rng(2)
    axis = np.array([1.0, -2.0, 0.5]) / np.linalg.norm([1.0, -2.0, 0.5])
    truth = np.eye(4)
    truth[:3, :3], truth[:3, 3] = Rotation.from_rotvec(np.radians(20.0) * axis).as_matrix(), [0.03, -0.02, 0.45]
    pts = sample_twin(twin, RegisterConfig().voxel_size_m, seed=12).points
    return twin, PointCloud(pts @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0.0, 3e-4, pts.shape)), truth


# Tolerances: the cloud is the twin's surface itself, so a method that converges leaves only the sampling error
# (points 2.5 mm apart, 0.3 mm noise), a fraction of the 2.5 mm voxel: 1 mm at the mug's farthest vertex and
# 0.5 degree (seen: under 0.2 mm and 0.15 degree over seeds). icp and paper fit no scale: exactly 1. fpfh takes
# its scale from the ratio of the clouds' spreads, not from the fit, and that ratio of two different samples
# stays within 1.5 % (seen 0.986-1.001 over seeds): for it 3 % and 3 mm (3 % of the ~9 cm from the mug's centre
# to its farthest vertex). A method that stops short of converging (the start is 20 degrees off) fails the angle.
@pytest.mark.parametrize("method, scale_tol, dev_tol_m", [("icp", 1e-9, 0.001), ("fpfh", 0.03, 0.003),
                                                          ("paper", 1e-9, 0.001)], ids=["icp", "fpfh", "paper"])
def test_baseline_methods_recover_a_known_pose_and_say_which_they_are(moved_mug, method, scale_tol, dev_tol_m):
    twin, cloud, truth = moved_mug
    reg = register(twin, cloud, RegisterConfig(method=method))          # the default min_fitness and min_coverage
    assert reg.method == method
    T = reg.transforms["twin2cloud"]
    s = np.cbrt(np.linalg.det(T[:3, :3]))
    assert abs(s - 1.0) < scale_tol
    R = T[:3, :3] / s
    angle = np.degrees(np.arccos(np.clip((np.trace(R.T @ truth[:3, :3]) - 1) / 2, -1, 1)))
    assert angle < 0.5
    v = np.asarray(twin.mesh.vertices)
    assert np.linalg.norm(v @ T[:3, :3].T + T[:3, 3] - (v @ truth[:3, :3].T + truth[:3, 3]), axis=1).max() < dev_tol_m
    assert reg.fitness > 0.95 > RegisterConfig().min_fitness
    agreement = next(d for d in reg.diagnostics if d["step"] == "agreement")
    assert agreement["coverage"] > 0.95 > RegisterConfig().min_coverage
    assert method in [d["step"].split("_")[0] for d in reg.diagnostics]   # the method's own step ran


def test_real_hammer_scan_against_the_procedural_twin():
    real = Path(__file__).resolve().parents[2] / ".." / "shared" / "data" / "real" / "hammer_rawscan.ply"
    if not real.is_file():
        pytest.skip("the real meshes of ../shared are not here")
    import trimesh
    mesh = trimesh.load(real, process=False)
    v = np.asarray(mesh.vertices)
    face = v[v[:, 0] < v[:, 0].min() + 0.0015]
    centre = np.array([v[:, 0].min(), np.ptp(face[:, 1]) / 2 + face[:, 1].min(), np.ptp(face[:, 2]) / 2 + face[:, 2].min()])
    f2o = np.eye(4)                                     # the striking face: the head's -x end, z outward
    f2o[:3, 2], f2o[:3, 0], f2o[:3, 1], f2o[:3, 3] = [-1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0], centre
    rng = np.random.default_rng(2)
    o2c = look_at_object2camera(mesh, f2o, rng, CAPTURE, feature_points=feature_samples(f2o, 0.025, "plane"))
    cloud = simulate_capture(mesh, o2c, CAPTURE)
    twin = twin_feature_from_shape(shapes.make_object("hammer"), "striking_face")
    frame = fit_frame(register(twin, cloud, RegisterConfig()), "plane", FrameConfig())
    gt = o2c @ f2o
    assert np.linalg.norm(np.array(frame.origin) - gt[:3, 3]) < 0.005
    assert np.degrees(np.arccos(np.dot(frame.z_axis, gt[:3, 2]))) < 6.0


# The twin-frame completion does not yet place a wrench's head face: it grows the face over the beam beside it (the
# frame stage's refit on the real points cuts the face back to its wide part, so the wrench's demo still
# lands within 1 mm).
# Nor the scissors' blade edge: the upper blade lies on the edge's outward side and tilts its bisector (17 deg).
_NOT_YET = {"head_face", "jaw_opening", "blade_edge"}


@pytest.mark.parametrize("category, key", [
    pytest.param(c, k, marks=pytest.mark.xfail(strict=True, reason="twin-frame completion of a wrench head, pliers jaws or scissors edge"))
    if k in _NOT_YET else (c, k)
    for c in shapes.TOOL_CATEGORIES for k in shapes.make_object(c).features])
def test_twin_frame_is_completed_from_a_one_sided_patch(category, key):
    from twinframe.tasks.register.twin_frame import complete_feature
    obj = shapes.make_object(category, shapes.sample_params(category, np.random.default_rng(3), (0.9, 1.1), 0.2))
    gt = obj.features[key].feature2object
    T, extent, region = complete_feature(twin_feature_from_shape(obj, key, view_tilt_deg=50.0))
    assert np.linalg.norm(T[:3, 3] - gt[:3, 3]) < 0.003
    assert np.degrees(np.arccos(np.clip(T[:3, 2] @ gt[:3, 2], -1, 1))) < 3.0
    assert len(region) >= 3 and np.linalg.norm(region.mean(0) - gt[:3, 3]) < max(0.02, extent)


def test_frames_carried_by_an_affine_map_keep_normals_normal():
    from twinframe.tasks.register.stage import carry_frame
    rng = np.random.default_rng(9)
    A = np.diag([1.3, 0.8, 1.1]) @ np.linalg.qr(rng.normal(size=(3, 3)))[0]
    if np.linalg.det(A) < 0:
        A[:, 0] *= -1
    M = np.eye(4)
    M[:3, :3], M[:3, 3] = A, [0.1, -0.2, 0.5]
    F = np.eye(4)
    F[:3, 3] = [0.01, 0.02, 0.03]
    carried = carry_frame(M, F, "plane")
    for tangent in (F[:3, 0], F[:3, 1]):                               # the plane's directions stay in the plane
        assert abs((A @ tangent) @ carried[:3, 2]) < 1e-9
    np.testing.assert_allclose(carried[:3, 3], A @ F[:3, 3] + M[:3, 3])
    R = carried[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    edge = carry_frame(M, F, "edge")                                  # an edge's z is a direction along the blade
    np.testing.assert_allclose(edge[:3, 2], A @ F[:3, 2] / np.linalg.norm(A @ F[:3, 2]), atol=1e-9)
    assert edge[:3, 0] @ (A @ F[:3, 0]) > 0.9 * np.linalg.norm(A @ F[:3, 0]) * 0.9


def test_a_full_resolution_capture_is_thinned_to_an_even_share_with_the_same_frame(mug_case):
    twin, cloud, o2c, reg = mug_case
    rng = np.random.default_rng(5)
    pts = np.asarray(cloud.points)
    dense = np.concatenate([pts + rng.normal(0, 0.0005, pts.shape) for _ in range(4)])   # 4x the density
    cfg = RegisterConfig(max_points=len(pts))
    reg_dense = register(twin, PointCloud(dense), cfg)
    assert reg_dense.diagnostics[0]["step"] == "thin_cloud" and reg_dense.diagnostics[0]["points_in"] == len(dense)
    assert len(reg_dense.labelled_cloud.points) <= len(pts)
    gt = o2c @ _scaled("mug", 1.15).features["opening"].feature2object
    frame = fit_frame(reg_dense, "plane", FrameConfig())
    assert np.linalg.norm(np.array(frame.origin) - gt[:3, 3]) < 0.004
    assert np.degrees(np.arccos(np.dot(frame.z_axis, gt[:3, 2]))) < 3.0
    assert [d["step"] for d in reg.diagnostics][0] == "prepare_cloud"          # a normal capture is not thinned


def _drill_like(rng, n=6000):
    """Points of a drill-like body along +x: a 30 mm housing from x = 0 to 0.15 and a 10 mm collet to its tip at
    x = 0.165 (the feature), and the frame of that tip (z = +x)."""
    x = np.concatenate([rng.uniform(0.0, 0.15, n), rng.uniform(0.15, 0.165, n // 6)])
    r = np.where(x > 0.15, 0.010, 0.030)
    a = rng.uniform(0, 2 * np.pi, len(x))
    pts = np.stack([x, r * np.cos(a), r * np.sin(a)], 1)
    tip = np.eye(4)
    tip[:3, :3] = np.array([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])     # columns x, y, z: z = +x
    tip[:3, 3] = (0.165, 0, 0)
    return pts, tip


def test_the_tip_cue_prefers_the_pose_whose_tip_ends_the_real_material_on_its_axis():
    from twinframe.tasks.register.align import Poses
    from twinframe.tasks.register.tip import tip_support

    rng = np.random.default_rng(3)
    twin, tip = _drill_like(rng)
    cloud = _drill_like(rng)[0] * 0.95 + np.array([0.01, 0, 0])        # another make, a little shorter
    half_turn = np.diag([-1.0, 1.0, -1.0])                               # end for end about y
    poses = Poses(np.ones(3), np.stack([np.eye(3), half_turn, np.eye(3)]),
                  np.array([[0, 0, 0], [0.095, 0, 0], [-0.10, 0, 0]], float))
    support = tip_support(poses, twin, tip, cloud, 0.06)
    assert support[0] == pytest.approx(1.0)           # at the collet: the material ends at the tip
    assert support[1] < 0.05                          # turned end for end: the tip in the air behind the housing
    assert support[2] < 0.2                           # 10 cm back: the tip inside the housing, material ahead


def test_the_vectorised_geometry_gives_the_same_bits_as_the_plain_forms():
    """The hypotheses' rotations, dot and cross products are computed in one pass for speed; a frame must not
    move by a bit for it (the artifacts are content-addressed)."""
    from twinframe.tasks.register.align import _cross3, _dot3, _rotvec, _rotvecs

    rng = np.random.default_rng(3)
    W = rng.normal(0.0, 0.05, (500, 3)) * rng.random((500, 1))
    W[:3] = 0.0
    assert np.array_equal(_rotvecs(W), np.array([_rotvec(w) for w in W]))
    a, b = rng.normal(size=(2, 40, 30, 3))
    assert np.array_equal(_dot3(a, b), (a * b).sum(-1))
    assert np.array_equal(_cross3(a, b), np.cross(a, b))


@pytest.mark.parametrize("seed", [0, 1])
def test_a_hollow_labelled_only_up_to_part_of_its_near_wall_is_framed_at_its_rim_all_round(seed):
    from twinframe.tasks.register.twin_frame import _dish
    rng = np.random.default_rng(seed)
    # a spoon's bowl (70 x 42 mm, 12 mm deep, rim plane z = 0) seen past its near wall: the labels end half way
    # up that wall, so the border there is low and the labels' smallest axis tilts toward it
    a, b, depth = 0.035, 0.021, 0.012
    r, t = np.sqrt(rng.uniform(0, 1, 4000)), rng.uniform(0, 2 * np.pi, 4000)
    bowl = np.stack([a * r * np.cos(t), b * r * np.sin(t), depth * (r ** 2 - 1.0)], 1)
    labels = bowl[bowl[:, 1] > -0.5 * b]
    found = _dish(labels, np.array([0.0, -0.3, 0.95]) / np.linalg.norm([0.0, -0.3, 0.95]), 0.25)
    assert found is not None
    T = found[0]
    assert np.degrees(np.arccos(T[2, 2])) < 2.0
    assert np.linalg.norm(T[:2, 3]) < 0.0015 and abs(T[2, 3]) < 0.0015


def test_labels_over_a_blade_face_give_an_edge_frame_across_the_blade_towards_its_edge():
    # a twin image's mask that spread over the whole blade labels one face of it: the material round the labels
    # then says nothing about the edge's side, and z would point out of the face (the labels' normal); an edge's
    # z lies in the blade's plane, on the side away from the handle (in line with the spine)
    import trimesh

    from twinframe.core.artifacts import Mesh, TwinFeature
    from twinframe.tasks.register.twin_frame import complete_feature

    knife = shapes.make_object("knife")
    gt = knife.features["cutting_edge"].feature2object
    v, f = trimesh.remesh.subdivide_to_size(np.asarray(knife.vertices, float), np.asarray(knife.faces), 0.004,
                                            max_iter=8)
    blade_x = knife.vertices[np.isin(knife.part, [p for p, n in knife.part_names.items() if n in ("edge", "blade")])][:, 0]
    normals = trimesh.Trimesh(v, f, process=False).vertex_normals
    face = (v[:, 0] > blade_x.min()) & (v[:, 0] < blade_x.max()) & (v[:, 1] > 0) & (normals[:, 1] > 0.7)
    T, _, _ = complete_feature(TwinFeature(Mesh(v, f, face.astype(np.int64)), v[face], "edge"))
    assert np.degrees(np.arccos(np.clip(T[:3, 2] @ gt[:3, 2], -1, 1))) < 10.0
    assert np.linalg.norm(T[:3, 3] - gt[:3, 3]) < 0.005
