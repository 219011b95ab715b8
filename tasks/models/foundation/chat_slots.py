"""Slot logic shared by every chat-style provider: interpret, detect, score and quadrant over a `chat` call.

A provider module (anthropic_backend, openai_backend, openai_compatible) supplies the wire format as
`_chat(system, messages) -> reply text`; messages are {"role", "content"} where content is a string or a list
of parts {"type": "text", "text"} / {"type": "image", "rgb": (H, W, 3) uint8}. Everything here is the same
whichever model answers, so switching a slot between providers is a change of YAML only.
"""
from __future__ import annotations

from pathlib import Path
from typing import Optional

import numpy as np
import yaml

from twinframe.core.artifacts import CandidateScore, Detections, Masks, Scores, TaskSpec, TwinSet, ViewBox
from twinframe.core.errors import PipelineError
from twinframe.core.fingerprint import source_fingerprint
from twinframe.tasks.models.foundation import prompts, replies
from twinframe.tasks.models.foundation.http_client import ReplyError, ask_until_valid, truncate

_SHARED_MODULES = ("twinframe.tasks.models.foundation.http_client", "twinframe.tasks.models.foundation.prompts", "twinframe.tasks.models.foundation.replies",
                   "twinframe.tasks.models.foundation.chat_slots")


class ChatBackend:
    """Base of the chat backends: settings, the exchange record, and the cache fingerprint."""

    kind_label = "chat"

    def __init__(self, settings):
        self.settings = settings
        self.exchanges: list[dict] = []

    @classmethod
    def fingerprint_settings(cls, settings) -> str:
        """The prompts and parsers are part of what a remote stage computes: editing them re-asks."""
        return source_fingerprint((*_SHARED_MODULES, cls.__module__))

    def _chat(self, system: str, messages: list[dict]) -> str:
        raise NotImplementedError

    def _ask(self, system: str, messages: list[dict], parse, what: str):
        return ask_until_valid(lambda m: self._chat(system, m), messages, parse,
                               max_reasks=self.settings.max_reasks, what=f"{what} ({self.settings.kind} "
                               f"{self.settings.model})", feedback=prompts.reask_feedback)


class ChatInterpreter(ChatBackend):
    """interpret: request -> TaskSpec, the reply checked against replies.InterpretReply."""

    def interpret(self, request: str) -> TaskSpec:
        vocab = knowledge_vocabulary() if getattr(self.settings, "use_knowledge_names", True) else None
        system, messages = prompts.interpret_messages(request, vocab)
        r = self._ask(system, messages, lambda t: replies.parse_json(t, replies.InterpretReply), "interpret")
        return TaskSpec(request=request, task_id=f"{replies.snake(r.tool)}_{r.feature_key}", tool=r.tool,
                        target=r.target, action=r.action, feature=r.feature, feature_key=r.feature_key,
                        feature_type=r.feature_type, image_prompt=r.image_prompt,
                        detection_query=r.detection_query, match_score=1.0, matched_phrase="",
                        backend=f"{self.settings.kind}:{self.settings.model}")


class ChatDetector(ChatBackend):
    """detect: each twin image and the relation-based query -> one box per view (None when not visible)."""

    answer_format = prompts.JSON_BOX_FORMAT

    def detect(self, twins: TwinSet, spec: TaskSpec) -> Detections:
        query = prompts.detect_text(spec, self._answer_format())
        boxes = []
        for i, view in enumerate(twins.views):
            h, w = view.rgb.shape[:2]
            messages = [{"role": "user", "content": [{"type": "image", "rgb": view.rgb},
                                                     {"type": "text", "text": query}]}]
            box, conf, reason = self._ask(None, messages, lambda t, w=w, h=h: self._parse_box(t, w, h),
                                          f"detect view {i}")
            boxes.append(ViewBox(view=i, box_xyxy=box, confidence=conf if box else 0.0, reason=reason))
        return Detections(query=query, boxes=boxes, backend=f"{self.settings.kind}:{self.settings.model}")

    def _answer_format(self) -> str:
        return self.answer_format

    def _parse_box(self, text: str, width: int, height: int):
        r = replies.parse_json(text, replies.JsonBoxReply)
        if not r.found:
            return None, 0.0, r.reason or "the model did not find the region"
        box = replies.parse_box(f"[[{','.join(str(v) for v in r.box)}]]", width, height, "norm1000")
        return box, float(r.confidence), r.reason


