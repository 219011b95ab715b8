"""OpenAI backends: chat completions with images for interpret, detect, score and quadrant (GPT-4o, as seed
001 used), and the images API for the four digital twins (DALL-E 3, as the feature paper used).

Chat wire format: POST {base_url}/chat/completions with `Authorization: Bearer <key>`; body {"model",
"messages": [{"role": "system"|"user"|"assistant", "content": str | [{"type": "text", "text"} |
{"type": "image_url", "image_url": {"url": "data:image/png;base64,..."}}]}]}; the answer is
choices[0].message.content. Images: POST {base_url}/images/generations {"model", "prompt", "n", "size",
"response_format": "b64_json"} (dall-e models; gpt-image models always answer base64); data[i].b64_json.
"""
from __future__ import annotations

import base64
import math
from typing import Literal, Optional

import cv2
import numpy as np
from pydantic import Field

from twinframe.core.artifacts import Camera, TaskSpec, TwinScene, TwinSet, TwinView
from twinframe.core.errors import PipelineError
from twinframe.core.fingerprint import source_fingerprint
from twinframe.tasks.models.foundation.chat_slots import (
    ChatBackend,
    ChatDetector,
    ChatInterpreter,
    ChatQuadrant,
    ChatScorer,
)
from twinframe.tasks.models.foundation.http_client import HttpClient, RemoteSettings, check_remote, png_base64, truncate

OPENAI_URL = "https://api.openai.com/v1"


class OpenAISettings(RemoteSettings):
    kind: Literal["openai"] = "openai"
    model: str = "gpt-4o"
    base_url: str = OPENAI_URL
    api_key_env: Optional[str] = "OPENAI_API_KEY"
    json_mode: bool = True       # response_format json_object where a JSON answer is asked for


class OpenAIChatTransport(ChatBackend):
    """The chat completions wire format, shared with the openai-compatible backends."""

    Settings = OpenAISettings
    default_url = OPENAI_URL
    extra = "openai"
    key_required = True
    token_field = "max_completion_tokens"
    wants_json = True

    def __init__(self, settings=None):
        super().__init__(settings or self.Settings())
        self.client = HttpClient(self.settings.kind, self.settings, extra=self.extra,
                                 key_required=self.key_required, exchanges=self.exchanges)

    @classmethod
    def check(cls, settings, contact: bool = True) -> tuple[bool, str]:
        return check_remote(settings, cls.default_url, extra=cls.extra, key_required=cls.key_required,
                            contact=contact)

    def _chat(self, system: Optional[str], messages: list[dict]) -> str:
        s = self.settings
        wire = ([{"role": "system", "content": system}] if system else []) + \
            [{"role": m["role"], "content": _content(m["content"])} for m in messages]
        body: dict = {"model": s.model, "messages": wire, self.token_field: s.max_tokens}
        if s.temperature is not None:
            body["temperature"] = s.temperature
        if self.wants_json and getattr(s, "json_mode", False):
            body["response_format"] = {"type": "json_object"}
        key = self.client.api_key()
        headers = {"content-type": "application/json", **({"authorization": f"Bearer {key}"} if key else {})}
        reply = self.client.post_json("chat/completions", body, headers)
        try:
            msg = reply["choices"][0]["message"]
        except (KeyError, IndexError, TypeError):
            return ""
        content = msg.get("content") or ""
        if isinstance(content, list):           # some servers answer with content parts
            content = "".join(p.get("text", "") for p in content if isinstance(p, dict))
        if not content and msg.get("refusal"):
            content = f"(refused: {msg['refusal']})"
        return content


class OpenAIInterpreter(OpenAIChatTransport, ChatInterpreter):
    """`openai` in the interpret slot."""

    class Settings(OpenAISettings):
        use_knowledge_names: bool = True


class OpenAIDetector(OpenAIChatTransport, ChatDetector):
    """`openai` in the detect slot: GPT-4o answers a JSON box normalised to 0-1000 per twin image."""

    class Settings(OpenAISettings):
        max_tokens: int = Field(300, ge=16, le=32768)


class OpenAIScorer(OpenAIChatTransport, ChatScorer):
    """`openai` in the score slot."""

    class Settings(OpenAISettings):
        max_tokens: int = Field(1500, ge=16, le=32768)


class OpenAIQuadrant(OpenAIChatTransport, ChatQuadrant):
    """`openai` in the quadrant slot: GPT-4o with the pointing paper's closed label set."""

    wants_json = False

    class Settings(OpenAISettings):
        max_tokens: int = Field(64, ge=16, le=32768)
        json_mode: bool = False
        unrecognized: Literal["not_recognized", "error"] = "not_recognized"


