"""The shared HTTP client: retries with backoff on timeouts, refusals, 429 and 5xx; clear failures; the record."""
from __future__ import annotations

import importlib.util
from typing import Literal, Optional

import pytest

from tests.models.conftest import FAST, SENTINEL_KEY
from tests.models.fake_providers import (
    Drop,
    FakeProvider,
    Reply,
    Slow,
    openai_chat,
    openai_error,
    rate_limited,
    refused_url,
)
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.tasks.models.foundation.http_client import (
    HttpClient,
    RemoteSettings,
    ReplyError,
    ask_until_valid,
    redact,
)


class _Settings(RemoteSettings):
    kind: Literal["test"] = "test"
    model: str = "m"
    base_url: str = "http://127.0.0.1:9"
    api_key_env: Optional[str] = "TWINFRAME_TEST_KEY"


def _client(base_url, sleeps=None, **kw):
    s = _Settings(base_url=base_url, **{**FAST, **kw})
    return HttpClient("test", s, extra="openai", sleep=(sleeps.append if sleeps is not None else lambda t: None))


def _post(c):
    return c.post_json("v1/chat/completions", {"model": "m", "messages": []},
                       {"authorization": f"Bearer {c.api_key()}"})


def test_well_formed_reply_is_returned_and_recorded_without_headers(key_env):
    with FakeProvider("openai", lambda r: openai_chat("hi"), key=key_env) as fake:
        c = _client(fake.base_url + "/v1")
        out = _post(c)
    assert out["choices"][0]["message"]["content"] == "hi"
    (ex,) = c.exchanges
    assert ex["status"] == 200 and ex["attempt"] == 1 and ex["error"] == ""
    assert set(ex) == {"backend", "url", "attempt", "status", "seconds", "request", "reply", "error"}
    assert SENTINEL_KEY not in repr(ex)


def test_rate_limit_is_retried_after_the_wait_the_service_asks_for(key_env):
    sleeps = []
    with FakeProvider("openai", lambda r: openai_chat("ok"), script=(rate_limited("openai", 0.04),),
                      key=key_env) as fake:
        c = _client(fake.base_url + "/v1", sleeps)
        assert _post(c)["choices"][0]["message"]["content"] == "ok"
    assert [e["status"] for e in c.exchanges] == [429, 200]
    assert sleeps == [pytest.approx(0.04)]          # retry-after (0.04) beats the first backoff (0.01)


def test_retry_after_is_capped_by_max_backoff(key_env):
    sleeps = []
    with FakeProvider("openai", lambda r: openai_chat("ok"), script=(rate_limited("openai", 3600),),
                      key=key_env) as fake:
        _post(_client(fake.base_url + "/v1", sleeps))
    assert sleeps == [pytest.approx(FAST["max_backoff_s"])]


def test_server_errors_exhaust_the_retries_and_say_what_and_how_often(key_env):
    sleeps = []
    with FakeProvider("openai", lambda r: openai_error(503, "server_error", "overloaded"), key=key_env) as fake:
        c = _client(fake.base_url + "/v1", sleeps, max_retries=2)
        with pytest.raises(PipelineError, match=r"3 attempts .*3 x HTTP 503.*max_retries"):
            _post(c)
    assert len(fake.requests) == 3 and len(c.exchanges) == 3
    assert sleeps == [pytest.approx(0.01), pytest.approx(0.02)]     # exponential backoff


def test_a_slow_service_times_out_and_fails_clearly(key_env):
    with FakeProvider("openai", lambda r: Slow(1.0, openai_chat("late")), key=key_env) as fake:
        c = _client(fake.base_url + "/v1", timeout_s=0.15, max_retries=1)
        with pytest.raises(PipelineError, match=r"2 x timed out after 0.15 s"):
            _post(c)


def test_a_refused_connection_is_retried_then_fails(key_env):
    c = _client(refused_url() + "/v1", max_retries=1)
    with pytest.raises(PipelineError, match=r"2 attempts.*could not connect"):
        _post(c)
    assert [e["status"] for e in c.exchanges] == [None, None]


def test_a_dropped_connection_then_success(key_env):
    with FakeProvider("openai", lambda r: openai_chat("ok"), script=(Drop(),), key=key_env) as fake:
        c = _client(fake.base_url + "/v1")
        assert _post(c)["choices"][0]["message"]["content"] == "ok"
    assert len(c.exchanges) == 2 and "connection failed" in c.exchanges[0]["error"]


def test_a_refused_key_is_a_config_error_naming_the_variable_and_not_retried(key_env, monkeypatch):
    with FakeProvider("openai", lambda r: openai_chat("ok"), key="another-key") as fake:
        c = _client(fake.base_url + "/v1")
        with pytest.raises(ConfigError, match=r"refused the key in \$TWINFRAME_TEST_KEY \(HTTP 401"):
            _post(c)
    assert len(fake.requests) == 1


def test_quota_exhausted_is_not_retried(key_env):
    quota = openai_error(429, "insufficient_quota", "You exceeded your current quota", "insufficient_quota")
    with FakeProvider("openai", lambda r: quota, key=key_env) as fake:
        with pytest.raises(PipelineError, match="quota or spend limit"):
            _post(_client(fake.base_url + "/v1"))
    assert len(fake.requests) == 1


def test_a_reply_that_is_not_json_is_retried(key_env):
    with FakeProvider("openai", lambda r: openai_chat("ok"), script=(Reply(200, "<html>proxy</html>"),),
                      key=key_env) as fake:
        c = _client(fake.base_url + "/v1")
        _post(c)
    assert c.exchanges[0]["error"] == "reply is not JSON" and c.exchanges[1]["status"] == 200


def test_missing_key_and_missing_extra_are_config_errors(monkeypatch):
    monkeypatch.delenv("TWINFRAME_TEST_KEY", raising=False)
    with pytest.raises(ConfigError, match=r"TWINFRAME_TEST_KEY is not set.*export TWINFRAME_TEST_KEY="):
        _client("http://127.0.0.1:9")
    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda n, *a: None if n == "httpx" else real(n, *a))
    with pytest.raises(ConfigError, match=r"pip install 'twinframe\[openai\]'"):
        _client("http://127.0.0.1:9")


def test_redact_replaces_images_and_the_key():
    import base64
    png = base64.b64encode(b"\x89PNG" + bytes(400)).decode()
    rec = redact({"messages": [{"content": [{"image_url": {"url": "data:image/png;base64," + png}},
                                            {"text": f"echo {SENTINEL_KEY}"}]}],
                  "source": {"type": "base64", "data": png}}, SENTINEL_KEY)
    assert rec["messages"][0]["content"][0]["image_url"]["url"]["bytes"] == 404
    assert len(rec["source"]["data"]["sha256"]) == 64
    assert SENTINEL_KEY not in repr(rec) and "[redacted]" in repr(rec)


def test_reask_feeds_the_problem_back_and_is_bounded():
    asked = []

    def chat(messages):
        asked.append(messages)
        return "not json"

    def parse(text):
        raise ReplyError("the reply holds no valid JSON object")

    with pytest.raises(PipelineError, match=r"3 times.*no valid JSON.*last reply: 'not json'"):
        ask_until_valid(chat, [{"role": "user", "content": "q"}], parse, max_reasks=2, what="interpret",
                        feedback=lambda p: f"fix: {p}")
    assert len(asked) == 3
    assert asked[2][-1] == {"role": "user", "content": "fix: the reply holds no valid JSON object"}
    assert asked[2][-2] == {"role": "assistant", "content": "not json"}
