"""The offline quadrant backend: colour names, the clean wheel, varied pictures, answers outside the wheel."""
import numpy as np
import pytest

from twinframe.tasks.models.offline.colour_quadrant import ColourQuadrant, parse_colour
from twinframe.tasks.simulate.wheel_images import WheelImageParams, random_params, render_wheel
from twinframe.tasks.wheel import NOT_RECOGNIZED, QUADRANT_LABELS


@pytest.mark.parametrize("request_text,colour", [
    ("point to the orange colour", "orange"), ("Point to the blue-green color", "blue-green"),
    ("where is blue green?", "blue-green"), ("show me BLUE", "blue"), ("the purple one", "violet"),
    ("teal please", "blue-green"), ("señala el color naranja", "orange"), ("yellow orange", "yellow-orange"),
    ("point somewhere nice", None)])
def test_colour_names_are_parsed_longest_first(request_text, colour):
    assert parse_colour(request_text) == colour


def test_clean_wheel_every_colour():
    img, truth = render_wheel(WheelImageParams())
    be = ColourQuadrant()
    for name in truth.colours:
        assert be.quadrant(img, f"point to the {name} colour") == truth.quadrant(name), name


def test_varied_pictures_mostly_right():
    rng = np.random.default_rng(123)
    be, right, n = ColourQuadrant(), 0, 0
    while n < 40:
        img, truth = render_wheel(random_params(rng, 320, 240))
        names = truth.unambiguous(12)
        if not names:
            continue
        name = names[int(rng.integers(len(names)))]
        ans = be.quadrant(img, f"point to the {name}")
        assert ans in QUADRANT_LABELS
        right += ans == truth.quadrant(name)
        n += 1
    assert right >= 38


def test_rotated_seed_wheel():
    img, truth = render_wheel(WheelImageParams(layout="quad4", rotation_deg=200.0, squash=0.85, cast_rgb=(1.2, 1.0, 0.8)))
    be = ColourQuadrant()
    for name in ("yellow", "orange", "purple", "blue-green"):
        assert be.quadrant(img, f"point to the {name} colour") == truth.quadrant(name)


def test_answers_outside_the_wheel_are_not_recognized():
    be = ColourQuadrant()
    img, _ = render_wheel(WheelImageParams(layout="quad4"))
    no_colour = be.analyse(img, "point to something")
    assert no_colour.label == NOT_RECOGNIZED and "no colour name" in no_colour.reason
    grey = np.full((240, 320, 3), 128, np.uint8)
    blank = be.analyse(grey, "point to the orange colour")
    assert blank.label == NOT_RECOGNIZED and ("wheel" in blank.reason or "coloured" in blank.reason)
    strict = ColourQuadrant(ColourQuadrant.Settings(max_hue_error_deg=10))
    green = strict.analyse(img, "point to the green colour")      # the seed's four colours hold no green
    assert green.label == NOT_RECOGNIZED and "looks green" in green.reason


def test_tinted_background_does_not_swap_neighbouring_warm_colours():
    # a yellowish table: grey world on it leaves a cast that the yellow anchor removes
    img, truth = render_wheel(WheelImageParams(background_rgb=(226, 232, 192), rotation_deg=-20.0, borders=False))
    be = ColourQuadrant()
    for name in ("yellow", "yellow-orange", "orange", "red-orange"):
        assert be.quadrant(img, f"point to the {name} colour") == truth.quadrant(name), name
