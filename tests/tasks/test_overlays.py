"""Overlays and the contact sheet: box in red, mask in blue, the chosen view framed."""
import numpy as np

from tests.tasks.feature_fixtures import spec_for, twins_for
from twinframe.core.artifacts import Picture
from twinframe.flows.pipelines.slots import default_backend
from twinframe.tasks.detect import DetectConfig, detect
from twinframe.tasks.pictures.overlays import contact_sheet, overlay
from twinframe.tasks.score import ScoreConfig, score
from twinframe.tasks.segment import SegmentConfig, segment

KEY = ("screwdriver", "screw", "tip")


def _run():
    twins = twins_for(*KEY)
    dets = detect(twins, spec_for(*KEY), DetectConfig(), default_backend('detect'))
    masks = segment(twins, dets, SegmentConfig(), default_backend('segment'))
    return twins, dets, masks, score(twins, masks, spec_for(*KEY), ScoreConfig(), default_backend('score'))


def test_overlay_draws_box_and_mask():
    twins, dets, masks, scores = _run()
    pic = overlay(twins.views[0], dets.boxes[0], masks.masks[0], scores.candidates[0])
    assert isinstance(pic, Picture) and pic.rgb.shape == twins.views[0].rgb.shape
    x0, y0, x1, y1 = (int(round(c)) for c in dets.boxes[0].box_xyxy)
    assert tuple(pic.rgb[y0, (x0 + x1) // 2]) == (220, 30, 30), "red box edge"
    m = masks.masks[0]
    assert np.mean(pic.rgb[m][:, 2].astype(int) - pic.rgb[m][:, 0]) > 20, "mask tinted blue"
    assert Picture.from_parts(pic.parts()).rgb.tobytes() == pic.rgb.tobytes()


def test_contact_sheet_holds_the_four_views_and_marks_the_chosen():
    twins, dets, masks, scores = _run()
    sheet = contact_sheet(twins, dets, masks, scores)
    h, w = twins.views[0].rgb.shape[:2]
    assert sheet.name == "contact_sheet" and sheet.rgb.shape[1] == 4 * w + 3 * 8 and sheet.rgb.shape[0] > h
    tile_x = scores.chosen * (w + 8)
    frame = sheet.rgb[sheet.rgb.shape[0] - 4, tile_x + 10: tile_x + w - 10]
    assert np.all(frame == (30, 170, 60)), "green frame around the chosen view"
