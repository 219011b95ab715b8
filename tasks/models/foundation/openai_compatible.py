"""Self-hosted models behind an OpenAI-style chat API (vLLM, SGLang, LMDeploy, llama.cpp server, ...):
CogVLM or Qwen-VL for detect (the feature paper used CogVLM), and any chat model for interpret, score and quadrant.

The detector understands the box formats such models emit (see twinframe.tasks.models.foundation.replies.parse_box): CogVLM's
`[[x0,y0,x1,y1]]` and Qwen-VL's grounding tags in 0-1000 coordinates, Qwen2.5-VL's JSON bbox_2d in pixels, or
plain numbers; `coords` fixes the convention when "auto" guesses wrong. A key is optional: set api_key_env
when the server wants one (vLLM's --api-key), and it is sent as a Bearer token.
"""
from __future__ import annotations

from typing import Literal, Optional

from pydantic import Field

from twinframe.tasks.models.foundation import prompts, replies
from twinframe.tasks.models.foundation.chat_slots import ChatDetector, ChatInterpreter, ChatQuadrant, ChatScorer
from twinframe.tasks.models.foundation.http_client import RemoteSettings
from twinframe.tasks.models.foundation.openai_backend import OpenAIChatTransport

LOCAL_URL = "http://127.0.0.1:8000/v1"


class CompatibleSettings(RemoteSettings):
    kind: Literal["openai-compatible"] = "openai-compatible"
    model: str = "cogvlm2"
    base_url: str = LOCAL_URL
    api_key_env: Optional[str] = None
    timeout_s: float = Field(120.0, gt=0, le=900)
    backoff_s: float = Field(0.5, ge=0, le=60)
    json_mode: bool = False          # many servers do not support response_format


class _Compatible(OpenAIChatTransport):
    Settings = CompatibleSettings
    default_url = ""                 # every base URL is the user's own: doctor may contact it
    extra = "openai-compatible"
    token_field = "max_tokens"

    @property
    def key_required(self) -> bool:  # type: ignore[override]
        return bool(self.settings.api_key_env)

    @classmethod
    def check(cls, settings, contact: bool = True) -> tuple[bool, str]:
        from twinframe.tasks.models.foundation.http_client import check_remote
        return check_remote(settings, cls.default_url, extra=cls.extra, key_required=bool(settings.api_key_env),
                            contact=contact)


class CompatibleDetector(_Compatible, ChatDetector):
    """`openai-compatible` in the detect slot: a grounding VLM (CogVLM, Qwen-VL) on the user's server."""

    class Settings(CompatibleSettings):
        box_format: Literal["grounding", "json"] = "grounding"   # what the prompt asks for
        answer_format: Optional[str] = None       # replaces the format sentence after the query, if given
        coords: replies.Coords = "auto"
        max_tokens: int = Field(256, ge=16, le=32768)

    def _answer_format(self) -> str:
        s = self.settings
        if s.answer_format is not None:
            return s.answer_format
        return prompts.GROUNDING_BOX_FORMAT if s.box_format == "grounding" else prompts.JSON_BOX_FORMAT

    def _parse_box(self, text: str, width: int, height: int):
        if self.settings.box_format == "json":
            try:
                r = replies.parse_json(text, replies.JsonBoxReply)
            except replies.ReplyError:
                r = None                          # not our JSON: try the free-form formats below
            if r is not None:
                if not r.found:
                    return None, 0.0, r.reason or "the model did not find the region"
                coords = "norm1000" if self.settings.coords == "auto" else self.settings.coords
                box = replies.parse_box("[[" + ",".join(str(v) for v in r.box) + "]]", width, height, coords)
                return box, float(r.confidence), r.reason
        box = replies.parse_box(text, width, height, self.settings.coords)
        reason = replies_reason(text)
        return box, (1.0 if box else 0.0), reason if box else f"the model did not find the region: {reason}"


class CompatibleInterpreter(_Compatible, ChatInterpreter):
    """`openai-compatible` in the interpret slot."""

    class Settings(CompatibleSettings):
        model: str = "qwen2.5-7b-instruct"
        use_knowledge_names: bool = True


class CompatibleScorer(_Compatible, ChatScorer):
    """`openai-compatible` in the score slot (a VLM that takes several images per message)."""

    class Settings(CompatibleSettings):
        model: str = "qwen2.5-vl-7b-instruct"
        max_tokens: int = Field(1500, ge=16, le=32768)


class CompatibleQuadrant(_Compatible, ChatQuadrant):
    """`openai-compatible` in the quadrant slot."""

    wants_json = False

    class Settings(CompatibleSettings):
        model: str = "qwen2.5-vl-7b-instruct"
        max_tokens: int = Field(64, ge=16, le=32768)
        unrecognized: Literal["not_recognized", "error"] = "not_recognized"


def replies_reason(text: str) -> str:
    """The reply itself, shortened, as the box's reason (grounding models give no other)."""
    t = " ".join((text or "").split())
    return t if len(t) <= 160 else t[:157] + "..."


__all__ = ["CompatibleDetector", "CompatibleInterpreter", "CompatibleScorer", "CompatibleQuadrant",
           "CompatibleSettings", "LOCAL_URL"]
