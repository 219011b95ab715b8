"""The rim refits of the frame stage: an opening's rim circle and a hollow's rim plane, on the real points."""
from __future__ import annotations

import numpy as np

from twinframe.core.geometry import frame_from_axes
from twinframe.tasks.frame_rim import hollow_depth, refit_hollow, refit_rim, ring_radius


def _tilt(deg: float, about=(1.0, 0.0, 0.0)) -> np.ndarray:
    a = np.radians(deg)
    k = np.asarray(about) / np.linalg.norm(about)
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * K + (1 - np.cos(a)) * K @ K


def _cup(rng, radius=0.04, height=0.09, handle=True, n=6000) -> np.ndarray:
    """Points of an open cup (rim at z = height) seen from above and one side, with a flat handle at the rim's level."""
    t = rng.uniform(0, 2 * np.pi, n)
    z = rng.uniform(0, height, n)
    wall = np.stack([radius * np.cos(t), radius * np.sin(t), z], 1)
    r = np.sqrt(rng.uniform(0, 1, n // 3)) * (radius - 0.003)
    t2 = rng.uniform(0, 2 * np.pi, n // 3)
    floor = np.stack([r * np.cos(t2), r * np.sin(t2), np.full(len(r), 0.004)], 1)
    pts = [wall, floor]
    if handle:                                     # a measuring cup's handle, flush with the rim
        hx = rng.uniform(radius, radius + 0.08, 800)
        hy = rng.uniform(-0.008, 0.008, 800)
        pts.append(np.stack([hx, hy, np.full(800, height)], 1))
    return np.concatenate(pts) + rng.normal(0, 0.0007, (sum(len(p) for p in pts), 3))


def test_the_rim_circle_is_found_above_a_prior_too_low_and_beside_a_handle_at_its_level():
    rng = np.random.default_rng(1)
    pts = _cup(rng)
    prior = frame_from_axes(np.array([0.004, -0.003, 0.07]), np.array([0.0, 0.05, 1.0]), np.array([1.0, 0, 0]))
    rim = refit_rim(pts, prior, 0.036, 15.0)
    assert rim is not None
    assert np.linalg.norm(rim.origin - [0.0, 0.0, 0.09]) < 0.0015
    assert np.degrees(np.arccos(rim.z[2])) < 2.0
    assert abs(rim.radius_m - 0.04) < 0.002


def test_a_foot_ring_round_a_bottom_is_no_rim_though_the_prior_says_opening():
    rng = np.random.default_rng(5)
    wall = _cup(rng, handle=False)
    r = np.sqrt(rng.uniform(0, 1, 2000)) * 0.036
    t = rng.uniform(0, 2 * np.pi, 2000)
    bottom = np.stack([r * np.cos(t), r * np.sin(t), np.full(2000, 0.002)], 1)     # recessed 2 mm in its foot
    pts = np.concatenate([wall, bottom])
    upside_down = frame_from_axes(np.array([0.0, 0.0, 0.01]), np.array([0.0, 0.0, -1.0]), np.array([1.0, 0, 0]))
    assert refit_rim(pts, upside_down, 0.038, 15.0) is None
    right_way = frame_from_axes(np.array([0.0, 0.0, 0.085]), np.array([0.0, 0.0, 1.0]), np.array([1.0, 0, 0]))
    assert refit_rim(pts, right_way, 0.038, 15.0) is not None


def test_no_rim_is_claimed_where_nothing_round_of_that_size_is_seen():
    rng = np.random.default_rng(2)
    slab = np.stack([rng.uniform(-0.05, 0.05, 3000), rng.uniform(-0.01, 0.01, 3000), rng.normal(0, 0.0005, 3000)], 1)
    prior = frame_from_axes(np.zeros(3), np.array([0, 0, 1.0]), np.array([1.0, 0, 0]))
    assert refit_rim(slab, prior, 0.04, 15.0) is None


def test_a_ring_over_a_hollow_is_a_rim_and_a_foot_ring_or_a_disc_is_not():
    rng = np.random.default_rng(3)
    t = rng.uniform(0, 2 * np.pi, 2000)
    ring = np.stack([0.04 * np.cos(t), 0.04 * np.sin(t), np.zeros_like(t)], 1) * rng.uniform(0.95, 1.0, (2000, 1))
    F = np.eye(4)
    deep = np.stack([0.01 * np.cos(t), 0.01 * np.sin(t), np.full_like(t, -0.08)], 1)    # a mug's floor far below
    shallow = deep.copy()
    shallow[:, 2] = 0.003                                                            # a bottom recessed in its foot
    assert abs(ring_radius(ring, F, np.concatenate([ring, deep])) - 0.04) < 0.002
    assert ring_radius(ring, F, np.concatenate([ring, shallow])) == 0.0
    r = np.sqrt(rng.uniform(0, 1, 2000)) * 0.04
    disc = np.stack([r * np.cos(t), r * np.sin(t), np.zeros_like(t)], 1)
    assert ring_radius(disc, F, disc) == 0.0


def _scoop(rng, n=5000) -> tuple[np.ndarray, np.ndarray]:
    """A spoon's bowl (rim plane z = 0, 70 x 45 mm, 12 mm deep, centred at x = 0) and its handle along -x."""
    a, b, depth = 0.035, 0.0225, 0.012
    r = np.sqrt(rng.uniform(0, 1, n))
    t = rng.uniform(0, 2 * np.pi, n)
    u, v = a * r * np.cos(t), b * r * np.sin(t)
    bowl = np.stack([u, v, depth * (r ** 2 - 1.0)], 1)
    s = rng.uniform(0, 0.12, 1000)
    handle = np.stack([-a - s, rng.uniform(-0.006, 0.006, 1000), 0.25 * s], 1)
    return bowl, handle


def test_a_hollow_is_framed_at_its_rim_plane_from_a_tilted_prior():
    rng = np.random.default_rng(4)
    bowl, handle = _scoop(rng)
    assert hollow_depth(bowl, np.eye(4)) > 0.008
    flat = bowl.copy()
    flat[:, 2] = 0.0
    assert hollow_depth(flat, np.eye(4)) == 0.0
    R = _tilt(20.0)
    prior = np.eye(4)
    prior[:3, :3], prior[:3, 3] = R, [0.004, 0.002, -0.004]
    labelled = np.concatenate([bowl, handle[handle[:, 0] > -0.045]]) + rng.normal(0, 0.0007, (1, 3))
    fit = refit_hollow(labelled, prior, 30.0)
    assert fit is not None
    assert np.degrees(np.arccos(fit.z[2])) < 3.0
    assert np.linalg.norm(fit.origin) < 0.003
