"""Loopback stand-ins for the model providers, speaking their documented wire formats.

`FakeProvider` is an HTTP server on 127.0.0.1 (port 0, a thread) that checks each request the way the real
service would (path, auth headers, body shape, images that decode) and answers from a script of behaviours,
then from a default responder: `Reply` (any status, JSON or bytes, headers such as retry-after), `Slow`
(answers after a delay, so a client with a short timeout gives up) and `Drop` (closes the connection
unanswered). `refused_url()` is a URL where nothing listens. Reply makers build the providers' bodies:
Anthropic Messages, OpenAI chat completions and images, and both error shapes.
"""
from __future__ import annotations

import base64
import json
import socket
import threading
import time
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer
from typing import Any, Callable, Optional, Union

import cv2
import numpy as np


@dataclass
class Reply:
    status: int = 200
    body: Any = None                 # dict/list -> JSON; bytes as they are; str as text
    headers: dict = field(default_factory=dict)


@dataclass
class Slow:
    seconds: float
    then: Reply = field(default_factory=Reply)


@dataclass
class Drop:
    """Close the connection without an answer."""


@dataclass
class Request:
    method: str
    path: str
    headers: dict[str, str]
    raw: bytes
    json: Any = None
    images: list = field(default_factory=list)      # decoded (H, W, 3) uint8 RGB images found in the body


Behaviour = Union[Reply, Slow, Drop]
Responder = Callable[[Request], Behaviour]


