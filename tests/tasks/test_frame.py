"""Frame fitting on labelled real points: plane, edge and vertex conventions, refits that beat the prior, errors,
and the picture of a frame."""
from __future__ import annotations

import numpy as np
import pytest

from twinframe.core.artifacts import PointCloud
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.tasks.frame import FrameConfig, fit_frame
from twinframe.tasks.pictures.frame import frame_picture
from twinframe.tasks.register.stage import Registration
from twinframe.tasks.simulate.ground_truth import frame_matrix


def _rot(axis, deg) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
    t = np.radians(deg)
    return np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K


def _registration(points, normals, labels, prior, extent=0.04, fitness=0.9) -> Registration:
    cloud = PointCloud(np.asarray(points, float), None if normals is None else np.asarray(normals, float),
                       None, np.asarray(labels, np.int32))
    return Registration({"feature2cloud_prior": prior, "feature_twin2cloud": np.eye(4), "twin2cloud": np.eye(4),
                         "cloud2twin": np.eye(4)}, fitness, 0.001, cloud, "plane", extent, "default", ())


def _disk(T, radius, n, rng, noise=0.0005):
    r, a = radius * np.sqrt(rng.random(n)), rng.uniform(0, 2 * np.pi, n)
    local = np.stack([r * np.cos(a), r * np.sin(a), rng.normal(0, noise, n)], 1)
    return local @ T[:3, :3].T + T[:3, 3], np.tile(T[:3, 2], (n, 1))


def _angle(a, b) -> float:
    return float(np.degrees(np.arccos(np.clip(np.dot(a, b), -1, 1))))


def test_plane_refit_recovers_normal_and_centre_from_a_prior_off_by_8_deg_and_4_mm():
    rng = np.random.default_rng(0)
    truth = frame_matrix([0.02, -0.01, 0.5], [0.2, -0.3, -1.0], [1, 0, 0])
    face, face_n = _disk(truth, 0.02, 800, rng)
    side = rng.normal(0, 1, (300, 3)) * [0.02, 0.02, 0.0]           # a rim wall behind the face, labelled too
    side = side / np.linalg.norm(side, axis=1, keepdims=True) * 0.02 - [0, 0, 0.004] * rng.random((300, 1))
    side_w = side @ truth[:3, :3].T + truth[:3, 3]
    side_n = (side * [1, 1, 0]) @ truth[:3, :3].T
    side_n /= np.linalg.norm(side_n, axis=1, keepdims=True)
    other = rng.uniform(-0.05, 0.05, (500, 3)) + [0, 0, 0.55]
    prior = truth.copy()
    prior[:3, :3] = _rot([1, 1, 0], 8.0) @ truth[:3, :3]
    prior[:3, 3] += [0.003, -0.002, 0.002]
    pts = np.concatenate([face, side_w, other])
    nrm = np.concatenate([face_n, side_n, np.tile([0, 0, -1.0], (500, 1))])
    labels = np.r_[np.ones(1100), np.zeros(500)]
    frame = fit_frame(_registration(pts, nrm, labels, prior), "plane", FrameConfig())
    assert _angle(frame.z_axis, truth[:3, 2]) < 1.0
    assert np.linalg.norm(np.array(frame.origin) - truth[:3, 3]) < 0.0015
    assert 0.5 < frame.confidence <= 1.0
    R = frame.matrix()[:3, :3]
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
    assert np.linalg.det(R) > 0.999


def test_a_flat_face_is_trusted_beyond_max_refit_deg_and_a_rough_patch_is_not():
    rng = np.random.default_rng(3)
    truth = frame_matrix([0.0, 0.01, 0.45], [0.1, 0.2, -1.0], [1, 0, 0])
    prior = truth.copy()
    prior[:3, :3] = _rot([1, 0, 0], 20.0) @ truth[:3, :3]          # the twin's head of other proportions
    face, face_n = _disk(truth, 0.015, 600, rng, noise=0.0004)
    frame = fit_frame(_registration(face, face_n, np.ones(600), prior), "plane", FrameConfig())
    assert _angle(frame.z_axis, truth[:3, 2]) < 2.0
    assert frame.confidence > 0.4
    rough, rough_n = _disk(truth, 0.015, 600, rng, noise=0.004)     # as rough as a crowned or textured patch
    frame = fit_frame(_registration(rough, rough_n, np.ones(600), prior), "plane", FrameConfig())
    assert _angle(frame.z_axis, prior[:3, 2]) < 0.5 * FrameConfig().max_refit_deg   # held near the prior's normal


