"""Prefect faults: its server killed in the middle of a run, port 4200 taken by a service that is not Prefect."""
from __future__ import annotations

import http.server
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from twinframe.core.errors import ConfigError
from twinframe.flows import api
from twinframe.flows.engine import prefect_env
from twinframe.flows.engine.store import ArtifactStore

REPO = Path(__file__).resolve().parents[2]


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _NotPrefect(http.server.BaseHTTPRequestHandler):
    def do_GET(self):                      # a web app that happens to sit on the port
        body = b"<html>my dashboard</html>"
        self.send_response(404 if self.path.startswith("/api") else 200)
        self.send_header("Content-Length", str(len(body)))
        self.end_headers()
        self.wfile.write(body)

    def log_message(self, *a):
        pass


@pytest.fixture
def foreign_http():
    server = http.server.ThreadingHTTPServer(("127.0.0.1", 0), _NotPrefect)
    threading.Thread(target=server.serve_forever, daemon=True).start()
    yield server.server_address[1]
    server.shutdown()
    server.server_close()


@pytest.fixture
def silent_tcp():
    """A service that accepts connections and never says a word (not HTTP at all)."""
    sock = socket.socket()
    sock.bind(("127.0.0.1", 0))
    sock.listen(8)
    held = []
    stop = threading.Event()

    def accept():
        sock.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(sock.accept()[0])
            except OSError:
                pass
    t = threading.Thread(target=accept, daemon=True)
    t.start()
    yield sock.getsockname()[1]
    stop.set()
    t.join()
    for c in held:
        c.close()
    sock.close()


def test_a_web_app_on_the_port_is_not_taken_for_prefect(foreign_http, tmp_path, monkeypatch):
    monkeypatch.setenv("TWINFRAME_PREFECT_HOME", str(tmp_path / "home"))
    assert prefect_env.probe_port(foreign_http)[0] == "other"
    assert not prefect_env.server_healthy(foreign_http)
    with pytest.raises(ConfigError, match=f"port {foreign_http} on 127.0.0.1 is taken by another service, not a "
                                          "Prefect server") as err:
        prefect_env.ensure_server(foreign_http)
    msg = str(err.value)
    assert "HTTP 404" in msg and "--set prefect.port=" in msg and "PREFECT_API_URL" in msg
    suggested = int(msg.split("--set prefect.port=")[1].split()[0])
    assert suggested != foreign_http and prefect_env.probe_port(suggested)[0] == "free"
    assert not (tmp_path / "home" / "server.pid").exists()        # no server was started over it


def test_a_silent_tcp_service_is_not_taken_for_prefect(silent_tcp, tmp_path, monkeypatch):
    monkeypatch.setenv("TWINFRAME_PREFECT_HOME", str(tmp_path / "home"))
    with pytest.raises(ConfigError, match="does not answer HTTP"):
        prefect_env.ensure_server(silent_tcp)


def test_a_free_port_probes_free():
    assert prefect_env.probe_port(_free_port())[0] == "free"


def test_the_cli_says_the_port_is_taken_with_exit_2(cli, foreign_http, tmp_path):
    cfg = tmp_path / "run.yaml"
    cfg.write_text("flow: feature\ntask: please put a nail in the wall\n")
    env_url = os.environ.pop("PREFECT_API_URL")          # the session's server would win otherwise
    try:
        r = cli("run", cfg, "--to", "interpret", "--set", f"prefect.port={foreign_http}", timeout=120)
    finally:
        os.environ["PREFECT_API_URL"] = env_url
    assert r.returncode == 2 and "Traceback" not in r.stderr
    assert "is taken by another service, not a Prefect server" in r.stderr


def test_a_prefect_failure_mid_run_finishes_the_run_without_it_and_keeps_the_record(tmp_path, monkeypatch):
    """Prefect's client raises (its server went away) after two stages: the rest run, the record is kept."""
    import httpx

    from twinframe.flows.engine import prefect_flows

    dead = f"http://127.0.0.1:{_free_port()}/api"
    monkeypatch.setattr(prefect_env, "configure", lambda *a, **k: dead)
    monkeypatch.setenv("PREFECT_API_URL", dead)

    def flaky_flow(run, name):
        for stage in run.selected()[:2]:
            run.execute_stage(stage)
        raise httpx.ConnectError("[Errno 111] Connection refused")
    monkeypatch.setattr(prefect_flows, "run_flow", flaky_flow)
    cfg = tmp_path / "run.yaml"
    cfg.write_text("flow: feature\ntask: please put a nail in the wall\n")
    notes = []
    store = ArtifactStore(tmp_path / "store")
    result = api.execute(api.load(cfg), store=store, to_stage="detect", notice=notes.append)
    assert result.error is None and result.prefect_lost
    assert [r.name for r in result.run.reports] == ["interpret", "twin", "detect"]
    assert all(r.status == "ran" for r in result.run.reports)
    assert "stopped answering during the run (ConnectError" in notes[0]
    record = json.loads((store.runs / f"{result.run.run_id}.json").read_text())
    assert record["status"] == "ok" and record["notes"] == notes and len(record["stages"]) == 3