class FakeProvider:
    """One fake provider. kind: "anthropic" | "openai" | "plain" (no wire checks); `key`: the key it accepts."""

    def __init__(self, kind: str, default: Optional[Responder] = None, script: tuple = (), key: Optional[str] = None):
        self.kind, self.key = kind, key
        self.default = default or (lambda req: Reply(500, {"error": {"message": "no responder"}}))
        self.script = list(script)
        self.requests: list[Request] = []
        self._lock = threading.Lock()
        provider = self

        class Handler(BaseHTTPRequestHandler):
            protocol_version = "HTTP/1.1"

            def do_POST(self):  # noqa: N802 (http.server's naming)
                n = int(self.headers.get("content-length", 0))
                raw = self.rfile.read(n)
                req = Request("POST", self.path, {k.lower(): v for k, v in self.headers.items()}, raw)
                provider._answer(self, req)

            def do_GET(self):  # noqa: N802
                provider._answer(self, Request("GET", self.path, {k.lower(): v for k, v in self.headers.items()}, b""))

            def log_message(self, *args):
                pass

        self.server = ThreadingHTTPServer(("127.0.0.1", 0), Handler)
        self.server.daemon_threads = True
        # serve_forever polls for shutdown every 0.5 s by default: half a second lost at each exit
        self._thread = threading.Thread(target=self.server.serve_forever, kwargs={"poll_interval": 0.01},
                                        daemon=True)

    @property
    def base_url(self) -> str:
        return f"http://127.0.0.1:{self.server.server_address[1]}"

    def __enter__(self) -> "FakeProvider":
        self._thread.start()
        return self

    def __exit__(self, *exc) -> None:
        self.server.shutdown()
        self.server.server_close()

    # ------------------------------------------------------------------ answering
    def _answer(self, handler: BaseHTTPRequestHandler, req: Request) -> None:
        problem = self._check(req)
        with self._lock:
            self.requests.append(req)
            behaviour = problem or (self.script.pop(0) if self.script else None)
        if behaviour is None:
            behaviour = self.default(req)
        if isinstance(behaviour, Drop):
            handler.close_connection = True
            try:
                handler.connection.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
            return
        if isinstance(behaviour, Slow):
            time.sleep(behaviour.seconds)
            behaviour = behaviour.then
        body = behaviour.body
        if isinstance(body, (dict, list)) or body is None:
            data, ctype = json.dumps(body if body is not None else {}).encode(), "application/json"
        elif isinstance(body, bytes):
            data, ctype = body, behaviour.headers.get("content-type", "application/octet-stream")
        else:
            data, ctype = str(body).encode(), "text/plain"
        try:
            handler.send_response(behaviour.status)
            handler.send_header("content-type", ctype)
            handler.send_header("content-length", str(len(data)))
            for k, v in behaviour.headers.items():
                if k.lower() != "content-type":
                    handler.send_header(k, v)
            handler.end_headers()
            handler.wfile.write(data)
        except (BrokenPipeError, ConnectionResetError):
            pass                        # the client gave up first (a timeout test)

    def _check(self, req: Request) -> Optional[Reply]:
        """The checks the real service makes; a Reply with its error when the request breaks them."""
        if self.kind == "plain" or req.method != "POST":
            return None
        try:
            req.json = json.loads(req.raw or b"null")
        except ValueError:
            return self._error(400, "invalid_request_error", "body is not JSON")
        if self.kind == "anthropic":
            return self._check_anthropic(req)
        return self._check_openai(req)

    def _check_anthropic(self, req: Request) -> Optional[Reply]:
        if req.path != "/v1/messages":
            return self._error(404, "not_found_error", f"Not found: {req.path}")
        if self.key is not None and req.headers.get("x-api-key") != self.key:
            return self._error(401, "authentication_error", "invalid x-api-key")
        if "anthropic-version" not in req.headers:
            return self._error(400, "invalid_request_error", "anthropic-version header is required")
        b = req.json
        if not isinstance(b, dict) or not all(k in b for k in ("model", "max_tokens", "messages")):
            return self._error(400, "invalid_request_error", "model, max_tokens and messages are required")
        for m in b["messages"]:
            if m.get("role") not in ("user", "assistant"):
                return self._error(400, "invalid_request_error", f"messages: unexpected role {m.get('role')!r}")
            for block in m["content"] if isinstance(m["content"], list) else []:
                if block.get("type") == "image":
                    src = block.get("source", {})
                    if src.get("type") != "base64" or src.get("media_type") != "image/png":
                        return self._error(400, "invalid_request_error", "image source must be base64 image/png")
                    image = _decode(src.get("data", ""))
                    if image is None:
                        return self._error(400, "invalid_request_error", "image data could not be decoded")
                    req.images.append(image)
        return None

    def _check_openai(self, req: Request) -> Optional[Reply]:
        if self.key is not None and req.headers.get("authorization") != f"Bearer {self.key}":
            return self._error(401, "invalid_request_error", "Incorrect API key provided", code="invalid_api_key")
        b = req.json
        if req.path.endswith("/chat/completions"):
            if not isinstance(b, dict) or "model" not in b or not isinstance(b.get("messages"), list):
                return self._error(400, "invalid_request_error", "model and messages are required")
            for m in b["messages"]:
                for part in m["content"] if isinstance(m.get("content"), list) else []:
                    if part.get("type") == "image_url":
                        url = part.get("image_url", {}).get("url", "")
                        if not url.startswith("data:image/png;base64,"):
                            return self._error(400, "invalid_request_error", "image_url must be a data URL")
                        image = _decode(url.split(",", 1)[1])
                        if image is None:
                            return self._error(400, "invalid_request_error", "image data could not be decoded")
                        req.images.append(image)
            return None
        if req.path.endswith("/images/generations"):
            if not isinstance(b, dict) or not b.get("prompt"):
                return self._error(400, "invalid_request_error", "prompt is required")
            return None
        return self._error(404, "invalid_request_error", f"Unknown request URL: POST {req.path}")

    def _error(self, status: int, etype: str, message: str, code: Optional[str] = None) -> Reply:
        return anthropic_error(status, etype, message) if self.kind == "anthropic" else \
            openai_error(status, etype, message, code)


# ---------------------------------------------------------------------- reply makers