def test_plane_origin_sits_on_the_outermost_layer_of_a_recessed_bottom():
    rng = np.random.default_rng(1)
    truth = frame_matrix([0.0, 0.0, 0.4], [0, 0, -1.0], [1, 0, 0])       # a mug bottom facing the sensor
    ring_r = np.sqrt(rng.uniform(0.025 ** 2, 0.035 ** 2, 500))
    a = rng.uniform(0, 2 * np.pi, 500)
    ring = np.stack([ring_r * np.cos(a), ring_r * np.sin(a), rng.normal(0, 0.0005, 500)], 1)
    inner_r = 0.025 * np.sqrt(rng.random(700))
    b = rng.uniform(0, 2 * np.pi, 700)
    recess = np.stack([inner_r * np.cos(b), inner_r * np.sin(b), -0.005 + rng.normal(0, 0.0005, 700)], 1)
    local = np.concatenate([ring, recess])
    pts = local @ truth[:3, :3].T + truth[:3, 3]
    nrm = np.tile(truth[:3, 2], (len(pts), 1))
    frame = fit_frame(_registration(pts, nrm, np.ones(len(pts)), truth), "plane", FrameConfig())
    assert np.linalg.norm(np.array(frame.origin) - truth[:3, 3]) < 0.0012
    assert _angle(frame.z_axis, truth[:3, 2]) < 1.0


def test_edge_refit_finds_the_midpoint_of_a_blade_longer_than_the_twin_said():
    rng = np.random.default_rng(2)
    truth = frame_matrix([0.0, 0.0, 0.5], [0, 1.0, 0], [1.0, 0, 0])       # edge along x, z from spine to edge
    n = 3000
    x = rng.uniform(-0.06, 0.06, n)
    h = rng.uniform(0.0, 0.03, n)                                   # blade height above the edge
    local = np.stack([x, -h, rng.normal(0, 0.0004, n)], 1)          # y_local = -h: spine at -z of the frame
    pts = local @ np.stack([truth[:3, 0], truth[:3, 2], -truth[:3, 1]], 1).T + truth[:3, 3]
    labels = (h < 0.006).astype(int) & (np.abs(x) < 0.04)           # the twin's shorter edge strip
    prior = truth.copy()
    prior[:3, 3] += truth[:3, 0] * 0.012 + truth[:3, 2] * 0.002
    frame = fit_frame(_registration(pts, None, labels, prior, extent=0.08), "edge", FrameConfig())
    assert np.linalg.norm(np.array(frame.origin) - truth[:3, 3]) < 0.003
    assert _angle(frame.x_axis, truth[:3, 0]) < 2.0
    assert abs(frame.extent_m - 0.12) < 0.01


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_edge_follows_a_blade_that_curves_up_into_its_tip_and_stops_at_the_handle(seed):
    rng = np.random.default_rng(seed)
    truth = frame_matrix([0.0, 0.0, 0.5], [0, 1.0, 0], [1.0, 0, 0])
    L = 0.14
    x = rng.uniform(0.0, L, 4000)
    rise = np.where(x > 0.09, 0.4 * (x - 0.09) ** 2 / 0.05, 0.0)            # the belly curving up to the tip
    h = rng.uniform(0.0, 0.03, 4000)
    edge = np.stack([x, -rise - h, rng.normal(0, 0.0004, 4000)], 1)         # (x, height toward the edge, across)
    hx = rng.uniform(-0.1, 0.0, 1500)                                        # a handle stepping back by 9 mm
    handle = np.stack([hx, -0.009 - rng.uniform(0, 0.02, 1500), rng.normal(0, 0.0004, 1500)], 1)
    local = np.concatenate([edge, handle])
    xs = np.linspace(0, L, 2000)
    prof = -np.where(xs > 0.09, 0.4 * (xs - 0.09) ** 2 / 0.05, 0.0)
    arc = np.concatenate([[0], np.cumsum(np.hypot(np.diff(xs), np.diff(prof)))])
    mid_x = float(np.interp(arc[-1] / 2, arc, xs))
    mid = np.array([mid_x, float(np.interp(mid_x, xs, prof)), 0.0])
    to_world = np.stack([truth[:3, 0], truth[:3, 2], -truth[:3, 1]], 1)
    pts = local @ to_world.T + truth[:3, 3]
    labels = ((np.abs(local[:, 0] - 0.04) < 0.02) & (local[:, 1] > -0.006)).astype(int)  # the twin's short strip
    prior = truth.copy()
    prior[:3, 3] = truth[:3, 3] + to_world @ [0.04, 0.0, 0.0]
    frame = fit_frame(_registration(pts, None, labels, prior, extent=0.04), "edge", FrameConfig())
    want = to_world @ mid + truth[:3, 3]
    assert np.linalg.norm(np.array(frame.origin) - want) < 0.006
    assert frame.extent_m > 0.12


