"""reconstruct: the chosen twin image's mask -> the twin tool mesh with its feature labelled, in the twin's frame."""
from __future__ import annotations

from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Masks, Scores, TwinFeature, TwinSet
from twinframe.core.errors import PipelineError
from twinframe.tasks.models.base import ReconstructBackend


class ReconstructConfig(BaseModel):
    """What the stage demands of any reconstructor: at least `min_feature_points` labelled feature points."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    min_feature_points: int = Field(20, ge=1)


def reconstruct(twins: TwinSet, masks: Masks, scores: Scores, cfg: ReconstructConfig,
                backend: ReconstructBackend) -> TwinFeature:
    """Twin mesh (part 1 = feature) and feature points."""
    out = backend.reconstruct(twins, masks, scores)
    n = len(out.feature_points)
    if n < cfg.min_feature_points:
        raise PipelineError(f"reconstruct: {n} feature points from view {out.view} < min_feature_points "
                            f"{cfg.min_feature_points}; the chosen mask is too small; inspect the masks.")
    return out
