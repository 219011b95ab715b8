"""The simulated depth camera: points on the mesh in the sensor frame, sensor errors as configured,
viewpoints that see the feature, and demo captures of variants with their ground-truth frames."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from twinframe.core.errors import ConfigError
from twinframe.tasks.shapes import catalog as shapes
from twinframe.tasks.simulate.capture import (
    CaptureConfig,
    look_at,
    look_at_object2camera,
    make_demo_capture,
    simulate_capture,
    simulate_capture_parts,
    twin_feature_from_shape,
)


def _box_in_front(distance=0.5):
    box = trimesh.creation.box(extents=(0.1, 0.08, 0.06))
    return box, look_at(np.array([0.0, 0.0, -distance]), np.zeros(3), np.array([0.0, -1.0, 0.0]))


def test_noise_free_capture_lies_on_the_seen_face_in_the_sensor_frame():
    box, o2c = _box_in_front()
    cfg = CaptureConfig(noise_m=0.0, dropout=0.0, outlier_fraction=0.0, resolution_px=(160, 120))
    cloud = simulate_capture(box, o2c, cfg)
    assert len(cloud.points) > 500
    np.testing.assert_allclose(cloud.points[:, 2], 0.5 - 0.03, atol=1e-5)     # the face toward the camera
    assert np.abs(cloud.points[:, 0]).max() <= 0.05 + 1e-6 and np.abs(cloud.points[:, 1]).max() <= 0.04 + 1e-6


def test_noise_dropout_outliers_and_determinism():
    box, o2c = _box_in_front()
    base = CaptureConfig(noise_m=0.0, dropout=0.0, outlier_fraction=0.0, resolution_px=(160, 120))
    n0 = len(simulate_capture(box, o2c, base).points)
    cfg = base.model_copy(update={"noise_m": 0.002, "dropout": 0.2, "outlier_fraction": 0.05, "seed": 7})
    cloud, part = simulate_capture_parts(box, o2c, cfg)
    on_object = part >= 0
    assert abs(on_object.sum() / n0 - 0.8) < 0.05
    assert abs((~on_object).sum() - 0.05 * on_object.sum()) <= 1
    assert 0.0015 < np.std(cloud.points[on_object, 2]) < 0.0025
    again = simulate_capture(box, o2c, cfg)
    np.testing.assert_array_equal(cloud.points, again.points)


def test_look_at_puts_the_target_on_the_optical_axis():
    T = look_at(np.array([0.3, -0.2, 0.5]), np.array([0.0, 0.05, 0.0]), np.array([0.0, 0.0, 1.0]))
    R = T[:3, :3]
    np.testing.assert_allclose(R @ R.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) > 0.999
    p = T @ np.array([0.0, 0.05, 0.0, 1.0])
    np.testing.assert_allclose(p[:2], 0.0, atol=1e-12)
    assert p[2] > 0
    up_in_image = R @ np.array([0.0, 0.0, 1.0])
    assert up_in_image[1] < 0                                               # world up is image up (-y)


def test_chosen_viewpoint_sees_the_feature():
    obj = shapes.make_object("mug")
    gt = obj.features["bottom"]
    o2c = look_at_object2camera(obj, gt.feature2object, np.random.default_rng(0), CaptureConfig())
    z_cam = o2c[:3, :3] @ gt.feature2object[:3, 2]
    origin_cam = o2c @ gt.feature2object[:, 3]
    assert z_cam @ (-origin_cam[:3]) > 0                                    # the bottom faces the sensor


def test_demo_capture_is_a_variant_with_its_truth_frame_on_the_points():
    cfg = CaptureConfig(resolution_px=(320, 240))
    cloud, truth = make_demo_capture("hammer", "striking_face", 3, cfg)
    again, truth2 = make_demo_capture("hammer", "striking_face", 3, cfg)
    np.testing.assert_array_equal(cloud.points, again.points)
    assert truth == truth2 and truth.feature_type == "plane" and truth.extent_m > 0
    origin = np.array(truth.origin)
    assert np.linalg.norm(cloud.points - origin, axis=1).min() < 0.003
    assert np.dot(truth.z_axis, -origin) > 0                                 # the face looks at the sensor
    other, _ = make_demo_capture("hammer", "striking_face", 4, cfg)
    assert len(other.points) != len(cloud.points)
    with pytest.raises(ConfigError, match="'hamer'"):
        make_demo_capture("hamer", "striking_face", 0, cfg)
    with pytest.raises(ConfigError, match="'claw'"):
        make_demo_capture("hammer", "claw", 0, cfg)


def test_twin_feature_labels_the_seen_patch_like_depth_lift_or_the_whole_part():
    obj = shapes.make_object("hammer")
    gt = obj.features["striking_face"]
    part = twin_feature_from_shape(obj, "striking_face", label="part")
    np.testing.assert_array_equal(part.mesh.part, (obj.part == gt.part).astype(int))
    twin = twin_feature_from_shape(obj, "striking_face", view_tilt_deg=40.0)
    assert len(twin.feature_points) > 20 and twin.feature_type == "plane"
    d = (twin.feature_points - gt.feature2object[:3, 3]) @ gt.feature2object[:3, 2]
    assert np.percentile(np.abs(d), 50) < 5e-4                              # mostly on the striking face
    labelled = twin.mesh.vertices[twin.mesh.part == 1]
    assert len(twin.mesh.vertices) > len(obj.vertices)                     # subdivided as depth-lift does
    assert np.linalg.norm(labelled - gt.feature2object[:3, 3], axis=1).max() < 0.03
