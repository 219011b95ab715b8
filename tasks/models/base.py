"""The interface of each model slot: what a backend takes and returns, whatever computes it.

A backend is a class with a frozen pydantic `Settings` model (its `kind` names the backend, the rest
are its settings) and one method for its slot. Offline defaults and foundation-model adapters
implement the same method, so switching a slot is a change of YAML only.
"""
from __future__ import annotations

from typing import Protocol

import numpy as np

from twinframe.core.artifacts import Detections, Masks, Scores, TaskSpec, TwinFeature, TwinSet


class InterpretBackend(Protocol):
    def interpret(self, request: str) -> TaskSpec: ...


class TwinBackend(Protocol):
    def make_twins(self, spec: TaskSpec, cfg) -> TwinSet: ...          # cfg: twinframe.tasks.twin.TwinConfig


class DetectBackend(Protocol):
    def detect(self, twins: TwinSet, spec: TaskSpec) -> Detections: ...   # images + query -> boxes


class SegmentBackend(Protocol):
    def segment(self, twins: TwinSet, detections: Detections) -> Masks: ...   # image + box -> mask


class ScoreBackend(Protocol):
    def score(self, twins: TwinSet, masks: Masks, spec: TaskSpec) -> Scores: ...   # candidates -> scores


class ReconstructBackend(Protocol):
    def reconstruct(self, twins: TwinSet, masks: Masks, scores: Scores) -> TwinFeature: ...  # image + mask -> mesh + labels


class QuadrantBackend(Protocol):
    def quadrant(self, image_rgb: np.ndarray, request: str) -> str: ...   # one of the closed label set or "not_recognized"
