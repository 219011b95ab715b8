"""score (geometric-quality): every candidate scored with a reason, the cleanest chosen, none -> clear error."""
import numpy as np
import pytest

from tests.tasks.feature_fixtures import spec_for, twins_for
from twinframe.core.artifacts import Masks, Scores
from twinframe.core.errors import PipelineError
from twinframe.flows.pipelines.slots import default_backend
from twinframe.tasks.score import ScoreConfig, score

HAMMER = ("hammer", "nail", "striking_face")


def _part_masks(twins, parts_per_view):
    return Masks(tuple(None if parts is None else np.isin(v.part_id, parts)
                       for v, parts in zip(twins.views, parts_per_view)),
                 tuple("test" for _ in twins.views), "test")


def test_the_clean_feature_mask_beats_one_that_spills_onto_the_head():
    twins = twins_for(*HAMMER)
    face = twins.scene.feature_part
    head = next(k for k, v in twins.scene.part_names.items() if v == "head")
    masks = _part_masks(twins, [[face, head], [face, head], [face], [face, head]])
    out = score(twins, masks, spec_for(*HAMMER), ScoreConfig(), default_backend('score'))
    assert out.chosen == 2 and out.feature_type == "plane" and out.backend == "geometric-quality"
    assert len(out.candidates) == 4
    for c in out.candidates:
        assert 0 <= c.score <= 1 and c.reason and set(c.components) >= {"flatness", "fill", "facing", "agreement"}


def test_a_view_without_a_mask_scores_lowest_and_keeps_its_reason():
    twins = twins_for(*HAMMER)
    face = twins.scene.feature_part
    masks = Masks(tuple(None if i == 1 else v.part_id == face for i, v in enumerate(twins.views)),
                  ("ok", "no box for view 1: hidden", "ok", "ok"), "test")
    out = score(twins, masks, spec_for(*HAMMER), ScoreConfig(), default_backend('score'))
    assert out.candidates[1].score == 0.0 and "hidden" in out.candidates[1].reason
    assert out.candidates[1].score == min(c.score for c in out.candidates) and out.chosen != 1


def test_edges_prefer_a_thin_strip_over_the_whole_blade():
    key = ("knife", "bread", "cutting_edge")
    twins = twins_for(*key)
    edge = twins.scene.feature_part
    blade = next(k for k, v in twins.scene.part_names.items() if v == "blade")
    masks = _part_masks(twins, [[edge, blade], [edge], [edge, blade], [edge, blade]])
    out = score(twins, masks, spec_for(*key), ScoreConfig(), default_backend('score'))
    assert out.chosen == 1
    assert out.candidates[1].components["linearity"] > max(out.candidates[k].components["linearity"] for k in (0, 2, 3))


def test_no_mask_at_all_is_a_pipeline_error_with_the_reasons():
    twins = twins_for(*HAMMER)
    masks = Masks((None,) * 4, tuple(f"no box for view {i}: hidden" for i in range(4)), "grabcut")
    with pytest.raises(PipelineError, match="none of the 4 twin views has a mask.*view 2: no box"):
        score(twins, masks, spec_for(*HAMMER), ScoreConfig(), default_backend('score'))


def test_scores_round_trip_with_their_feature_type():
    twins = twins_for(*HAMMER)
    out = score(twins, _part_masks(twins, [[twins.scene.feature_part]] * 4), spec_for(*HAMMER), ScoreConfig(), default_backend('score'))
    assert Scores.from_parts(out.parts()) == out


def test_a_mask_mostly_off_the_twins_feature_part_scores_zero_and_another_view_is_chosen():
    # GrabCut from the box of a thin rim or a hidden bottom can spread over the body; such a mask is not the
    # feature, however flat or well filled it is
    twins = twins_for(*HAMMER)
    face = twins.scene.feature_part
    head = next(k for k, v in twins.scene.part_names.items() if v == "head")
    masks = _part_masks(twins, [[head], [face], [head], [head]])
    out = score(twins, masks, spec_for(*HAMMER), ScoreConfig(), default_backend('score'))
    assert out.chosen == 1
    for k in (0, 2, 3):
        assert out.candidates[k].score == 0.0 and "0% of the mask lies on the twin's feature part" in \
            out.candidates[k].reason
    with pytest.raises(PipelineError, match=r"min_score.*stages.score.min_on_feature"):
        score(twins, _part_masks(twins, [[head]] * 4), spec_for(*HAMMER), ScoreConfig(), default_backend('score'))
