"""Shared HTTP plumbing of the foundation-model backends: retries with backoff, schema-checked replies with
bounded re-asks, and a record of every request and reply with secrets and image bytes removed.

The API key is read from the environment variable that the settings *name* (never from the settings
themselves), only when a request is sent; it travels in a header, and headers are never recorded. Every
recorded string is scrubbed of the key's value all the same, so a service that echoes it cannot leak it.
"""
from __future__ import annotations

import base64
import hashlib
import importlib.util
import json
import os
import socket
import time
from typing import Any, Callable, Optional, TypeVar
from urllib.parse import urlparse

from pydantic import BaseModel, ConfigDict, Field

from twinframe.core import codec
from twinframe.core.errors import ConfigError, PipelineError

T = TypeVar("T")

RETRY_STATUS = frozenset({408, 409, 425, 429, 500, 502, 503, 504, 529})
_NO_RETRY_MARKERS = ("insufficient_quota", "enforced_spend_limit", "billing_hard_limit", "credit_balance")
_REDACTED = "[redacted]"
_IMAGE_KEYS = frozenset({"data", "b64_json", "url", "image"})


class RemoteSettings(BaseModel):
    """Settings every HTTP backend shares; each backend's `Settings` subclasses this and fixes `kind` and
    the provider's defaults. `api_key_env` is the NAME of the variable holding the key, never the key."""

    model_config = ConfigDict(frozen=True, extra="forbid")
    model: str
    base_url: str
    api_key_env: Optional[str] = None
    timeout_s: float = Field(60.0, gt=0, le=900)
    max_retries: int = Field(4, ge=0, le=10)          # extra attempts after a timeout, refusal, 429 or 5xx
    max_reasks: int = Field(2, ge=0, le=5)            # extra questions after a reply that fails its schema
    backoff_s: float = Field(1.0, ge=0, le=60)        # first wait between attempts; doubles each time
    max_backoff_s: float = Field(30.0, ge=0, le=600)  # cap on any wait, `retry-after` included
    max_tokens: int = Field(1024, ge=16, le=32768)
    temperature: Optional[float] = Field(0.0, ge=0, le=2)   # None: leave it to the service


class ReplyError(ValueError):
    """A reply that does not fit what was asked; its message is fed back to the model on a re-ask."""


