"""`twinframe report` (one HTML page per run or per batch) and `twinframe ui` (a read-only web UI over the store)."""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

from twinframe.core.errors import ConfigError


def add_commands(sub) -> None:
    r = sub.add_parser("report", help="write one self-contained HTML page for a run (or --batch for a batch)")
    r.add_argument("ref", help="a run id (or prefix), `latest`; with --batch a batch id or a run id of the batch")
    r.add_argument("--batch", action="store_true", help="the page of a whole batch, with a page per run beside it")
    r.add_argument("--to", type=Path, help="the HTML file to write (default ./<run id>.html, ./batch-<id>.html)")
    r.add_argument("--store", type=Path)
    r.add_argument("--json", action="store_true", help="print what was written as JSON")
    r.add_argument("--debug", action="store_true")
    r.set_defaults(func=_report)

    u = sub.add_parser("ui", help="a read-only web UI over the store, on 127.0.0.1")
    u.add_argument("--port", type=int, default=8765)
    u.add_argument("--host", default="127.0.0.1", help="bind another address (the UI has no login: take care)")
    u.add_argument("--store", type=Path)
    u.add_argument("--debug", action="store_true")
    u.set_defaults(func=_ui)


def _report(args) -> int:
    from twinframe.flows import api
    from twinframe.flows.report import records
    from twinframe.flows.report.batch_page import batch_report
    from twinframe.flows.report.run_page import run_report

    t0 = time.perf_counter()
    store = api.open_store(None, args.store)
    written = []
    if args.batch:
        batch = records.find_batch(store, args.ref)
        out = args.to or Path(f"batch-{batch['batch_id']}.html")
        _check_target(out)
        for row in batch.get("runs", []):
            if row.get("run_id"):
                written.append(_write(out.parent / f"{row['run_id']}.html",
                                      run_report(store, records.find_run(store, row["run_id"]))))
        written.insert(0, _write(out, batch_report(store, batch)))
    else:
        rec = records.find_run(store, args.ref)
        out = args.to or Path(f"{rec['run_id']}.html")
        _check_target(out)
        written.append(_write(out, run_report(store, rec)))
    seconds = time.perf_counter() - t0
    if args.json:
        print(json.dumps({"report": [{"path": str(p), "bytes": p.stat().st_size} for p in written],
                          "seconds": round(seconds, 3)}, indent=1))
    else:
        print(written[0])
        extra = f" (and {len(written) - 1} run pages beside it)" if len(written) > 1 else ""
        print(f"wrote {written[0]} ({written[0].stat().st_size / 1e6:.2f} MB){extra} in {seconds:.2f} s; "
              "open it in a browser", file=sys.stderr)
    return 0


def _check_target(out: Path) -> None:
    if out.suffix.lower() not in (".html", ".htm"):
        raise ConfigError(f"report: --to {out} should name an .html file; e.g. --to run.html")
    if out.exists() and out.is_dir():
        raise ConfigError(f"report: --to {out} is a folder; give a file name such as {out / 'run.html'}")
    if not out.parent.exists():
        raise ConfigError(f"report: the folder {out.parent} does not exist; create it or pick another --to")


def _write(path: Path, text: str) -> Path:
    try:
        path.write_text(text, encoding="utf-8")
    except OSError as e:
        raise ConfigError(f"report: cannot write {path}: {e.strerror}; pick another --to") from None
    return path


def _ui(args) -> int:
    from twinframe.flows import api
    from twinframe.flows.ui.app import serve

    store = api.open_store(None, args.store)
    if args.host not in ("127.0.0.1", "localhost", "::1"):
        print(f"twinframe ui: warning: serving on {args.host}, so other machines can read this store "
              f"({store.root}); the UI has no login", file=sys.stderr)
    serve(store, host=args.host, port=args.port)
    return 0
