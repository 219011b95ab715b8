"""Pictures for people: each twin image with its box (red), mask (translucent blue) and score, and a contact sheet."""
from __future__ import annotations

import textwrap
from typing import Optional

import numpy as np

from twinframe.core.artifacts import CandidateScore, Detections, Masks, Picture, Scores, TwinSet, TwinView, ViewBox
from twinframe.core.lazy import lazy_import

cv2 = lazy_import("cv2")                # loaded on first use: cached runs never pay for it

_RED, _BLUE, _GREEN, _INK = (220, 30, 30), (40, 90, 255), (30, 170, 60), (20, 20, 20)


def overlay(view: TwinView, box: Optional[ViewBox], mask: Optional[np.ndarray], score: Optional[CandidateScore],
            chosen: bool = False, name: str = "overlay") -> Picture:
    """(H, W, 3) picture of one twin view: mask blended blue, box in red, score and reason written on top."""
    img = np.asarray(view.rgb, np.uint8).copy()
    h, w = img.shape[:2]
    if mask is not None:
        m = np.asarray(mask, bool)
        img[m] = (0.55 * img[m] + 0.45 * np.array(_BLUE)).astype(np.uint8)
        contours, _ = cv2.findContours(m.astype(np.uint8), cv2.RETR_LIST, cv2.CHAIN_APPROX_SIMPLE)
        cv2.drawContours(img, contours, -1, _BLUE, 1, lineType=cv2.LINE_AA)
    if box is not None and box.box_xyxy is not None:
        x0, y0, x1, y1 = (int(round(c)) for c in box.box_xyxy)
        cv2.rectangle(img, (x0, y0), (max(x1 - 1, x0), max(y1 - 1, y0)), _RED, 2)
    view_i = score.view if score is not None else (box.view if box is not None else -1)
    title = f"view {view_i}"
    if score is not None:
        title += f"  score {score.score:.2f}"
    if chosen:
        title += "  CHOSEN"
    lines = [title]
    if box is not None and box.box_xyxy is None:
        lines += _wrap(f"no box: {box.reason}", w)
    elif score is not None:
        lines += _wrap(score.reason, w)
    _text_block(img, lines[:5])
    if chosen:
        cv2.rectangle(img, (2, 2), (w - 3, h - 3), _GREEN, 5)
    return Picture(img, name)


def contact_sheet(twins: TwinSet, dets: Detections, masks: Masks, scores: Scores) -> Picture:
    """The four overlays side by side under the detection query; the chosen view framed in green."""
    by_view = {b.view: b for b in dets.boxes}
    by_score = {c.view: c for c in scores.candidates}
    tiles = []
    for i, view in enumerate(twins.views):
        m = masks.masks[i] if i < len(masks.masks) else None
        tiles.append(overlay(view, by_view.get(i), m, by_score.get(i), chosen=(i == scores.chosen)).rgb)
    height = max(t.shape[0] for t in tiles)
    gap = np.full((height, 8, 3), 255, np.uint8)
    row = [tiles[0]]
    for t in tiles[1:]:
        row += [gap, _pad_to(t, height)]
    body = np.concatenate(row, axis=1)
    header = np.full((34, body.shape[1], 3), 255, np.uint8)
    cv2.putText(header, f"{dets.query}   (detect: {dets.backend}, segment: {masks.backend}, score: {scores.backend})",
                (8, 23), cv2.FONT_HERSHEY_SIMPLEX, 0.6, _INK, 1, cv2.LINE_AA)
    return Picture(np.concatenate([header, body], axis=0), "contact_sheet")


def _wrap(text: str, width_px: int) -> list[str]:
    return textwrap.wrap(text, max(20, width_px // 8))


def _text_block(img: np.ndarray, lines: list[str]) -> None:
    """Write lines top-left on a translucent white band so they read on any background."""
    line_h = 17
    band = img[: 8 + line_h * len(lines)]
    band[:] = (0.35 * band + 0.65 * 255).astype(np.uint8)
    for k, line in enumerate(lines):
        scale = 0.5 if k == 0 else 0.4
        cv2.putText(img, line, (6, 16 + line_h * k), cv2.FONT_HERSHEY_SIMPLEX, scale, _INK, 1, cv2.LINE_AA)


def _pad_to(tile: np.ndarray, height: int) -> np.ndarray:
    if tile.shape[0] == height:
        return tile
    pad = np.full((height - tile.shape[0], tile.shape[1], 3), 255, np.uint8)
    return np.concatenate([tile, pad], axis=0)
