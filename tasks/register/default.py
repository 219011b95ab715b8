"""The default register method: view hypotheses, two-sided similarity ICP, symmetric flips, local refinement."""
from __future__ import annotations

from typing import Any

import numpy as np

from twinframe.tasks.register.affine import affine_icp, affine_score
from twinframe.tasks.register.align import (
    Poses,
    Side,
    camera_visible,
    distinct_best,
    soft_agreement,
    two_sided_icp,
    view_hypotheses,
    with_flips,
)
from twinframe.tasks.register.prep import PreparedCloud, downsample
from twinframe.tasks.register.tip import tip_support
from twinframe.tasks.register.twin import TwinSample


def align_default(tw: TwinSample, prepared: PreparedCloud, feature2twin: np.ndarray, extent_twin: float,
                  cfg, diag: list[dict[str, Any]], feature_type: str = "") -> tuple[Poses, np.ndarray]:
    """(global twin2cloud similarity, feature-neighbourhood twin2cloud (4, 4) affine); cfg is a RegisterConfig.

    1. every viewing direction of the twin at every roll, scaled to the cloud's silhouette, a few
       coarse ICP steps each on a handful of points, ranked by two-sided agreement;
    2. the best distinct ones at three scales, coarse two-sided ICP;
    3. the best few plus the half-turns of the best (symmetric twins), fine ICP, chosen by a sharp
       two-sided score with a small preference for poses under which the sensor sees the feature and, for a
       tip (feature_type "vertex"), for poses whose tip the real points bear out (tasks/register/tip.py);
    4. the feature's neighbourhood refined on its own, affinely (the real object's other proportions).
    """
    rng = np.random.default_rng(cfg.seed)
    vox = cfg.voxel_size_m
    twin_c = _subsample_side(tw.points, tw.normals, 800, rng)
    twin_f = _subsample_side(tw.points, tw.normals, 1600, rng)
    cp, cn = downsample(prepared.points, prepared.normals, 2.5 * vox)
    cloud_c = _subsample_side(cp, cn, 400, rng)
    cloud_f = _subsample_side(prepared.points, prepared.normals, 1200, rng)
    hyps, view_of, seen_by_view = view_hypotheses(twin_c, tw.scene, cloud_c, cfg.n_views, cfg.n_rolls)
    size_c = float(np.median(hyps.s)) * tw.size_m
    twin_q = _subsample_side(twin_c.points, twin_c.normals, 160, rng)
    cloud_q = _subsample_side(cloud_c.points, cloud_c.normals, 100, rng)
    hyps = two_sided_icp(hyps, twin_q, tw.scene, cloud_q, [0.06 * size_c, 0.04 * size_c, 0.03 * size_c],
                         visibility_every=3)
    quick = soft_agreement(hyps, twin_q, tw.scene, cloud_q, 0.02 * size_c)
    top = distinct_best(hyps, quick, cfg.n_candidates)
    seeds = hyps.take(np.repeat(top, 3))
    seeds.s = seeds.s * np.tile([1.0, 0.8, 1.25], len(top))
    cand = two_sided_icp(seeds, twin_c, tw.scene, cloud_c, list(np.geomspace(0.04 * size_c, 2.5 * vox, 9)))
    coarse_score = soft_agreement(cand, twin_c, tw.scene, cloud_c, 2.0 * vox)
    diag.append({"step": "coarse", "hypotheses": int(len(hyps.s)), "refined": int(len(cand.s)),
                 "best_score": float(coarse_score.max()), "scores": [float(x) for x in np.sort(coarse_score)[::-1]]})
    final_idx = distinct_best(cand, coarse_score, cfg.n_finalists, 10.0)
    flips = with_flips(cand.take(final_idx[0]), tw.points).take(np.arange(1, 4))   # the best's three half-turns
    finalists = cand.take(final_idx).concat(flips)
    fine = two_sided_icp(finalists, twin_f, tw.scene, cloud_f, list(np.geomspace(6.0 * vox, 1.2 * vox, 8)))
    fine_score = soft_agreement(fine, twin_f, tw.scene, cloud_f, 0.8 * vox)
    seen = feature_visibility(fine, tw)
    ranked = fine_score * (1.0 + cfg.feature_view_prior * seen)
    tip = np.ones(len(fine.s))
    if feature_type == "vertex" and cfg.tip_cue > 0:
        tip = tip_support(fine, tw.points, feature2twin, prepared.points, 2.0 * local_radius(extent_twin, tw.size_m))
        ranked = ranked * (1.0 - cfg.tip_cue + cfg.tip_cue * tip)
    best = int(np.argmax(ranked))
    rival = rival_share(fine, ranked, best, feature2twin, extent_twin)
    diag.append({"step": "fine", "finalists": int(len(fine.s)), "scores": [float(x) for x in fine_score],
                 "feature_seen": [float(x) for x in seen], "tip_support": [float(x) for x in tip], "chosen": best,
                 "scale": float(fine.s[best]), "rival_share": rival})
    global_pose = fine.take(best)
    if not cfg.local_refine:
        return global_pose, global_pose.matrices()[0]
    return global_pose, _local_refine(global_pose, tw, prepared, feature2twin, extent_twin, vox, cfg, diag)


