"""The household categories: every knowledge-base task has a procedural scene and a demo capture whose
truth frame follows the conventions of docs/design.md on the simulated points."""
from __future__ import annotations

import numpy as np
import pytest

from tests.tasks.demo_tasks import check_scene_config_and_truth, knowledge_tasks
from twinframe.tasks.shapes.catalog import make_object, sample_params

HOUSEHOLD = knowledge_tasks("household.yaml")


@pytest.mark.parametrize("task", HOUSEHOLD, ids=lambda t: t["id"])
def test_each_household_task_has_a_scene_a_demo_config_and_a_truth_frame(task):
    check_scene_config_and_truth(task)


@pytest.mark.parametrize("category, key, up", [("bowl", "opening", 1), ("bowl", "bottom", -1), ("cup", "opening", 1),
                                               ("glass", "bottom", -1), ("frying_pan", "cooking_surface", 1),
                                               ("plate", "serving_surface", 1), ("spoon", "scoop", 1),
                                               ("ladle", "scoop", 1)])
def test_vessel_and_flatware_frames_point_out_of_the_opening_or_surface_for_any_variant(category, key, up):
    rng = np.random.default_rng(5)
    for _ in range(4):
        obj = make_object(category, sample_params(category, rng, (0.8, 1.25), 0.2))
        T = obj.features[key].feature2object
        assert np.isclose(T[2, 2], up)                         # standing objects: z up or down
        top = obj.vertices[:, 2].max()
        if key in ("opening", "scoop"):                        # the rim's plane: nothing of the part above it
            assert np.isclose(obj.vertices[obj.part == obj.features[key].part][:, 2].max(), T[2, 3], atol=1e-6)
        elif key == "bottom":
            assert np.isclose(T[2, 3], obj.vertices[:, 2].min())
        else:                                                  # an inner surface lies below the rim
            assert T[2, 3] < top


def test_the_pitcher_spout_points_out_level_with_the_rim():
    obj = make_object("pitcher")
    T = obj.features["spout"].feature2object
    assert np.allclose(T[:3, 2], [1.0, 0.0, 0.0])                 # horizontal, out of the spout
    body = obj.vertices[obj.part == obj.part_id("pitcher_body")]
    assert np.isclose(T[2, 3], body[:, 2].max(), atol=1e-6)       # level with the rim
    assert T[0, 3] > body[:, 0].max()                             # beyond the body
