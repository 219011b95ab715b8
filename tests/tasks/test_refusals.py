"""Honest refusals: a request for a tool without a twin, and a frame below the confidence floor, fail
with a RefusalError that names what was asked, what is known and how to proceed."""
from __future__ import annotations

import numpy as np
import pytest

from twinframe.core.artifacts import FeatureFrame
from twinframe.core.errors import PipelineError, RefusalError
from twinframe.tasks.frame import FrameConfig
from twinframe.tasks.frame_gate import refuse_unsure, weigh_evidence
from twinframe.tasks.models.offline.knowledge import KnowledgeInterpreter

KB = """
tasks:
  - {id: mug_place, tool: mug, target: table, action: placing, feature: bottom, feature_key: bottom,
     feature_type: plane, examples: [put the mug on the table, set the mug down on the desk],
     image_prompt: p, detection_query: q}
  - {id: knife_cut, tool: knife, target: bread, action: cutting, feature: edge, feature_key: cutting_edge,
     feature_type: edge, examples: [cut the bread, slice the loaf], image_prompt: p, detection_query: q}
synonyms:
  table: [table, desk, counter]
  bread: [bread, loaf, cake]
objects:
  bowl: [bowl, salad bowl]
  plate: [plate]
  scissors: [scissors]
"""


@pytest.fixture(scope="module")
def backend(tmp_path_factory):
    folder = tmp_path_factory.mktemp("kb")
    (folder / "kb.yaml").write_text(KB)
    return KnowledgeInterpreter(KnowledgeInterpreter.Settings(path=folder))


@pytest.mark.parametrize("request_text, tool", [
    ("put the bowl on the table", "bowl"),              # the bowl stands where the mug would: not the mug task
    ("set the salad bowl down on the desk", "bowl"),
    ("cut the cake with scissors", "scissors"),         # the instrument is named after "with"
])
def test_a_request_for_a_tool_without_a_twin_is_refused_naming_it_and_the_known_tools(backend, request_text, tool):
    with pytest.raises(RefusalError) as e:
        backend.interpret(request_text)
    msg = str(e.value)
    assert f"'{tool}'" in msg and "the tools it knows: knife, mug" in msg
    assert "configs/knowledge/" in msg and "interpret backend" in msg        # how to proceed
    assert "`twin.mesh: PATH` with `twin.feature_points`" in msg             # or a twin mesh of one's own
    assert e.value.details["tool"] == tool and e.value.details["known_tools"] == ["knife", "mug"]
    assert isinstance(e.value, PipelineError) and e.value.exit_code == 1


@pytest.mark.parametrize("request_text, task_id", [
    ("put the mug on the table", "mug_place"),
    ("put the mug next to the bowl on the table", "mug_place"),   # the tool is named: the bowl is a place
    ("cut the bread on the plate", "knife_cut"),                 # after the target, a handled object is a place
    ("slice the loaf", "knife_cut"),                             # an implied tool is fine
])
def test_requests_that_name_the_tool_or_only_places_are_not_refused(backend, request_text, task_id):
    assert backend.interpret(request_text).task_id == task_id


def test_an_object_entry_is_ignored_once_a_task_uses_it_as_its_tool(tmp_path):
    (tmp_path / "kb.yaml").write_text(KB.replace("  bowl: [bowl, salad bowl]\n", "  mug: [mug]\n"))
    b = KnowledgeInterpreter(KnowledgeInterpreter.Settings(path=tmp_path))
    assert b.interpret("put the mug on the table").task_id == "mug_place"


def _frame(confidence: float) -> FeatureFrame:
    return FeatureFrame(feature_type="plane", origin=(0.0, 0.0, 0.5), x_axis=(1.0, 0.0, 0.0), y_axis=(0.0, 1.0, 0.0),
                        z_axis=(0.0, 0.0, 1.0), confidence=confidence, n_points=40, fit_residual_m=0.0012)