class ChatScorer(ChatBackend):
    """score: the second agent sees all candidates (mask in blue, its box in red) and scores each 0-10."""

    def score(self, twins: TwinSet, masks: Masks, spec: TaskSpec) -> Scores:
        views = [i for i, m in enumerate(masks.masks) if m is not None and np.any(m)]
        if not views:
            raise PipelineError("score: no view has a usable mask to score (reasons: "
                                f"{'; '.join(masks.reasons) or 'none given'}); check the detect and segment "
                                "stages' outputs with `twinframe artifacts show`")
        content: list[dict] = []
        for i in views:
            content += [{"type": "text", "text": f"Candidate {i}:"},
                        {"type": "image", "rgb": overlay(twins.views[i].rgb, masks.masks[i])}]
        content.append({"type": "text", "text": prompts.score_text(spec, views)})
        r = self._ask(prompts.SCORE_SYSTEM, [{"role": "user", "content": content}],
                      lambda t: replies.parse_score(t, views), "score")
        by_view = {c.view: c for c in r.candidates}
        cands = []
        for i in range(len(twins.views)):
            if i in by_view:
                cands.append(CandidateScore(view=i, score=round(by_view[i].score / 10.0, 4),
                                            reason=by_view[i].reason))
            else:
                why = masks.reasons[i] if i < len(masks.reasons) and masks.reasons[i] else "no mask"
                cands.append(CandidateScore(view=i, score=0.0, reason=f"not scored: {why}"))
        chosen = max(views, key=lambda v: (by_view[v].score, -v))
        return Scores(candidates=cands, chosen=chosen, backend=f"{self.settings.kind}:{self.settings.model}",
                      feature_type=spec.feature_type)


class ChatQuadrant(ChatBackend):
    """quadrant (the pointing paper): image + request -> one label of the closed set, or not_recognized.

    A reply naming no label (or several) is re-asked with the allowed labels fed back; if it still names
    none, the answer is not_recognized as in the paper ("outside the expected domain"), unless the settings
    ask for an error."""

    def quadrant(self, image_rgb: np.ndarray, request: str) -> str:
        messages = [{"role": "user", "content": [{"type": "image", "rgb": np.asarray(image_rgb, np.uint8)},
                                                 {"type": "text", "text": prompts.quadrant_text(request)}]}]
        try:
            return self._ask(prompts.QUADRANT_SYSTEM, messages, replies.parse_quadrant, "quadrant")
        except PipelineError:
            if getattr(self.settings, "unrecognized", "not_recognized") == "error":
                raise
            return prompts.NOT_RECOGNIZED


def overlay(rgb: np.ndarray, mask: np.ndarray, alpha: float = 0.5) -> np.ndarray:
    """(H, W, 3) uint8 with the mask tinted blue and its bounding box drawn in red (the feature paper, Figure 2)."""
    out = np.asarray(rgb, np.float32).copy()
    m = np.asarray(mask, bool)
    out[m] = (1 - alpha) * out[m] + alpha * np.array([0, 90, 255], np.float32)
    ys, xs = np.nonzero(m)
    if len(xs):
        x0, x1, y0, y1 = xs.min(), xs.max(), ys.min(), ys.max()
        t = max(1, round(min(rgb.shape[:2]) / 200))
        red = np.array([230, 20, 20], np.float32)
        out[y0:y0 + t, x0:x1 + 1] = red
        out[max(y1 - t + 1, 0):y1 + 1, x0:x1 + 1] = red
        out[y0:y1 + 1, x0:x0 + t] = red
        out[y0:y1 + 1, max(x1 - t + 1, 0):x1 + 1] = red
    return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def knowledge_vocabulary(folder: Optional[Path] = None) -> dict[str, list[str]]:
    """The tasks the offline stages know, as "tool / target / feature_key" names read from the knowledge base
    YAML (the procedural twin and the geometric detector are keyed on these three)."""
    from twinframe.tasks.models.offline.knowledge import DEFAULT_KNOWLEDGE_DIR

    keys = ("tool", "target", "feature_key")
    names: list[str] = []
    for f in sorted(Path(folder or DEFAULT_KNOWLEDGE_DIR).glob("*.yaml")):
        try:
            data = yaml.safe_load(f.read_text()) or {}
        except (OSError, yaml.YAMLError):
            continue
        for t in data.get("tasks", []) or []:
            if isinstance(t, dict) and all(isinstance(t.get(k), str) for k in keys):
                names.append(" / ".join(t[k] for k in keys))
    return {" / ".join(keys): names}


__all__ = ["ChatBackend", "ChatInterpreter", "ChatDetector", "ChatScorer", "ChatQuadrant", "overlay",
           "knowledge_vocabulary", "ReplyError", "truncate"]
