"""Prefect set-up: which API flows report to, no analytics, and Prefect's console noise sent to a log file.

Default (`prefect.mode: server`): a local Prefect server on 127.0.0.1, started once in the
background by the first run and reused by every later one, so a run costs about a second of Prefect
instead of the 9-17 s an ephemeral server takes to start, and no task-run record is dropped at
exit. `twinframe prefect status|stop` manage it; its UI shows every run. PREFECT_API_URL in the
environment (your own server or Prefect Cloud) always wins. This module must run before prefect is
imported, because Prefect reads its settings at import.
"""
from __future__ import annotations

import json
import logging
import os
import re
import socket
import subprocess
import sys
import time
import urllib.error
import urllib.request
from pathlib import Path

from twinframe.core.errors import ConfigError, PipelineError

_QUIET = {
    "PREFECT_SERVER_ANALYTICS_ENABLED": "false",          # nothing leaves the machine: not from the server,
    "DO_NOT_TRACK": "1",                                  # nor from the SDK (its import-time telemetry asks this)
    "PREFECT_SERVER_UI_SHOW_PROMOTIONAL_CONTENT": "false",
    "PREFECT_CLI_PROMPT": "false",
    "PREFECT_RESULTS_PERSIST_BY_DEFAULT": "false",         # the artifact store caches, not Prefect
    "PREFECT_LOGGING_LOG_PRINTS": "false",
    # A retry waits 2**n s: five (Prefect's default) hold a run for about a minute per call when the local
    # server is gone; two still ride out a busy moment of a server on loopback.
    "PREFECT_CLIENT_MAX_RETRIES": "2",
}

# Settings of the local server twinframe starts (a user's own server keeps its own). Its SQLite database
# takes one writer at a time, and an API call whose transaction meets a write committed meanwhile is
# answered 503 and retried by the client 2-4 s later. With its default of one event per transaction the
# task-run recorder commits every few milliseconds during a run (and the event persister every 20
# events), so most runs of a batch lost 2 s there; writing both in batches (task runs and events at most
# 5 s late in the UI) leaves few commits to collide with, and the server's transactions begin IMMEDIATE
# (SERVER_MODULE), so one that meets another writer waits for it instead of failing.
_SERVER = {
    "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_BATCH_SIZE": "500",
    "PREFECT_SERVER_SERVICES_TASK_RUN_RECORDER_FLUSH_INTERVAL": "5",
    "PREFECT_SERVER_SERVICES_EVENT_PERSISTER_BATCH_SIZE": "500",
    "PREFECT_SERVER_SERVICES_EVENT_PERSISTER_FLUSH_INTERVAL": "5",
}


_SERVER_CSRF = ("PREFECT_SERVER_API_CSRF_PROTECTION_ENABLED", "PREFECT_SERVER_CSRF_PROTECTION_ENABLED")

# Prefect's `prefect server start`, with its SQLite write transactions begun IMMEDIATE (see that module).
SERVER_MODULE = "twinframe.flows.engine.prefect_server"


def prefect_home() -> Path:
    return Path(os.environ.get("TWINFRAME_PREFECT_HOME", Path.home() / ".twinframe" / "prefect"))


def configure(mode: str = "server", port: int = 4200, log_dir: Path | None = None,
              progress=lambda msg: None) -> str:
    """Point Prefect at its API before import; returns a description of where runs are recorded."""
    for k, v in _QUIET.items():
        os.environ.setdefault(k, v)
    os.environ.setdefault("PREFECT_HOME", str(prefect_home()))
    if os.environ.get("PREFECT_API_URL"):
        where = os.environ["PREFECT_API_URL"]
    elif mode == "ephemeral":
        os.environ["PREFECT_SERVER_ALLOW_EPHEMERAL_MODE"] = "true"
        where = "ephemeral Prefect server"
    else:
        url = f"http://127.0.0.1:{port}/api"
        ensure_server(port, progress)
        os.environ["PREFECT_API_URL"] = url
        if not any(os.environ.get(k, "").lower() in ("1", "true") for k in _SERVER_CSRF):
            # The local server asks for no CSRF token (Prefect's default), so a client need not fetch one: each
            # subflow's tracking task run is created on a client of its own, one request more per run.
            os.environ.setdefault("PREFECT_CLIENT_CSRF_SUPPORT_ENABLED", "false")
        where = url
    _silence_console(log_dir)
    # Prefect's API log worker writes "--- Error logging to API ---" to stderr when the server is gone;
    # the run says so itself, in one sentence (logging's documented switch for production use).
    logging.raiseExceptions = False
    return where


