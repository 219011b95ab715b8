"""The procedural wheel pictures: deterministic, and their truth matches what is drawn."""
import numpy as np

from twinframe.tasks.simulate.wheel_images import RYB12, WheelImageParams, random_params, render_wheel


def test_same_params_same_pixels():
    rng = np.random.default_rng(5)
    p = random_params(rng)
    a, ta = render_wheel(p)
    b, tb = render_wheel(p)
    assert np.array_equal(a, b) and ta == tb
    assert a.shape == (p.height, p.width, 3) and a.dtype == np.uint8


def test_truth_angles_point_at_the_drawn_colours():
    p = WheelImageParams(rotation_deg=37.0, borders=False)
    img, truth = render_wheel(p)
    palette = dict(RYB12)
    for name, (ang, quad) in truth.colours.items():
        r = 0.6 * p.radius_px
        x = p.centre_px[0] + r * np.cos(np.radians(ang))
        y = p.centre_px[1] - r * np.sin(np.radians(ang))
        assert np.abs(img[int(y), int(x)].astype(int) - palette[name]).max() <= 2, name
    assert truth.quadrant("yellow") == "upper_left"                 # 135 + 37 = 172 deg
    assert "yellow-orange" in truth.unambiguous(10) and "yellow" not in truth.unambiguous(10)


def test_random_params_stay_inside_the_picture():
    rng = np.random.default_rng(0)
    for _ in range(50):
        p = random_params(rng)
        assert p.radius_px <= p.centre_px[0] <= p.width - p.radius_px
        assert p.radius_px <= p.centre_px[1] <= p.height - p.radius_px
