"""Segment backend `grabcut`: OpenCV GrabCut prompted by each view's box, the box-prompt interface SAM2 also has.

GrabCut sees only the image and the box. Outside the box (plus a small margin) is background; inside is probable
foreground, except pixels of the plain white background the twin prompt asks for, which are background.
GrabCut then learns colour models of both and cuts along colour edges, so a metal face inside its box separates
from the wooden handle or the nail beside it. Only a crop around the box is processed.
"""
from __future__ import annotations

from typing import Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Detections, Masks, TwinSet
from twinframe.core.lazy import lazy_import
from twinframe.tasks.models.box_prompts import segment_each_box

cv2 = lazy_import("cv2")                # loaded on first use: cached runs never pay for it

HARD_SHARE = 0.1       # in-box colours found outside the box four times more often than inside are background


class GrabCutSegmenter:
    """One binary mask per view from GrabCut initialised with the view's box; no box -> no mask and a reason."""

    class Settings(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")
        kind: Literal["grabcut"] = "grabcut"
        iterations: int = Field(5, ge=1, le=50)
        box_margin_px: int = Field(1, ge=0)          # the box grown by this much may still hold foreground
        context_px: int = Field(24, ge=4)            # crop around the box that GrabCut sees as background
        white_level: int = Field(246, ge=0, le=256)  # pixels this bright in every channel are background (256 = off)
        min_box_px: int = Field(3, ge=1)             # a box narrower or lower than this is degenerate
        colour_seed_ratio: float = Field(0.6, ge=0.0, le=1.0)   # in-box colours rarer than this outside seed
                                                                 # foreground, the rest background (0 = off)

    def __init__(self, settings: "GrabCutSegmenter.Settings | None" = None):
        self.settings = settings or GrabCutSegmenter.Settings()

    def segment(self, twins: TwinSet, detections: Detections) -> Masks:
        return segment_each_box(twins, detections, self._one, self.settings.kind)

    def _one(self, rgb: np.ndarray, box) -> tuple[Optional[np.ndarray], str]:
        s = self.settings
        h, w = rgb.shape[:2]
        x0, y0 = int(np.floor(max(box[0], 0))), int(np.floor(max(box[1], 0)))
        x1, y1 = int(np.ceil(min(box[2], w))), int(np.ceil(min(box[3], h)))
        if x1 - x0 < s.min_box_px or y1 - y0 < s.min_box_px:
            return None, (f"degenerate box {tuple(round(float(c), 1) for c in box)} in a {w}x{h} image: "
                          f"{x1 - x0}x{y1 - y0} px inside the image, need at least {s.min_box_px}x{s.min_box_px}")
        cx0, cy0 = max(x0 - s.context_px, 0), max(y0 - s.context_px, 0)
        cx1, cy1 = min(x1 + s.context_px, w), min(y1 + s.context_px, h)
        crop = np.ascontiguousarray(rgb[cy0:cy1, cx0:cx1, ::-1])           # OpenCV wants BGR
        gc = np.full(crop.shape[:2], cv2.GC_BGD, np.uint8)
        m = s.box_margin_px
        gc[max(y0 - m - cy0, 0):y1 + m - cy0, max(x0 - m - cx0, 0):x1 + m - cx0] = cv2.GC_PR_FGD
        white = np.all(crop >= s.white_level, axis=2)
        gc[white] = cv2.GC_BGD
        if s.colour_seed_ratio > 0:
            _seed_by_colour(rgb, (x0, y0, x1, y1), (cx0, cy0), gc, s.colour_seed_ratio)
        if not np.any((gc == cv2.GC_PR_FGD) | (gc == cv2.GC_FGD)):
            return None, f"box {tuple(round(float(c), 1) for c in box)} holds only white background"
        if np.all(gc != cv2.GC_BGD):
            gc[0, :] = cv2.GC_BGD                                          # GrabCut needs some background
        bgd, fgd = np.zeros((1, 65), np.float64), np.zeros((1, 65), np.float64)
        cv2.setRNGSeed(0)
        cv2.grabCut(crop, gc, None, bgd, fgd, s.iterations, cv2.GC_INIT_WITH_MASK)
        fg = (gc == cv2.GC_FGD) | (gc == cv2.GC_PR_FGD)
        mask = np.zeros((h, w), bool)
        mask[cy0:cy1, cx0:cx1] = fg
        n = int(mask.sum())
        if n == 0:
            return None, "GrabCut found no foreground inside the box"
        return mask, f"GrabCut ({s.iterations} iterations) from the box: {n} px foreground"


def _seed_by_colour(rgb: np.ndarray, box, corner, gc: np.ndarray, ratio: float) -> None:
    """Relabel the box's pixels by how specific their colour is to the box.

    For each colour (16 levels a channel, lightly smoothed) count where it occurs in the whole image: the
    share inside the box is near 1 for the surface only the box holds and lower for surfaces that continue
    outside it (a blade above the knife's edge, a mug's wall around its rim). Colours with a share below
    `ratio` become probable background, so GrabCut starts from the surface specific to the box.
    Nothing changes when the image has no non-white pixels outside the box.
    """
    x0, y0, x1, y1 = box
    q = _quantize(rgb)
    non_white = ~np.all(rgb >= 246, axis=2) & _flat(rgb)     # blends along outlines carry no surface colour
    in_box = np.zeros(non_white.shape, bool)
    in_box[y0:y1, x0:x1] = True
    c_in = _smooth_hist(np.bincount(q[in_box & non_white], minlength=4096))
    c_out = _smooth_hist(np.bincount(q[~in_box & non_white], minlength=4096))
    if c_out.sum() < 20 or c_in.sum() < 20:
        return
    share = c_in / np.maximum(c_in + c_out, 1e-12)
    cx0, cy0 = corner
    qc = q[cy0:cy0 + gc.shape[0], cx0:cx0 + gc.shape[1]]
    inside = (gc == cv2.GC_PR_FGD) & _flat(rgb)[cy0:cy0 + gc.shape[0], cx0:cx0 + gc.shape[1]]
    specific = share[qc] >= ratio
    if np.any(specific & inside):
        gc[inside & ~specific] = cv2.GC_PR_BGD
        gc[inside & (share[qc] < HARD_SHARE)] = cv2.GC_BGD


def _flat(rgb: np.ndarray, step: int = 24) -> np.ndarray:
    """(H, W) bool: pixels within `step` of their 4-neighbours in every channel (not on an outline)."""
    a = rgb.astype(np.int16)
    flat = np.ones(rgb.shape[:2], bool)
    dx = np.abs(a[:, 1:] - a[:, :-1]).max(axis=2) < step
    dy = np.abs(a[1:] - a[:-1]).max(axis=2) < step
    flat[:, 1:] &= dx
    flat[:, :-1] &= dx
    flat[1:] &= dy
    flat[:-1] &= dy
    return flat


def _quantize(rgb: np.ndarray) -> np.ndarray:
    return ((rgb[..., 0] >> 4).astype(np.int32) * 256 + (rgb[..., 1] >> 4).astype(np.int32) * 16
            + (rgb[..., 2] >> 4).astype(np.int32))


def _smooth_hist(h: np.ndarray) -> np.ndarray:
    from scipy.ndimage import gaussian_filter
    return gaussian_filter(h.reshape(16, 16, 16).astype(np.float64), 0.7, mode="constant").ravel()
