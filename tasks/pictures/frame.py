"""A picture to check a frame at a glance: the real cloud, its feature points highlighted, the frame's axes drawn,
from the sensor's viewpoint and from the side (the frame's z in the image plane), rendered by point splatting."""
from __future__ import annotations

import numpy as np

from twinframe.core.artifacts import FeatureFrame, Picture
from twinframe.core.geometry import look_rotation
from twinframe.core.lazy import lazy_import

cv2 = lazy_import("cv2")                # loaded on first use: cached runs never pay for it

PANEL_PX = 480
_GREY = np.array([190, 190, 195], np.float64)
_FEATURE = np.array([255, 120, 20], np.float64)
_AXES = ((0, (230, 40, 40), "x"), (1, (40, 180, 60), "y"), (2, (40, 90, 240), "z"))   # RGB


def frame_picture(reg, frame: FeatureFrame) -> Picture:
    """(PANEL_PX + 40, 2 * PANEL_PX, 3) uint8: left the cloud as the sensor saw it, right seen from the side."""
    cloud = reg.labelled_cloud
    pts = np.asarray(cloud.points, np.float64)
    labels = np.zeros(len(pts), bool) if cloud.labels is None else np.asarray(cloud.labels) == 1
    normals = None if cloud.normals is None else np.asarray(cloud.normals, np.float64)
    F = frame.matrix()
    axis_len = max(0.6 * frame.extent_m, 0.03)
    sensor = _sensor_view(pts)
    side = _side_view(F, sensor)
    panels = [_render(pts, labels, normals, F, axis_len, R, title)
              for R, title in ((sensor, "sensor view"), (side, "side view (z in the image plane)"))]
    image = np.concatenate(panels, axis=1)
    caption = np.full((40, image.shape[1], 3), 255, np.uint8)
    o = frame.origin
    text = (f"{frame.feature_type}  origin [{o[0]:+.3f} {o[1]:+.3f} {o[2]:+.3f}] m  confidence {frame.confidence:.2f}  "
            f"{int(labels.sum())} feature points  fitness {reg.fitness:.2f}")
    cv2.putText(caption, text, (10, 26), cv2.FONT_HERSHEY_SIMPLEX, 0.5, (30, 30, 30), 1, cv2.LINE_AA)
    return Picture(np.ascontiguousarray(np.concatenate([image, caption], axis=0)), "frame")


def _sensor_view(pts: np.ndarray) -> np.ndarray:
    """World-to-view rotation (rows: right, down, forward) of the sensor looking at the cloud's centre."""
    c = np.median(pts, axis=0) if len(pts) else np.array([0.0, 0.0, 1.0])
    if not np.linalg.norm(c) > 1e-9:            # a cloud centred on the sensor: look along its optical axis
        c = np.array([0.0, 0.0, 1.0])
    return look_rotation(c, (0.0, -1.0, 0.0))     # the sensor's image-up is -y


def _side_view(F: np.ndarray, sensor: np.ndarray) -> np.ndarray:
    """A view whose forward axis is perpendicular to the frame's z, as close as possible to the sensor's right."""
    z = F[:3, 2]
    fwd = sensor[0] - (sensor[0] @ z) * z
    if np.linalg.norm(fwd) < 1e-6:
        fwd = F[:3, 0]
    fwd /= np.linalg.norm(fwd)
    down = -z                                   # z points up in the picture
    right = np.cross(down, fwd)
    return np.stack([right, down, fwd])


def _render(pts, labels, normals, F, axis_len, R, title) -> np.ndarray:
    img = np.full((PANEL_PX, PANEL_PX, 3), 255, np.uint8)
    origin = F[:3, 3]
    ends = [origin + F[:3, k] * axis_len for k in range(3)]
    centre = origin if not len(pts) else 0.5 * (np.percentile(pts, 2, axis=0) + np.percentile(pts, 98, axis=0))
    view = (pts - centre) @ R.T
    marks = (np.stack([origin] + ends) - centre) @ R.T
    half = max(float(np.percentile(np.abs(view[:, :2]), 99.5)) if len(view) else 0.0,
               float(np.abs(marks[:, :2]).max()) * 1.1, 1e-3)
    scale = 0.44 * PANEL_PX / half
    px = view[:, :2] * scale + PANEL_PX / 2
    if len(pts):
        shade = np.full(len(pts), 0.8) if normals is None else 0.35 + 0.65 * np.abs(normals @ R[2])
        radius = 1 if len(pts) > 20000 else 2
        rest = ~labels
        if rest.any():
            splat(img, px[rest], view[rest, 2], _GREY * shade[rest, None], radius)
        if labels.any():                                              # feature points flat orange, over the rest
            splat(img, px[labels], view[labels, 2], np.tile(_FEATURE, (int(labels.sum()), 1)), radius)
    mk = marks[:, :2] * scale + PANEL_PX / 2
    o = tuple(int(round(v)) for v in mk[0])
    for k, rgb, name in sorted(_AXES, key=lambda a: -marks[1 + a[0], 2]):     # far axes first
        tip = tuple(int(round(v)) for v in mk[1 + k])
        cv2.arrowedLine(img, o, tip, (255, 255, 255), 6, cv2.LINE_AA, tipLength=0.18)
        cv2.arrowedLine(img, o, tip, rgb, 3, cv2.LINE_AA, tipLength=0.18)
        cv2.putText(img, name, (tip[0] + 4, tip[1] - 4), cv2.FONT_HERSHEY_SIMPLEX, 0.6, rgb, 2, cv2.LINE_AA)
    cv2.circle(img, o, 5, (0, 0, 0), -1, cv2.LINE_AA)
    cv2.putText(img, title, (10, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.55, (60, 60, 60), 1, cv2.LINE_AA)
    cv2.rectangle(img, (0, 0), (PANEL_PX - 1, PANEL_PX - 1), (210, 210, 210), 1)
    return img


def splat(img: np.ndarray, px: np.ndarray, depth: np.ndarray, colour: np.ndarray, radius: int) -> None:
    """Draw points as small squares with a depth buffer (nearest wins)."""
    h, w = img.shape[:2]
    offsets = [(du, dv) for du in range(-radius, radius + 1) for dv in range(-radius, radius + 1)]
    u0, v0 = np.rint(px[:, 0]).astype(np.int64), np.rint(px[:, 1]).astype(np.int64)
    us = np.concatenate([u0 + du for du, _ in offsets])
    vs = np.concatenate([v0 + dv for _, dv in offsets])
    ds = np.tile(depth, len(offsets))
    cs = np.tile(colour, (len(offsets), 1))
    ok = (us >= 0) & (us < w) & (vs >= 0) & (vs < h)
    flat, ds, cs = vs[ok] * w + us[ok], ds[ok], cs[ok]
    zbuf = np.full(h * w, np.inf)
    np.minimum.at(zbuf, flat, ds)
    win = ds <= zbuf[flat]
    out = img.reshape(-1, 3)
    out[flat[win]] = np.clip(cs[win], 0, 255).astype(np.uint8)