@pytest.mark.parametrize("seed", [11, 12])
def test_an_edge_registered_on_the_spine_is_turned_over_to_the_side_away_from_the_handle(seed):
    rng = np.random.default_rng(seed)
    truth = frame_matrix([0.0, 0.0, 0.5], [0, 1.0, 0], [1.0, 0, 0])          # x heel to tip, z spine to edge
    n = 4000
    blade = np.stack([rng.uniform(0.0, 0.14, n), rng.normal(0, 0.0004, n), rng.uniform(-0.03, 0.0, n)], 1)
    m = 1500                                              # the handle: thick, in line with the spine, 12 mm back
    handle = np.stack([rng.uniform(-0.11, -0.01, m), rng.uniform(0.0, 0.008, m), rng.uniform(-0.035, -0.012, m)], 1)
    local = np.concatenate([blade, handle])                 # (along x, along y, along z) of the truth frame
    pts = local @ truth[:3, :3].T + truth[:3, 3]
    labels = ((local[:, 2] < -0.024) & (local[:, 0] > 0.03) & (local[:, 0] < 0.11)).astype(int)   # the spine
    spine = truth.copy()                                    # the twin registered upside down: its edge on the spine
    spine[:3, 1], spine[:3, 2] = -truth[:3, 1], -truth[:3, 2]
    spine[:3, 3] = truth[:3, 3] + truth[:3, 0] * 0.07 - truth[:3, 2] * 0.03
    frame = fit_frame(_registration(pts, None, labels, spine, extent=0.08), "edge", FrameConfig())
    assert _angle(frame.z_axis, truth[:3, 2]) < 10.0
    assert np.linalg.norm(np.array(frame.origin) - (truth[:3, 3] + truth[:3, 0] * 0.07)) < 0.008
    kept = fit_frame(_registration(pts, None, labels, spine, extent=0.08), "edge", FrameConfig(handle_cue=False))
    assert _angle(kept.z_axis, truth[:3, 2]) > 170.0


@pytest.mark.parametrize("seed", [7, 8])
def test_plane_grows_over_the_real_blade_and_stops_where_it_narrows_into_its_neck(seed):
    rng = np.random.default_rng(seed)
    truth = frame_matrix([0.0, 0.0, 0.45], [0.1, -0.2, -1.0], [1, 0, 0])
    # a blade 80 mm long tapering from 75 to 60 mm wide, then a flat neck 20 mm wide and 50 mm long
    u = rng.uniform(-0.09, 0.04, 20000)
    half = np.where(u > -0.04, 0.03 + 0.0075 * (u + 0.04) / 0.08, 0.01)
    v = rng.uniform(-1, 1, 20000) * half
    keep = rng.random(20000) < half / 0.0375
    local = np.stack([u, v, rng.normal(0, 0.0004, 20000)], 1)[keep]
    pts = local @ truth[:3, :3].T + truth[:3, 3]
    nrm = np.tile(truth[:3, 2], (len(pts), 1))
    blade = local[:, 0] > -0.04
    want_u = float(local[blade, 0].mean())
    labels = ((np.abs(local[:, 0] + 0.02) < 0.035)).astype(int)              # the twin's shorter blade, off centre
    prior = truth.copy()
    prior[:3, 3] = truth[:3, 3] + truth[:3, 0] * -0.02
    frame = fit_frame(_registration(pts, nrm, labels, prior), "plane", FrameConfig())
    got = (np.array(frame.origin) - truth[:3, 3]) @ truth[:3, :3]
    assert abs(got[0] - want_u) < 0.004
    assert abs(got[1]) < 0.003 and abs(got[2]) < 0.0015


