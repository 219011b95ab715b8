"""The axis of revolution fitted to points and normals, and the frame turned onto a vessel's real axis."""
import numpy as np

from twinframe.core.geometry import frame_from_axes
from twinframe.tasks.frame_axis import on_own_axis, revolution_axis


def _bowl_points(axis, centre, rng, n=3000, handle=0):
    """Points and normals of a bowl-like surface of revolution (radius grows with height) about `axis`."""
    h = rng.uniform(0.0, 0.07, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    r = 0.04 + 0.5 * h
    local = np.stack([r * np.cos(phi), r * np.sin(phi), h], 1)
    nl = np.stack([np.cos(phi), np.sin(phi), -0.5 * np.ones(n)], 1)
    nl /= np.linalg.norm(nl, axis=1, keepdims=True)
    if handle:                         # a lump that is not round: robust weights leave it out
        local = np.concatenate([local, rng.normal([0.09, 0, 0.03], 0.01, (handle, 3))])
        nl = np.concatenate([nl, rng.normal(0, 1, (handle, 3))])
        nl /= np.linalg.norm(nl, axis=1, keepdims=True)
    R = frame_from_axes(np.zeros(3), axis, np.array([1.0, 0, 0]) if abs(axis[0]) < 0.9 else np.array([0, 1.0, 0]))[:3, :3]
    return local @ R.T + centre, nl @ R.T


def test_the_axis_of_a_partial_noisy_bowl_with_a_lump_is_found():
    rng = np.random.default_rng(0)
    axis = np.array([0.3, -0.5, 0.8]) / np.linalg.norm([0.3, -0.5, 0.8])
    centre = np.array([0.05, 0.02, 0.6])
    P, N = _bowl_points(axis, centre, rng, handle=300)
    half = (P - centre) @ np.cross(axis, [1.0, 0, 0]) > -0.01        # one side seen, as by one sensor
    P, N = P[half] + rng.normal(0, 0.0005, (half.sum(), 3)), N[half]
    fit = revolution_axis(P, N)
    assert fit is not None
    assert np.degrees(np.arccos(abs(fit.direction @ axis))) < 2.0
    assert np.linalg.norm(np.cross(fit.point - centre, axis)) < 0.003
    F = frame_from_axes(centre, axis, np.cross(axis, [1.0, 0, 0]))
    assert on_own_axis(fit, F, 0.2)
    F_off = frame_from_axes(centre + 0.02 * np.cross(axis, [1.0, 0, 0]) / np.linalg.norm(np.cross(axis, [1.0, 0, 0])),
                            axis, np.cross(axis, [1.0, 0, 0]))
    assert not on_own_axis(fit, F_off, 0.2)                           # a feature off the axis is not the vessel's


def test_a_flat_patch_or_too_few_points_pin_no_axis():
    rng = np.random.default_rng(1)
    P = np.column_stack([rng.uniform(-0.05, 0.05, (500, 2)), np.zeros(500)])
    N = np.tile([0.0, 0.0, 1.0], (500, 1))
    fit = revolution_axis(P, N)
    assert fit is None or not on_own_axis(fit, np.eye(4), 0.1)         # any line along z fits a plane: not pinned
    assert revolution_axis(P[:10], N[:10]) is None