def server_healthy(port: int, timeout_s: float = 0.5) -> bool:
    """True when a Prefect server answers on 127.0.0.1:port (its /api/health says true)."""
    return probe_port(port, timeout_s)[0] == "prefect"


def probe_port(port: int, timeout_s: float = 0.5) -> tuple[str, str]:
    """("prefect" | "free" | "other", what was seen) for 127.0.0.1:port. Only Prefect's health answer, the
    JSON `true`, counts as Prefect; anything else listening there is never talked to as if it were."""
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=timeout_s):
            pass
    except ConnectionRefusedError:
        return "free", "nothing listens there"
    except OSError as e:
        return "other", f"connecting failed: {e.strerror or e}"
    try:
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/api/health", timeout=timeout_s) as r:
            body = r.read(64)
            if r.status == 200 and json.loads(body or b"null") is True:
                return "prefect", "a Prefect server"
            return "other", f"it answered /api/health with HTTP {r.status} and {body[:40]!r}"
    except urllib.error.HTTPError as e:
        return "other", f"it answered /api/health with HTTP {e.code}"
    except (urllib.error.URLError, OSError, ValueError) as e:
        reason = getattr(e, "reason", e)
        return "other", f"it does not answer HTTP on /api/health ({reason})"


def api_answers(url: str, timeout_s: float = 1.0) -> bool:
    """True when the Prefect API at url (…/api) answers its health check."""
    try:
        with urllib.request.urlopen(url.rstrip("/") + "/health", timeout=timeout_s) as r:
            return r.status == 200
    except (urllib.error.URLError, OSError, ValueError):
        return False


def ensure_server(port: int, progress=lambda msg: None, wait_s: float = 90.0) -> None:
    """Start the local Prefect server in the background unless one already answers on the port.

    ConfigError when another service holds the port: it is never started over or talked to.
    """
    kind, seen = probe_port(port)
    if kind == "other":                 # a busy Prefect server may be slow to answer: ask once more, patiently
        kind, seen = probe_port(port, 5.0)
    if kind == "prefect":
        return
    if kind == "other":
        raise ConfigError(f"port {port} on 127.0.0.1 is taken by another service, not a Prefect server ({seen}); "
                          f"twinframe does not talk to it. Choose a free port for the local Prefect server with "
                          f"--set prefect.port={_free_port_near(port)} (or `prefect: {{port: ...}}` in the config, "
                          "`twinframe prefect start --port ...`), or use your own server with PREFECT_API_URL")
    home = prefect_home()
    home.mkdir(parents=True, exist_ok=True)
    log = open(home / "server.log", "ab")
    env = server_env(home)
    progress(f"starting the local Prefect server on 127.0.0.1:{port} (once; later runs reuse it)")
    proc = subprocess.Popen([sys.executable, "-m", SERVER_MODULE, "server", "start", "--host", "127.0.0.1",
                             "--port", str(port)], stdin=subprocess.DEVNULL, stdout=log, stderr=log,
                            env=env, start_new_session=True)   # detached: it outlives this run
    (home / "server.pid").write_text(str(proc.pid))
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if server_healthy(port):
            return
        if proc.poll() is not None:
            break
        time.sleep(0.25)
    raise PipelineError(f"the local Prefect server did not come up on 127.0.0.1:{port} "
                        f"(see {home / 'server.log'}); free the port or set prefect.port, or run "
                        "against your own server with PREFECT_API_URL")


