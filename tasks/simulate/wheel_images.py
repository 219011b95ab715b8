"""Procedural colour-wheel photographs with known answers, for tests, benchmarks and the demo.

A wheel (a 12-colour artist's wheel, a continuous hue wheel, or four flat quadrants like the pointing paper's
four representative colours) on a paper or table background, turned, scaled, seen slightly
obliquely, lit unevenly with a colour cast, blurred, noised and JPEG-compressed.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, Optional

import cv2
import numpy as np

from twinframe.tasks.wheel import quadrant_of_angle

Layout = Literal["ryb12", "hue", "quad4"]

# A printed 12-colour artist's wheel (sRGB), yellow first, going clockwise.
RYB12 = (("yellow", (248, 224, 38)), ("yellow-orange", (250, 180, 36)), ("orange", (244, 134, 32)),
         ("red-orange", (234, 86, 36)), ("red", (216, 38, 44)), ("red-violet", (176, 34, 112)),
         ("violet", (122, 46, 146)), ("blue-violet", (78, 58, 160)), ("blue", (34, 88, 172)),
         ("blue-green", (0, 148, 142)), ("green", (46, 158, 72)), ("yellow-green", (152, 198, 56)))
# The pointing paper's four representative colours, one flat quadrant each, clockwise from upper left.
QUAD4 = (("yellow", (246, 222, 40)), ("orange", (242, 132, 30)), ("purple", (120, 48, 146)),
         ("blue-green", (0, 146, 140)))
# Where each name sits on a continuous HSV hue wheel (hue degrees).
HUE_NAMES = {"red": 0, "orange": 30, "yellow": 57, "yellow-green": 85, "green": 122, "blue-green": 172,
             "blue": 226, "violet": 275, "purple": 280, "magenta": 310, "red-violet": 325}


@dataclass(frozen=True)
class WheelImageParams:
    """Everything one picture depends on. Angles: degrees, counter-clockwise, image y up."""

    width: int = 480
    height: int = 360
    centre_px: tuple[float, float] = (240.0, 180.0)
    radius_px: float = 130.0
    layout: Layout = "ryb12"
    rotation_deg: float = 0.0            # turn of the wheel (0: yellow centred upper left, at 135 deg)
    squash: float = 1.0                  # vertical foreshortening of an oblique view (1 = face-on)
    hub_frac: float = 0.18               # white centre, as a fraction of the radius
    borders: bool = True                 # thin dark lines between sectors
    palette_jitter: float = 0.0          # +- per channel, printing differences (0..255 scale)
    background_rgb: tuple[int, int, int] = (200, 200, 196)
    cast_rgb: tuple[float, float, float] = (1.0, 1.0, 1.0)   # illuminant gains on linear RGB
    brightness: float = 1.0
    gradient: float = 0.0                # light falling off across the picture (0..0.6)
    gradient_deg: float = 0.0
    blur_px: float = 0.0
    noise: float = 0.0                   # std of additive noise (0..255 scale)
    jpeg_quality: Optional[int] = None
    seed: int = 0


@dataclass(frozen=True)
class WheelTruth:
    """The answers: colour name -> (image angle of its centre in degrees, quadrant)."""

    colours: dict[str, tuple[float, str]] = field(default_factory=dict)
    centre_px: tuple[float, float] = (0.0, 0.0)
    radius_px: float = 0.0

    def quadrant(self, colour: str) -> str:
        return self.colours[colour][1]

    def unambiguous(self, margin_deg: float) -> list[str]:
        """Names whose centre is at least margin_deg from every quadrant boundary."""
        return [n for n, (a, _) in self.colours.items() if min(abs((a % 90.0)), 90.0 - (a % 90.0)) >= margin_deg]


def random_params(rng: np.random.Generator, width: int = 480, height: int = 360) -> WheelImageParams:
    """Varied lighting, colour cast, blur, noise, rotation, scale, position and layout."""
    r = float(rng.uniform(0.22, 0.45) * min(width, height))
    cx = float(rng.uniform(r + 4, width - r - 4))
    cy = float(rng.uniform(r + 4, height - r - 4))
    cast = np.exp(rng.normal(0, 0.18, 3))
    bg = np.clip(rng.normal(195, 30) + rng.normal(0, 8, 3), 60, 250)
    return WheelImageParams(
        width=width, height=height, centre_px=(cx, cy), radius_px=r,
        layout=("ryb12", "hue", "quad4")[int(rng.choice(3, p=[0.5, 0.3, 0.2]))],
        rotation_deg=float(rng.uniform(0, 360)), squash=float(rng.uniform(0.8, 1.0)),
        hub_frac=float(rng.choice([0.0, rng.uniform(0.1, 0.3)])), borders=bool(rng.random() < 0.5),
        palette_jitter=float(rng.uniform(0, 14)), background_rgb=tuple(int(v) for v in bg),
        cast_rgb=tuple(float(v) for v in cast / cast.mean()), brightness=float(rng.uniform(0.45, 1.25)),
        gradient=float(rng.uniform(0, 0.5)), gradient_deg=float(rng.uniform(0, 360)),
        blur_px=float(rng.choice([0.0, rng.uniform(0.5, 3.0)])), noise=float(rng.uniform(0, 10)),
        jpeg_quality=int(rng.choice([0, 60, 75, 90])) or None, seed=int(rng.integers(1 << 31)))


def render_wheel(spec: np.random.Generator | WheelImageParams) -> tuple[np.ndarray, WheelTruth]:
    """(H, W, 3) uint8 RGB picture and its truth; a Generator draws random_params first."""
    p = random_params(spec) if isinstance(spec, np.random.Generator) else spec
    rng = np.random.default_rng(p.seed)
    names, colours, centres, width = _layout(p, rng)
    yy, xx = np.mgrid[0:p.height, 0:p.width].astype(np.float64)
    dx = xx + 0.5 - p.centre_px[0]
    dy = (p.centre_px[1] - (yy + 0.5)) / p.squash          # y up, undo the foreshortening
    rad = np.hypot(dx, dy) / p.radius_px
    ang = np.degrees(np.arctan2(dy, dx))
    wheel_ang = np.mod(ang - p.rotation_deg, 360.0)
    lin = np.empty((p.height, p.width, 3))
    bg = _to_linear(np.array(p.background_rgb, np.float64) / 255.0)
    tex = 1.0 + 0.04 * cv2.GaussianBlur(rng.normal(0, 1, (p.height, p.width)), (0, 0), 3)
    lin[:] = bg * tex[..., None]
    inside = rad <= 1.0
    if p.layout == "hue":
        hue = np.mod(57.0 + (wheel_ang - 135.0), 360.0)        # yellow at 135 deg, hues falling clockwise
        hsv = np.stack([hue / 2.0, np.full_like(hue, 235), np.full_like(hue, 240)], -1).astype(np.uint8)
        rgb = cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB).astype(np.float64) / 255.0
        lin[inside] = _to_linear(rgb[inside])
    else:
        k = len(colours)
        idx = np.floor(np.mod(135.0 + width / 2 - wheel_ang, 360.0) / width).astype(int) % k
        table = _to_linear(np.array(colours, np.float64) / 255.0)
        lin[inside] = table[idx[inside]]
        if p.borders:
            edge = np.abs(((135.0 + width / 2 - wheel_ang) % width + width / 2) % width - width / 2)
            line = inside & (edge * np.pi / 180.0 * rad * p.radius_px < 1.0)
            lin[line] = 0.03
    if p.hub_frac > 0:
        lin[rad < p.hub_frac] = _to_linear(np.array([0.93, 0.93, 0.92]))
    rim = (rad > 1.0) & (rad < 1.0 + 2.0 / p.radius_px)
    lin[rim] = 0.05
    light = p.brightness * (1.0 + p.gradient * ((xx / p.width - 0.5) * math.cos(math.radians(p.gradient_deg))
                                                 + (yy / p.height - 0.5) * math.sin(math.radians(p.gradient_deg))))
    lin = lin * np.asarray(p.cast_rgb)[None, None, :] * light[..., None]
    img = _to_srgb(np.clip(lin, 0, 1)) * 255.0
    if p.blur_px > 0:
        img = cv2.GaussianBlur(img, (0, 0), p.blur_px)
    if p.noise > 0:
        img = img + rng.normal(0, p.noise, img.shape)
    out = np.clip(np.rint(img), 0, 255).astype(np.uint8)
    if p.jpeg_quality:
        ok, buf = cv2.imencode(".jpg", cv2.cvtColor(out, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, p.jpeg_quality])
        out = cv2.cvtColor(cv2.imdecode(buf, cv2.IMREAD_COLOR), cv2.COLOR_BGR2RGB)
    truth = {}
    for n, c in zip(names, centres):
        a = (c + p.rotation_deg) % 360.0
        # the foreshortening moves a direction's image angle towards the horizontal
        a_img = math.degrees(math.atan2(math.sin(math.radians(a)) * p.squash, math.cos(math.radians(a)))) % 360.0
        truth[n] = (a_img, quadrant_of_angle(a_img))
    return out, WheelTruth(truth, p.centre_px, p.radius_px)


def jpeg_bytes(image_rgb: np.ndarray, quality: int = 85) -> bytes:
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(image_rgb, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, quality])
    if not ok:
        raise ValueError("could not encode the picture as JPEG")
    return buf.tobytes()


def _layout(p: WheelImageParams, rng: np.random.Generator):
    """Names, sRGB colours, wheel-frame centre angles and sector width of the layout."""
    if p.layout == "hue":
        names = list(HUE_NAMES)
        centres = [(135.0 + HUE_NAMES[n] - 57.0) % 360.0 for n in names]
        return names, [], centres, 0.0
    base = RYB12 if p.layout == "ryb12" else QUAD4
    width = 360.0 / len(base)
    names = [n for n, _ in base]
    jitter = rng.uniform(-p.palette_jitter, p.palette_jitter, (len(base), 3))
    colours = [tuple(np.clip(np.array(c) + j, 0, 255)) for (_, c), j in zip(base, jitter)]
    centres = [(135.0 - i * width) % 360.0 for i in range(len(base))]
    return names, colours, centres, width


def _to_linear(c: np.ndarray) -> np.ndarray:
    c = np.asarray(c, np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def _to_srgb(c: np.ndarray) -> np.ndarray:
    return np.where(c <= 0.0031308, c * 12.92, 1.055 * np.power(np.maximum(c, 0), 1 / 2.4) - 0.055)
