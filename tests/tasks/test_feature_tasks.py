"""Every knowledge-base task through twin -> detect -> segment -> score -> reconstruct with the offline backends.

The chosen mask must cover the twin's labelled feature part (the part-id map is the ground truth) with IoU >= 0.7
and at least 95% of the lifted points must lie on that part.
"""
from pathlib import Path

import pytest
import yaml

from twinframe.core.artifacts import TaskSpec
from twinframe.flows.pipelines.slots import default_backend
from twinframe.tasks.detect import DetectConfig, detect
from twinframe.tasks.models.offline.knowledge import DEFAULT_KNOWLEDGE_DIR
from twinframe.tasks.reconstruct import ReconstructConfig, reconstruct
from twinframe.tasks.score import ScoreConfig, score
from twinframe.tasks.segment import SegmentConfig, segment
from twinframe.tasks.simulate.ground_truth import lifted_point_precision
from twinframe.tasks.simulate.ground_truth import mask_iou as iou
from twinframe.tasks.twin import TwinConfig, make_twins

# The folder the offline interpreter reads (package data), not a path guessed from the checkout: a knowledge
# base that moved or did not ship fails test_the_knowledge_base_is_present instead of leaving nothing to test.
KNOWLEDGE = Path(DEFAULT_KNOWLEDGE_DIR)


def _kb_tasks():
    tasks = []
    for f in sorted(KNOWLEDGE.glob("*.yaml")):
        tasks += (yaml.safe_load(f.read_text()) or {}).get("tasks", [])
    return tasks


# The scissors' blade edge is a narrow strip beside the rest of the blade in the same steel: GrabCut from its box
# takes in the blade round it (IoU about 0.5). Known; the task's flow is not dependable yet (docs/design.md).
_NOT_YET = {"scissors_cut"}


@pytest.mark.parametrize("task", [pytest.param(t, marks=pytest.mark.xfail(reason="scissors edge mask IoU ~0.5"))
                                  if t["id"] in _NOT_YET else t for t in _kb_tasks()], ids=lambda t: t["id"])
def test_knowledge_base_task_finds_its_feature_on_the_twin(task):
    spec = TaskSpec(request=task["examples"][0], task_id=task["id"], tool=task["tool"], target=task["target"],
                    action=task["action"], feature=task["feature"], feature_key=task["feature_key"],
                    feature_type=task["feature_type"], image_prompt=task["image_prompt"],
                    detection_query=task["detection_query"])
    twins = make_twins(spec, TwinConfig(seed=1, image_size_px=384), default_backend('twin'))
    dets = detect(twins, spec, DetectConfig(), default_backend('detect'))
    masks = segment(twins, dets, SegmentConfig(), default_backend('segment'))
    scores = score(twins, masks, spec, ScoreConfig(), default_backend('score'))
    feat = reconstruct(twins, masks, scores, ReconstructConfig(), default_backend('reconstruct'))
    fp = twins.scene.feature_part
    chosen = twins.views[scores.chosen]
    assert iou(masks.masks[scores.chosen], chosen.part_id == fp) >= 0.7
    assert lifted_point_precision(twins, feat) >= 0.95


def test_the_knowledge_base_is_present():
    assert KNOWLEDGE.is_dir(), f"the knowledge base {KNOWLEDGE} is missing"
    tasks = _kb_tasks()
    assert len(tasks) >= 9
    ids = [t["id"] for t in tasks]
    assert len(set(ids)) == len(ids) and {"hammer_nail", "mug_place"} <= set(ids)
