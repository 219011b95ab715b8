"""Affine refinement of the feature's neighbourhood: a real object of the same category has other proportions
(a wider mug, a longer shaft), which one scale cannot absorb; a two-sided affine ICP held near the global
similarity lets the neighbourhood stretch the way the real one does."""
from __future__ import annotations

import numpy as np

from twinframe.tasks.register.align import Poses, Side, camera_weights, query


def affine_icp(A: np.ndarray, t: np.ndarray, twin: Side, scene, cloud: Side, sigmas: list[float],
               prior_A: np.ndarray, prior_weight: float, twin_weight: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """Refine x = A p + t (A (3, 3), t (3,)) by robust Gauss-Newton on the two-sided point-to-plane cost,
    one step per sigma (m); prior_weight pulls A toward prior_A (relative deviation A prior_A^-1 - I)."""
    A, t = np.array(A, float), np.array(t, float)
    pivot = cloud.points.mean(0)
    prior_inv = np.linalg.inv(prior_A)
    w_vis = None
    for it, sigma in enumerate(sigmas):
        if w_vis is None or it % 4 == 0:
            w_vis = camera_weights(similar(A, t), scene, twin.points, twin.normals)[0]
        vis = w_vis > 0
        normal_map = np.linalg.inv(A).T
        X = twin.points[vis] @ A.T + t
        d1, j1 = query(cloud.tree, X)
        J1, r1, w1 = _rows(X, cloud.points[j1], cloud.normals[j1], pivot, w_vis[vis] * _gm(d1, sigma))
        Y = (cloud.points - t) @ np.linalg.inv(A).T
        _, j2 = query(twin.tree, Y)
        Xp = twin.points[j2] @ A.T + t
        Np = twin.normals[j2] @ normal_map.T
        Np /= np.linalg.norm(Np, axis=1, keepdims=True)
        d2 = np.linalg.norm(Xp - cloud.points, axis=1)
        J2, r2, w2 = _rows(Xp, cloud.points, Np, pivot, _gm(d2, sigma))
        H = twin_weight * (J1 * w1[:, None]).T @ J1 / max(w_vis[vis].sum(), 1.0) \
            + (1 - twin_weight) * (J2 * w2[:, None]).T @ J2 / len(cloud.points)
        b = twin_weight * (J1 * (w1 * r1)[:, None]).sum(0) / max(w_vis[vis].sum(), 1.0) \
            + (1 - twin_weight) * (J2 * (w2 * r2)[:, None]).sum(0) / len(cloud.points)
        dev = (A @ prior_inv - np.eye(3)).ravel()
        H[:9, :9] += prior_weight * np.eye(9)
        b[:9] += prior_weight * dev
        H += 1e-4 * np.trace(H) / 12.0 * np.eye(12) + 1e-12 * np.eye(12)
        delta = -np.linalg.solve(H, b)
        D = np.eye(3) + np.clip(delta[:9], -0.1, 0.1).reshape(3, 3)
        A = D @ A
        t = D @ (t - pivot) + pivot + delta[9:]
    return A, t


def affine_score(A: np.ndarray, t: np.ndarray, twin: Side, scene, cloud: Side, sigma_m: float) -> float:
    """Two-sided soft agreement fit^2 * cover of x = A p + t, as register_align.soft_agreement scores poses."""
    w = camera_weights(similar(A, t), scene, twin.points, twin.normals)[0]
    vis = w > 0
    d1 = np.full(len(w), np.inf)
    d1[vis], _ = query(cloud.tree, twin.points[vis] @ A.T + t)
    cover = float((w * np.exp(-0.5 * (d1 / sigma_m) ** 2)).sum() / max(w.sum(), 1e-9))
    Y = (cloud.points - t) @ np.linalg.inv(A).T
    _, j = query(twin.tree, Y)
    d2 = np.linalg.norm(twin.points[j] @ A.T + t - cloud.points, axis=1)
    fit = float(np.exp(-0.5 * (d2 / sigma_m) ** 2).mean())
    return fit * fit * cover


def similar(A: np.ndarray, t: np.ndarray) -> Poses:
    """The similarity nearest to x = A p + t (polar decomposition), for the sensor-visibility model."""
    u, sv, vt = np.linalg.svd(A)
    R = u @ vt
    if np.linalg.det(R) < 0:
        u[:, -1] *= -1
        R = u @ vt
    return Poses(np.array([float(np.cbrt(abs(np.linalg.det(A))))]), R[None], np.asarray(t, float)[None])


def _rows(X, Q, N, pivot, w):
    """Jacobian rows (n, 12) of r = (x - q) . n for x' = (I + dA)(x - pivot) + pivot + dt, residuals, weights."""
    rel = X - pivot
    J = np.concatenate([(N[:, :, None] * rel[:, None, :]).reshape(len(X), 9), N], axis=1)
    return J, ((X - Q) * N).sum(1), w


def _gm(d, sigma):
    return 1.0 / (1.0 + (d / sigma) ** 2) ** 2