def test_vertex_refit_slides_along_the_axis_to_the_real_tip():
    rng = np.random.default_rng(3)
    truth = frame_matrix([0.01, 0.02, 0.45], [1.0, 0.2, 0.1], [0, 1.0, 0])
    t = rng.uniform(-0.1, 0.0, 2000)
    a = rng.uniform(0, np.pi, 2000)                                  # the half of a 3 mm shaft the sensor sees
    local = np.stack([0.003 * np.cos(a), 0.003 * np.sin(a), t], 1)
    pts = local @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.0003, (2000, 3))
    labels = (t > -0.01).astype(int)
    prior = truth.copy()
    prior[:3, 3] -= truth[:3, 2] * 0.008                             # the twin's shaft was shorter
    frame = fit_frame(_registration(pts, None, labels, prior, extent=0.0), "vertex", FrameConfig())
    assert np.linalg.norm(np.array(frame.origin) - truth[:3, 3]) < 0.0015
    assert _angle(frame.z_axis, truth[:3, 2]) < 0.5


def test_too_few_labelled_points_gives_the_prior_with_low_confidence():
    prior = frame_matrix([0, 0, 0.5], [0, 0, -1.0], [1, 0, 0])
    pts = np.random.default_rng(4).uniform(-0.05, 0.05, (200, 3)) + [0, 0, 0.5]
    frame = fit_frame(_registration(pts, None, np.zeros(200), prior), "plane", FrameConfig())
    np.testing.assert_allclose(frame.matrix(), prior, atol=1e-12)
    assert frame.confidence == 0.0 and frame.n_points == 0


def test_errors_name_the_bad_value():
    prior = frame_matrix([0, 0, 0.5], [0, 0, -1.0], [1, 0, 0])
    reg = _registration(np.zeros((3, 3)) + [0, 0, 0.5], None, np.ones(3), prior)
    with pytest.raises(ConfigError, match="'corner'"):
        fit_frame(reg, "corner", FrameConfig())
    bare = Registration({"twin2cloud": np.eye(4)}, 0.9, 0.001, reg.labelled_cloud, "plane", 0.04, "default", ())
    with pytest.raises(PipelineError, match="feature2cloud_prior"):
        fit_frame(bare, "plane", FrameConfig())


def test_picture_shows_both_views_with_feature_points_and_is_deterministic():
    rng = np.random.default_rng(5)
    truth = frame_matrix([0.0, 0.0, 0.5], [0, 0, -1.0], [1, 0, 0])
    face, face_n = _disk(truth, 0.02, 500, rng)
    body = rng.uniform(-0.04, 0.04, (2000, 3)) * [1, 1, 0.2] + [0, 0, 0.52]
    pts = np.concatenate([face, body])
    nrm = np.concatenate([face_n, np.tile([0, 0, -1.0], (2000, 1))])
    reg = _registration(pts, nrm, np.r_[np.ones(500), np.zeros(2000)], truth)
    frame = fit_frame(reg, "plane", FrameConfig())
    a, b = frame_picture(reg, frame), frame_picture(reg, frame)
    assert a.rgb.shape == (520, 960, 3) and a.rgb.dtype == np.uint8
    assert a.parts() == b.parts()
    orange = (a.rgb[..., 0] > 150) & (a.rgb[..., 1] > 50) & (a.rgb[..., 1] < 130) & (a.rgb[..., 2] < 60)
    assert orange[:, :480].sum() > 200 and orange[:, 480:].sum() > 20


