"""A picture of what the isolate stage saw: the scene from the sensor, the support plane, each object in its own
colour with its number and score, the chosen one outlined, and a caption saying how it was chosen."""
from __future__ import annotations

import numpy as np

from twinframe.core.artifacts import Picture
from twinframe.core.lazy import lazy_import
from twinframe.tasks.pictures.frame import splat

cv2 = lazy_import("cv2")                # loaded on first use: cached runs never pay for it

PANEL_PX = 560
_PLANE = np.array([205, 205, 210], np.float64)
_OTHER = np.array([150, 150, 150], np.float64)
_CHOSEN = np.array([255, 120, 20], np.float64)
_PALETTE = np.array([(66, 133, 244), (52, 168, 83), (171, 71, 188), (0, 172, 193), (124, 179, 66),
                     (121, 85, 72), (233, 30, 99), (63, 81, 181)], np.float64)


def isolation_picture(isolation, sensor2cloud=None) -> Picture:
    """(PANEL_PX + 48, PANEL_PX, 3) uint8 RGB: the working cloud as the sensor saw it, coloured by label."""
    scene = isolation.scene
    summary = isolation.summary
    pts = np.asarray(scene.points, np.float64)
    labels = np.asarray(scene.labels) if scene.labels is not None else -np.ones(len(pts), np.int64)
    S = np.eye(4) if sensor2cloud is None else np.asarray(sensor2cloud, np.float64)
    inv = np.linalg.inv(S)
    cam = pts @ inv[:3, :3].T + inv[:3, 3]
    img = np.full((PANEL_PX, PANEL_PX, 3), 255, np.uint8)
    chosen = summary.get("chosen")
    if len(cam):
        z = np.maximum(cam[:, 2], 1e-6)
        uv = cam[:, :2] / z[:, None]
        lo, hi = np.percentile(uv, 1, axis=0), np.percentile(uv, 99, axis=0)
        centre, half = 0.5 * (lo + hi), max(float(np.max(hi - lo)) * 0.55, 1e-6)
        px = (uv - centre) / half * (PANEL_PX * 0.48) + PANEL_PX / 2
        colour = np.tile(_OTHER, (len(pts), 1))
        colour[labels == 0] = _PLANE
        for k in np.unique(labels[labels > 0]):
            colour[labels == k] = _CHOSEN if k == chosen else _PALETTE[(int(k) - 1) % len(_PALETTE)]
        splat(img, px, z, colour, 1 if len(pts) > 30000 else 2)
        for c in summary.get("clusters", []):
            sel = labels == c["id"]
            if not sel.any():
                continue
            q = px[sel]
            x0, y0 = np.percentile(q, 1, axis=0).astype(int)
            x1, y1 = np.percentile(q, 99, axis=0).astype(int)
            is_chosen = c["id"] == chosen
            rgb = (230, 90, 0) if is_chosen else (90, 90, 90)
            cv2.rectangle(img, (x0 - 4, y0 - 4), (x1 + 4, y1 + 4), rgb, 2 if is_chosen else 1, cv2.LINE_AA)
            score = f" {c['score']:.2f}" if "score" in c else ""
            if "length_m" in c:                # the length the twin fitted onto it gives it, against the tool's range
                score += f" {c['length_m'] * 100:.0f} cm"
            cv2.putText(img, f"#{c['id']}{score}{' chosen' if is_chosen else ''}", (x0 - 4, max(y0 - 10, 14)),
                        cv2.FONT_HERSHEY_SIMPLEX, 0.5, rgb, 1, cv2.LINE_AA)
    cv2.putText(img, "sensor view: support plane grey, objects in colour", (10, 20), cv2.FONT_HERSHEY_SIMPLEX,
                0.5, (60, 60, 60), 1, cv2.LINE_AA)
    caption = np.full((48, PANEL_PX, 3), 255, np.uint8)
    if summary.get("passthrough"):
        text = "no support plane: the cloud passed through unchanged"
    else:
        text = f"{len(summary.get('clusters', []))} objects on the plane; #{chosen} by {summary.get('method', '')}"
    cv2.putText(caption, text, (10, 20), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (30, 30, 30), 1, cv2.LINE_AA)
    cv2.putText(caption, f"pick: {summary.get('pick', 'auto')}", (10, 40), cv2.FONT_HERSHEY_SIMPLEX, 0.45,
                (80, 80, 80), 1, cv2.LINE_AA)
    return Picture(np.ascontiguousarray(np.concatenate([img, caption], axis=0)), "isolate")


