"""Claude backends against a loopback server speaking the Messages API."""
from __future__ import annotations

import json

import numpy as np
import pytest

from tests.models.conftest import FAST, tiny_masks
from tests.models.fake_providers import FakeProvider, anthropic_message, rate_limited, user_text
from twinframe.core.errors import ConfigError, PipelineError
from twinframe.tasks.models.foundation.anthropic_backend import ClaudeInterpreter, ClaudeQuadrant, ClaudeScorer
from twinframe.tasks.models.foundation.prompts import PAPER_EXAMPLE_ANSWER


def _make(cls, fake, **kw):
    return cls(cls.Settings(base_url=fake.base_url, **{**FAST, **kw}))


def test_interpret_sends_the_messages_api_and_builds_a_taskspec(key_env):
    with FakeProvider("anthropic", lambda r: anthropic_message(json.dumps(PAPER_EXAMPLE_ANSWER)), key=key_env) as fake:
        backend = _make(ClaudeInterpreter, fake)
        spec = backend.interpret("please put a nail in the wall")
    (req,) = fake.requests
    assert req.path == "/v1/messages" and req.headers["anthropic-version"] == "2023-06-01"
    assert req.json["model"] == "claude-sonnet-4-5" and req.json["max_tokens"] > 0
    assert "geometric feature" in req.json["system"]
    assert (spec.tool, spec.target, spec.action, spec.feature_type) == ("hammer", "nail", "hammering", "plane")
    assert spec.detection_query == PAPER_EXAMPLE_ANSWER["detection_query"]
    assert spec.backend == "anthropic:claude-sonnet-4-5" and spec.task_id == "hammer_striking_face"
    assert len(backend.exchanges) == 1 and backend.exchanges[0]["status"] == 200


def test_a_malformed_reply_is_reasked_with_the_error_fed_back(key_env):
    bad = dict(PAPER_EXAMPLE_ANSWER, feature_type="surface")
    script = (anthropic_message("I think it is the hammer."), anthropic_message(json.dumps(bad)))
    with FakeProvider("anthropic", lambda r: anthropic_message(json.dumps(PAPER_EXAMPLE_ANSWER)), script=script,
                      key=key_env) as fake:
        spec = _make(ClaudeInterpreter, fake, max_reasks=2).interpret("please put a nail in the wall")
    assert spec.feature_type == "plane" and len(fake.requests) == 3
    second, third = fake.requests[1].json["messages"], fake.requests[2].json["messages"]
    assert [m["role"] for m in second] == ["user", "assistant", "user"]
    assert second[1]["content"] == "I think it is the hammer." and "no valid JSON" in second[2]["content"]
    assert "feature_type" in third[-1]["content"] and "plane" in third[-1]["content"]


def test_a_model_that_keeps_replying_badly_fails_showing_its_reply(key_env):
    with FakeProvider("anthropic", lambda r: anthropic_message("The hammer, obviously."), key=key_env) as fake:
        with pytest.raises(PipelineError, match=r"interpret \(anthropic claude-sonnet-4-5\).*2 times.*"
                                                r"last reply: 'The hammer, obviously.'"):
            _make(ClaudeInterpreter, fake, max_reasks=1).interpret("please put a nail in the wall")
    assert len(fake.requests) == 2


def test_scorer_shows_all_candidates_and_picks_the_best(key_env, twins, spec):
    reply = {"candidates": [{"view": 0, "score": 4, "reason": "too much handle"},
                            {"view": 1, "score": 9, "reason": "exactly the face"},
                            {"view": 3, "score": 6, "reason": "part of the nail"}]}
    with FakeProvider("anthropic", lambda r: anthropic_message(json.dumps(reply)), key=key_env) as fake:
        scores = _make(ClaudeScorer, fake).score(twins, tiny_masks(twins, missing=(2,)), spec)
    (req,) = fake.requests
    assert len(req.images) == 3                      # view 2 has no mask and is not shown
    assert req.images[0].shape == twins.views[0].rgb.shape
    text = user_text(req)
    assert "Candidate 0:" in text and "Candidate 3:" in text and "Candidate 2:" not in text
    assert "score" in text and "reason" in text and spec.detection_query in text
    assert scores.chosen == 1
    assert [c.score for c in scores.candidates] == [0.4, 0.9, 0.0, 0.6]
    assert scores.candidates[2].reason == "not scored: no box"


def test_quadrant_enforces_the_closed_label_set(key_env):
    image = np.zeros((32, 32, 3), np.uint8)
    script = (anthropic_message("It is the orange part."),)
    with FakeProvider("anthropic", lambda r: anthropic_message("Upper right."), script=script, key=key_env) as fake:
        assert _make(ClaudeQuadrant, fake).quadrant(image, "point to the orange colour") == "upper_right"
    assert "upper_left, upper_right, lower_left, lower_right" in fake.requests[1].json["messages"][-1]["content"]
    with FakeProvider("anthropic", lambda r: anthropic_message("purple-ish"), key=key_env) as fake:
        assert _make(ClaudeQuadrant, fake).quadrant(image, "point to the purple colour") == "not_recognized"
        with pytest.raises(PipelineError, match="purple-ish"):
            _make(ClaudeQuadrant, fake, unrecognized="error").quadrant(image, "point to purple")


def test_rate_limited_then_answered(key_env):
    with FakeProvider("anthropic", lambda r: anthropic_message("lower_left"), script=(rate_limited("anthropic"),),
                      key=key_env) as fake:
        backend = _make(ClaudeQuadrant, fake)
        assert backend.quadrant(np.zeros((8, 8, 3), np.uint8), "blue-green") == "lower_left"
    assert [e["status"] for e in backend.exchanges] == [429, 200]


def test_missing_key_names_the_variable(monkeypatch):
    monkeypatch.delenv("ANTHROPIC_API_KEY", raising=False)
    with pytest.raises(ConfigError, match="ANTHROPIC_API_KEY is not set"):
        ClaudeInterpreter(ClaudeInterpreter.Settings())
