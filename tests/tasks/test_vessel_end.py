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


def _thin_walled_cup(wall_m: float = 0.0012) -> tuple[TwinFeature, np.ndarray]:
    """A cup of another make than the families' (a thin wall, as a scanned paper or porcelain cup), labelled on
    the band of wall just inside its rim, all round but more on the far side (what the mask of the opening
    lifts to from a view into it), and the opening's true feature2object (rim centre, z up out of it)."""
    r, height = 0.04, 0.09
    tube = trimesh.creation.annulus(r_min=r - wall_m, r_max=r, height=height, sections=96)
    floor = trimesh.creation.cylinder(radius=r, height=0.004, sections=96)
    floor.apply_translation([0, 0, -height / 2 + 0.002])
    cup = trimesh.util.concatenate([tube, floor])
    v, f = trimesh.remesh.subdivide_to_size(cup.vertices, cup.faces, max_edge=0.004, max_iter=12)
    gt = np.eye(4)
    gt[2, 3] = height / 2
    depth = height / 2 - v[:, 2]
    lateral = np.linalg.norm(v[:, :2], axis=1)
    inside = lateral < r - wall_m / 2
    far = v[:, 0] > 0
    band = inside & (depth > 0.001) & (depth < np.where(far, 0.03, 0.008))
    return TwinFeature(Mesh(v, np.asarray(f, np.int64), band.astype(np.int64)), v[band], "plane", view=-1,
                       backend="user-mesh"), gt


def _inner_rim_labelled(category: str, seed: int) -> tuple[TwinFeature, np.ndarray]:
    """The vessel's twin labelled on the band of wall just inside its rim, all round but more on the far side
    (what the mask of the opening lifts to from a view into the vessel), and the opening's true feature2object."""
    obj = shapes.make_object(category, shapes.sample_params(category, np.random.default_rng(seed), (0.9, 1.1), 0.2))
    gt = np.asarray(obj.features["opening"].feature2object, np.float64)
    v, f = trimesh.remesh.subdivide_to_size(np.asarray(obj.vertices, np.float64), np.asarray(obj.faces, np.int64),
                                            max_edge=0.004, max_iter=12)
    rel = v - gt[:3, 3]
    depth = -(rel @ gt[:3, 2])                        # how far below the rim's plane
    lateral = np.linalg.norm(rel - np.outer(rel @ gt[:3, 2], gt[:3, 2]), axis=1)
    radial = rel - np.outer(rel @ gt[:3, 2], gt[:3, 2])
    facing_in = np.einsum("ij,ij->i", trimesh.Trimesh(v, f, process=False).vertex_normals, radial) < 0
    far = rel @ gt[:3, 0] > 0
    band = facing_in & (depth > 0.001) & (depth < np.where(far, 0.03, 0.008)) & (lateral > 0.5 * lateral.max())
    return TwinFeature(Mesh(v, np.asarray(f, np.int64), band.astype(np.int64)), v[band], "plane", view=-1,
                       backend="shapes"), gt


@pytest.mark.parametrize("make", ["cup", "mug", "thin-walled"])
def test_an_opening_labelled_inside_its_rim_is_the_opening_across_the_axis(make):
    """The face with most labels is a sliver of the inner wall; the opening lies across the axis at its end,
    also where the rim's top is too thin for the registration's sample of the twin to hold a face there."""
    from twinframe.tasks.register.twin import sample_twin
    from twinframe.tasks.register.twin_frame import complete_feature
    twin, gt = _thin_walled_cup() if make == "thin-walled" else _inner_rim_labelled(make, 2)
    T, extent, region = complete_feature(twin, sample_twin(twin, 0.0025, 0))     # as register samples it
    assert np.degrees(np.arccos(np.clip(T[:3, 2] @ gt[:3, 2], -1, 1))) < 3.0
    assert np.linalg.norm(T[:3, 3] - gt[:3, 3]) < 0.006


def test_labels_along_the_middle_of_a_wall_are_no_end():
    from twinframe.tasks.frame_axis import ring_end
    twin, gt = _inner_rim_labelled("mug", 2)
    v = np.asarray(twin.mesh.vertices)
    z = gt[:3, 2]
    h = (v - gt[:3, 3]) @ z
    middle = v[(h < -0.03) & (h > -0.05)]              # a ring of wall halfway down: no end of the vessel
    tri = trimesh.Trimesh(v, np.asarray(twin.mesh.faces), process=False)
    pts, face = trimesh.sample.sample_surface_even(tri, 6000, seed=0)
    assert ring_end(pts, tri.face_normals[face], middle, np.cross(z, [1.0, 0, 0])) is None


def test_an_opening_labelled_inside_its_rim_past_a_pouring_bottle_is_still_the_opening():
    """What pours into the vessel (a bottle's neck, its stream) hides an arc of the rim in the twin image: the
    labels go three quarters of the way round, and the opening is still the end across the axis."""
    from twinframe.tasks.register.twin import sample_twin
    from twinframe.tasks.register.twin_frame import complete_feature
    twin, gt = _inner_rim_labelled("mug", 2)
    v = np.asarray(twin.mesh.vertices)
    rel = v - gt[:3, 3]
    ang = np.degrees(np.arctan2(rel @ gt[:3, 1], rel @ gt[:3, 0]))
    kept = (np.asarray(twin.mesh.part) == 1) & (np.abs(ang - 90.0) > 35.0)       # a 70 deg arc hidden
    twin = TwinFeature(Mesh(v, np.asarray(twin.mesh.faces), kept.astype(np.int64)), v[kept], "plane", view=-1,
                       backend="shapes")
    T, extent, region = complete_feature(twin, sample_twin(twin, 0.0025, 0))
    assert np.degrees(np.arccos(np.clip(T[:3, 2] @ gt[:3, 2], -1, 1))) < 3.0
    assert np.linalg.norm(T[:3, 3] - gt[:3, 3]) < 0.006
