"""Which backends each model slot offers, by the name a config uses (`backends.<slot>: <kind>`).

The first backend of each slot is its default: always the offline one, which needs no key, GPU or
download. Foundation-model adapters are listed after it.
"""
from __future__ import annotations

from twinframe.tasks.models.foundation import anthropic_backend as _claude
from twinframe.tasks.models.foundation import openai_backend as _openai
from twinframe.tasks.models.foundation import openai_compatible as _compat
from twinframe.tasks.models.foundation.sam2_backend import Sam2Segmenter
from twinframe.tasks.models.foundation.sf3d_backend import Sf3dReconstructor
from twinframe.tasks.models.offline.colour_quadrant import ColourQuadrant
from twinframe.tasks.models.offline.contact_geometry import ContactGeometryDetector
from twinframe.tasks.models.offline.depth_lift import DepthLift
from twinframe.tasks.models.offline.geometric_quality import GeometricQualityScorer
from twinframe.tasks.models.offline.grabcut import GrabCutSegmenter
from twinframe.tasks.models.offline.knowledge import KnowledgeInterpreter
from twinframe.tasks.models.offline.procedural import ProceduralTwin

FEATURE_SLOTS: dict[str, dict[str, type]] = {
    "interpret": {"knowledge": KnowledgeInterpreter},
    "twin": {"procedural": ProceduralTwin},
    "detect": {"contact-geometry": ContactGeometryDetector},
    "segment": {"grabcut": GrabCutSegmenter},
    "score": {"geometric-quality": GeometricQualityScorer},
    "reconstruct": {"depth-lift": DepthLift},
}

POINTING_SLOTS: dict[str, dict[str, type]] = {
    "quadrant": {"colour": ColourQuadrant},
}


def default_backend(slot: str):
    """The offline default of `slot` with its default settings: what a config that names no backend gets."""
    table = FEATURE_SLOTS.get(slot) or POINTING_SLOTS[slot]
    cls = next(iter(table.values()))
    return cls(cls.Settings())


def all_kinds() -> set[str]:
    return {kind for slots in (FEATURE_SLOTS, POINTING_SLOTS) for table in slots.values() for kind in table}


# Foundation-model adapters (issue 6), added after each slot's offline default, which stays first and the
# default; a slot joins here once its offline default is in the tables above.
FOUNDATION_SLOTS: dict[str, dict[str, type]] = {
    "interpret": {"anthropic": _claude.ClaudeInterpreter, "openai": _openai.OpenAIInterpreter,
                  "openai-compatible": _compat.CompatibleInterpreter},
    "twin": {"openai": _openai.DalleTwin},
    "detect": {"openai": _openai.OpenAIDetector, "openai-compatible": _compat.CompatibleDetector},
    "segment": {"sam2": Sam2Segmenter},
    "score": {"anthropic": _claude.ClaudeScorer, "openai": _openai.OpenAIScorer,
              "openai-compatible": _compat.CompatibleScorer},
    "reconstruct": {"sf3d": Sf3dReconstructor},
    "quadrant": {"anthropic": _claude.ClaudeQuadrant, "openai": _openai.OpenAIQuadrant,
                 "openai-compatible": _compat.CompatibleQuadrant},
}


def _add_foundation(slots: dict[str, dict[str, type]]) -> None:
    for slot, table in FOUNDATION_SLOTS.items():
        if slot in slots and slots[slot]:
            for kind, cls in table.items():
                slots[slot].setdefault(kind, cls)


_add_foundation(FEATURE_SLOTS)
_add_foundation(POINTING_SLOTS)