class DalleTwin:
    """`openai` in the twin slot: four images from the TaskSpec's image prompt through the images API.

    The images carry no depth or part ids; each view gets a nominal pinhole camera (the twin config's
    field of view, identity pose) and the scene names the task's tool and target with empty part maps.
    Images are resized to the twin config's image_size_px so later stages see the same sizes as offline."""

    class Settings(RemoteSettings):
        kind: Literal["openai"] = "openai"
        model: str = "dall-e-3"
        base_url: str = OPENAI_URL
        api_key_env: Optional[str] = "OPENAI_API_KEY"
        timeout_s: float = Field(120.0, gt=0, le=900)
        size: str = Field("1024x1024", pattern=r"^\d+x\d+$")
        quality: Optional[str] = None                 # e.g. "hd" (dall-e-3), "high" (gpt-image-1)
        images_per_request: int = Field(1, ge=1, le=4)   # dall-e-3 makes one image per request

    def __init__(self, settings: Optional["DalleTwin.Settings"] = None):
        self.settings = settings or self.Settings()
        self.exchanges: list[dict] = []
        self.client = HttpClient("openai", self.settings, extra="openai", exchanges=self.exchanges)

    @classmethod
    def fingerprint_settings(cls, settings) -> str:
        return source_fingerprint(("twinframe.tasks.models.foundation.http_client", cls.__module__))

    @classmethod
    def check(cls, settings, contact: bool = True) -> tuple[bool, str]:
        return check_remote(settings, OPENAI_URL, extra="openai", contact=contact)

    def make_twins(self, spec: TaskSpec, cfg) -> TwinSet:
        s = self.settings
        n_views = getattr(cfg, "n_views", 4)
        images: list[np.ndarray] = []
        while len(images) < n_views:
            n = min(s.images_per_request, n_views - len(images))
            body: dict = {"model": s.model, "prompt": spec.image_prompt, "n": n, "size": s.size}
            if s.model.startswith("dall-e"):
                body["response_format"] = "b64_json"
            if s.quality:
                body["quality"] = s.quality
            headers = {"content-type": "application/json", "authorization": f"Bearer {self.client.api_key()}"}
            reply = self.client.post_json("images/generations", body, headers)
            data = reply.get("data") if isinstance(reply, dict) else None
            if not isinstance(data, list) or not data:
                raise PipelineError(f"twin (openai {s.model}): the images API answered without images: "
                                    f"{truncate(str(self.exchanges[-1]['reply']), 300)}; check the model name")
            for item in data[:n]:
                images.append(_decode_image(item, s.model))
        size = getattr(cfg, "image_size_px", None)
        fov = getattr(cfg, "fov_deg", 40.0)
        views = tuple(TwinView(rgb, nominal_camera(rgb.shape[1], rgb.shape[0], fov))
                      for rgb in (_resize(im, size) for im in images))
        scene = TwinScene(tool=spec.tool, target=spec.target, part_names={}, tool_parts=[], target_parts=[],
                          backend=f"openai:{s.model}")
        return TwinSet(views, scene)


def nominal_camera(width: int, height: int, fov_deg: float) -> Camera:
    """A pinhole camera with the given field of view across the larger side, at the origin (identity pose)."""
    f = 0.5 * max(width, height) / math.tan(math.radians(fov_deg) / 2)
    K = np.array([[f, 0, width / 2], [0, f, height / 2], [0, 0, 1]], np.float64)
    return Camera(K, np.eye(4), width, height)


def _decode_image(item: dict, model: str) -> np.ndarray:
    b64 = item.get("b64_json") if isinstance(item, dict) else None
    if not b64:
        raise PipelineError(f"twin (openai {model}): an image came back without b64_json "
                            f"(keys {sorted(item) if isinstance(item, dict) else type(item).__name__}); "
                            "the backend asks for base64 images, so this service does not follow the images API")
    arr = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_COLOR)
    if arr is None:
        raise PipelineError(f"twin (openai {model}): an image in the reply could not be decoded")
    return cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)


def _resize(rgb: np.ndarray, size: Optional[int]) -> np.ndarray:
    if not size or rgb.shape[:2] == (size, size):
        return rgb
    h, w = rgb.shape[:2]
    scale = size / max(h, w)
    out = cv2.resize(rgb, (max(1, round(w * scale)), max(1, round(h * scale))), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(out)


def _content(content) -> list[dict] | str:
    if isinstance(content, str):
        return content
    out = []
    for part in content:
        if part["type"] == "image":
            out.append({"type": "image_url", "image_url": {"url": "data:image/png;base64," + png_base64(part["rgb"])}})
        else:
            out.append({"type": "text", "text": part["text"]})
    return out


__all__ = ["OpenAIInterpreter", "OpenAIDetector", "OpenAIScorer", "OpenAIQuadrant", "DalleTwin",
           "OpenAIChatTransport", "OpenAISettings", "nominal_camera", "OPENAI_URL"]
