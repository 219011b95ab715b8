"""reconstruct (depth-lift): the chosen mask lifted onto the tool mesh, labels and points in the twin's frame."""
import numpy as np
import open3d as o3d
import pytest

from tests.tasks.feature_fixtures import twins_for
from twinframe.core.artifacts import CandidateScore, Masks, Scores, TwinFeature
from twinframe.core.errors import PipelineError
from twinframe.flows.pipelines.slots import default_backend
from twinframe.tasks.models.offline.depth_lift import tool_mesh
from twinframe.tasks.raycast import raycasting_scene
from twinframe.tasks.reconstruct import ReconstructConfig, reconstruct

HAMMER = ("hammer", "nail", "striking_face")


def _scores(chosen, ftype="plane"):
    return Scores(candidates=[CandidateScore(view=i, score=0.5, reason="t") for i in range(4)], chosen=chosen,
                  backend="t", feature_type=ftype)


def _feature_part_distance(twins, pts_tool):
    """Distance of twin-frame points to the feature part's surface in the scene."""
    T = np.asarray(twins.scene.tool2scene)
    pts = pts_tool @ T[:3, :3].T + T[:3, 3]
    mesh = twins.scene_mesh
    keep = np.all(mesh.part[mesh.faces] == twins.scene.feature_part, axis=1)
    scene = raycasting_scene(mesh.vertices, mesh.faces[keep])
    return scene.compute_distance(o3d.core.Tensor(pts.astype(np.float32))).numpy()


def test_lifted_points_and_labels_sit_on_the_feature_part_in_the_twin_frame():
    twins = twins_for(*HAMMER)
    masks = Masks(tuple(v.part_id == twins.scene.feature_part for v in twins.views), ("",) * 4, "t")
    feat = reconstruct(twins, masks, _scores(1), ReconstructConfig(), default_backend('reconstruct'))
    assert feat.view == 1 and feat.feature_type == "plane" and feat.backend == "depth-lift"
    assert np.mean(_feature_part_distance(twins, feat.feature_points) < 1e-3) > 0.99
    labelled = feat.mesh.vertices[feat.mesh.part == 1]
    assert len(labelled) >= 10 and set(np.unique(feat.mesh.part)) == {0, 1}
    assert np.mean(_feature_part_distance(twins, labelled) < 4e-3) > 0.95
    v, _ = tool_mesh(twins)
    assert len(feat.mesh.vertices) >= len(v), "the tool only (subdivided), no target vertices"
    assert np.ptp(feat.mesh.vertices, axis=0).max() < 0.5


def test_points_off_the_tool_are_dropped():
    twins = twins_for(*HAMMER)
    fp = twins.scene.feature_part
    masks = Masks(tuple((v.part_id == fp) | np.isin(v.part_id, twins.scene.target_parts) for v in twins.views),
                  ("",) * 4, "t")
    feat = reconstruct(twins, masks, _scores(0), ReconstructConfig(), default_backend('reconstruct'))
    assert np.mean(_feature_part_distance(twins, feat.feature_points) < 2.5e-3) > 0.97


def test_twin_feature_round_trips_through_ply():
    twins = twins_for(*HAMMER)
    masks = Masks(tuple(v.part_id == twins.scene.feature_part for v in twins.views), ("",) * 4, "t")
    feat = reconstruct(twins, masks, _scores(2), ReconstructConfig(), default_backend('reconstruct'))
    back = TwinFeature.from_parts(feat.parts())
    assert np.allclose(back.feature_points, feat.feature_points) and np.array_equal(back.mesh.part, feat.mesh.part)


def test_a_chosen_view_without_a_mask_is_a_clear_error():
    twins = twins_for(*HAMMER)
    masks = Masks((None,) * 4, ("no box for view 0: hidden",) * 4, "t")
    with pytest.raises(PipelineError, match="chosen view 0 has no mask"):
        reconstruct(twins, masks, _scores(0), ReconstructConfig(), default_backend('reconstruct'))