@pytest.mark.slow
@pytest.mark.skipif(not os.environ.get("TWINFRAME_SLOW_PROBES"), reason="starts and kills a Prefect server of its "
                    "own (about a minute); set TWINFRAME_SLOW_PROBES=1 to run it")
def test_the_prefect_server_killed_mid_run(tmp_path):
    port = _free_port()
    env = {k: v for k, v in os.environ.items() if k != "PREFECT_API_URL"}
    env.update(TWINFRAME_PREFECT_HOME=str(tmp_path / "home"), TWINFRAME_STORE=str(tmp_path / "store"))
    cmd = [sys.executable, "-m", "twinframe.flows.cli.main"]
    subprocess.run([*cmd, "prefect", "start", "--port", str(port)], env=env, check=True, capture_output=True,
                   timeout=180)
    server_pid = int((tmp_path / "home" / "server.pid").read_text())
    run = subprocess.Popen([*cmd, "run", "configs/hammer_nail.yaml", "--json", "--set", f"prefect.port={port}"],
                           cwd=REPO, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list((tmp_path / "store" / "objects").glob("*/*")):
            time.sleep(0.2)
        os.killpg(server_pid, signal.SIGKILL)              # the server this test started, and its children
        out, err = run.communicate(timeout=300)
    finally:
        if run.poll() is None:
            run.kill()
    assert run.returncode == 0 and "Traceback" not in err and "Error logging to API" not in err, err
    assert "stopped answering during the run" in err
    summary = json.loads(out)
    assert summary["frame"]["units"] == "m"
    record = json.loads((tmp_path / "store" / "runs" / f"{summary['run_id']}.json").read_text())
    assert record["status"] == "ok" and "stopped answering" in record["notes"][0]


def test_the_local_server_records_task_runs_in_batches_unless_told_otherwise(monkeypatch, tmp_path):
    monkeypatch.setenv("PREFECT_API_URL", "http://example.invalid/api")
    monkeypatch.delenv("PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_BATCH_SIZE", raising=False)
    monkeypatch.setenv("PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_FLUSH_INTERVAL", "1")
    env = prefect_env.server_env(tmp_path)
    assert env["PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_BATCH_SIZE"] == "500"
    assert env["PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_FLUSH_INTERVAL"] == "1"    # the user's value wins
    assert env["PREFECT_HOME"] == str(tmp_path) and "PREFECT_API_URL" not in env
    assert env["PREFECT_SERVER_ANALYTICS_ENABLED"] == "false" and env["DO_NOT_TRACK"] == "1"


def test_a_client_of_the_local_server_fetches_no_csrf_token_unless_the_server_asks_for_one(monkeypatch):
    monkeypatch.setattr(prefect_env, "ensure_server", lambda port, progress: None)
    for name in ("PREFECT_API_URL", "PREFECT_CLIENT_CSRF_SUPPORT_ENABLED", *prefect_env._SERVER_CSRF):
        monkeypatch.delenv(name, raising=False)
    assert prefect_env.configure("server", 4999) == "http://127.0.0.1:4999/api"
    assert os.environ["PREFECT_CLIENT_CSRF_SUPPORT_ENABLED"] == "false"
    for name in ("PREFECT_API_URL", "PREFECT_CLIENT_CSRF_SUPPORT_ENABLED"):
        monkeypatch.delenv(name)
    monkeypatch.setenv("PREFECT_SERVER_CSRF_PROTECTION_ENABLED", "true")      # the server it starts will ask
    prefect_env.configure("server", 4999)
    assert "PREFECT_CLIENT_CSRF_SUPPORT_ENABLED" not in os.environ


def test_nothing_leaves_the_machine_from_prefects_sdk_either(monkeypatch):
    """Prefect's SDK sends usage events from an interactive terminal at import unless DO_NOT_TRACK is set."""
    monkeypatch.setenv("PREFECT_API_URL", "http://example.invalid/api")
    monkeypatch.delenv("DO_NOT_TRACK", raising=False)
    prefect_env.configure()
    assert os.environ["DO_NOT_TRACK"] == "1"
    probe = subprocess.run([sys.executable, "-c", "from prefect._internal.analytics.enabled import "
                            "is_telemetry_enabled; print(is_telemetry_enabled())"],
                           capture_output=True, text=True, env={**os.environ, "CI": ""}, timeout=120)
    assert probe.stdout.strip() == "False", probe.stderr


def test_a_stale_pid_file_naming_another_process_stops_nothing(monkeypatch, tmp_path):
    monkeypatch.setenv("TWINFRAME_PREFECT_HOME", str(tmp_path))
    other = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"], start_new_session=True)
    try:
        (tmp_path / "server.pid").write_text(str(other.pid))      # the server died and the pid was reused
        assert prefect_env.stop_server() is False
        assert other.poll() is None                                # never signalled
        assert not (tmp_path / "server.pid").exists()              # the stale file is gone
        (tmp_path / "server.pid").write_text("not a pid")
        assert prefect_env.stop_server() is False and not (tmp_path / "server.pid").exists()
    finally:
        other.kill()
        other.wait()
