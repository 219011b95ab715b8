"""Alignment machinery: pose hypotheses from viewing directions, and a batched two-sided similarity ICP.

A hypothesis is a similarity twin2cloud: x = s R p + t. The two-sided cost matches every real
point to the twin's surface and every twin point the sensor would see under the hypothesis to the
real cloud, so a partial view can neither shrink the twin into itself (scale collapse) nor leave
twin surface floating where the sensor saw nothing. Hypotheses are solved side by side in numpy.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from twinframe.core.geometry import basis_across
from twinframe.core.lazy import lazy_import

spatial = lazy_import("scipy.spatial")
o3d = lazy_import("open3d")          # loaded on first use: cached runs never pay for it


@dataclass
class Poses:
    """H similarity transforms: s (H,), R (H, 3, 3), t (H, 3); twin2cloud x = s R p + t."""

    s: np.ndarray
    R: np.ndarray
    t: np.ndarray

    def matrices(self) -> np.ndarray:
        """(H, 4, 4) twin2cloud matrices."""
        T = np.tile(np.eye(4), (len(self.s), 1, 1))
        T[:, :3, :3] = self.s[:, None, None] * self.R
        T[:, :3, 3] = self.t
        return T

    def take(self, idx) -> "Poses":
        idx = np.atleast_1d(idx)
        return Poses(self.s[idx].copy(), self.R[idx].copy(), self.t[idx].copy())

    def concat(self, other: "Poses") -> "Poses":
        return Poses(np.concatenate([self.s, other.s]), np.concatenate([self.R, other.R]),
                     np.concatenate([self.t, other.t]))


@dataclass(frozen=True)
class Side:
    """One side of the matching: points (N, 3), normals (N, 3) and a KD-tree over the points."""

    points: np.ndarray
    normals: np.ndarray
    tree: spatial.cKDTree

    @classmethod
    def of(cls, points: np.ndarray, normals: np.ndarray) -> "Side":
        return cls(points, normals, spatial.cKDTree(points))


def view_hypotheses(twin: Side, scene, cloud: Side, n_views: int, n_rolls: int) -> tuple[Poses, np.ndarray, np.ndarray]:
    """Poses that put each of n_views viewing directions of the twin toward the sensor, at n_rolls rolls,
    scaled so the twin's seen silhouette spreads like the cloud's and centred on the cloud.
    Returns the poses, per pose its view index, and (V, N) which twin points each view sees."""
    views = fibonacci(n_views)
    size = float(np.linalg.norm(np.ptp(twin.points, axis=0)))
    vis = ortho_visible(scene, twin.points, twin.normals, views, size)          # (V, N)
    w = np.clip(twin.normals @ views.T, 0.0, None).T * vis                      # projected area weights
    q_mean = cloud.points.mean(0)
    u_c = -q_mean / np.linalg.norm(q_mean)
    e1, e2 = basis_across(u_c)
    q2 = (cloud.points - q_mean) @ np.stack([e1, e2], 1)
    spread_c = float(np.trace(np.cov(q2.T)))
    s_all, R_all, t_all, view_of = [], [], [], []
    rolls = [_axis_angle(u_c, roll) for roll in np.arange(n_rolls) * 2 * np.pi / n_rolls]   # the same for every view
    for k, v in enumerate(views):
        wk = w[k]
        if wk.sum() <= 0:
            continue
        m = (wk[:, None] * twin.points).sum(0) / wk.sum()
        f1, f2 = basis_across(v)
        p2 = (twin.points - m) @ np.stack([f1, f2], 1)
        spread_t = float((wk * (p2 ** 2).sum(1)).sum() / wk.sum())
        s = np.sqrt(spread_c / max(spread_t, 1e-12))
        R0 = np.stack([e1, e2, u_c], 1) @ np.stack([f1, f2, v], 1).T
        for turn in rolls:
            R = turn @ R0
            s_all.append(s)
            R_all.append(R)
            t_all.append(q_mean - s * R @ m)
            view_of.append(k)
    return Poses(np.array(s_all), np.array(R_all), np.array(t_all)), np.array(view_of), vis


def soft_agreement(poses: Poses, twin: Side, scene, cloud: Side, sigma_m: float) -> np.ndarray:
    """(H,) sharp two-sided score: fit^2 * cover, fit the mean Gaussian kernel of the real points' distances
    to the twin, cover that of the distances to the cloud of the twin points the sensor would return,
    weighted by how surely it would (the real object is another variant and the sensor drops grazing
    returns, so an unexplained real point weighs more than an unmatched twin point)."""
    H = len(poses.s)
    w = camera_weights(poses, scene, twin.points, twin.normals)
    vis = w > 0
    X = poses.s[:, None, None] * np.matmul(twin.points, poses.R.transpose(0, 2, 1)) + poses.t[:, None]
    d1 = np.full(vis.shape, np.inf)
    d1[vis], _ = query(cloud.tree, X[vis])
    cover = (w * np.exp(-0.5 * (d1 / sigma_m) ** 2)).sum(1) / np.maximum(w.sum(1), 1e-9)
    Y = np.matmul(cloud.points[None] - poses.t[:, None], poses.R) / poses.s[:, None, None]
    d2, _ = query(twin.tree, Y.reshape(-1, 3))
    fit = np.exp(-0.5 * (d2.reshape(H, -1) * poses.s[:, None] / sigma_m) ** 2).mean(1)
    return fit * fit * cover


def with_flips(poses: Poses, twin_points: np.ndarray) -> Poses:
    """Each pose followed by its three half-turns about the twin's principal axes through its centroid
    (the symmetric twins of a pose: the other end of a hammer head, a mug upside down)."""
    c = twin_points.mean(0)
    axes = np.linalg.eigh(np.cov((twin_points - c).T))[1].T
    s, R, t = [], [], []
    for i in range(len(poses.s)):
        s.append(poses.s[i])
        R.append(poses.R[i])
        t.append(poses.t[i])
        for a in axes:
            F = 2.0 * np.outer(a, a) - np.eye(3)                 # half-turn about a
            s.append(poses.s[i])
            R.append(poses.R[i] @ F)
            t.append(poses.t[i] + poses.s[i] * poses.R[i] @ (c - F @ c))
    return Poses(np.array(s), np.array(R), np.array(t))


def distinct_best(poses: Poses, scores: np.ndarray, k: int, min_angle_deg: float = 20.0) -> np.ndarray:
    """Indices of up to k best-scoring poses, each at least min_angle_deg away in rotation from the others."""
    order = np.argsort(-scores, kind="stable")
    picked: list[int] = []
    cos_min = np.cos(np.radians(min_angle_deg))
    for i in order:
        if all((np.trace(poses.R[i].T @ poses.R[j]) - 1) / 2 < cos_min for j in picked):
            picked.append(int(i))
            if len(picked) == k:
                break
    return np.array(picked)


def two_sided_icp(poses: Poses, twin: Side, scene, cloud: Side, sigmas: list[float], *, twin_weight: float = 0.5,
                  point_weight: float = 0.0, allow_scale: bool = True, visibility_every: int = 4,
                  prior: Poses | None = None, prior_weight: float = 0.0) -> Poses:
    """Refine each pose by robust Gauss-Newton on the two-sided point-to-plane cost, one step per sigma (m).

    `prior` with prior_weight > 0 pulls each pose toward the given one (used for local refinement).
    """
    s, R, t = poses.s.copy(), poses.R.copy(), poses.t.copy()
    H = len(s)
    pivot = cloud.points.mean(0)
    vis = None
    for it, sigma in enumerate(sigmas):
        if vis is None or it % visibility_every == 0:
            vis_w = camera_weights(Poses(s, R, t), scene, twin.points, twin.normals)
            vis = vis_w > 0
        X = s[:, None, None] * np.matmul(twin.points, R.transpose(0, 2, 1)) + t[:, None]          # (H, Nt, 3)
        d1 = np.full(vis.shape, np.inf)
        j1 = np.zeros(vis.shape, np.int64)
        d1[vis], j1[vis] = query(cloud.tree, X[vis])
        A1, b1 = _normal_eqs(X, cloud.points[j1], cloud.normals[j1], pivot, vis_w * _gm(d1, sigma), point_weight)
        Y = np.matmul(cloud.points[None] - t[:, None], R) / s[:, None, None]   # twin frame
        d2, j2 = query(twin.tree, Y.reshape(-1, 3))
        j2 = j2.reshape(H, -1)
        Xp = s[:, None, None] * np.matmul(twin.points[j2], R.transpose(0, 2, 1)) + t[:, None]
        Np = np.matmul(twin.normals[j2], R.transpose(0, 2, 1))
        w2 = _gm(d2.reshape(H, -1) * s[:, None], sigma)
        A2, b2 = _normal_eqs(Xp, np.broadcast_to(cloud.points, Xp.shape), Np, pivot, w2, point_weight)
        n1 = np.maximum(vis_w.sum(1), 1.0)[:, None, None]
        n2 = float(len(cloud.points))
        A = twin_weight * A1 / n1 + (1 - twin_weight) * A2 / n2
        b = twin_weight * b1 / n1[:, :, 0] + (1 - twin_weight) * b2 / n2
        if prior is not None and prior_weight > 0:
            A, b = _add_prior(A, b, Poses(s, R, t), prior, pivot, prior_weight)
        if not allow_scale:
            A[:, 0, :] = 0.0
            A[:, :, 0] = 0.0
            A[:, 0, 0] = 1.0
            b[:, 0] = 0.0
        A = A + 1e-4 * np.einsum("hii->hi", A).mean(1)[:, None, None] * np.eye(7) + 1e-12 * np.eye(7)
        delta = -np.linalg.solve(A, b[..., None])[..., 0]
        ds = np.clip(delta[:, 0], -0.1, 0.1)
        E = _rotvecs(delta[:, 1:4])
        R = np.einsum("hij,hjk->hik", E, R)
        t = (1 + ds)[:, None] * np.einsum("hij,hj->hi", E, t - pivot) + pivot + delta[:, 4:7]
        s = s * (1 + ds)
    return Poses(s, R, t)


def agreement(poses: Poses, twin: Side, scene, cloud: Side, inlier_m: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Per pose: fitness (fraction of real points within inlier_m of the twin), coverage (fraction of the
    twin points the sensor would see that have a real point within inlier_m) and the inlier RMSE (m)."""
    H = len(poses.s)
    vis = camera_visible(poses, scene, twin.points, twin.normals)
    X = poses.s[:, None, None] * np.matmul(twin.points, poses.R.transpose(0, 2, 1)) + poses.t[:, None]
    d1, _ = query(cloud.tree, X.reshape(-1, 3))
    ok1 = (d1.reshape(H, -1) < inlier_m) & vis
    coverage = ok1.sum(1) / np.maximum(vis.sum(1), 1)
    Y = np.matmul(cloud.points[None] - poses.t[:, None], poses.R) / poses.s[:, None, None]
    d2, _ = query(twin.tree, Y.reshape(-1, 3))
    d2 = d2.reshape(H, -1) * poses.s[:, None]
    ok2 = d2 < inlier_m
    fitness = ok2.mean(1)
    rmse = np.sqrt((np.where(ok2, d2, 0.0) ** 2).sum(1) / np.maximum(ok2.sum(1), 1))
    return fitness, coverage, rmse


