"""A sentinel API key set in the environment appears in no exchange, no artifact byte and no log output."""
from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from tests.models.conftest import FAST, SENTINEL_KEY
from tests.models.fake_providers import (
    FakeProvider,
    anthropic_message,
    backends_yaml,
    feature_responders,
    openai_chat,
    rate_limited,
)
from twinframe.tasks.models.foundation.anthropic_backend import ClaudeQuadrant
from twinframe.tasks.models.foundation.openai_compatible import CompatibleDetector


def _walk_bytes(root: Path):
    for p in Path(root).rglob("*"):
        if p.is_file():
            yield p, p.read_bytes()


def test_no_exchange_holds_the_key_even_when_the_service_echoes_it(key_env, twins, spec):
    echo = f"your key {SENTINEL_KEY} is fine; lower_left"
    backends = []
    with FakeProvider("anthropic", lambda r: anthropic_message(echo), script=(rate_limited("anthropic"),),
                      key=key_env) as a, \
            FakeProvider("openai", lambda r: openai_chat(echo), key=key_env) as o:
        q = ClaudeQuadrant(ClaudeQuadrant.Settings(base_url=a.base_url, **FAST))
        assert q.quadrant(np.zeros((8, 8, 3), np.uint8), "blue-green") == "lower_left"
        d = CompatibleDetector(CompatibleDetector.Settings(base_url=o.base_url + "/v1",
                                                           api_key_env="OPENAI_API_KEY", **FAST))
        with pytest.raises(Exception) as err:
            d.detect(twins, spec)
        backends += [q, d]
    assert SENTINEL_KEY not in str(err.value)
    for b in backends:
        blob = json.dumps(b.exchanges)
        assert b.exchanges and SENTINEL_KEY not in blob and "[redacted]" in blob
        assert not any("headers" in e for e in b.exchanges)
    settings_blob = json.dumps([b.settings.model_dump(mode="json") for b in backends])
    assert SENTINEL_KEY not in settings_blob and "OPENAI_API_KEY" in settings_blob   # the name, never the value


def assert_no_key_anywhere(procs, store: Path) -> None:
    """The sentinel is in no process output, no file of the store, no file of the Prefect home."""
    for proc in procs:
        assert SENTINEL_KEY not in proc.stdout and SENTINEL_KEY not in proc.stderr
    roots = [Path(store)] + ([Path(os.environ["TWINFRAME_PREFECT_HOME"])] if os.environ.get("TWINFRAME_PREFECT_HOME")
                             else [])
    for root in roots:
        for path, data in _walk_bytes(root):
            assert SENTINEL_KEY.encode() not in data, f"the key leaked into {path}"


def test_no_key_in_the_store_or_the_output_of_failing_runs(cli, tmp_path, monkeypatch):
    """Failures print messages built from replies: a refused key and a wrong URL (the successful runs are
    checked in test_flow_on_fake_servers)."""
    monkeypatch.setenv("ANTHROPIC_API_KEY", SENTINEL_KEY)
    r = feature_responders()
    with FakeProvider("anthropic", r["anthropic"], key="the-right-key-is-another") as a:
        urls = {"anthropic": a.base_url, "images": "", "cogvlm": "", "sf3d": ""}
        cfg = tmp_path / "run.yaml"
        cfg.write_text("flow: feature\ntask: please put a nail in the wall\n" + backends_yaml(urls, ["interpret"]))
        refused = cli("run", cfg, "--json", "--to", "interpret", "--debug")
    assert refused.returncode == 2 and "refused the key in $ANTHROPIC_API_KEY" in refused.stderr
    assert_no_key_anywhere([refused], cli.store)
