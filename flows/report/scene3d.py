"""The registration as an interactive 3D view: real cloud, aligned twin, labelled feature points, frame axes.

The figure is plain plotly JSON (traces and a layout), built here without importing plotly's Python
side, and drawn by the plotly.js that the page embeds. Clouds are downsampled with a seeded generator
so a page stays small and the same run always gives the same page.
"""
from __future__ import annotations

from typing import Optional

import numpy as np

MAX_CLOUD_POINTS = 6000
MAX_TWIN_POINTS = 2500


def registration_figure(reg, twin_feature=None, frame=None) -> dict:
    """{"data": [...], "layout": {...}} for plotly.newPlot; coordinates in metres, the cloud's frame."""
    cloud = reg.labelled_cloud
    pts = np.asarray(cloud.points, np.float64)
    labels = np.asarray(cloud.labels) if cloud.labels is not None else np.zeros(len(pts), int)
    rng = np.random.default_rng(0)
    traces = []
    rest, feat = pts[labels == 0], pts[labels != 0]
    traces.append(_points("real cloud", _sample(rest, MAX_CLOUD_POINTS, rng), "#8a93a6", 1.6, 0.55))
    if twin_feature is not None:
        T = np.asarray(reg.transforms["twin2cloud"], np.float64)
        verts = _apply(T, np.asarray(twin_feature.mesh.vertices, np.float64))
        traces.append(_points("aligned twin", _sample(verts, MAX_TWIN_POINTS, rng), "#2f6fe0", 1.8, 0.35))
    traces.append(_points("feature points (labelled on the real cloud)", _sample(feat, MAX_CLOUD_POINTS, rng),
                          "#f08c00", 2.6, 0.95))
    if frame is not None:
        traces += _axes(frame, pts)
    layout = {"margin": {"l": 0, "r": 0, "t": 10, "b": 0}, "legend": {"x": 0, "y": 1},
              "scene": {"aspectmode": "data", "xaxis": {"title": {"text": "x (m)"}},
                        "yaxis": {"title": {"text": "y (m)"}}, "zaxis": {"title": {"text": "z (m)"}},
                        "camera": {"eye": {"x": 0.0, "y": -0.4, "z": -1.8}, "up": {"x": 0, "y": -1, "z": 0}}}}
    return {"data": traces, "layout": layout}


def _points(name: str, pts: np.ndarray, colour: str, size: float, opacity: float) -> dict:
    pts = np.round(pts, 5)
    return {"type": "scatter3d", "mode": "markers", "name": f"{name} ({len(pts)})",
            "x": pts[:, 0].tolist(), "y": pts[:, 1].tolist(), "z": pts[:, 2].tolist(),
            "marker": {"size": size, "color": colour, "opacity": opacity}, "hoverinfo": "skip"}


def _axes(frame, pts: np.ndarray) -> list[dict]:
    o = np.asarray(frame.origin, np.float64)
    span = float(np.ptp(pts, axis=0).max()) if len(pts) else 0.1
    length = max(frame.extent_m, 0.15 * span, 0.01)
    out = []
    for name, axis, colour in (("x", frame.x_axis, "#d62728"), ("y", frame.y_axis, "#2ca02c"),
                               ("z (task direction)", frame.z_axis, "#1f3fbf")):
        end = o + length * np.asarray(axis, np.float64)
        out.append({"type": "scatter3d", "mode": "lines+markers", "name": f"frame {name}",
                    "x": [o[0], end[0]], "y": [o[1], end[1]], "z": [o[2], end[2]],
                    "line": {"color": colour, "width": 8}, "marker": {"size": [3, 0], "color": colour}})
    return out


def _apply(T: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ T[:3, :3].T + T[:3, 3]


def _sample(pts: np.ndarray, n: int, rng: Optional[np.random.Generator]) -> np.ndarray:
    if len(pts) <= n:
        return pts
    return pts[np.sort(rng.choice(len(pts), n, replace=False))]