def _vessel(axis_point, axis, rng, n=4000, radius=0.04, flare=0.5, height=0.07, floor=True):
    """Points and outward normals of a round vessel about `axis` from axis_point (its bottom's centre): a
    wall whose radius grows with height and a floor disk facing -axis."""
    h = rng.uniform(0.0, height, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    r = radius + flare * h
    local = np.stack([r * np.cos(phi), r * np.sin(phi), h], 1)
    nl = np.stack([np.cos(phi), np.sin(phi), -flare * np.ones(n)], 1)
    if floor:
        rr, pp = radius * np.sqrt(rng.random(n // 4)), rng.uniform(0, 2 * np.pi, n // 4)
        local = np.concatenate([local, np.stack([rr * np.cos(pp), rr * np.sin(pp), np.zeros(n // 4)], 1)])
        nl = np.concatenate([nl, np.tile([0.0, 0.0, -1.0], (n // 4, 1))])
    nl /= np.linalg.norm(nl, axis=1, keepdims=True)
    T = frame_matrix(axis_point, axis, [1.0, 0, 0] if abs(axis[0]) < 0.9 else [0, 1.0, 0])
    return local @ T[:3, :3].T + T[:3, 3], nl @ T[:3, :3].T


def test_a_bottom_registered_40_deg_askew_is_turned_onto_the_real_vessels_axis():
    from dataclasses import replace
    rng = np.random.default_rng(5)
    up = np.array([0.0, -0.6, -0.8])                           # the vessel's axis, its bottom toward the sensor
    base = np.array([0.01, 0.03, 0.5])
    pts, nrm = _vessel(base, up, rng)
    pts = pts + rng.normal(0, 0.0003, pts.shape)
    truth_z = -up
    prior = frame_matrix(base + 0.01 * np.array([1.0, 0, 0]), _rot([1.0, 0, 0], 40) @ truth_z, [1.0, 0, 0])
    labels = np.linalg.norm(pts - prior[:3, 3], axis=1) < 0.03
    reg = replace(_registration(pts, nrm, labels, prior, extent=0.08), feature_axial=True)
    frame = fit_frame(reg, "plane", FrameConfig())
    assert _angle(frame.z_axis, truth_z) < 2.0
    assert np.linalg.norm(np.array(frame.origin) - base) < 0.003
    off = fit_frame(replace(reg, feature_axial=False), "plane", FrameConfig())     # not a vessel's feature: no turn
    assert _angle(off.z_axis, truth_z) > 10.0


def test_an_opening_seen_from_behind_its_plane_is_refused_its_confidence():
    from dataclasses import replace
    rng = np.random.default_rng(6)
    conf = {}
    for name, up in (("facing", np.array([0.0, 0.0, -1.0])), ("behind", np.array([0.0, 0.0, 1.0]))):
        base = np.array([0.0, 0.0, 0.5]) - up * 0.035              # the rim's centre at 0.5 m from the sensor
        pts, nrm = _vessel(base, up, rng, flare=0.0, height=0.07, floor=True)
        rim_c = base + up * 0.07
        prior = frame_matrix(rim_c, up, [1.0, 0, 0])
        labels = np.abs((pts - rim_c) @ up) < 0.005
        reg = replace(_registration(pts, nrm, labels, prior, extent=0.08), feature_ring_m=0.04)
        frame = fit_frame(reg, "plane", FrameConfig())
        assert np.linalg.norm(np.array(frame.origin) - rim_c) < 0.003
        conf[name] = frame.confidence
    assert conf["facing"] > 0.6 and conf["behind"] < 0.4 < conf["facing"]


def test_a_vertex_prior_8_deg_askew_is_turned_onto_the_axis_of_the_round_chuck_behind_the_tip():
    rng = np.random.default_rng(7)
    truth = frame_matrix([0.02, -0.01, 0.45], [1.0, 0.3, 0.2], [0, 1.0, 0])
    n = 3000
    t = rng.uniform(-0.045, 0.0, n)
    a = rng.uniform(-0.2, np.pi + 0.2, n)                            # the side of a 15 mm chuck the sensor sees
    local = np.stack([0.015 * np.cos(a), 0.015 * np.sin(a), t], 1)
    nl = np.stack([np.cos(a), np.sin(a), np.zeros(n)], 1)
    pts = local @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.0003, (n, 3))
    nrm = nl @ truth[:3, :3].T
    prior = truth.copy()
    prior[:3, :3] = _rot([0, 1.0, 0], 8) @ truth[:3, :3]
    labels = (t > -0.01).astype(int)
    frame = fit_frame(_registration(pts, nrm, labels, prior, extent=0.0), "vertex", FrameConfig())
    assert _angle(frame.z_axis, truth[:3, 2]) < 2.0
    assert np.linalg.norm(np.array(frame.origin) - truth[:3, 3]) < 0.004
    kept = fit_frame(_registration(pts, nrm, labels, prior, extent=0.0), "vertex", FrameConfig(tip_axis_refit=False))
    assert _angle(kept.z_axis, truth[:3, 2]) > 7.0


def test_a_tip_on_the_refit_axis_stays_on_it_and_a_blunt_collet_is_trusted_for_the_round_part_behind_it():
    """A twin with a long chuck on an impact driver's short collet: the prior 30 mm ahead of the real tip and 8 deg
    askew, and the twin's way from its seen tip to its axis (tip_offset_m) 7 mm off for this nose. The tip comes
    out on the real axis, and the few points of the flat collet face near the axis do not make it unsure."""
    rng = np.random.default_rng(5)
    truth = frame_matrix([0.01, 0.02, 0.40], [0.2, 1.0, 0.1], [1.0, 0, 0])
    n = 3000
    t = rng.uniform(-0.05, 0.0, n)
    r = np.where(t > -0.015, 0.010, 0.030)                           # a 10 mm collet before a 30 mm housing
    a = rng.uniform(-0.2, np.pi + 0.2, n)                            # the side the sensor sees
    side = np.stack([r * np.cos(a), r * np.sin(a), t], 1)
    face_r, face_a = 0.010 * np.sqrt(rng.random(300)), rng.uniform(0, 2 * np.pi, 300)
    face = np.stack([face_r * np.cos(face_a), face_r * np.sin(face_a), np.zeros(300)], 1)   # the flat collet end
    local = np.concatenate([side, face])
    nl = np.concatenate([np.stack([np.cos(a), np.sin(a), np.zeros(n)], 1), np.tile([0, 0, 1.0], (300, 1))])
    pts = local @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.0003, (len(local), 3))
    nrm = nl @ truth[:3, :3].T
    prior = truth.copy()
    prior[:3, :3] = _rot(truth[:3, 0], 8) @ truth[:3, :3]
    prior[:3, 3] = truth[:3, 3] + 0.03 * prior[:3, 2]
    labels = (local[:, 2] > -0.01).astype(int)
    reg = _registration(pts, nrm, labels, prior, extent=0.0)
    reg = Registration(reg.transforms, reg.fitness, reg.inlier_rmse_m, reg.labelled_cloud, "vertex", 0.0, "default",
                       (), tip_offset_m=tuple(0.007 * truth[:3, 0]))
    frame = fit_frame(reg, "vertex", FrameConfig())
    assert np.linalg.norm(np.array(frame.origin) - truth[:3, 3]) < 0.003
    assert _angle(frame.z_axis, truth[:3, 2]) < 3.0
    assert frame.confidence >= FrameConfig().min_confidence


def test_a_pan_floor_seen_past_its_wall_is_centred_on_the_real_pans_axis_not_on_the_part_seen():
    """A frying pan's floor (a 60 mm disk) half hidden behind its wall from an oblique view, a long handle off one
    side: the middle of the floor seen is 20 mm off centre, the axis of the pan's wall and floor near the prior
    is not (the handle, beyond the feature's size of it, does not tilt that fit)."""
    rng = np.random.default_rng(11)
    truth = frame_matrix([0.03, -0.02, 0.55], [0.1, -0.3, 1.0], [1.0, 0, 0])
    r, a = 0.06 * np.sqrt(rng.random(4000)), rng.uniform(0, 2 * np.pi, 4000)
    floor = np.stack([r * np.cos(a), r * np.sin(a), np.zeros(4000)], 1)
    floor = floor[floor[:, 0] > -0.02]                                   # the part the wall leaves in view
    wa, wh = rng.uniform(0, 2 * np.pi, 3000), rng.uniform(0.0, 0.04, 3000)
    wall = np.stack([0.06 * np.cos(wa), 0.06 * np.sin(wa), wh], 1)
    wall_n = -np.stack([np.cos(wa), np.sin(wa), np.zeros(3000)], 1)      # the inside of the wall faces the axis
    hx, ha = rng.uniform(0.07, 0.22, 1500), rng.uniform(0, 2 * np.pi, 1500)
    handle = np.stack([hx, 0.01 * np.cos(ha), 0.03 + 0.01 * np.sin(ha)], 1)
    handle_n = np.stack([np.zeros(1500), np.cos(ha), np.sin(ha)], 1)
    local = np.concatenate([floor, wall, handle])
    nl = np.concatenate([np.tile([0, 0, 1.0], (len(floor), 1)), wall_n, handle_n])
    pts = local @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.0003, (len(local), 3))
    nrm = nl @ truth[:3, :3].T
    labels = np.concatenate([np.ones(len(floor), int), np.zeros(len(wall) + len(handle), int)])
    reg = _registration(pts, nrm, labels, truth, extent=0.12)
    reg = Registration(reg.transforms, reg.fitness, reg.inlier_rmse_m, reg.labelled_cloud, "plane", 0.12, "default",
                       (), feature_axial=True)
    frame = fit_frame(reg, "plane", FrameConfig())
    assert np.linalg.norm(np.array(frame.origin) - truth[:3, 3]) < 0.003
    assert _angle(frame.z_axis, truth[:3, 2]) < 1.0


def test_a_tip_is_pinned_by_a_real_round_part_behind_it_and_not_by_a_flat_one():
    """tip_pinned says when the vertex frame rests on the real points' own axis (a drill's chuck): the evidence gate
    then does not hold the twin's labels against it. A flat blade behind the tip pins nothing."""
    from twinframe.tasks.frame import tip_pinned

    rng = np.random.default_rng(7)
    truth = frame_matrix([0.0, 0.03, 0.45], [0.3, 1.0, 0.2], [1.0, 0, 0])
    t, a = rng.uniform(-0.05, 0.0, 3000), rng.uniform(-0.2, np.pi + 0.2, 3000)
    chuck = np.stack([0.012 * np.cos(a), 0.012 * np.sin(a), t], 1)
    chuck_n = np.stack([np.cos(a), np.sin(a), np.zeros(3000)], 1)
    blade = np.stack([rng.uniform(-0.012, 0.012, 3000), np.zeros(3000), t], 1)
    blade_n = np.tile([0, 1.0, 0], (3000, 1))
    prior = truth.copy()
    prior[:3, :3] = _rot(truth[:3, 0], 8) @ truth[:3, :3]           # askew enough for the axis refit to turn it
    for local, nl, pinned in ((chuck, chuck_n, True), (blade, blade_n, False)):
        pts = local @ truth[:3, :3].T + truth[:3, 3] + rng.normal(0, 0.0003, (len(local), 3))
        reg = _registration(pts, nl @ truth[:3, :3].T, (local[:, 2] > -0.01).astype(int), prior, extent=0.0)
        assert tip_pinned(reg, "vertex", FrameConfig()) is pinned
        assert tip_pinned(reg, "vertex", FrameConfig(tip_axis_refit=False)) is False
        assert tip_pinned(reg, "plane", FrameConfig()) is False


def test_the_face_pool_is_unique_rows_in_numpys_order():
    """_grow_face's pool of face points is np.unique(axis=0) computed by a faster sort: the same rows in the
    same order, and each input row's place in it."""
    from twinframe.tasks.frame import _unique_rows

    rng = np.random.default_rng(5)
    a = np.round(rng.normal(size=(2000, 3)), 1)          # coarse values: many repeated rows and equal keys
    a = np.concatenate([a, a[:300]])
    pool, row = _unique_rows(a)
    assert np.array_equal(pool, np.unique(a, axis=0))
    assert np.array_equal(pool[row], a)


@pytest.mark.parametrize("seed", [3, 4])
def test_a_scoop_labelled_only_toward_its_tip_grows_to_its_neck_and_is_centred_on_the_whole_bowl(seed):
    from dataclasses import replace
    rng = np.random.default_rng(seed)
    truth = frame_matrix([0.0, 0.0, 0.45], [0.1, -0.2, -1.0], [1, 0, 0])
    # a paddle-like bowl 110 x 66 mm, 6 mm deep below its rim plane, narrowing into a handle 12 mm wide
    a, b, depth, n = 0.055, 0.033, 0.006, 12000
    r, t = np.sqrt(rng.uniform(0, 1, n)), rng.uniform(0, 2 * np.pi, n)
    bowl = np.stack([a * r * np.cos(t), b * r * np.sin(t), depth * (r ** 2 - 1.0)], 1)
    s = rng.uniform(0.0, 0.15, 3000)
    handle = np.stack([-a + 0.005 - s, rng.uniform(-0.006, 0.006, 3000), 0.05 * s], 1)
    local = np.concatenate([bowl, handle]) + rng.normal(0, 0.0004, (n + 3000, 3))
    pts = local @ truth[:3, :3].T + truth[:3, 3]
    labels = (np.arange(len(local)) < n) & (local[:, 0] > a - 0.065)      # the twin's 65 mm bowl, at the tip
    prior = truth.copy()
    prior[:3, 3] = truth[:3, 3] + truth[:3, 0] * (a - 0.0325)               # the middle of the labels
    reg = replace(_registration(pts, None, labels.astype(int), prior, extent=0.065), feature_hollow_m=0.006)
    got = {}
    for grow in (True, False):
        frame = fit_frame(reg, "plane", FrameConfig(scoop_growth=grow))
        off = (np.array(frame.origin) - truth[:3, 3]) @ truth[:3, :3]
        got[grow] = off, _angle(np.array(frame.z_axis), truth[:3, 2])
    assert np.linalg.norm(got[True][0]) < 0.004 and got[True][1] < 3.0
    assert got[False][0][0] > 0.006          # the labels' own rim: pulled toward the tip


def _head(truth, radius, rng, n_face=900):
    """A hammer head's flat face (disk of `radius` in frame `truth`, z to the sensor) with the head's round side
    behind it: (points, normals) in the cloud's frame."""
    face, face_n = _disk(truth, radius, n_face, rng, noise=0.0004)
    a, h = rng.uniform(0, 2 * np.pi, 900), -rng.uniform(0.002, 0.04, 900)
    side = np.stack([radius * np.cos(a), radius * np.sin(a), h], 1)
    side_n = np.stack([np.cos(a), np.sin(a), np.zeros(900)], 1)
    return (np.concatenate([face, side @ truth[:3, :3].T + truth[:3, 3]]),
            np.concatenate([face_n, side_n @ truth[:3, :3].T]))


def test_a_few_labels_on_a_real_face_larger_than_the_twins_fit_that_whole_face():
    """A twin head of other proportions labels only a few real points, near the real face's border: the face they
    lie on is fitted, not the twin's pose (which lies 10 mm and 18 deg off)."""
    rng = np.random.default_rng(11)
    truth = frame_matrix([0.03, -0.01, 0.48], [-0.1, 0.3, -1.0], [1, 0, 0])
    pts, nrm = _head(truth, 0.016, rng)
    rel = pts - truth[:3, 3]
    on_face = np.abs(rel @ truth[:3, 2]) < 0.001
    labels = on_face & (rel @ truth[:3, 0] > 0.013)                 # a few points at one border of the face
    labels &= np.cumsum(labels) <= 10
    prior = truth.copy()
    prior[:3, :3] = _rot([0, 1, 0], 18.0) @ truth[:3, :3]
    prior[:3, 3] += truth[:3, 0] * 0.01
    frame = fit_frame(_registration(pts, nrm, labels, prior, extent=0.012), "plane", FrameConfig())
    assert np.linalg.norm(np.array(frame.origin) - truth[:3, 3]) < 0.0015
    assert _angle(frame.z_axis, truth[:3, 2]) < 2.0
    assert frame.confidence > 0.4 and frame.n_points > 100


def test_a_face_the_twin_calls_unseen_is_centred_on_the_real_face_unless_an_occluder_cuts_its_border():
    """The twin's pose says the sensor sees none of its patch (a grazing view a few degrees off): a real face whose
    borders nothing in front of it hides was seen whole and gives the centre; cut by an occluder in front, the
    part seen is not the whole face, and the pose's centre is kept along the axis it cuts."""
    from dataclasses import replace
    rng = np.random.default_rng(12)
    truth = frame_matrix([0.0, 0.0, 0.5], [0.0, 0.0, -1.0], [1, 0, 0])
    prior = truth.copy()
    prior[:3, 3] += [0.004, 0.0, 0.0]
    pts, nrm = _head(truth, 0.012, rng)
    labels = np.abs((pts - truth[:3, 3]) @ truth[:3, 2]) < 0.001
    unseen = dict(patch_seen_share=(0.0, 0.0), feature_size_xy_m=(0.024, 0.024))
    frame = fit_frame(replace(_registration(pts, nrm, labels, prior, extent=0.024), **unseen), "plane", FrameConfig())
    assert np.linalg.norm(np.array(frame.origin) - truth[:3, 3]) < 0.001
    # the face's +x half hidden by a plate 30 mm in front of it: only the -x half is seen
    keep = ~labels | (pts[:, 0] < 0.0)
    g = np.stack(np.meshgrid(np.linspace(0.0, 0.03, 25), np.linspace(-0.03, 0.03, 49)), -1).reshape(-1, 2)
    plate = np.column_stack([g * 0.47 / 0.5, np.full(len(g), 0.47)])
    pts2 = np.concatenate([pts[keep], plate])
    nrm2 = np.concatenate([nrm[keep], np.tile([0.0, 0.0, -1.0], (len(plate), 1))])
    lab2 = np.r_[labels[keep], np.zeros(len(plate), bool)]
    frame = fit_frame(replace(_registration(pts2, nrm2, lab2, prior, extent=0.024), **unseen), "plane", FrameConfig())
    assert abs(frame.origin[0] - prior[0, 3]) < 0.001               # the pose's centre across the cut
