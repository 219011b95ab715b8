"""Shared fixtures: a local Prefect server for tests that run flows through the CLI, and paths."""
from __future__ import annotations

import os
import socket
import subprocess
import sys
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"


SLOW = ("slow: over ~3 s, mostly `twinframe` CLI subprocesses against the session's Prefect server (every test "
        "that needs that server carries it: starting it costs ~10 s); they run by default, -m 'not slow' skips them")


def pytest_configure(config):
    config.addinivalue_line("markers", SLOW)


def pytest_collection_modifyitems(config, items):
    # A test that needs the Prefect server is slow by construction, even when its own call is short: one
    # of them left in a -m "not slow" run would start the server for it.
    for item in items:
        if "prefect_api" in getattr(item, "fixturenames", ()) and item.get_closest_marker("slow") is None:
            item.add_marker(pytest.mark.slow)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="session")
def prefect_api(tmp_path_factory):
    """A Prefect server of the test session's own on loopback; subprocesses inherit PREFECT_API_URL."""
    from twinframe.flows.engine import prefect_env

    home = tmp_path_factory.mktemp("prefect-home")
    os.environ["TWINFRAME_PREFECT_HOME"] = str(home)
    port = _free_port()
    prefect_env.ensure_server(port)
    os.environ["PREFECT_API_URL"] = f"http://127.0.0.1:{port}/api"
    # Flows run in this process too; their log lines need not outlive the server at teardown.
    os.environ.setdefault("PREFECT_LOGGING_TO_API_ENABLED", "false")
    yield os.environ["PREFECT_API_URL"]
    prefect_env.stop_server()


@pytest.fixture
def cli(prefect_api, tmp_path):
    """Run `twinframe ...` in a subprocess with its own store; returns CompletedProcess."""
    store = tmp_path / "store"

    def run(*args, cwd=None, timeout=300):
        env = dict(os.environ, TWINFRAME_STORE=str(store))
        return subprocess.run([sys.executable, "-m", "twinframe.flows.cli.main", *map(str, args)], cwd=cwd or REPO, env=env,
                              capture_output=True, text=True, timeout=timeout)
    run.store = store
    return run


@pytest.fixture
def shared_data():
    real = SHARED / "data" / "real"
    if not real.is_dir():
        pytest.skip("the development data folder shared/data/real is not present next to the repository")
    return real
