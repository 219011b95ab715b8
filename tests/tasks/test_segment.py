"""segment (grabcut): one mask per box; missing or degenerate boxes give a reason, not a crash."""
import numpy as np
import pytest

from tests.tasks.feature_fixtures import spec_for, twins_for
from twinframe.core.artifacts import Camera, Detections, TwinScene, TwinSet, TwinView, ViewBox
from twinframe.flows.pipelines.slots import default_backend
from twinframe.tasks.detect import DetectConfig, detect
from twinframe.tasks.models.offline.grabcut import GrabCutSegmenter
from twinframe.tasks.segment import SegmentConfig, segment
from twinframe.tasks.simulate.ground_truth import mask_iou as iou


def _synthetic(n_views=4):
    """A red disc on a grey bar beside a blue block, on white: the disc is what the box asks for."""
    rng = np.random.default_rng(0)
    views = []
    for _ in range(n_views):
        img = np.full((120, 160, 3), 255, np.uint8)
        img[50:90, 20:140] = (120, 120, 125)
        img[20:60, 100:150] = (40, 60, 170)
        yy, xx = np.mgrid[:120, :160]
        disc = (yy - 70) ** 2 + (xx - 60) ** 2 < 18 ** 2
        img[disc] = (200, 40, 30)
        img = np.clip(img.astype(int) + rng.integers(-6, 7, img.shape), 0, 255).astype(np.uint8)
        cam = Camera(np.eye(3), np.eye(4), 160, 120)
        views.append(TwinView(img, cam))
    scene = TwinScene(tool="t", target="u", part_names={0: "a"}, tool_parts=[0], target_parts=[])
    return TwinSet(tuple(views), scene), disc


def test_grabcut_cuts_the_boxed_surface_from_its_neighbours():
    twins, disc = _synthetic(1)
    dets = Detections(query="q", boxes=[ViewBox(view=0, box_xyxy=(41, 51, 79, 89), confidence=1.0)])
    masks = segment(twins, dets, SegmentConfig(), default_backend('segment'))
    assert masks.backend == "grabcut"
    assert iou(masks.masks[0], disc) > 0.9


def test_missing_and_degenerate_boxes_get_reasons_not_errors():
    twins, _ = _synthetic(4)
    dets = Detections(query="q", boxes=[
        ViewBox(view=0, box_xyxy=None, reason="hidden: 3 px visible"),
        ViewBox(view=1, box_xyxy=(50, 50, 51, 90), confidence=0.5),             # one pixel wide
        ViewBox(view=2, box_xyxy=(400, 300, 500, 400), confidence=0.5),         # outside the image
        ViewBox(view=3, box_xyxy=(41, 51, 79, 89), confidence=0.9)])
    masks = segment(twins, dets, SegmentConfig(), default_backend('segment'))
    assert masks.masks[0] is None and "hidden: 3 px visible" in masks.reasons[0]
    assert masks.masks[1] is None and "degenerate box" in masks.reasons[1]
    assert masks.masks[2] is None and "degenerate box" in masks.reasons[2]
    assert masks.masks[3] is not None


def test_a_box_of_white_background_only_gives_no_mask():
    twins, _ = _synthetic(1)
    dets = Detections(query="q", boxes=[ViewBox(view=0, box_xyxy=(2, 2, 15, 15), confidence=0.5)])
    masks = segment(twins, dets, SegmentConfig(), default_backend('segment'))
    assert masks.masks[0] is None and "white background" in masks.reasons[0]


def test_min_mask_px_drops_tiny_masks():
    twins, _ = _synthetic(1)
    dets = Detections(query="q", boxes=[ViewBox(view=0, box_xyxy=(41, 51, 79, 89), confidence=1.0)])
    masks = segment(twins, dets, SegmentConfig(min_mask_px=100000), default_backend('segment'))
    assert masks.masks[0] is None and "min_mask_px" in masks.reasons[0]


@pytest.mark.parametrize("key", [("hammer", "nail", "striking_face"), ("mug", "table", "bottom"),
                                 ("screwdriver", "screw", "tip")])
def test_twin_masks_follow_the_feature_part(key):
    twins = twins_for(*key)
    masks = segment(twins, detect(twins, spec_for(*key), DetectConfig(), default_backend("detect")), SegmentConfig(),
                    GrabCutSegmenter(GrabCutSegmenter.Settings(iterations=4)))
    ious = [iou(m, v.part_id == twins.scene.feature_part) for m, v in zip(masks.masks, twins.views) if m is not None]
    assert len(ious) >= 3 and np.median(ious) > 0.8


def test_masks_are_deterministic():
    key = ("spatula", "pancake", "blade")
    twins = twins_for(*key)
    dets = detect(twins, spec_for(*key), DetectConfig(), default_backend('detect'))
    assert segment(twins, dets, SegmentConfig(), default_backend('segment')).parts() == segment(twins, dets, SegmentConfig(), default_backend('segment')).parts()
