"""Quadrant backend `colour` (offline): which quadrant of the colour wheel in the picture holds the
colour the request names, by colour analysis instead of a VLM.

Steps: parse the colour name (orange, blue-green, purple, ...); find the wheel (the largest strongly
coloured, roughly elliptical blob, holes such as a white hub filled); white-balance by grey world on
the background around the wheel, with a per-channel plane fitted to it so uneven light is divided out
(a colour cast or dim light then does not move hues); sample the wheel along rays in CIELAB; anchor
warm hues on the wheel's lightest strong colour, its yellow, to undo what a tinted background left;
pick the angles whose hue is nearest the named colour's; their circular centre, as an angle about
the wheel centre in the picture, names the quadrant. A colour it cannot parse, or
one the wheel does not show, gives "not_recognized".
"""
from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.lazy import lazy_import
from twinframe.tasks.wheel import NOT_RECOGNIZED, quadrant_of_angle

cv2 = lazy_import("cv2")                # loaded on first use: cached runs never pay for it

# Reference colours as printed on artist's and hue wheels (sRGB 0..255).
REFERENCE_SRGB: dict[str, tuple[int, int, int]] = {
    "red": (214, 36, 42), "red-orange": (236, 90, 34), "orange": (245, 138, 30), "yellow-orange": (250, 184, 34),
    "yellow": (246, 226, 40), "yellow-green": (150, 200, 54), "green": (50, 165, 60), "blue-green": (0, 150, 144),
    "cyan": (0, 172, 214), "blue": (34, 88, 172), "blue-violet": (80, 58, 160), "violet": (124, 46, 146),
    "red-violet": (178, 34, 112), "magenta": (200, 30, 150), "pink": (232, 110, 160),
}
SYNONYMS: dict[str, str] = {
    "purple": "violet", "lilac": "violet", "lavender": "violet", "indigo": "blue-violet",
    "teal": "blue-green", "turquoise": "blue-green", "aqua": "cyan", "sky blue": "cyan", "light blue": "cyan",
    "green-blue": "blue-green", "bluish green": "blue-green", "greenish blue": "blue-green",
    "lime": "yellow-green", "chartreuse": "yellow-green", "green-yellow": "yellow-green",
    "gold": "yellow-orange", "golden": "yellow-orange", "amber": "yellow-orange", "orange-yellow": "yellow-orange",
    "scarlet": "red", "crimson": "red", "vermilion": "red-orange", "orange-red": "red-orange",
    "fuchsia": "magenta", "violet-red": "red-violet", "purple-red": "red-violet", "maroon": "red-violet",
    "violet-blue": "blue-violet", "navy": "blue",
    # Spanish, as the pointing paper's students spoke
    "rojo": "red", "naranja": "orange", "anaranjado": "orange", "amarillo": "yellow", "verde": "green",
    "azul": "blue", "morado": "violet", "violeta": "violet", "rosa": "pink", "turquesa": "blue-green",
}


def parse_colour(request: str) -> Optional[str]:
    """The colour a request names, as a key of REFERENCE_SRGB, or None. Longest name first, so
    "blue-green" is not read as "blue"; "blue green", "blue-green" and "bluegreen" are one name."""
    text = " " + re.sub(r"[^a-záéíóúñ]+", " ", request.lower()) + " "
    names = {n: n for n in REFERENCE_SRGB} | SYNONYMS
    for name in sorted(names, key=len, reverse=True):
        for form in {name.replace("-", " "), name.replace("-", "")}:
            if f" {form} " in text:
                return names[name]
    return None


@dataclass(frozen=True)
class QuadrantAnalysis:
    """What the backend saw: the answer, the colour parsed, the wheel in pixels, the angle found."""

    label: str
    colour: Optional[str]
    reason: str = ""
    centre_px: tuple[float, float] = (0.0, 0.0)
    axes_px: tuple[float, float] = (0.0, 0.0)
    angle_deg: float = float("nan")          # image angle of the colour about the wheel centre, y up
    hue_error_deg: float = float("nan")


