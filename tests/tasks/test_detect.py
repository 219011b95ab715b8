"""detect (contact-geometry): boxes around the tool surface that meets the target, hidden views get a reason."""
import dataclasses

import numpy as np
import pytest

from tests.tasks.feature_fixtures import spec_for, twins_for
from twinframe.core.artifacts import Camera
from twinframe.core.errors import PipelineError
from twinframe.flows.pipelines.slots import default_backend
from twinframe.tasks.detect import DetectConfig, detect
from twinframe.tasks.models.offline.contact_geometry import ContactGeometryDetector
from twinframe.tasks.models.offline.procedural import look_at, render_views
from twinframe.tasks.twin import TwinConfig

HAMMER = ("hammer", "nail", "striking_face")


def test_boxes_hold_the_contact_part_in_every_view():
    twins = twins_for(*HAMMER)
    dets = detect(twins, spec_for(*HAMMER), DetectConfig(), default_backend('detect'))
    assert dets.backend == "contact-geometry" and dets.query == spec_for(*HAMMER).detection_query
    assert [b.view for b in dets.boxes] == [0, 1, 2, 3]
    for b, v in zip(dets.boxes, twins.views):
        assert b.box_xyxy is not None and 0 < b.confidence <= 1
        assert "face" in b.reason
        ys, xs = np.nonzero(v.part_id == twins.scene.feature_part)
        x0, y0, x1, y1 = b.box_xyxy
        assert x0 <= xs.min() and y0 <= ys.min() and x1 >= xs.max() + 1 and y1 >= ys.max() + 1
        assert (x1 - x0) <= (xs.max() - xs.min() + 1) + 8, "the box is tight around the region"


@pytest.mark.parametrize("key", [("mug", "table", "bottom"), ("mug", "bowl", "opening"),
                                 ("knife", "bread", "cutting_edge"), ("power_drill", "wood_board", "chuck_tip")])
def test_the_region_is_the_labelled_feature_part(key):
    twins = twins_for(*key)
    assert ContactGeometryDetector()._contact_part(twins.scene_mesh, twins.scene.tool_parts,
                                                   twins.scene.target_parts)[0] == twins.scene.feature_part


def test_a_hidden_view_gets_no_box_and_a_reason():
    twins = twins_for(*HAMMER)
    tool2scene = np.asarray(twins.scene.tool2scene)
    above = tool2scene[:3, 3] + np.array([0.05, 0.0, 0.6])             # looking down on the hammer's back
    v0 = twins.views[0].camera
    cam = Camera(v0.K, look_at(above, tool2scene[:3, 3]), v0.width, v0.height)
    hidden = render_views(twins, [cam], TwinConfig(image_size_px=256))[0]
    twins2 = dataclasses.replace(twins, views=twins.views[:3] + (hidden,))
    dets = detect(twins2, spec_for(*HAMMER), DetectConfig(), default_backend('detect'))
    assert dets.boxes[3].box_xyxy is None and dets.boxes[3].confidence == 0.0
    assert dets.boxes[3].reason.startswith("hidden")
    assert all(b.box_xyxy is not None for b in dets.boxes[:3])


def test_min_confidence_drops_weak_boxes_with_their_reason():
    dets = detect(twins_for(*HAMMER), spec_for(*HAMMER), DetectConfig(min_confidence=0.999), default_backend('detect'))
    assert all(b.box_xyxy is None for b in dets.boxes)
    assert all("min_confidence" in b.reason for b in dets.boxes)


def test_twins_without_a_scene_mesh_are_a_clear_error():
    twins = dataclasses.replace(twins_for(*HAMMER), scene_mesh=None)
    with pytest.raises(PipelineError, match="no scene mesh"):
        detect(twins, spec_for(*HAMMER), DetectConfig(), default_backend('detect'))