@pytest.mark.parametrize("confidence", np.random.default_rng(3).uniform(0.0, 1.0, 12).round(3))
def test_the_confidence_floor_refuses_below_and_keeps_at_or_above(confidence):
    floor = FrameConfig().min_confidence
    if confidence >= floor:
        assert refuse_unsure(_frame(confidence), floor, "striking face").confidence == confidence
        return
    with pytest.raises(RefusalError) as e:
        refuse_unsure(_frame(confidence), floor, "striking face")
    msg = str(e.value)
    assert f"confidence {confidence:.2f} < stages.frame.min_confidence {floor:.2f}" in msg
    assert "nothing is dispatched" in msg and "striking face" in msg
    d = e.value.details
    assert d["reason"] == "low_confidence" and d["min_confidence"] == floor
    assert d["refused_frame"]["confidence"] == pytest.approx(confidence)


def test_min_confidence_zero_refuses_nothing():
    assert refuse_unsure(_frame(0.0), 0.0).confidence == 0.0


def _reg(coverage=1.0, seen=(1.0, 1.0), ring=0.0, hollow=0.0):
    from types import SimpleNamespace
    return SimpleNamespace(feature_coverage=coverage, patch_seen_share=seen, feature_ring_m=ring, feature_hollow_m=hollow)


def test_a_frame_the_cloud_does_not_show_near_the_feature_is_refused():
    cfg = FrameConfig()
    weigh = lambda frame, reg: weigh_evidence(frame, reg, cfg.min_feature_coverage, cfg.unseen_face)   # noqa: E731
    sure = _frame(0.85)
    assert weigh(sure, _reg()).confidence == 0.85                     # the feature seen: nothing changes
    missing = weigh(sure, _reg(coverage=0.05))                           # its neighbourhood absent from the cloud
    with pytest.raises(RefusalError):
        refuse_unsure(missing, cfg.min_confidence)
    hidden = weigh(sure, _reg(seen=(0.0, 0.0)))                        # a face the pose turns away (upside down)
    with pytest.raises(RefusalError):
        refuse_unsure(hidden, cfg.min_confidence)
    rim = weigh(sure, _reg(seen=(0.0, 0.0), ring=0.03))                # a rim is judged by its own refit
    assert rim.confidence == 0.85


def test_a_face_the_twins_pose_hides_is_kept_when_the_real_points_show_it_facing_the_sensor():
    """The twin's pose predicts none of its patch seen (its own recess hides it at 70 deg), yet the cloud shows a
    face on the frame's plane facing the sensor: the gate keeps the frame. The same frame turned away from the
    sensor (a pose upside down: the cloud's normals point against its z) finds no such face and is refused."""
    from dataclasses import replace

    from twinframe.core.artifacts import PointCloud
    from twinframe.tasks.register.stage import Registration

    cfg = FrameConfig()
    rng = np.random.default_rng(5)
    r, a = 0.02 * np.sqrt(rng.random(600)), rng.uniform(0, 2 * np.pi, 600)
    face = np.stack([r * np.cos(a), r * np.sin(a), 0.5 + rng.normal(0, 0.0005, 600)], 1)
    cloud = PointCloud(face, np.tile([0.0, 0.0, -1.0], (600, 1)), None, np.ones(600, np.int32))
    reg = replace(Registration({}, 0.9, 0.001, cloud, "plane", 0.04, "default", ()),
                  patch_seen_share=(0.0, 0.0), feature_size_xy_m=(0.04, 0.04))
    facing = FeatureFrame(feature_type="plane", origin=(0.0, 0.0, 0.5), x_axis=(1.0, 0.0, 0.0),
                          y_axis=(0.0, -1.0, 0.0), z_axis=(0.0, 0.0, -1.0), confidence=0.7, n_points=600,
                          fit_residual_m=0.0005)
    kept = weigh_evidence(facing, reg, cfg.min_feature_coverage, cfg.unseen_face)
    assert refuse_unsure(kept, cfg.min_confidence).confidence == 0.7
    away = weigh_evidence(_frame(0.7), reg, cfg.min_feature_coverage, cfg.unseen_face)     # z (0, 0, 1)
    with pytest.raises(RefusalError):
        refuse_unsure(away, cfg.min_confidence)