def server_env(home: Path) -> dict[str, str]:
    """The environment of the local server: this one's, with its quiet settings and (unless set) _SERVER's."""
    env = dict(_SERVER, **os.environ)
    env.update(PREFECT_HOME=str(home), **_QUIET)
    env.pop("PREFECT_API_URL", None)           # the server is the API; it must not call one
    return env


def _free_port_near(port: int) -> int:
    """The first port after `port` that nothing listens on (a suggestion; it may be taken by the time it is used)."""
    for p in range(port + 1, min(port + 50, 65535)):
        if probe_port(p, 0.2)[0] == "free":
            return p
    return port + 1


def stop_server() -> bool:
    """Stop the server this machine's twinframe started; True when one was running and is told to stop.

    The pid file can outlive its server, and the OS reuses pids: a pid whose process is not a Prefect
    server (or is gone) only removes the stale file, and nothing else is ever signalled.
    """
    pid_file = prefect_home() / "server.pid"
    if not pid_file.exists():
        return False
    try:
        pid = int(pid_file.read_text())
    except (ValueError, OSError):
        pid = 0
    pid_file.unlink(missing_ok=True)
    if pid <= 0 or not _is_prefect_server(pid):
        return False
    try:
        os.killpg(pid, 15)          # the server and the workers it spawned: it was started in its own session
    except (ProcessLookupError, PermissionError):
        return False
    return True


def runs_our_server(url: str) -> bool:
    """True when `url` is the API of the local server twinframe started here (through SERVER_MODULE, so its
    SQLite transactions wait for each other rather than answer concurrent writers 503)."""
    m = re.match(r"^http://(?:127\.0\.0\.1|localhost):(\d+)/api/?$", url or "")
    if not m:
        return False
    try:
        pid = int((prefect_home() / "server.pid").read_text())
    except (OSError, ValueError):
        return False
    words = _command_line(pid)
    return SERVER_MODULE in words and m.group(1) in words


def _is_prefect_server(pid: int) -> bool:
    """True when process `pid` is running `prefect server start`."""
    words = _command_line(pid)
    return bool({"prefect", SERVER_MODULE} & set(words)) and "server" in words and "start" in words


def _command_line(pid: int) -> list[str]:
    """The words of process `pid`'s command line (read from /proc; elsewhere, from `ps`); [] when it is gone."""
    try:
        argv = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        return [a.decode(errors="replace") for a in argv]
    except FileNotFoundError:
        if Path("/proc/self").exists():
            return []                                       # Linux, and the process is gone
        try:                                                # macOS and the BSDs have no /proc
            out = subprocess.run(["ps", "-o", "command=", "-p", str(pid)], capture_output=True, text=True,
                                 timeout=5).stdout
        except (OSError, subprocess.SubprocessError):
            return []
        return out.split()
    except OSError:
        return []


def _silence_console(log_dir: Path | None) -> None:
    """Prefect's own logging config with its console handlers turned into a log file, set before import.

    Users see twinframe's display only; what Prefect says lands in `<store>/logs/prefect.log`, and
    run and task logs still reach the Prefect API.
    """
    if "prefect" in sys.modules:
        return
    import importlib.util

    import yaml

    spec = importlib.util.find_spec("prefect")
    default = Path(next(iter(spec.submodule_search_locations))) / "logging" / "logging.yml"
    conf = yaml.safe_load(default.read_text())
    log_file = (log_dir or prefect_home()) / "prefect.log"
    log_file.parent.mkdir(parents=True, exist_ok=True)
    for name in ("console", "debug"):
        if name in conf.get("handlers", {}):
            conf["handlers"][name] = {"class": "logging.FileHandler", "filename": str(log_file),
                                      "formatter": "standard", "level": 0}
    import hashlib
    text = yaml.safe_dump(conf)
    out = prefect_home() / f"logging-{hashlib.sha256(text.encode()).hexdigest()[:12]}.yml"
    if not out.exists():
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(f".tmp{os.getpid()}")
        tmp.write_text(text)
        os.replace(tmp, out)
    os.environ["PREFECT_LOGGING_SETTINGS_PATH"] = str(out)