def anthropic_message(text: str, model: str = "claude-sonnet-4-5", stop_reason: str = "end_turn") -> Reply:
    return Reply(200, {"id": "msg_fake", "type": "message", "role": "assistant", "model": model,
                       "content": [{"type": "text", "text": text}], "stop_reason": stop_reason,
                       "stop_sequence": None, "usage": {"input_tokens": 10, "output_tokens": len(text.split())}})


def anthropic_error(status: int, etype: str, message: str, headers: Optional[dict] = None) -> Reply:
    return Reply(status, {"type": "error", "error": {"type": etype, "message": message}}, headers or {})


def openai_chat(text: str, model: str = "gpt-4o") -> Reply:
    return Reply(200, {"id": "chatcmpl-fake", "object": "chat.completion", "created": 0, "model": model,
                       "choices": [{"index": 0, "message": {"role": "assistant", "content": text, "refusal": None},
                                    "logprobs": None, "finish_reason": "stop"}],
                       "usage": {"prompt_tokens": 10, "completion_tokens": 5, "total_tokens": 15}})


def openai_error(status: int, etype: str, message: str, code: Optional[str] = None,
                 headers: Optional[dict] = None) -> Reply:
    return Reply(status, {"error": {"message": message, "type": etype, "param": None, "code": code}}, headers or {})


def openai_images(images: list[np.ndarray]) -> Reply:
    data = [{"b64_json": base64.b64encode(_png(im)).decode(), "revised_prompt": "fake"} for im in images]
    return Reply(200, {"created": 0, "data": data})


def rate_limited(kind: str, retry_after_s: float = 0) -> Reply:
    headers = {"retry-after": f"{retry_after_s:g}"}
    if kind == "anthropic":
        return anthropic_error(429, "rate_limit_error", "Number of request tokens has exceeded your rate limit",
                               headers)
    return openai_error(429, "requests", "Rate limit reached for requests", "rate_limit_exceeded", headers)


