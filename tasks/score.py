"""score: the four candidate masks -> a score in [0, 1] and a reason each, and the chosen one (the feature paper, stage 2)."""
from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Masks, Scores, TaskSpec, TwinSet
from twinframe.core.errors import PipelineError
from twinframe.tasks.models.base import ScoreBackend


class ScoreConfig(BaseModel):
    """What the stage demands of any scorer: the chosen candidate must reach `min_score`."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    min_score: float = Field(0.05, ge=0.0, le=1.0)


def score(twins: TwinSet, masks: Masks, spec: TaskSpec, cfg: ScoreConfig,
          backend: ScoreBackend) -> Scores:
    """Scores of every candidate (all kept, with reasons)."""
    if all(m is None for m in masks.masks):
        why = "; ".join(f"view {i}: {r}" for i, r in enumerate(masks.reasons))
        raise PipelineError(f"score: none of the {len(masks.masks)} twin views has a mask ({why}); the feature was "
                            "not found in any twin image; try another twin seed (stages.twin.seed) or detect backend.")
    out = backend.score(twins, masks, spec)
    best = out.candidates[out.chosen]
    if best.score < cfg.min_score:
        raise PipelineError(f"score: the best candidate (view {out.chosen}) scores {best.score:.2f} < min_score "
                            f"{cfg.min_score:.2f}: {best.reason}; inspect the contact sheet or try another twin seed.")
    if out.feature_type is None:
        out = out.model_copy(update={"feature_type": spec.feature_type})
    return out