class ColourQuadrant:
    """QuadrantBackend: image + request -> one of QUADRANT_LABELS or NOT_RECOGNIZED, offline."""

    class Settings(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")
        kind: Literal["colour"] = "colour"
        max_side_px: int = Field(320, ge=64)          # the picture is analysed at most this large
        min_wheel_frac: float = Field(0.01, gt=0, lt=1)   # the wheel covers at least this much of the picture
        min_chroma: float = Field(14.0, ge=0)         # CIELAB chroma below this is not a wheel colour
        max_hue_error_deg: float = Field(45.0, gt=0)  # no wheel hue this close: the colour is not on the wheel
        region_tol_deg: float = Field(8.0, ge=0)      # angles this near the best hue count as the colour's region
        bins: int = Field(120, ge=16)
        flatten: bool = True                          # divide out light falling off across the background
        yellow_anchor: bool = True                    # correct warm hues by the wheel's lightest, yellowish part

    def __init__(self, settings: "ColourQuadrant.Settings | None" = None):
        self.settings = settings or ColourQuadrant.Settings()

    def quadrant(self, image_rgb: np.ndarray, request: str) -> str:
        return self.analyse(image_rgb, request).label

    def analyse(self, image_rgb: np.ndarray, request: str) -> QuadrantAnalysis:
        s = self.settings
        colour = parse_colour(request)
        if colour is None:
            return QuadrantAnalysis(NOT_RECOGNIZED, None, f"no colour name found in {request!r}")
        img = _prepare(image_rgb, s.max_side_px)
        found = _find_wheel(img, s)
        if isinstance(found, str):
            return QuadrantAnalysis(NOT_RECOGNIZED, colour, found)
        (cx, cy), (ax, bx), rot, mask = found
        lin = _white_balance(img, mask, s.flatten)
        t, img_ang, lab = _sample_rays(lin, (cx, cy), (ax, bx), rot, s.bins)
        a, b = lab[..., 1], lab[..., 2]
        chroma = np.hypot(a, b)
        ok = chroma >= s.min_chroma
        hue = np.degrees(np.arctan2(b, a))
        ref = _srgb_to_lab(np.array(REFERENCE_SRGB[colour], np.float64) / 255.0)
        ref_h = float(np.degrees(np.arctan2(ref[2], ref[1])))
        if s.yellow_anchor:
            hue = _anchor_on_yellow(hue, lab[..., 0], chroma, ok)
        err = np.abs((hue - ref_h + 180.0) % 360.0 - 180.0)
        err = np.where(ok, err, np.nan)
        with np.errstate(all="ignore"):
            per_bin = np.nanmedian(err, axis=1)                                    # (bins,)
        if np.all(np.isnan(per_bin)):
            return QuadrantAnalysis(NOT_RECOGNIZED, colour, "the wheel shows no saturated colour", (cx, cy), (ax, bx))
        filled = np.where(np.isnan(per_bin), 180.0, per_bin)
        smooth = (np.roll(filled, 1) + filled + np.roll(filled, -1)) / 3.0
        best = int(np.argmin(smooth))
        if smooth[best] > s.max_hue_error_deg:
            return QuadrantAnalysis(NOT_RECOGNIZED, colour, f"no part of the wheel looks {colour} (nearest hue "
                                    f"{smooth[best]:.0f} deg away)", (cx, cy), (ax, bx), hue_error_deg=float(smooth[best]))
        region = _region(smooth, best, smooth[best] + s.region_tol_deg)
        w = 1.0 / (1.0 + smooth[region])
        mean_t = np.arctan2(np.sum(w * np.sin(t[region])), np.sum(w * np.cos(t[region])))
        ang = _image_angle(mean_t, (ax, bx), rot)
        return QuadrantAnalysis(quadrant_of_angle(ang), colour, "", (cx, cy), (ax, bx), float(ang), float(smooth[best]))


# ---------------------------------------------------------------- private

def _prepare(image_rgb: np.ndarray, max_side: int) -> np.ndarray:
    img = np.asarray(image_rgb)
    if img.ndim != 3 or img.shape[2] < 3:
        raise ValueError(f"quadrant: need an (H, W, 3) RGB picture, got shape {img.shape}")
    img = img[..., :3]
    scale = max_side / max(img.shape[:2])
    if scale < 1:
        img = cv2.resize(img, (round(img.shape[1] * scale), round(img.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    img = img.astype(np.float32) / (65535.0 if img.dtype == np.uint16 else 255.0)
    return cv2.GaussianBlur(img, (0, 0), 0.8)


def _find_wheel(img: np.ndarray, s) -> tuple | str:
    lin = _to_linear(img)
    gains = lin.reshape(-1, 3).mean(0)
    lin = lin * (gains.mean() / np.maximum(gains, 1e-6))
    lab = _linear_to_lab(lin)
    chroma = np.hypot(lab[..., 1], lab[..., 2])
    c8 = np.clip(chroma * 2.0, 0, 255).astype(np.uint8)
    thr, _ = cv2.threshold(c8, 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    mask = (c8 > max(thr, 2 * s.min_chroma)).astype(np.uint8)
    k = max(3, int(round(min(img.shape[:2]) / 60)) | 1)
    mask = cv2.morphologyEx(mask, cv2.MORPH_CLOSE, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k)))
    mask = cv2.morphologyEx(mask, cv2.MORPH_OPEN, cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (3, 3)))
    contours, _ = cv2.findContours(mask, cv2.RETR_EXTERNAL, cv2.CHAIN_APPROX_NONE)
    if not contours:
        return "no coloured region found in the picture"
    c = max(contours, key=cv2.contourArea)
    area = cv2.contourArea(c)
    if area < s.min_wheel_frac * img.shape[0] * img.shape[1] or len(c) < 5:
        return f"no colour wheel found (largest coloured region {area:.0f} px at the analysis size)"
    (cx, cy), (w, h), rot = cv2.fitEllipse(c)
    if area < 0.75 * np.pi * w * h / 4:
        return "the largest coloured region is not round enough to be a colour wheel"
    filled = np.zeros(img.shape[:2], np.uint8)
    cv2.drawContours(filled, [c], -1, 1, -1)
    return (cx, cy), (w / 2, h / 2), float(rot), filled.astype(bool)


def _white_balance(img: np.ndarray, wheel: np.ndarray, flatten: bool = True) -> np.ndarray:
    """Linear RGB with grey-world gains from the background around the wheel (whole picture if too
    little); with flatten, each channel's gain is a plane fitted to the background, so light falling
    off across the picture is divided out too."""
    lin = _to_linear(img)
    k = max(5, int(round(min(img.shape[:2]) / 20)) | 1)
    near = cv2.dilate(wheel.astype(np.uint8), cv2.getStructuringElement(cv2.MORPH_ELLIPSE, (k, k))).astype(bool)
    bg = lin[~near]
    if len(bg) <= 0.03 * wheel.size:
        ref = lin.reshape(-1, 3).mean(0)
        out = lin * (ref.mean() / np.maximum(ref, 1e-6))
    elif flatten:
        h, w = wheel.shape
        yy, xx = np.mgrid[0:h, 0:w]
        A = np.stack([np.ones(h * w), xx.ravel() / w - 0.5, yy.ravel() / h - 0.5], 1)
        sel = ~near.ravel()
        coef, *_ = np.linalg.lstsq(A[sel], lin.reshape(-1, 3)[sel], rcond=None)
        fit = np.maximum((A @ coef).reshape(h, w, 3), 1e-4)
        out = lin / fit * float(np.median(bg, axis=0).mean())
    else:
        ref = np.median(bg, axis=0)
        out = lin * (ref.mean() / np.maximum(ref, 1e-6))
    return out / max(float(np.percentile(out, 99.5)), 1e-6)      # exposure: brightest pixels to 1


def _sample_rays(lin, centre, axes, rot_deg, bins):
    """Parametric angles t (bins,), image angles (bins,), CIELAB (bins, radii, 3) along rays."""
    t = np.linspace(0, 2 * np.pi, bins, endpoint=False)
    rf = np.linspace(0.38, 0.88, 8)
    c, s = np.cos(np.radians(rot_deg)), np.sin(np.radians(rot_deg))
    u = axes[0] * np.cos(t)[:, None] * rf[None, :]
    v = axes[1] * np.sin(t)[:, None] * rf[None, :]
    x = (centre[0] + c * u - s * v).astype(np.float32)
    y = (centre[1] + s * u + c * v).astype(np.float32)
    samples = cv2.remap(lin.astype(np.float32), x, y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    img_ang = np.degrees(np.arctan2(-(y[:, -1] - centre[1]), x[:, -1] - centre[0]))
    return t, img_ang, _linear_to_lab(samples.astype(np.float64))


def _image_angle(t: float, axes, rot_deg: float) -> float:
    c, s = np.cos(np.radians(rot_deg)), np.sin(np.radians(rot_deg))
    u, v = axes[0] * np.cos(t), axes[1] * np.sin(t)
    dx, dy = c * u - s * v, s * u + c * v
    return float(np.degrees(np.arctan2(-dy, dx)) % 360.0)


def _anchor_on_yellow(hue: np.ndarray, L: np.ndarray, chroma: np.ndarray, ok: np.ndarray) -> np.ndarray:
    """Every wheel's lightest strong colour is its yellow: shift hues near it so that it reads as the
    reference yellow (at most 20 deg, fading out 50 deg of hue away), undoing a residual cast."""
    ref = _srgb_to_lab(np.array(REFERENCE_SRGB["yellow"], np.float64) / 255.0)
    ref_h = float(np.degrees(np.arctan2(ref[2], ref[1])))
    with np.errstate(all="ignore"):
        Lb = np.nanmedian(np.where(ok, L, np.nan), axis=1)
        Cb = np.nanmedian(np.where(ok, chroma, np.nan), axis=1)
        hb = np.degrees(np.angle(np.nansum(np.where(ok, np.exp(1j * np.radians(hue)), 0), axis=1)))
    near = (np.abs((hb - ref_h + 180) % 360 - 180) < 35) & (Cb > 30)
    if not near.any():
        return hue
    i = int(np.nanargmax(np.where(near, Lb, -np.inf)))
    delta = float(np.clip((ref_h - hb[i] + 180) % 360 - 180, -20, 20))
    dist = np.abs((hue - hb[i] + 180) % 360 - 180)
    return hue + delta * np.clip(1 - dist / 50.0, 0, 1)


def _region(score: np.ndarray, best: int, limit: float) -> np.ndarray:
    n = len(score)
    idx = [best]
    for step in (1, -1):
        i = best
        for _ in range(n // 2):
            i = (i + step) % n
            if score[i] > limit:
                break
            idx.append(i)
    return np.array(sorted(set(idx)))


def _to_linear(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, np.float32)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


_RGB2XYZ = np.array([[0.4124564, 0.3575761, 0.1804375], [0.2126729, 0.7151522, 0.0721750],
                     [0.0193339, 0.1191920, 0.9503041]])
_WHITE = np.array([0.95047, 1.0, 1.08883])


def _linear_to_lab(lin: np.ndarray) -> np.ndarray:
    xyz = (np.asarray(lin, np.float64) @ _RGB2XYZ.T) / _WHITE
    f = np.where(xyz > (6 / 29) ** 3, np.cbrt(xyz), xyz / (3 * (6 / 29) ** 2) + 4 / 29)
    return np.stack([116 * f[..., 1] - 16, 500 * (f[..., 0] - f[..., 1]), 200 * (f[..., 1] - f[..., 2])], -1)


def _srgb_to_lab(srgb: np.ndarray) -> np.ndarray:
    return _linear_to_lab(_to_linear(srgb))