def camera_visible(poses: Poses, scene, points: np.ndarray, normals: np.ndarray, tol_m: float = 0.0015,
                   grazing_cos: float = 0.15) -> np.ndarray:
    """(H, N) bool: twin points (twin frame) that a sensor at the cloud's origin would see under each pose:
    unoccluded and facing it less obliquely than acos(grazing_cos) (depth sensors lose grazing returns)."""
    H, N = len(poses.s), len(points)
    cam = -np.einsum("hji,hj->hi", poses.R, poses.t) / poses.s[:, None]                  # sensor in twin frame
    d = points[None] - cam[:, None]                                                       # (H, N, 3)
    dist = np.sqrt(_dot3(d, d))
    facing = _dot3(normals[None], d) < -grazing_cos * dist
    rays = np.concatenate([np.broadcast_to(cam[:, None], d.shape), d / dist[..., None]], -1).reshape(-1, 6)
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy().reshape(H, N)
    return facing & (hit >= dist - tol_m / poses.s[:, None])


def camera_weights(poses: Poses, scene, points: np.ndarray, normals: np.ndarray, tol_m: float = 0.0015,
                   grazing_cos: float = 0.15, full_cos: float = 0.5) -> np.ndarray:
    """(H, N) in [0, 1]: how surely the sensor returns each twin point under each pose: 0 when occluded or
    seen beyond acos(grazing_cos), rising to 1 at acos(full_cos) (returns thin out at grazing angles)."""
    H, N = len(poses.s), len(points)
    cam = -np.einsum("hji,hj->hi", poses.R, poses.t) / poses.s[:, None]
    d = points[None] - cam[:, None]
    dist = np.sqrt(_dot3(d, d))
    cos = -_dot3(normals[None], d) / dist
    ramp = np.clip((cos - grazing_cos) / (full_cos - grazing_cos), 0.0, 1.0)
    rays = np.concatenate([np.broadcast_to(cam[:, None], d.shape), d / dist[..., None]], -1).reshape(-1, 6)
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy().reshape(H, N)
    return ramp * (hit >= dist - tol_m / poses.s[:, None])


