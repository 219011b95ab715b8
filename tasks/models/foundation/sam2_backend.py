"""Segment backend `sam2`: SAM 2 (the sam2 package, a local checkpoint) prompted by each view's box, as the feature paper
used SAMv2 after the VLM's boxes.

Needs `pip install 'twinframe[sam2]'` (sam2 and torch) and a checkpoint file downloaded by the user, e.g.
sam2.1_hiera_small.pt with its model config name configs/sam2.1/sam2.1_hiera_s.yaml. The model is built once,
on the first segment call, on the CPU unless `device` says otherwise.
"""
from __future__ import annotations

import importlib.util
from pathlib import Path
from typing import Literal, Optional

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from twinframe.core.artifacts import Detections, Masks, TwinSet
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.core.fingerprint import file_fingerprint
from twinframe.tasks.models.box_prompts import segment_each_box

_INSTALL = "pip install 'twinframe[sam2]'"


class Sam2Segmenter:
    """One mask per view from SAM 2's image predictor with the view's box as the prompt; no box -> no mask."""

    class Settings(BaseModel):
        model_config = ConfigDict(frozen=True, extra="forbid")
        kind: Literal["sam2"] = "sam2"
        checkpoint: Optional[Path] = None                    # e.g. checkpoints/sam2.1_hiera_small.pt
        model_cfg: str = "configs/sam2.1/sam2.1_hiera_s.yaml"   # the config name that matches the checkpoint
        device: str = "cpu"
        multimask: bool = True                               # ask for 3 masks, keep the best-scored one
        mask_threshold: float = 0.0                          # on SAM's logits
        min_score: float = Field(0.0, ge=0, le=1)            # a predicted IoU below this gives no mask

    def __init__(self, settings: Optional["Sam2Segmenter.Settings"] = None):
        self.settings = settings or self.Settings()
        self.exchanges: list[dict] = []
        problem = self.problem(self.settings)
        if problem:
            raise ConfigError(problem)
        self._predictor = None

    @classmethod
    def problem(cls, settings) -> str:
        """Why this backend cannot run here ("" when it can): a missing package or checkpoint."""
        missing = [m for m in ("torch", "sam2") if importlib.util.find_spec(m) is None]
        if missing:
            return (f"the sam2 segment backend needs {' and '.join(missing)}, not installed; install with: "
                    f"{_INSTALL}")
        if settings.checkpoint is None:
            return ("backends.segment.checkpoint is not set; download a SAM 2 checkpoint (e.g. "
                    "sam2.1_hiera_small.pt) and give its path, with model_cfg naming its config")
        if not Path(settings.checkpoint).is_file():
            return (f"backends.segment.checkpoint: the SAM 2 checkpoint {settings.checkpoint} was not found; "
                    "check the path (relative paths are against the config file's folder)")
        return ""

    @classmethod
    def check(cls, settings, contact: bool = True) -> tuple[bool, str]:
        problem = cls.problem(settings)
        return (not problem, problem or f"checkpoint {settings.checkpoint} found; device {settings.device}")

    @classmethod
    def fingerprint_settings(cls, settings) -> str:
        """The checkpoint's identity (size and the hash of its first and last MiB), cheap for big files."""
        return file_fingerprint(settings.checkpoint)

    def segment(self, twins: TwinSet, detections: Detections) -> Masks:
        return segment_each_box(twins, detections, self._one, self.settings.kind)

    def _one(self, rgb: np.ndarray, box) -> tuple[Optional[np.ndarray], str]:
        s = self.settings
        predictor = self._load()
        predictor.set_image(np.ascontiguousarray(rgb, dtype=np.uint8))
        out = predictor.predict(box=np.asarray(box, np.float32)[None, :], multimask_output=s.multimask,
                                return_logits=True)
        masks, scores = np.asarray(out[0]), np.asarray(out[1]).reshape(-1)
        if masks.ndim == 4:                                  # (1, C, H, W) for a batch of one box
            masks = masks[0]
        best = int(np.argmax(scores))
        mask = masks[best] > s.mask_threshold
        if mask.shape != rgb.shape[:2]:
            raise PipelineError(f"segment (sam2): a mask of shape {mask.shape} came back for an image of "
                                f"{rgb.shape[:2]}; check that model_cfg matches the checkpoint")
        if float(scores[best]) < s.min_score or not mask.any():
            return None, f"SAM 2 found no confident mask in box {tuple(round(float(c), 1) for c in box)} " \
                         f"(predicted IoU {float(scores[best]):.2f} < min_score {s.min_score})"
        return mask, f"SAM 2 mask of {int(mask.sum())} px, predicted IoU {float(scores[best]):.2f}"

    def _load(self):
        if self._predictor is None:
            from sam2.build_sam import build_sam2
            from sam2.sam2_image_predictor import SAM2ImagePredictor

            s = self.settings
            try:
                model = build_sam2(s.model_cfg, str(s.checkpoint), device=s.device)
            except (RuntimeError, KeyError, ValueError) as e:
                raise ConfigError(f"backends.segment: SAM 2 could not load {s.checkpoint} with model_cfg "
                                  f"{s.model_cfg!r} ({type(e).__name__}: {str(e)[:200]}); the config must match the "
                                  "checkpoint (e.g. sam2.1_hiera_s.yaml for sam2.1_hiera_small.pt)") from None
            self._predictor = SAM2ImagePredictor(model, mask_threshold=s.mask_threshold)
        return self._predictor


__all__ = ["Sam2Segmenter"]
