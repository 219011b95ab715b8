"""Wheel geometry and the closed label set: answer validation, symmetric centroids, orientation."""
import math

import numpy as np
import pytest

from twinframe.core.errors import PipelineError
from twinframe.tasks.wheel import (
    NOT_RECOGNIZED,
    QUADRANT_LABELS,
    WheelConfig,
    normalize_quadrant,
    quadrant_axes,
    quadrant_centroid,
    quadrant_of_angle,
)


@pytest.mark.parametrize("answer,label", [
    ("upper_left", "upper_left"), ("Lower right", "lower_right"), ("the lower-left quadrant.", "lower_left"),
    ("TOP RIGHT", "upper_right"), ("Upper Left", "upper_left"), ("bottom_left", "lower_left"),
    ("middle", NOT_RECOGNIZED), ("left", NOT_RECOGNIZED), ("upper left or lower right", NOT_RECOGNIZED),
    ("", NOT_RECOGNIZED), ("1", NOT_RECOGNIZED)])
def test_answers_map_to_the_closed_label_set(answer, label):
    assert normalize_quadrant(answer) == label


def test_centroid_is_the_quarter_disc_centroid():
    wheel = WheelConfig(centre_base_m=(0.0, 0.0, 0.0), radius_m=0.1, normal_base=(0, 0, 1), up_base=(1, 0, 0))
    # Monte Carlo centroid of the upper-right quarter disc in the wheel's (right, up) coordinates
    rng = np.random.default_rng(0)
    pts = rng.uniform(0, 0.1, (400000, 2))
    pts = pts[np.hypot(pts[:, 0], pts[:, 1]) <= 0.1]
    assert np.allclose(pts.mean(0), 4 * 0.1 / (3 * math.pi), atol=5e-4)
    up, right, n = quadrant_axes(wheel)
    assert np.allclose(up, [1, 0, 0]) and np.allclose(right, [0, -1, 0]) and np.allclose(n, [0, 0, 1])
    c = quadrant_centroid("upper_right", wheel)
    k = 4 * 0.1 / (3 * math.pi)
    assert np.allclose(c, k * up + k * right)
    assert np.isclose(np.linalg.norm(c), 4 * math.sqrt(2) * 0.1 / (3 * math.pi))


def test_default_wheel_stands_in_front_of_the_arm():
    w = WheelConfig()
    cs = {lab: quadrant_centroid(lab, w) for lab in QUADRANT_LABELS}
    assert cs["upper_left"][2] > cs["lower_left"][2]              # upper is higher
    assert cs["upper_left"][1] > cs["upper_right"][1]             # left, seen from the arm, is +y
    assert np.allclose([c[0] for c in cs.values()], w.centre_base_m[0])   # all on the wheel's plane
    assert set(sum(w.quadrant_colours.values(), ())) >= {"yellow", "orange", "violet", "blue-green"}


def test_orientation_turns_the_quadrants_about_the_normal():
    base = dict(centre_base_m=(0.0, 0.0, 0.0), radius_m=0.1, normal_base=(0, 0, 1), up_base=(0, 1, 0))
    turned = quadrant_centroid("upper_right", WheelConfig(**base, orientation_deg=90))
    assert np.allclose(turned, quadrant_centroid("upper_left", WheelConfig(**base)))


def test_not_recognized_has_no_centroid():
    with pytest.raises(PipelineError, match="'not_recognized' is not one of upper_left"):
        quadrant_centroid(NOT_RECOGNIZED, WheelConfig())
    with pytest.raises(PipelineError, match="'middle'"):
        quadrant_centroid("middle", WheelConfig())


def test_quadrant_of_image_angles():
    assert quadrant_of_angle(45) == "upper_right" and quadrant_of_angle(135) == "upper_left"
    assert quadrant_of_angle(-100) == "lower_left" and quadrant_of_angle(359) == "lower_right"
    assert list(quadrant_of_angle(np.array([10, 190]))) == ["upper_right", "lower_left"]