def refused_url() -> str:
    """A loopback URL where nothing listens (connections are refused)."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    return f"http://127.0.0.1:{port}"


def user_text(req: Request) -> str:
    """All text of a chat request (system and messages), to let a responder decide what is asked."""
    b = req.json or {}
    parts = [b.get("system", "") if isinstance(b.get("system"), str) else ""]
    for m in b.get("messages", []):
        c = m.get("content")
        parts += [c] if isinstance(c, str) else [p.get("text", "") for p in c or [] if isinstance(p, dict)]
    return "\n".join(p for p in parts if p)


def _png(rgb: np.ndarray) -> bytes:
    ok, buf = cv2.imencode(".png", cv2.cvtColor(np.asarray(rgb, np.uint8), cv2.COLOR_RGB2BGR))
    assert ok
    return buf.tobytes()


def _decode(b64: str) -> Optional[np.ndarray]:
    try:
        arr = cv2.imdecode(np.frombuffer(base64.b64decode(b64), np.uint8), cv2.IMREAD_COLOR)
    except (ValueError, cv2.error):
        return None
    return None if arr is None else cv2.cvtColor(arr, cv2.COLOR_BGR2RGB)




# ---------------------------------------------------------------------- every model slot of the feature flow

HEAD_RGB, HANDLE_RGB = (70, 75, 90), (150, 100, 50)
OBJECT_BOX = (160, 192, 352, 320)        # x0, y0, x1, y1 of the tool in the fake twin images (512 px)
HEAD_X1 = 240                            # the head (the feature side) is x0..HEAD_X1


def fake_twin_image(view: int, size: int = 512) -> np.ndarray:
    """A white image with a two-colour block: a steel head (the feature side) and a brown handle."""
    x0, y0, x1, y1 = OBJECT_BOX
    dy = 4 * view                                        # the four views differ a little
    rgb = np.full((size, size, 3), 255, np.uint8)
    rgb[y0 + dy:y1 + dy, x0:HEAD_X1] = HEAD_RGB
    rgb[y0 + dy:y1 + dy, HEAD_X1:x1] = HANDLE_RGB
    return rgb


def box_mesh_glb(half_x: float = 0.378) -> bytes:
    """A dense box whose projection through SF3D's default input camera fills the fake tool's frame."""
    import trimesh
    (x0, y0, x1, y1) = OBJECT_BOX
    b = trimesh.creation.box([2 * half_x, 2 * half_x * (y1 - y0) / (x1 - x0), 2 * half_x])
    v, f = trimesh.remesh.subdivide_to_size(b.vertices, b.faces, max_edge=0.03)
    return trimesh.Trimesh(v, f).export(file_type="glb")


def feature_responders():
    """Responders for the anthropic (interpret, score), openai (images), openai-compatible (detect) and sf3d
    fakes, answering like well-behaved models would for the hammer task on the fake twin images."""
    from twinframe.tasks.models.foundation.prompts import INTERPRET_SYSTEM, PAPER_EXAMPLE_ANSWER

    def claude(req: Request) -> Behaviour:
        text = user_text(req)
        if INTERPRET_SYSTEM in text:
            return anthropic_message(json.dumps(PAPER_EXAMPLE_ANSWER))
        if "second agent" in text:
            views = [int(v) for v in text.split("Candidates: ", 1)[1].split(".", 1)[0].split(", ")]
            return anthropic_message(json.dumps({"candidates": [
                {"view": v, "score": 9 - v, "reason": f"candidate {v} covers the face"} for v in views]}))
        return anthropic_message("upper_right")

    made = []

    def images(req: Request) -> Behaviour:
        n = req.json.get("n", 1)
        made.extend(range(len(made), len(made) + n))
        return openai_images([fake_twin_image(i % 4) for i in made[-n:]])

    def cogvlm(req: Request) -> Behaviour:
        img = req.images[0]
        ys, xs = np.nonzero(np.all(np.abs(img.astype(int) - HEAD_RGB) < 12, axis=2))
        h, w = img.shape[:2]
        box = [xs.min() / w, ys.min() / h, (xs.max() + 1) / w, (ys.max() + 1) / h]
        return openai_chat("[[" + ",".join(f"{round(v * 1000):03d}" for v in box) + "]]", "cogvlm2")

    glb = box_mesh_glb()
    return {"anthropic": claude, "images": images, "cogvlm": cogvlm,
            "sf3d": lambda req: Reply(200, glb, {"content-type": "model/gltf-binary"})}


def backends_yaml(urls: dict[str, str], slots: list[str]) -> str:
    """The YAML lines that switch `slots` to the fake servers at `urls` (short timeouts and backoff)."""
    fast = "    timeout_s: 20\n    max_retries: 1\n    backoff_s: 0.01\n"
    table = {
        "interpret": f"  interpret:\n    kind: anthropic\n    base_url: {urls['anthropic']}\n{fast}",
        "twin": f"  twin:\n    kind: openai\n    base_url: {urls['images']}/v1\n{fast}",
        "detect": f"  detect:\n    kind: openai-compatible\n    base_url: {urls['cogvlm']}/v1\n    model: cogvlm2\n{fast}",
        "score": f"  score:\n    kind: anthropic\n    base_url: {urls['anthropic']}\n{fast}",
        "reconstruct": f"  reconstruct:\n    kind: sf3d\n    endpoint: {urls['sf3d']}/generate\n    max_retries: 1\n"
                       "    backoff_s: 0.01\n",
    }
    return "backends:\n" + "".join(table[s] for s in slots if s in table)


__all__ = ["FakeProvider", "Reply", "Slow", "Drop", "Request", "anthropic_message", "anthropic_error",
           "openai_chat", "openai_error", "openai_images", "rate_limited", "refused_url", "user_text",
           "fake_twin_image", "box_mesh_glb", "feature_responders", "backends_yaml"]
