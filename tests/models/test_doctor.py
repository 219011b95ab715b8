"""`twinframe doctor`: why each backend can or cannot run here, without contacting public hosts."""
from __future__ import annotations

import argparse
import json
import socket

import pytest

from tests.models.conftest import SENTINEL_KEY
from tests.models.fake_providers import FakeProvider, refused_url
from twinframe.flows.cli import doctor


def _rows_by_name(rows):
    return {r["name"]: r for r in rows}


@pytest.fixture
def no_public_contact(monkeypatch):
    """Record every TCP connect; fail the test if one goes anywhere but loopback."""
    seen = []
    real = socket.create_connection

    def guarded(address, *a, **kw):
        seen.append(address)
        assert address[0] in ("127.0.0.1", "localhost", "::1"), f"doctor contacted {address}"
        return real(address, *a, **kw)

    monkeypatch.setattr(socket, "create_connection", guarded)
    return seen


def test_keys_are_checked_not_used(monkeypatch, no_public_contact):
    monkeypatch.delenv("ANTHROPIC_API_KEY", raising=False)
    monkeypatch.setenv("OPENAI_API_KEY", SENTINEL_KEY)
    rows = _rows_by_name(doctor.doctor_report())
    assert rows["interpret: knowledge"]["ok"] and "offline default" in rows["interpret: knowledge"]["detail"]
    assert not rows["interpret: anthropic"]["ok"]
    assert rows["interpret: anthropic"]["detail"] == "key unset: export ANTHROPIC_API_KEY"
    assert rows["interpret: openai"]["ok"] and "not contacted" in rows["interpret: openai"]["detail"]
    assert all(host == "127.0.0.1" for host, _ in no_public_contact)     # at most the local Prefect server
    assert SENTINEL_KEY not in json.dumps(list(rows.values()))
    system = {r["name"] for r in rows.values() if r["group"] == "system"}
    assert {"open3d", "prefect server", "serial ports", "httpx", "store"} <= system


def test_configured_endpoints_are_contacted(tmp_path, monkeypatch, no_public_contact):
    with FakeProvider("openai") as fake:
        cfg = tmp_path / "run.yaml"
        cfg.write_text("flow: feature\ntask: put a nail in the wall\nreal_object:\n  point_cloud: c.ply\n"
                       f"backends:\n  interpret:\n    kind: openai-compatible\n    base_url: {fake.base_url}/v1\n")
        rows = _rows_by_name(doctor.doctor_report(cfg))
        assert fake.requests == []                      # a TCP connect only, no request
    row = rows["interpret: openai-compatible"]
    assert row["selected"] and row["ok"] and "reachable" in row["detail"]
    cfg.write_text(cfg.read_text().replace(fake.base_url, refused_url()))
    row = _rows_by_name(doctor.doctor_report(cfg))["interpret: openai-compatible"]
    assert not row["ok"] and "endpoint unreachable" in row["detail"]


def test_the_command_prints_json_and_fails_on_a_selected_backend_that_cannot_run(tmp_path, capsys, monkeypatch,
                                                                               no_public_contact):
    monkeypatch.delenv("ANTHROPIC_API_KEY", raising=False)
    parser = argparse.ArgumentParser()
    doctor.add_command(parser.add_subparsers())
    args = parser.parse_args(["doctor", "--json"])
    assert args.func(args) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["ok"] is True and any(r["name"] == "python" for r in out["doctor"])
    cfg = tmp_path / "run.yaml"
    cfg.write_text("flow: feature\ntask: x\nreal_object:\n  point_cloud: c.ply\nbackends:\n  interpret: anthropic\n")
    args = parser.parse_args(["doctor", str(cfg)])
    assert args.func(args) == 1
    text = capsys.readouterr().out
    assert "interpret: anthropic *" in text and "export ANTHROPIC_API_KEY" in text


def test_a_local_server_an_earlier_twinframe_started_is_named_with_how_to_restart_it(monkeypatch):
    from twinframe.flows.engine import prefect_env
    monkeypatch.delenv("PREFECT_API_URL", raising=False)
    monkeypatch.setattr(prefect_env, "server_healthy", lambda port: True)
    monkeypatch.setattr(prefect_env, "runs_our_server", lambda url: False)
    row = doctor._prefect_row(4200)
    assert row["ok"] and "not started by this twinframe" in row["detail"] and "twinframe prefect stop" in row["detail"]
    monkeypatch.setattr(prefect_env, "runs_our_server", lambda url: url == "http://127.0.0.1:4200/api")
    assert doctor._prefect_row(4200)["detail"] == "local server on 127.0.0.1:4200 running"