class HttpClient:
    """One provider endpoint: POST JSON (or a form), retry what is worth retrying, record each attempt."""

    def __init__(self, backend: str, settings: RemoteSettings, *, key_required: bool = True,
                 extra: str = "", exchanges: Optional[list] = None, sleep: Callable[[float], None] = time.sleep):
        require_modules(["httpx"], extra or backend)
        self.backend = backend
        self.settings = settings
        self.key_required = key_required
        self.exchanges: list[dict] = exchanges if exchanges is not None else []
        self.sleep = sleep
        if key_required:
            self.api_key()           # a missing key is a config error before anything is sent

    def api_key(self) -> Optional[str]:
        """The key from the environment variable the settings name; ConfigError when it is required and unset."""
        name = self.settings.api_key_env
        value = os.environ.get(name, "").strip() if name else ""
        if value:
            return value
        if self.key_required:
            if not name:
                raise ConfigError(f"{self.backend}: api_key_env is not set; name the environment variable that "
                                  "holds the API key, e.g. api_key_env: OPENAI_API_KEY")
            raise ConfigError(f"{self.backend}: the environment variable {name} is not set; export it with your "
                              f"API key (export {name}=...) or name another variable in api_key_env")
        return None

    def url(self, path: str) -> str:
        """base_url joined with `path`; an empty path is base_url itself (an endpoint given whole)."""
        if not path:
            return self.settings.base_url
        return self.settings.base_url.rstrip("/") + "/" + path.lstrip("/")

    def post_json(self, path: str, body: dict, headers: dict[str, str]) -> dict:
        """POST `body` as JSON; the parsed JSON reply. Retries timeouts, refusals, 429 and 5xx with backoff."""
        return self._send(path, headers, body=body)

    def post_form(self, path: str, files: dict, data: dict, headers: dict[str, str], *, what: str) -> bytes:
        """POST a multipart form; the raw reply bytes (e.g. a GLB). `what` names the reply in the record."""
        return self._send(path, headers, files=files, data=data, raw_what=what)

    # ------------------------------------------------------------------ the loop
    def _send(self, path, headers, *, body=None, files=None, data=None, raw_what=None):
        import httpx

        s = self.settings
        url = self.url(path)
        key = self.api_key()
        recorded = redact(body if body is not None else {"form": data or {}, "files": _describe_files(files)},
                          key)
        failures: list[str] = []
        t_start = time.perf_counter()
        for attempt in range(1, s.max_retries + 2):
            t0 = time.perf_counter()
            entry = {"backend": self.backend, "url": url, "attempt": attempt, "status": None, "seconds": 0.0,
                     "request": recorded, "reply": None, "error": ""}
            wait = None
            try:
                resp = httpx.post(url, json=body, files=files, data=data, headers=headers, timeout=s.timeout_s)
            except httpx.TimeoutException:
                entry["error"] = f"timed out after {s.timeout_s:g} s"
            except httpx.TransportError as e:
                what = "could not connect" if isinstance(e, httpx.ConnectError) else "connection failed"
                entry["error"] = f"{what} ({type(e).__name__}: {scrub(str(e), key)})"
            else:
                entry["status"] = resp.status_code
                if resp.status_code < 300:
                    result = self._parse_ok(resp, entry, key, raw_what)
                    if result is not None:
                        self._record(entry, t0)
                        return result
                else:
                    text = scrub(resp.text, key)
                    entry["reply"] = _json_or_text(text)
                    entry["error"] = f"HTTP {resp.status_code}"
                    if resp.status_code not in RETRY_STATUS or any(m in text for m in _NO_RETRY_MARKERS):
                        self._record(entry, t0)
                        raise self._final_error(resp.status_code, text, url)
                    wait = _retry_after(resp.headers.get("retry-after"))
            self._record(entry, t0)
            failures.append(entry["error"])
            if attempt <= s.max_retries:
                backoff = s.backoff_s * 2 ** (attempt - 1)
                self.sleep(min(s.max_backoff_s, max(backoff, wait or 0.0)))
        counts = {f: failures.count(f) for f in dict.fromkeys(failures)}
        seen = ", ".join(f"{n} x {f}" for f, n in counts.items())
        raise PipelineError(f"{self.backend}: {url} did not answer usefully in {len(failures)} attempts over "
                            f"{time.perf_counter() - t_start:.1f} s ({seen}); check the service and its status, "
                            "then re-run (the stages before this one are cached), or raise max_retries / timeout_s")

    def _parse_ok(self, resp, entry: dict, key: Optional[str], raw_what: Optional[str]):
        if raw_what is not None:
            content = resp.content
            entry["reply"] = {raw_what: _digest(content), "content_type": resp.headers.get("content-type", "")}
            return content
        try:
            parsed = resp.json()
        except ValueError:
            entry["reply"] = scrub(resp.text[:2000], key)
            entry["error"] = "reply is not JSON"
            return None
        entry["reply"] = redact(parsed, key)
        return scrub_deep(parsed, key)        # a service echoing the key cannot pass it on to errors or artifacts

    def _record(self, entry: dict, t0: float) -> None:
        entry["seconds"] = round(time.perf_counter() - t0, 3)
        self.exchanges.append(entry)

    def _final_error(self, status: int, text: str, url: str):
        detail = _error_message(text)
        if status in (401, 403):
            return ConfigError(f"{self.backend}: the service refused the key in ${self.settings.api_key_env} "
                               f"(HTTP {status}: {detail}); check that the key is valid for {url} and model "
                               f"{self.settings.model!r}")
        if status == 429 or any(m in text for m in _NO_RETRY_MARKERS):
            return PipelineError(f"{self.backend}: the account's quota or spend limit is reached (HTTP {status}: "
                                 f"{detail}); retrying will not help until the limit is raised")
        hint = ("check base_url and model" if status == 404 else "the request was rejected as sent")
        return PipelineError(f"{self.backend}: {url} answered HTTP {status} ({detail}) for model "
                             f"{self.settings.model!r}; {hint}")


# ---------------------------------------------------------------------- re-asking

def ask_until_valid(chat: Callable[[list[dict]], str], messages: list[dict], parse: Callable[[str], T], *,
                    max_reasks: int, what: str, feedback: Callable[[str], str]) -> T:
    """Ask, check the reply with `parse` (raises ReplyError), and on a bad reply ask again with the problem
    fed back, at most `max_reasks` more times; then PipelineError showing the last reply."""
    problem = ""
    text = ""
    for _ in range(max_reasks + 1):
        text = chat(messages)
        try:
            return parse(text)
        except ReplyError as e:
            problem = str(e)
        messages = [*messages, {"role": "assistant", "content": text or "(empty)"},
                    {"role": "user", "content": feedback(problem)}]
    raise PipelineError(f"{what}: the model's reply did not fit the expected answer {max_reasks + 1} times; "
                        f"last problem: {problem}; last reply: {truncate(text, 400)!r}; try another model, or "
                        "raise max_reasks")


# ---------------------------------------------------------------------- images and secrets

def png_base64(rgb) -> str:
    """(H, W, 3) uint8 RGB -> base64 PNG text."""
    return base64.b64encode(codec.png_bytes(rgb)).decode("ascii")


def redact(obj: Any, key: Optional[str]) -> Any:
    """A JSON value with every embedded image replaced by {"sha256", "bytes"} and the key's value removed."""
    if isinstance(obj, dict):
        return {k: (_image_stub(v) if k in _IMAGE_KEYS and _looks_like_image(v) else redact(v, key))
                for k, v in obj.items()}
    if isinstance(obj, list):
        return [redact(v, key) for v in obj]
    if isinstance(obj, str):
        return _image_stub(obj) if _looks_like_image(obj) else scrub(obj, key)
    return obj


