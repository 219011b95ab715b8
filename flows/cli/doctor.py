"""`twinframe doctor`: for each backend, whether it can be used here and if not why, and the system facts a user
needs (Open3D, the Prefect server, serial ports, the store).

Nothing that costs money is sent: a key is checked for being set, not used; an endpoint is contacted (a TCP
connect, no request) only when its base URL is one the user configured in the given config; public hosts are
never contacted ("key set; not contacted").
"""
from __future__ import annotations

import importlib.util
import json
import os
import platform
import sys
from pathlib import Path
from typing import Optional

from twinframe.core.errors import TwinframeError


def doctor_report(config: Optional[Path] = None, overrides: list[str] = (), contact: bool = True) -> list[dict]:
    """Rows {"group": "backend"|"system", "name", "ok", "detail", "selected"}; with a config, its chosen
    backends are checked with its settings (and their configured endpoints contacted when `contact`)."""
    from twinframe.flows.pipelines import slots as backends

    chosen: dict[tuple[str, str], object] = {}
    flow_name = None
    port = 4200
    if config is not None:
        from twinframe.flows import api
        loaded = api.load(config, list(overrides))
        flow_name = loaded.flow.name
        port = loaded.cfg.prefect.port
        for slot in loaded.flow.slots:
            settings = getattr(loaded.cfg.backends, slot)
            chosen[(slot, settings.kind)] = settings
    rows: list[dict] = []
    for flow, slots in (("feature", backends.FEATURE_SLOTS), ("pointing", backends.POINTING_SLOTS)):
        for slot, table in slots.items():
            for i, (kind, cls) in enumerate(table.items()):
                selected = flow == flow_name and (slot, kind) in chosen
                if flow_name is None or flow == flow_name:
                    rows.append(_backend_row(slot, kind, cls, i == 0, chosen.get((slot, kind)) if selected else None,
                                             contact and selected))
                    rows[-1]["selected"] = selected
    rows += system_rows(port)
    return rows


def add_command(subparsers) -> None:
    """Add `doctor [CONFIG] [--set ...] [--json] [--no-contact]` to the CLI's subcommands."""
    p = subparsers.add_parser("doctor", help="which backends can run here and why not; system facts")
    p.add_argument("config", nargs="?", type=Path, help="a run config: check its chosen backends with its settings")
    p.add_argument("--set", action="append", default=[], metavar="KEY.PATH=VALUE", help="override a config field")
    p.add_argument("--no-contact", action="store_true", help="do not connect to configured endpoints")
    p.add_argument("--json", action="store_true", help="print one JSON object on stdout")
    p.add_argument("--debug", action="store_true", help="show tracebacks")
    p.set_defaults(func=cmd_doctor)


def cmd_doctor(args) -> int:
    rows = doctor_report(args.config, args.set, contact=not args.no_contact)
    bad_selected = [r for r in rows if r.get("selected") and not r["ok"]]
    if args.json:
        print(json.dumps({"doctor": rows, "ok": not bad_selected}, indent=1))
    else:
        print(format_report(rows))
    return 1 if bad_selected else 0


def format_report(rows: list[dict]) -> str:
    lines = []
    for group, title in (("backend", "backends"), ("system", "system")):
        lines.append(f"{title}:")
        for r in (r for r in rows if r["group"] == group):
            mark = "ok " if r["ok"] else "-- "
            sel = " *" if r.get("selected") else ""
            lines.append(f"  {mark} {r['name'] + sel:<36} {r['detail']}")
    if any(r.get("selected") for r in rows):
        lines.append("(* the backends this config selects)")
    return "\n".join(lines)


# ---------------------------------------------------------------------- rows

def _backend_row(slot: str, kind: str, cls, is_default: bool, settings, contact: bool) -> dict:
    name = f"{slot}: {kind}"
    if settings is None:
        try:
            settings = cls.Settings()
        except Exception as e:                        # a Settings with required fields: say so
            return _row("backend", name, False, f"needs settings: {str(e).splitlines()[0]}")
    check = getattr(cls, "check", None)
    if check is None:
        detail = "offline default; needs no key, GPU or download" if is_default else "offline; built in"
        return _row("backend", name, True, detail)
    try:
        ok, detail = check(settings, contact=contact)
    except TwinframeError as e:
        ok, detail = False, str(e)
    return _row("backend", name, ok, detail)


def system_rows(prefect_port: int = 4200) -> list[dict]:
    rows = [_row("system", "python", True, f"{platform.python_version()} ({sys.executable})")]
    try:
        import open3d
        rows.append(_row("system", "open3d", True, f"imports, version {open3d.__version__}"))
    except Exception as e:                            # a broken wheel raises OSError/ImportError alike
        rows.append(_row("system", "open3d", False, f"does not import ({type(e).__name__}: {e}); reinstall with "
                                                    "pip install open3d"))
    rows.append(_prefect_row(prefect_port))
    rows.append(_serial_row())
    from twinframe.hardware.realsense import status as realsense_status
    rows.append(_row("system", "realsense", *realsense_status()))
    for module, what in (("httpx", "HTTP client of the foundation-model backends"),
                         ("torch", "needed by sam2 and a local sf3d"), ("sam2", "segment: sam2"),
                         ("sf3d", "reconstruct: sf3d with a local checkpoint")):
        found = importlib.util.find_spec(module) is not None
        optional = "" if found or module == "httpx" else "optional; "
        rows.append(_row("system", module, found, f"{'installed' if found else 'not installed'} ({optional}{what})"))
    store = Path(os.environ.get("TWINFRAME_STORE", "artifacts"))
    probe = store if store.exists() else store.parent if str(store.parent) else Path(".")
    writable = os.access(probe if str(probe) else ".", os.W_OK)
    rows.append(_row("system", "store", writable, f"{store.resolve()} "
                     f"{'(exists)' if store.exists() else '(will be created)'}"
                     f"{'' if writable else ' is not writable; pick another with --store'}"))
    return rows


def _prefect_row(port: int) -> dict:
    from twinframe.tasks.models.foundation.http_client import tcp_reachable

    url = os.environ.get("PREFECT_API_URL")
    if url:
        ok, detail = tcp_reachable(url, 1.0)
        return _row("system", "prefect server", ok, f"PREFECT_API_URL={url}: {detail}")
    from twinframe.flows.engine import prefect_env
    up = prefect_env.server_healthy(port)
    if up and not prefect_env.runs_our_server(f"http://127.0.0.1:{port}/api"):
        return _row("system", "prefect server", True,
                    f"local server on 127.0.0.1:{port} running, not started by this twinframe: its SQLite answers "
                    "concurrent writers 503 (retried 2-4 s later); if it is twinframe's, restart it with "
                    "`twinframe prefect stop` and `twinframe prefect start`")
    return _row("system", "prefect server", True,
                f"local server on 127.0.0.1:{port} {'running' if up else 'not running (the first run starts it)'}")


def _serial_row() -> dict:
    try:
        from serial.tools import list_ports
        ports = [p.device for p in list_ports.comports()]
    except Exception as e:                            # pyserial's port scan touches the OS
        return _row("system", "serial ports", False, f"could not list ports ({type(e).__name__}: {e})")
    return _row("system", "serial ports", True, ", ".join(ports) if ports else
                "none found (an arm on USB shows up as /dev/ttyUSB0 or /dev/ttyACM0)")


def _row(group: str, name: str, ok: bool, detail: str) -> dict:
    return {"group": group, "name": name, "ok": bool(ok), "detail": detail, "selected": False}


__all__ = ["doctor_report", "add_command", "cmd_doctor", "format_report", "system_rows"]
