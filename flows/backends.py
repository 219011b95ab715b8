"""Which backends each model slot offers, by the name a config uses (`backends.<slot>: <kind>`).

The first backend of each slot is its default: always the offline one, which needs no key, GPU or
download. Foundation-model adapters are listed after it.
"""
from __future__ import annotations

from tasks.models.knowledge import KnowledgeInterpreter
from tasks.models.procedural import ProceduralTwin

FEATURE_SLOTS: dict[str, dict[str, type]] = {
    "interpret": {"knowledge": KnowledgeInterpreter},
    "twin": {"procedural": ProceduralTwin},
}

POINTING_SLOTS: dict[str, dict[str, type]] = {}


def all_kinds() -> set[str]:
    return {kind for slots in (FEATURE_SLOTS, POINTING_SLOTS) for table in slots.values() for kind in table}