def rival_share(poses: Poses, ranked: np.ndarray, best: int, feature2twin: np.ndarray, extent_twin: float,
                min_offset_m: float = 0.005, min_turn_deg: float = 10.0) -> float:
    """The best score of a pose that puts the feature elsewhere, as a share of the chosen pose's score (0 when
    every pose near the best agrees on the feature). A pose that scores about as well with the feature in
    another place (the other end of a drill, a cup upside down) leaves the choice a coin toss: the frame
    stage's confidence falls with this share. Poses that differ only by a turn about the feature's own
    axis (a round bottom, a rim) put the feature in the same place and are no rivals."""
    T = poses.matrices()
    o = T[:, :3, :3] @ feature2twin[:3, 3] + T[:, :3, 3]
    z = poses.R @ feature2twin[:3, 2]
    reach = max(min_offset_m, 0.15 * extent_twin * float(poses.s[best]))
    apart = (np.linalg.norm(o - o[best], axis=1) > reach) | (z @ z[best] < np.cos(np.radians(min_turn_deg)))
    if not apart.any() or ranked[best] <= 0:
        return 0.0
    return float(np.clip(ranked[apart].max() / ranked[best], 0.0, 1.0))


def feature_visibility(poses: Poses, tw: TwinSample) -> np.ndarray:
    """(H,) fraction of the twin's feature patch the sensor would see under each pose."""
    if not len(tw.patch_points):
        return np.zeros(len(poses.s))
    return camera_visible(poses, tw.scene, tw.patch_points, tw.patch_normals).mean(1)


def _local_refine(pose: Poses, tw: TwinSample, prepared: PreparedCloud, feature2twin: np.ndarray,
                  extent_twin: float, vox: float, cfg, diag: list[dict[str, Any]]) -> np.ndarray:
    """(4, 4) twin2cloud for the feature's neighbourhood: an affine two-sided ICP of that neighbourhood alone,
    held near the global similarity, kept when it agrees better with the real points there."""
    T = pose.matrices()[0]
    radius = local_radius(extent_twin, tw.size_m)
    centre = feature2twin[:3, 3]
    near_t = np.linalg.norm(tw.points - centre, axis=1) < radius
    centre_c = T[:3, :3] @ centre + T[:3, 3]
    near_c = np.linalg.norm(prepared.points - centre_c, axis=1) < pose.s[0] * radius + 2 * vox
    if near_t.sum() < 30 or near_c.sum() < 30:
        diag.append({"step": "local_refine", "skipped": "too few points near the feature",
                     "twin_points": int(near_t.sum()), "cloud_points": int(near_c.sum())})
        return T
    twin_l = Side.of(tw.points[near_t], tw.normals[near_t])
    cloud_l = Side.of(prepared.points[near_c], prepared.normals[near_c])
    sigmas = list(np.geomspace(0.3 * pose.s[0] * radius, 1.0 * vox, 8))
    A, t = affine_icp(T[:3, :3], T[:3, 3], twin_l, tw.scene, cloud_l, sigmas, T[:3, :3], cfg.local_stiffness)
    before = affine_score(T[:3, :3], T[:3, 3], twin_l, tw.scene, cloud_l, 0.8 * vox)
    after = affine_score(A, t, twin_l, tw.scene, cloud_l, 0.8 * vox)
    better = after >= before
    stretch = np.linalg.svd(A @ np.linalg.inv(T[:3, :3]), compute_uv=False)
    diag.append({"step": "local_refine", "twin_points": int(near_t.sum()), "cloud_points": int(near_c.sum()),
                 "score_before": before, "score_after": after, "kept": bool(better),
                 "stretch": [float(v) for v in stretch]})
    if not better:
        return T
    L = np.eye(4)
    L[:3, :3], L[:3, 3] = A, t
    return L


def local_radius(extent_twin: float, size_m: float) -> float:
    """Radius (twin metres) of the feature's neighbourhood that is refined on its own."""
    return float(np.clip(extent_twin, 0.03, 0.5 * size_m))


def _subsample_side(points: np.ndarray, normals: np.ndarray, n: int, rng: np.random.Generator) -> Side:
    if len(points) > n:
        idx = np.sort(rng.choice(len(points), n, replace=False))
        points, normals = points[idx], normals[idx]
    return Side.of(points, normals)
