"""A round vessel's bottom seen at a grazing angle: the labels fall mostly on the foot of the wall, yet the
twin's feature frame is the bottom across the vessel's axis (the face with the most labels is a wall sliver)."""
from __future__ import annotations

import numpy as np
import pytest
import trimesh

from twinframe.core.artifacts import Mesh, TwinFeature
from twinframe.tasks.shapes import catalog as shapes


def _wall_foot_labelled(category: str, key: str, seed: int) -> tuple[TwinFeature, np.ndarray]:
    """The vessel's twin with its labels on a band of the wall next to the feature's end, on one side only
    (what a mask of the bottom lifts to when the camera sees the bottom edge-on), and the true feature2object."""
    obj = shapes.make_object(category, shapes.sample_params(category, np.random.default_rng(seed), (0.9, 1.1), 0.2))
    gt = np.asarray(obj.features[key].feature2object, np.float64)
    v, f = trimesh.remesh.subdivide_to_size(np.asarray(obj.vertices, np.float64), np.asarray(obj.faces, np.int64),
                                            max_edge=0.004, max_iter=12)
    rel = v - gt[:3, 3]
    height = -(rel @ gt[:3, 2])                       # how far into the vessel from the feature's plane
    side = rel @ gt[:3, 0]
    radius = float(np.percentile(np.linalg.norm(rel - np.outer(rel @ gt[:3, 2], gt[:3, 2]), axis=1), 95))
    band = (height > 0.0005) & (height < 0.007) & (side < -0.6 * radius)
    labels = band.astype(np.int64)
    return TwinFeature(Mesh(v, np.asarray(f, np.int64), labels), v[band], "plane", view=-1, backend="shapes"), gt


@pytest.mark.parametrize("category", ["cup", "glass", "mug"])
def test_a_bottom_labelled_on_its_wall_foot_is_the_bottom_on_the_axis(category):
    from twinframe.tasks.register.twin_frame import complete_feature
    twin, gt = _wall_foot_labelled(category, "bottom", 1)
    T, extent, region = complete_feature(twin)
    assert np.degrees(np.arccos(np.clip(T[:3, 2] @ gt[:3, 2], -1, 1))) < 3.0
    assert np.linalg.norm(T[:3, 3] - gt[:3, 3]) < 0.004
    footprint = np.ptp(region - region.mean(0), axis=0)
    assert sorted(footprint)[1] > 0.7 * sorted(footprint)[2]          # round, not a sliver of the wall


def test_a_face_across_no_axis_is_left_alone():
    from twinframe.tasks.frame_axis import end_face
    rng = np.random.default_rng(0)
    pts = rng.uniform(-0.05, 0.05, (2000, 3)) * [1.0, 0.3, 0.1]     # a box-like blob: no axis of revolution
    nrm = rng.normal(size=(2000, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    assert end_face(pts, nrm, pts[:50], np.array([1.0, 0.0, 0.0]), 0.1) is None
