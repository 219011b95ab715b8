"""The pointing flow's stages: the quadrant a backend names from the closed label set, then where to point.

After the educational robotics study of VLM-guided pointing: the model only chooses among four labels;
the wheel's symmetry gives the quadrant's centroid, so no pixel coordinates come from the model.
"""
from __future__ import annotations

from typing import ClassVar

import numpy as np

from twinframe.core.artifacts import JsonArtifact, register_type
from twinframe.core.errors import PipelineError
from twinframe.tasks.models.base import QuadrantBackend
from twinframe.tasks.wheel import (
    NOT_RECOGNIZED,
    QUADRANT_LABELS,
    WheelConfig,
    normalize_quadrant,
    quadrant_axes,
    quadrant_centroid,
)


@register_type
class QuadrantAnswer(JsonArtifact):
    """The quadrant a backend named for the request, normalised to the closed label set."""

    type_name: ClassVar[str] = "quadrant"
    request: str
    label: str                             # one of QUADRANT_LABELS or "not_recognized"
    raw_answer: str
    reason: str = ""
    backend: str = ""


@register_type
class PointTarget(JsonArtifact):
    """Where to point, in the arm's base frame: the quadrant's centroid by the wheel's symmetry."""

    type_name: ClassVar[str] = "pointtarget"
    label: str
    target_base_m: tuple[float, float, float]
    normal_base: tuple[float, float, float]
    standoff_m: float


def name_quadrant(image_rgb: np.ndarray, request: str, backend: QuadrantBackend) -> QuadrantAnswer:
    """The backend's answer for the request about `image_rgb` (H, W, 3) uint8, normalised to the closed label
    set; anything else becomes "not_recognized" (kept with the raw answer, never guessed into a label)."""
    reason = ""
    if hasattr(backend, "analyse"):
        analysis = backend.analyse(image_rgb, request)
        raw, reason = analysis.label, analysis.reason
    else:
        raw = backend.quadrant(image_rgb, request)
    kind = getattr(getattr(backend, "settings", None), "kind", "")
    return QuadrantAnswer(request=request, label=normalize_quadrant(raw), raw_answer=str(raw), reason=reason,
                          backend=kind)


def centroid_target(answer: QuadrantAnswer, wheel: WheelConfig) -> PointTarget:
    """The named quadrant's centroid on the wheel, base frame; a not-recognised answer stops the flow here."""
    if answer.label == NOT_RECOGNIZED:
        raise PipelineError(f"quadrant: the {answer.backend or 'quadrant'} backend answered {answer.raw_answer!r} for "
                            f"\"{answer.request}\", which is not one of {', '.join(QUADRANT_LABELS)}"
                            f"{' (' + answer.reason + ')' if answer.reason else ''}; nothing was sent to the arm. "
                            "Ask again naming a colour on the wheel, or try another quadrant backend.")
    target = quadrant_centroid(answer.label, wheel)
    _, _, normal = quadrant_axes(wheel)
    return PointTarget(label=answer.label, target_base_m=tuple(float(x) for x in target),
                       normal_base=tuple(float(x) for x in normal), standoff_m=wheel.standoff_m)