def ortho_visible(scene, points: np.ndarray, normals: np.ndarray, views: np.ndarray, size_m: float) -> np.ndarray:
    """(V, N) bool: points seen by an orthographic camera looking from each view direction (twin frame)."""
    far = 2.0 * size_m + 0.1
    facing = (normals @ views.T).T > 0.05
    origins = points[None] + views[:, None] * far
    rays = np.concatenate([origins, np.broadcast_to(-views[:, None], origins.shape)], -1).reshape(-1, 6)
    hit = scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))["t_hit"].numpy().reshape(len(views), -1)
    return facing & (hit >= far - 0.001)


def query(tree: spatial.cKDTree, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest neighbours of (N, 3) points; threads only pay off for large queries."""
    return tree.query(points, workers=-1 if len(points) > 40000 else 1)


def fibonacci(n: int) -> np.ndarray:
    """(n, 3) nearly uniform unit vectors."""
    i = np.arange(n) + 0.5
    phi = np.arccos(1 - 2 * i / n)
    theta = np.pi * (1 + 5 ** 0.5) * i
    return np.stack([np.cos(theta) * np.sin(phi), np.sin(theta) * np.sin(phi), np.cos(phi)], axis=1)


def _normal_eqs(X, Q, N, pivot, w, point_weight):
    """Gauss-Newton normal equations (H, 7, 7), (H, 7) of point-to-plane plus a little point-to-point."""
    rel = X - pivot
    r = _dot3(X - Q, N)
    J = np.empty(rel.shape[:-1] + (7,))                                                  # (H, N, 7)
    J[..., 0] = _dot3(rel, N)
    J[..., 1:4] = _cross3(rel, N)
    J[..., 4:7] = N
    Jw = J * w[..., None]
    A = np.matmul(Jw.transpose(0, 2, 1), J)
    b = (Jw * r[..., None]).sum(1)
    if point_weight > 0:
        H, n = w.shape
        e = (X - Q).reshape(H, 3 * n)
        # rows for the 3 axes: d(x)/d[ds, w, t] = [rel, -[rel]x, I]
        Jx = np.zeros((H, n, 3, 7))
        Jx[..., 0] = rel
        Jx[..., 0, 2], Jx[..., 0, 3] = rel[..., 2], -rel[..., 1]
        Jx[..., 1, 1], Jx[..., 1, 3] = -rel[..., 2], rel[..., 0]
        Jx[..., 2, 1], Jx[..., 2, 2] = rel[..., 1], -rel[..., 0]
        Jx[..., 0, 4] = Jx[..., 1, 5] = Jx[..., 2, 6] = 1.0
        Jx = Jx.reshape(H, 3 * n, 7)
        wp = np.repeat(point_weight * w, 3, axis=1)
        Jxw = Jx * wp[..., None]
        A = A + np.matmul(Jxw.transpose(0, 2, 1), Jx)
        b = b + (Jxw * e[..., None]).sum(1)
    return A, b


def _add_prior(A, b, cur: Poses, prior: Poses, pivot, weight):
    """Pull toward `prior`: residuals on log-scale, rotation vector and translation of the pivot."""
    H = len(cur.s)
    rel_R = np.einsum("hij,hkj->hik", prior.R, cur.R)            # prior R cur^T
    rv = np.array([_log_rot(M) for M in rel_R])
    p_cur = cur.s[:, None] * np.einsum("hij,j->hi", cur.R, np.zeros(3)) + cur.t - pivot
    p_pri = prior.t - pivot
    r = np.concatenate([np.log(cur.s / prior.s)[:, None], -rv, p_cur - p_pri], 1)
    A = A + weight * np.eye(7)[None].repeat(H, 0)
    b = b + weight * r
    return A, b


def _gm(d, sigma):
    return 1.0 / (1.0 + (d / sigma) ** 2) ** 2


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    return _rotvec(np.asarray(axis, float) / np.linalg.norm(axis) * angle)


def _dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(a * b).sum(-1) over a last axis of 3, the same bits (numpy adds three terms in order), without the
    slow reduction over a short axis: the normal equations call it on every hypothesis's points."""
    return a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1] + a[..., 2] * b[..., 2]


