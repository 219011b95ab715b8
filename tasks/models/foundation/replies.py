"""What the models must answer: pydantic schemas of the replies, and parsers for the box formats VLMs emit.

Every parser raises `ReplyError` with a message meant to be fed back to the model on a re-ask.

Box formats (`parse_box`): JSON {"box": [...]} / {"bbox_2d": [...]} / {"bbox": [...]}; CogVLM's grounding
answer `[[x0,y0,x1,y1]]` (0-1000, often zero-padded: [[086,540,400,760]]); Qwen-VL `<box>(x0,y0),(x1,y1)</box>`
and Qwen2-VL `<|box_start|>(x0,y0),(x1,y1)<|box_end|>` (both 0-1000); a bare `x0, y0, x1, y1`. Coordinates are
normalised 0-1000 (CogVLM, Qwen-VL, Qwen2-VL, our JSON prompt), pixels (Qwen2.5-VL's bbox_2d) or fractions 0-1;
"auto" decides from the format and the values.
"""
from __future__ import annotations

import json
import re
from typing import Literal, Optional

from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from twinframe.core.artifacts import FeatureType
from twinframe.tasks.models.foundation.http_client import ReplyError
from twinframe.tasks.models.foundation.prompts import NOT_RECOGNIZED, QUADRANT_LABELS

Coords = Literal["auto", "norm1000", "pixel", "norm1"]
_STRICT = ConfigDict(frozen=True, extra="ignore", str_strip_whitespace=True)


class InterpretReply(BaseModel):
    """The interpret answer (the feature paper, Figure 2 step 1): objects, action, feature and its type, two prompts."""

    model_config = _STRICT
    tool: str = Field(min_length=1, max_length=60)
    target: str = Field(min_length=1, max_length=60)
    action: str = Field(min_length=1, max_length=60)
    feature: str = Field(min_length=1, max_length=80)
    feature_key: str = Field("", max_length=80)
    feature_type: FeatureType
    image_prompt: str = Field(min_length=20, max_length=4000)
    detection_query: str = Field(min_length=8, max_length=400)

    @field_validator("tool", "target", "action", "feature")
    @classmethod
    def _lower(cls, v: str) -> str:
        return v.lower()

    @field_validator("feature_type", mode="before")
    @classmethod
    def _type_lower(cls, v):
        return v.strip().lower() if isinstance(v, str) else v

    @model_validator(mode="after")
    def _relation(self) -> "InterpretReply":
        key = snake(self.feature_key or self.feature)
        if not key:
            raise ValueError("feature_key must contain letters, e.g. striking_face")
        object.__setattr__(self, "feature_key", key)
        if not _mentions(self.detection_query, self.target):
            raise ValueError(f"detection_query must ask about the feature in its relation to the {self.target!r} "
                             f"(e.g. \"Where is 'the {self.tool} surface which touches the {self.target}' in the "
                             f"image?\"), got {self.detection_query!r}")
        missing = [o for o in (self.tool, self.target) if not _mentions(self.image_prompt, o)]
        if missing:
            raise ValueError(f"image_prompt must show both objects; it does not mention {', '.join(missing)}")
        return self


class JsonBoxReply(BaseModel):
    """The detect answer asked for by prompts.JSON_BOX_FORMAT."""

    model_config = _STRICT
    found: bool
    box: Optional[list[float]] = None
    confidence: float = Field(1.0, ge=0, le=1)
    reason: str = ""

    @model_validator(mode="after")
    def _box_when_found(self) -> "JsonBoxReply":
        if self.found and (self.box is None or len(self.box) != 4):
            raise ValueError("found is true, so box must be four numbers [x0, y0, x1, y1]")
        return self


class CandidateReply(BaseModel):
    model_config = _STRICT
    view: int
    score: float = Field(ge=0, le=10)
    reason: str = Field(min_length=1, max_length=1000)


class ScoreReply(BaseModel):
    """The score answer: one entry per candidate shown, each with a score 0-10 and a reason."""

    model_config = _STRICT
    candidates: list[CandidateReply] = Field(min_length=1)


def parse_json(text: str, schema: type[BaseModel], **check) -> BaseModel:
    """The first JSON object in `text` (code fences and chatter around it allowed), validated by `schema`."""
    obj = extract_json(text)
    try:
        return schema.model_validate(obj)
    except ValidationError as e:
        raise ReplyError(_concise(e)) from None


def parse_score(text: str, views: list[int]) -> ScoreReply:
    reply = parse_json(text, ScoreReply)
    got = sorted(c.view for c in reply.candidates)
    if got != sorted(views):
        raise ReplyError(f"the candidates scored are {got}, expected exactly one entry for each of {sorted(views)}")
    return reply


def extract_json(text: str) -> dict:
    """The first balanced {...} of the text, parsed."""
    if not isinstance(text, str) or not text.strip():
        raise ReplyError("the reply is empty; a JSON object was expected")
    body = re.sub(r"```(?:json)?", "", text)
    start = body.find("{")
    while start != -1:
        end = _balanced_end(body, start)
        if end is None:
            break
        try:
            obj = json.loads(body[start:end])
            if isinstance(obj, dict):
                return obj
        except json.JSONDecodeError:
            pass
        start = body.find("{", start + 1)
    raise ReplyError("the reply holds no valid JSON object")


