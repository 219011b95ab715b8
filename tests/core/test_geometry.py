"""Frames from axes and the rigid check: orthonormal, right-handed, x the projection of the given x, and
scaled or reflected matrices refused."""
from __future__ import annotations

import numpy as np
import pytest

from twinframe.core.geometry import (
    basis_across,
    frame_from_axes,
    is_rigid,
    look_rotation,
    orthogonal_unit,
    perpendicular,
    require_rigid,
)

RNG = np.random.default_rng(0)
# random axes, x nearly along z, z along the x axis (the helper switch) and exactly along x
CASES = [(RNG.normal(size=3) * s, RNG.normal(size=3)) for s in (1e-3, 1.0, 50.0) for _ in range(100)]
CASES += [(z, 3.0 * z + 1e-12 * RNG.normal(size=3)) for z in RNG.normal(size=(20, 3))]
CASES += [((1.0, 0.0, 0.0), (0.0, 0.0, 1.0)), ((-1.0, 0.01, 0.0), (1.0, 0.0, 0.0)), ((0.0, 0.0, 2.0), (0.0, 0.0, -1.0))]


def _assert_rotation(R: np.ndarray) -> None:
    np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
    assert np.linalg.det(R) == pytest.approx(1.0, abs=1e-12)


def test_frame_from_axes_is_orthonormal_right_handed_with_z_along_z_and_x_the_projection_of_x():
    for z, x in CASES:
        origin = RNG.normal(size=3)
        T = frame_from_axes(origin, z, x)
        _assert_rotation(T[:3, :3])
        np.testing.assert_allclose(T[:3, 1], np.cross(T[:3, 2], T[:3, 0]), atol=1e-15)
        np.testing.assert_allclose(T[:3, 2], np.asarray(z) / np.linalg.norm(z), atol=1e-15)
        np.testing.assert_array_equal(T[3], [0, 0, 0, 1])
        np.testing.assert_array_equal(T[:3, 3], origin)
        zu = T[:3, 2]
        across = np.asarray(x, float) - (np.asarray(x, float) @ zu) * zu
        if np.linalg.norm(across) > 1e-6:             # x not along z: x is its normalised projection
            np.testing.assert_allclose(T[:3, 0], across / np.linalg.norm(across), atol=1e-12)


def test_frame_from_axes_keeps_a_unit_z_bit_for_bit_when_told_it_is_unit():
    z = np.linalg.eigh(np.cov(RNG.normal(size=(3, 30))))[1][:, 0]
    T = frame_from_axes(np.zeros(3), z, (1.0, 0.0, 0.0), z_is_unit=True)
    assert T[:3, 2].tobytes() == z.tobytes()


def test_orthogonal_unit_and_perpendicular_are_unit_and_across_z():
    for z, x in CASES:
        zu = np.asarray(z, float) / np.linalg.norm(z)
        for v in (orthogonal_unit(x, zu), perpendicular(zu)):
            assert np.linalg.norm(v) == pytest.approx(1.0, abs=1e-12)
            assert abs(v @ zu) < 1e-12
        e1, e2 = basis_across(zu)
        _assert_rotation(np.stack([e1, e2, zu], 1))


def test_look_rotation_looks_along_forward_with_image_up_near_up():
    for forward, up in CASES:
        R = look_rotation(forward, up)
        _assert_rotation(R)
        np.testing.assert_allclose(R[2], np.asarray(forward) / np.linalg.norm(forward), atol=1e-15)
        up_across = np.asarray(up, float) - (np.asarray(up, float) @ R[2]) * R[2]
        if np.linalg.norm(up_across) > 1e-3:         # OpenCV: y points down, so up projects onto -y
            assert R[1] @ up_across < 0 and abs(R[0] @ up_across) < 1e-9 * np.linalg.norm(up)


def _rigid(seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    T = np.eye(4)
    T[:3, :3], T[:3, 3] = q * np.sign(np.linalg.det(q)), rng.normal(size=3)
    return T


def test_is_rigid_accepts_rotations_and_refuses_scaled_reflected_sheared_or_malformed_matrices():
    for seed in range(50):
        T = _rigid(seed)
        assert is_rigid(T) and is_rigid(T.tolist()) and require_rigid(T) is T
        scaled, reflected, sheared, last_row = T.copy(), T.copy(), T.copy(), T.copy()
        scaled[:3, :3] *= 1.01
        reflected[:3, 0] *= -1.0
        sheared[0, 1] += 0.01
        last_row[3, 0] = 0.1
        for bad in (scaled, reflected, sheared, last_row, T[:3], np.full((4, 4), np.nan)):
            assert not is_rigid(bad)
            with pytest.raises(ValueError, match="rigid"):
                require_rigid(bad)
    assert not is_rigid([[1.0, 0.0], [0.0, 1.0, 0.0, 0.0]])     # ragged