def _cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """np.cross(a, b) of (..., 3) arrays, the same bits, without np.cross's axis juggling."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _rotvecs(W: np.ndarray) -> np.ndarray:
    """(H, 3, 3) rotations of the rotation vectors W (H, 3): [_rotvec(w) for w in W] in one pass, the same
    bits (the angle by the same dot product, K K by the same matrix product)."""
    th = np.sqrt(np.matmul(W[:, None, :], W[:, :, None])[:, 0, 0])
    small = th < 1e-12
    k = W / np.where(small, 1.0, th)[:, None]
    K = np.zeros((len(W), 3, 3))
    K[:, 0, 1], K[:, 0, 2] = -k[:, 2], k[:, 1]
    K[:, 1, 0], K[:, 1, 2] = k[:, 2], -k[:, 0]
    K[:, 2, 0], K[:, 2, 1] = -k[:, 1], k[:, 0]
    E = np.eye(3) + np.sin(th)[:, None, None] * K + np.matmul((1 - np.cos(th))[:, None, None] * K, K)
    E[small] = np.eye(3)
    return E


def _rotvec(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    if th < 1e-12:
        return np.eye(3)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def _log_rot(M: np.ndarray) -> np.ndarray:
    c = np.clip((np.trace(M) - 1) / 2, -1.0, 1.0)
    th = np.arccos(c)
    if th < 1e-9:
        return np.zeros(3)
    v = np.array([M[2, 1] - M[1, 2], M[0, 2] - M[2, 0], M[1, 0] - M[0, 1]])
    return v * th / (2 * np.sin(th)) if np.sin(th) > 1e-6 else v * 0.5
