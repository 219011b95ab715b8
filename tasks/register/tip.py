"""Which pose puts a tip (a vertex feature) where the real points end: the tip cue of the hypothesis choice.

A twin of another make explains the real object's body about as well turned end for end (a drill's motor
housing, grip and battery look alike from either end; an impact driver's stubby collet gives the twin's
long chuck nothing to tell the ends apart by), and a single view even favours the turn that hides the
twin's unmatched end from the sensor. But a tip is the end of the real material along the tool's axis: the
frame stage refits it from the real points just behind it on that axis (tasks/frame.py), so a pose that
puts the tip in empty space, or deep inside the real object, cannot give a frame. This scores each pose
by that, from the real points alone.
"""
from __future__ import annotations

import numpy as np

from twinframe.tasks.register.align import Poses


def tip_support(poses: Poses, twin_points: np.ndarray, feature2twin: np.ndarray, cloud_points: np.ndarray,
                depth_m: float, min_points: int = 10) -> np.ndarray:
    """(H,) in [0, 1] per pose: how well the real points bear out the tip under it.

    The cylinder about the tip's axis has the radius of the twin's own material within depth_m (twin metres)
    behind its tip (scaled, with a margin for another make's thicker nose). Real points in it from depth_m
    behind the tip to half depth_m ahead of it (the real tool may be longer) support the tip, up to
    min_points; points farther ahead say the tip lies inside the object: as many as behind take it all."""
    o, z = feature2twin[:3, 3], feature2twin[:3, 2]
    rel = twin_points - o
    t = rel @ z
    lat = np.linalg.norm(rel - np.outer(t, z), axis=1)
    end = (t > -depth_m) & (t <= 1e-9)
    if end.sum() < 3:
        return np.ones(len(poses.s))
    radius = 1.25 * float(np.percentile(lat[end], 90))
    T = poses.matrices()
    out = np.ones(len(poses.s))
    for h in range(len(poses.s)):
        s = float(poses.s[h])
        tip = T[h, :3, :3] @ o + T[h, :3, 3]
        axis = poses.R[h] @ z
        r = cloud_points - tip
        d = r @ axis
        inside = np.linalg.norm(r - np.outer(d, axis), axis=1) < s * radius
        behind = int((inside & (d > -s * depth_m) & (d <= 0.5 * s * depth_m)).sum())
        ahead = int((inside & (d > 0.5 * s * depth_m)).sum())
        out[h] = min(1.0, behind / max(min_points, 1)) * max(0.0, 1.0 - ahead / max(behind, 1))
    return out