def parse_quadrant(text: str) -> str:
    """One label of the closed set (or not_recognized), from "lower_left", "the lower-left quadrant",
    "Lower Left." or {"quadrant": "lower_left"}; ReplyError when none or several labels are named."""
    raw = text or ""
    try:
        obj = extract_json(raw)
        raw = str(obj.get("quadrant", obj.get("label", raw)))
    except ReplyError:
        pass
    norm = re.sub(r"[^a-z]+", "_", raw.lower())
    if re.search(r"not_?recogni[sz]ed", norm):
        found = {NOT_RECOGNIZED}
    else:
        found = {lab for lab in QUADRANT_LABELS if lab in norm
                 or f"{lab.split('_')[1]}_{lab.split('_')[0]}" in norm}      # "left_lower" too
    if len(found) != 1:
        allowed = ", ".join([*QUADRANT_LABELS, NOT_RECOGNIZED])
        what = "no label" if not found else f"several labels ({', '.join(sorted(found))})"
        raise ReplyError(f"the answer names {what}; answer with exactly one of: {allowed}")
    return found.pop()


_GROUNDING = [
    re.compile(r"<\|box_start\|>\s*\(\s*([\d.]+)\s*,\s*([\d.]+)\s*\)\s*,\s*\(\s*([\d.]+)\s*,\s*([\d.]+)\s*\)"),
    re.compile(r"<box>\s*\(\s*([\d.]+)\s*,\s*([\d.]+)\s*\)\s*,\s*\(\s*([\d.]+)\s*,\s*([\d.]+)\s*\)\s*</box>"),
    re.compile(r"\[\[\s*([\d.]+)\s*,\s*([\d.]+)\s*,\s*([\d.]+)\s*,\s*([\d.]+)\s*\]"),
]
_BARE = re.compile(r"\(?\[?\s*(\d+(?:\.\d+)?)\s*,\s*(\d+(?:\.\d+)?)\s*\)?\s*,\s*\(?\s*(\d+(?:\.\d+)?)\s*,\s*"
                   r"(\d+(?:\.\d+)?)\s*\]?\)?")
_NONE = re.compile(r"^\W*(none|no|not (?:found|visible|present)|nothing)\b", re.IGNORECASE)


def parse_box(text: str, width: int, height: int, coords: Coords = "auto") -> Optional[tuple[float, float, float,
                                                                                              float]]:
    """The first box in a VLM's reply as pixel (x0, y0, x1, y1) in an image of `width` x `height`; None when the
    reply says plainly that the region is not there ("none", "not found", or JSON found: false)."""
    if _NONE.match(text or ""):
        return None
    nums, fmt = _find_box(text)
    if fmt == "none":
        return None
    if nums is None:
        raise ReplyError("the reply holds no bounding box; give it as [[x0,y0,x1,y1]] with coordinates "
                         "normalised to 0-1000, or answer none if the region is not visible")
    mode = coords if coords != "auto" else _guess_coords(nums, fmt, width, height)
    scale = {"norm1000": (width / 1000.0, height / 1000.0), "pixel": (1.0, 1.0), "norm1": (float(width), float(height))}
    sx, sy = scale[mode]
    x0, y0, x1, y1 = nums[0] * sx, nums[1] * sy, nums[2] * sx, nums[3] * sy
    x0, x1 = sorted((x0, x1))
    y0, y1 = sorted((y0, y1))
    x0, x1 = max(0.0, x0), min(float(width), x1)
    y0, y1 = max(0.0, y0), min(float(height), y1)
    if x1 - x0 < 1 or y1 - y0 < 1:
        raise ReplyError(f"the box {nums} ({mode} coordinates) has no area inside the {width}x{height} image")
    return (round(x0, 2), round(y0, 2), round(x1, 2), round(y1, 2))


def snake(text: str) -> str:
    return "_".join(re.findall(r"[a-z0-9]+", text.lower()))


def _find_box(text: str) -> tuple[Optional[list[float]], str]:
    text = text or ""
    try:
        obj = extract_json(text)
    except ReplyError:
        obj = None
    if obj is not None:
        if obj.get("found") is False:
            return None, "none"
        for key, fmt in (("bbox_2d", "pixel"), ("box", "norm1000"), ("bbox", "auto"), ("box_2d", "norm1000")):
            v = obj.get(key)
            if isinstance(v, list) and len(v) == 4 and all(isinstance(x, (int, float)) for x in v):
                return [float(x) for x in v], fmt
    for pat in _GROUNDING:
        m = pat.search(text)
        if m:
            return [float(g) for g in m.groups()], "norm1000"
    m = _BARE.search(text)
    if m:
        return [float(g) for g in m.groups()], "auto"
    return None, ""


def _guess_coords(nums: list[float], fmt: str, width: int, height: int) -> str:
    if all(0 <= v <= 1.0 for v in nums) and any(v > 0 for v in nums):
        return "norm1"
    if fmt in ("norm1000", "pixel"):
        return fmt
    return "pixel" if max(nums) > 1000 else "norm1000"


def _balanced_end(s: str, start: int) -> Optional[int]:
    depth, in_str, esc = 0, False, False
    for i in range(start, len(s)):
        c = s[i]
        if in_str:
            if esc:
                esc = False
            elif c == "\\":
                esc = True
            elif c == '"':
                in_str = False
            continue
        if c == '"':
            in_str = True
        elif c == "{":
            depth += 1
        elif c == "}":
            depth -= 1
            if depth == 0:
                return i + 1
    return None


def _mentions(text: str, name: str) -> bool:
    words = set(re.findall(r"[a-z]+", text.lower()))
    return any(w in words or w.rstrip("s") in words or w + "s" in words for w in re.findall(r"[a-z]+", name.lower()))


def _concise(e: ValidationError) -> str:
    parts = []
    for err in e.errors()[:5]:
        loc = ".".join(str(p) for p in err["loc"]) or "the object"
        parts.append(f"{loc}: {err['msg']}")
    return "; ".join(parts)


__all__ = ["InterpretReply", "JsonBoxReply", "CandidateReply", "ScoreReply", "parse_json", "parse_score",
           "extract_json", "parse_quadrant", "parse_box", "snake", "Coords"]
