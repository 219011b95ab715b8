"""score: the four candidate masks -> a score in [0, 1] and a reason each, and the chosen one (the feature paper, stage 2)."""
from __future__ import annotations

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Masks, Scores, TaskSpec, TwinSet
from twinframe.core.errors import PipelineError
from twinframe.tasks.models.base import ScoreBackend


class ScoreConfig(BaseModel):
    """What the stage demands of any scorer: the chosen candidate must reach `min_score`."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    min_score: float = Field(0.05, ge=0.0, le=1.0)
    # where the twin knows its feature's part (a procedural family's, the region found on a user's twin.mesh), a mask
    # with less than this share of its pixels on that part is not the feature: GrabCut spread from the box over the
    # body round a thin rim, a hidden bottom's or a blade's edge, and the frame then fitted to the body is wrong
    min_on_feature: float = Field(0.5, ge=0.0, le=1.0)


def score(twins: TwinSet, masks: Masks, spec: TaskSpec, cfg: ScoreConfig,
          backend: ScoreBackend) -> Scores:
    """Scores of every candidate (all kept, with reasons)."""
    if all(m is None for m in masks.masks):
        why = "; ".join(f"view {i}: {r}" for i, r in enumerate(masks.reasons))
        raise PipelineError(f"score: none of the {len(masks.masks)} twin views has a mask ({why}); the feature was "
                            "not found in any twin image; try another twin seed (stages.twin.seed) or detect backend.")
    out = _off_feature_refused(backend.score(twins, masks, spec), twins, masks, cfg.min_on_feature)
    best = out.candidates[out.chosen]
    if best.score < cfg.min_score:
        raise PipelineError(f"score: the best candidate (view {out.chosen}) scores {best.score:.2f} < min_score "
                            f"{cfg.min_score:.2f}: {best.reason}; inspect the contact sheet or try another twin seed.")
    if out.feature_type is None:
        out = out.model_copy(update={"feature_type": spec.feature_type})
    return out


def _off_feature_refused(out: Scores, twins: TwinSet, masks: Masks, min_on_feature: float) -> Scores:
    """`out` with every candidate whose mask lies mostly off the twin's own feature part scored 0 (its reason
    saying how much lay on it) and the best of the rest chosen; `out` itself when the twin's views carry no part
    ids or no feature part is known."""
    part = twins.scene.feature_part
    if part is None or min_on_feature <= 0:
        return out
    cands = list(out.candidates)
    for k, c in enumerate(cands):
        view, mask = twins.views[c.view], masks.masks[c.view]
        if mask is None or view.part_id is None or not mask.any() or c.score <= 0:
            continue
        share = float(np.count_nonzero(mask & (view.part_id == part)) / np.count_nonzero(mask))
        if share < min_on_feature:
            cands[k] = c.model_copy(update={"score": 0.0, "reason": (
                f"{c.reason}; but only {100 * share:.0f}% of the mask lies on the twin's {_name(twins, part)} (need "
                f"{100 * min_on_feature:.0f}%, stages.score.min_on_feature): it is not the feature -> 0")})
    best = max(range(len(cands)), key=lambda k: (cands[k].score, -k))
    return out.model_copy(update={"candidates": cands, "chosen": cands[best].view})


def _name(twins: TwinSet, part: int) -> str:
    return f"feature part {twins.scene.part_names.get(part, part)!r}"
