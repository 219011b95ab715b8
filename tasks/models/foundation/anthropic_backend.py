"""Claude backends (Anthropic Messages API) for the interpret, score and quadrant slots.

Wire format: POST {base_url}/v1/messages with headers x-api-key, anthropic-version and content-type; body
{"model", "max_tokens", "system", "messages": [{"role", "content": [{"type": "text", "text"} |
{"type": "image", "source": {"type": "base64", "media_type": "image/png", "data"}}]}]}; the reply's
"content" is a list of blocks whose "text" blocks hold the answer. The feature paper used Claude for task
interpretation and as the second, scoring agent.
"""
from __future__ import annotations

from typing import Literal, Optional

from pydantic import Field

from twinframe.tasks.models.foundation.chat_slots import ChatBackend, ChatInterpreter, ChatQuadrant, ChatScorer
from twinframe.tasks.models.foundation.http_client import HttpClient, RemoteSettings, check_remote, png_base64

ANTHROPIC_URL = "https://api.anthropic.com"
ANTHROPIC_VERSION = "2023-06-01"
DEFAULT_MODEL = "claude-sonnet-4-5"


class AnthropicSettings(RemoteSettings):
    kind: Literal["anthropic"] = "anthropic"
    model: str = DEFAULT_MODEL
    base_url: str = ANTHROPIC_URL
    api_key_env: Optional[str] = "ANTHROPIC_API_KEY"
    anthropic_version: str = ANTHROPIC_VERSION


class _Claude(ChatBackend):
    Settings = AnthropicSettings

    def __init__(self, settings: Optional[AnthropicSettings] = None):
        super().__init__(settings or self.Settings())
        self.client = HttpClient("anthropic", self.settings, extra="anthropic", exchanges=self.exchanges)

    @classmethod
    def check(cls, settings: AnthropicSettings, contact: bool = True) -> tuple[bool, str]:
        return check_remote(settings, ANTHROPIC_URL, extra="anthropic", contact=contact)

    def _chat(self, system: Optional[str], messages: list[dict]) -> str:
        s = self.settings
        body: dict = {"model": s.model, "max_tokens": s.max_tokens,
                      "messages": [{"role": m["role"], "content": _content(m["content"])} for m in messages]}
        if system:
            body["system"] = system
        if s.temperature is not None:
            body["temperature"] = s.temperature
        headers = {"x-api-key": self.client.api_key() or "", "anthropic-version": s.anthropic_version,
                   "content-type": "application/json"}
        reply = self.client.post_json("v1/messages", body, headers)
        blocks = reply.get("content") if isinstance(reply, dict) else None
        if not isinstance(blocks, list):
            return ""
        return "".join(b.get("text", "") for b in blocks if isinstance(b, dict) and b.get("type") == "text")


class ClaudeInterpreter(_Claude, ChatInterpreter):
    """`anthropic` in the interpret slot."""

    class Settings(AnthropicSettings):
        use_knowledge_names: bool = True     # ask the model to reuse tool/target/feature names the offline stages know


class ClaudeScorer(_Claude, ChatScorer):
    """`anthropic` in the score slot: the second agent of the feature paper."""

    class Settings(AnthropicSettings):
        max_tokens: int = Field(1500, ge=16, le=32768)


class ClaudeQuadrant(_Claude, ChatQuadrant):
    """`anthropic` in the quadrant slot (the pointing paper's closed label set)."""

    class Settings(AnthropicSettings):
        max_tokens: int = Field(64, ge=16, le=32768)
        unrecognized: Literal["not_recognized", "error"] = "not_recognized"


def _content(content) -> list[dict] | str:
    if isinstance(content, str):
        return content
    out = []
    for part in content:
        if part["type"] == "image":
            out.append({"type": "image", "source": {"type": "base64", "media_type": "image/png",
                                                    "data": png_base64(part["rgb"])}})
        else:
            out.append({"type": "text", "text": part["text"]})
    return out


__all__ = ["ClaudeInterpreter", "ClaudeScorer", "ClaudeQuadrant", "AnthropicSettings", "ANTHROPIC_URL"]