def scrub_deep(obj: Any, key: Optional[str]) -> Any:
    """A JSON value with the key's value removed from every string (images kept)."""
    if not key:
        return obj
    if isinstance(obj, dict):
        return {k: scrub_deep(v, key) for k, v in obj.items()}
    if isinstance(obj, list):
        return [scrub_deep(v, key) for v in obj]
    return scrub(obj, key) if isinstance(obj, str) and not _looks_like_image(obj) else obj


def scrub(text: str, key: Optional[str]) -> str:
    """The text with the key's value replaced (keys shorter than 6 characters are not real secrets and would
    mangle ordinary words)."""
    return text.replace(key, _REDACTED) if key and len(key) >= 6 and isinstance(text, str) else text


def truncate(text: str, n: int) -> str:
    text = text if isinstance(text, str) else json.dumps(text)
    return text if len(text) <= n else text[: n - 3] + "..."


def require_modules(modules: list[str], extra: str) -> None:
    """ConfigError naming the install command when an optional extra's packages are missing."""
    missing = [m for m in modules if importlib.util.find_spec(m) is None]
    if missing:
        raise ConfigError(f"the {extra} backend needs the Python package{'s' if len(missing) > 1 else ''} "
                          f"{', '.join(missing)}, which {'are' if len(missing) > 1 else 'is'} not installed; "
                          f"install it with: pip install 'twinframe[{extra}]'")


def check_remote(settings: RemoteSettings, default_base_url: str, *, extra: str, key_required: bool = True,
                 contact: bool = True, connect_timeout_s: float = 2.0) -> tuple[bool, str]:
    """Whether a remote backend can be used here, and why not, without sending any request that costs money:
    the extra's packages, the key's variable, and (only for a base URL the user configured) a TCP connect."""
    if importlib.util.find_spec("httpx") is None:
        return False, f"extra missing: pip install 'twinframe[{extra}]'"
    name = settings.api_key_env
    if key_required and not (name and os.environ.get(name, "").strip()):
        return False, f"key unset: export {name or 'the variable named in api_key_env'}"
    key_note = f"key set in ${name}" if name and os.environ.get(name, "").strip() else "no key needed"
    if settings.base_url.rstrip("/") == default_base_url.rstrip("/") or not contact:
        return True, f"{key_note}; {settings.base_url} not contacted"
    ok, detail = tcp_reachable(settings.base_url, connect_timeout_s)
    return ok, f"{key_note}; {detail}"


def tcp_reachable(base_url: str, timeout_s: float = 2.0) -> tuple[bool, str]:
    """A TCP connect to the URL's host and port (no HTTP request is sent)."""
    u = urlparse(base_url)
    if not u.hostname:
        return False, f"base_url {base_url!r} has no host"
    port = u.port or (443 if u.scheme == "https" else 80)
    try:
        with socket.create_connection((u.hostname, port), timeout=timeout_s):
            return True, f"endpoint {u.hostname}:{port} reachable"
    except OSError as e:
        return False, f"endpoint unreachable: {u.hostname}:{port} ({e.strerror or type(e).__name__})"


def _looks_like_image(v: Any) -> bool:
    return isinstance(v, str) and (v.startswith("data:image/") or (len(v) >= 256 and _is_base64(v[:256])))


def _is_base64(s: str) -> bool:
    return all(c.isalnum() or c in "+/=\n" for c in s)


def _image_stub(v: str) -> dict:
    raw = v.split(",", 1)[1] if v.startswith("data:") else v
    try:
        data = base64.b64decode(raw, validate=False)
    except (ValueError, TypeError):
        data = raw.encode()
    return _digest(data)


def _describe_files(files) -> dict:
    out = {}
    for name, spec in (files or {}).items():
        content = spec[1] if isinstance(spec, tuple) else spec
        out[name] = _digest(content)
    return out


def _digest(data: bytes) -> dict:
    """What an exchange record keeps of bytes it does not store: their sha256 and length."""
    return {"sha256": hashlib.sha256(data).hexdigest(), "bytes": len(data)}


def _json_or_text(text: str):
    try:
        return json.loads(text)
    except ValueError:
        return text[:2000]


def _error_message(text: str) -> str:
    """The provider's own error message (both providers nest it as error.message), else the start of the body."""
    try:
        body = json.loads(text)
        err = body.get("error", body) if isinstance(body, dict) else body
        msg = err.get("message") if isinstance(err, dict) else err
        return truncate(str(msg), 300)
    except (ValueError, AttributeError):
        return truncate(text.strip(), 300) or "empty body"


def _retry_after(value: Optional[str]) -> Optional[float]:
    if not value:
        return None
    try:
        return max(0.0, float(value))
    except ValueError:
        return None            # an HTTP date: fall back to the exponential backoff


__all__ = ["RemoteSettings", "ReplyError", "HttpClient", "ask_until_valid", "png_base64", "redact", "scrub", "scrub_deep",
           "truncate", "require_modules", "check_remote", "tcp_reachable", "RETRY_STATUS"]
