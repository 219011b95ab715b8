"""Frames and rotations built from axes, and the rigid-transform check (numpy only; lengths in metres)."""
from __future__ import annotations

import numpy as np

RIGID_MESSAGE = "must be a 4x4 rigid transform (rotation, translation, last row 0 0 0 1)"


def perpendicular(z) -> np.ndarray:
    """(3,) unit vector across unit `z`: z x (the x axis, or the y axis when z is near x)."""
    z = np.asarray(z, np.float64)
    helper = np.array([1.0, 0.0, 0.0]) if abs(z[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    e = np.cross(z, helper)
    return e / np.linalg.norm(e)


def basis_across(z) -> tuple[np.ndarray, np.ndarray]:
    """(e1, e2), unit vectors across unit `z` with (e1, e2, z) right-handed."""
    e1 = perpendicular(z)
    return e1, np.cross(z, e1)


def orthogonal_unit(v, z) -> np.ndarray:
    """(3,) the part of `v` across unit `z`, normalised; perpendicular(z) when v lies (nearly) along z."""
    z = np.asarray(z, np.float64)
    x = np.asarray(v, np.float64) - (np.asarray(v, np.float64) @ z) * z
    if np.linalg.norm(x) < 1e-9:
        return perpendicular(z)
    return x / np.linalg.norm(x)


def frame_from_axes(origin, z, x, *, z_is_unit: bool = False) -> np.ndarray:
    """(4, 4) right-handed frame at `origin` (3,): unit z along `z`, x the part of `x` across z, y = z x x.

    z_is_unit: `z` is unit already (an eigenvector, a column of a rigid frame) and is used as given,
    so that normalising it again cannot move its last bit.
    """
    z = np.asarray(z, np.float64)
    if not z_is_unit:
        z = z / np.linalg.norm(z)
    x = orthogonal_unit(x, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2], T[:3, 3] = x, np.cross(z, x), z, origin
    return T


def look_rotation(forward, up) -> np.ndarray:
    """(3, 3) rows x, y, z of a camera (OpenCV: x right, y down, z forward) looking along `forward`
    with image-up near `up`; any roll when up is (nearly) along forward."""
    z = np.asarray(forward, np.float64)
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.asarray(up, np.float64))
    x = perpendicular(z) if np.linalg.norm(x) < 1e-6 else x / np.linalg.norm(x)
    return np.stack([x, np.cross(z, x), z])


def is_rigid(T, atol: float = 1e-4) -> bool:
    """True for a (4, 4) rotation-and-translation: last row 0 0 0 1, rotation orthonormal within atol, det +1
    (a scaled, sheared or reflected matrix is not rigid)."""
    try:
        M = np.asarray(T, np.float64)
    except (TypeError, ValueError):          # ragged nested lists
        return False
    return bool(M.shape == (4, 4) and np.allclose(M[3], [0, 0, 0, 1])
                and np.allclose(M[:3, :3] @ M[:3, :3].T, np.eye(3), atol=atol) and np.linalg.det(M[:3, :3]) > 0)


def require_rigid(T):
    """`T` unchanged when is_rigid(T), else ValueError (what a pydantic validator reports)."""
    if not is_rigid(T):
        raise ValueError(RIGID_MESSAGE)
    return T
