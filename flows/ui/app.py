"""The read-only web UI (Starlette, served by uvicorn): the run list, run and batch pages, lineage graphs, diffs.

Every route is a GET that reads the store; nothing here writes to it. The run list reads a page of run
records (or, when filtered, one cached row per record), so it stays fast with many stored runs.
"""
from __future__ import annotations

import contextlib
import dataclasses
import html as html_mod
import re
import threading
from urllib.parse import urlencode

from starlette.applications import Starlette
from starlette.requests import Request
from starlette.responses import HTMLResponse, JSONResponse
from starlette.routing import Route

from twinframe.core.errors import ConfigError, TwinframeError
from twinframe.flows import inspect
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.inspect import lineage_in_run
from twinframe.flows.report import records
from twinframe.flows.report.batch_page import batch_report
from twinframe.flows.report.diff import diff_page
from twinframe.flows.report.html import page, render
from twinframe.flows.report.lineage_page import lineage_page
from twinframe.flows.report.run_page import Links, run_report

PAGE_SIZE = 50

LIST = """
<section id="runs"><h2>Runs ({{ p.total }}{% if filtered %} matching{% endif %})</h2>
<form class="filters" method="get" action="/">
 <select name="flow"><option value="">any flow</option>{% for f in ['feature', 'pointing'] %}
 <option value="{{ f }}"{% if flow == f %} selected{% endif %}>{{ f }}</option>{% endfor %}</select>
 <select name="status"><option value="">any status</option>{% for s in ['ok', 'failed'] %}
 <option value="{{ s }}"{% if status == s %} selected{% endif %}>{{ s }}</option>{% endfor %}</select>
 <input name="config" placeholder="config contains" value="{{ config }}">
 <button type="submit">filter</button>
</form>
<table class="sortable" id="run-list"><thead><tr><th class="sortable">started</th><th class="sortable">run</th>
<th class="sortable">flow</th><th class="sortable">status</th><th class="sortable">config</th><th class="sortable">result</th>
<th class="sortable">seconds</th><th>stages</th><th></th></tr></thead><tbody>
{% for r in p.rows %}<tr data-run="{{ r.run_id }}"><td>{{ r.when }}</td>
<td class="mono"><a href="/runs/{{ r.run_id }}">{{ r.run_id }}</a></td><td>{{ r.flow }}</td>
<td class="status-{{ r.status }}">{{ r.status }}</td><td class="mono">{{ r.config }}</td><td class="mono">{{ r.result }}</td>
<td data-sort="{{ r.seconds }}">{{ '%.2f' % r.seconds }}</td><td>{{ r.ran }} ran, {{ r.cached }} cached</td>
<td>{% if r.prev %}<a class="diff" href="/diff?a={{ r.prev }}&amp;b={{ r.run_id }}">diff with previous</a>{% endif %}</td></tr>
{% endfor %}</tbody></table>
<p>{% if prev_href %}<a href="{{ prev_href }}">newer</a> {% endif %}{% if next_href %}<a href="{{ next_href }}">older</a>{% endif %}</p>
</section>
{% if batches %}<section id="batches"><h2>Batches</h2><table><thead><tr><th>started</th><th>batch</th><th>runs</th><th>failed</th></tr></thead><tbody>
{% for b in batches %}<tr><td>{{ b.when }}</td><td class="mono"><a href="/batches/{{ b.batch_id }}">{{ b.batch_id }}</a> {{ b.name }}</td>
<td>{{ b.runs }}</td><td>{{ b.failed }}</td></tr>{% endfor %}</tbody></table></section>{% endif %}
"""

_LINKS = Links(run=lambda run_id: f"/runs/{run_id}", lineage=lambda d: f"/artifacts/{d}/lineage", home="/")


def create_app(store: ArtifactStore) -> Starlette:
    """The UI's ASGI app over one store."""

    def run_list(request: Request):
        q = request.query_params
        flow, status, config = q.get("flow", ""), q.get("status", ""), q.get("config", "")
        offset = max(0, _int(q.get("offset"), 0))
        p = records.list_runs(store, flow=flow, status=status, config=config, offset=offset, limit=PAGE_SIZE)
        rows = [dict(r, prev=_previous_on_page(p.rows, i)) for i, r in enumerate(p.rows)]
        base = {k: v for k, v in (("flow", flow), ("status", status), ("config", config)) if v}
        prev_href = "/?" + urlencode({**base, "offset": max(0, offset - PAGE_SIZE)}) if offset else ""
        next_href = "/?" + urlencode({**base, "offset": offset + PAGE_SIZE}) if offset + PAGE_SIZE < p.total else ""
        body = render(LIST, p=type(p)(rows, p.total, p.offset, p.limit), flow=flow, status=status, config=config,
                      filtered=bool(base), prev_href=prev_href, next_href=next_href,
                      batches=records.list_batches(store) if not offset else [])
        return HTMLResponse(page("twinframe runs", f"store {store.root} (read-only)", body))

    def runs_json(request: Request):
        q = request.query_params
        p = records.list_runs(store, flow=q.get("flow", ""), status=q.get("status", ""), config=q.get("config", ""),
                              offset=max(0, _int(q.get("offset"), 0)), limit=min(500, _int(q.get("limit"), PAGE_SIZE)))
        return JSONResponse({"total": p.total, "offset": p.offset, "runs": p.rows})

    def run_page(request: Request):
        rec = records.find_run(store, request.path_params["run_id"])
        links = dataclasses.replace(_LINKS, diff=lambda r: _diff_href(store, r))
        return HTMLResponse(run_report(store, rec, links))

    def batch_page(request: Request):
        return HTMLResponse(batch_report(store, records.find_batch(store, request.path_params["batch_id"]), _LINKS))

    def lineage(request: Request):
        ref = request.path_params["digest"]
        if not re.fullmatch(r"(sha256:)?[0-9a-f]{6,64}", ref):
            raise ConfigError(f"{ref!r} is not an artifact digest; give 6 to 64 hex digits, as `twinframe artifacts ls` shows")
        digest = inspect.resolve(store, ref)
        run = request.query_params.get("run")
        chain = lineage_in_run(records.find_run(store, run), digest) if run else []
        return HTMLResponse(lineage_page(chain or inspect.lineage(store, digest), digest, _LINKS.run))

    def diff(request: Request):
        q = request.query_params
        a, b = records.find_run(store, q.get("a", "")), records.find_run(store, q.get("b", ""))
        return HTMLResponse(diff_page(a, b, _LINKS.run))

    async def not_found(request: Request, exc: TwinframeError):
        return HTMLResponse(page("twinframe: not found", str(request.url.path),
                                 f'<section><p class="error">{html_mod.escape(str(exc))}</p>'
                                 '<p><a href="/">all runs</a></p></section>'), status_code=404)

    @contextlib.asynccontextmanager
    async def lifespan(app):
        # records copied into runs/ by hand are indexed on the first question; ask it before anyone does
        threading.Thread(target=records.catch_up, args=(store,), daemon=True, name="twinframe-ui-index").start()
        yield

    routes = [Route("/", run_list), Route("/api/runs", runs_json), Route("/runs/{run_id}", run_page),
              Route("/batches/{batch_id}", batch_page), Route("/artifacts/{digest}/lineage", lineage),
              Route("/diff", diff)]
    return Starlette(routes=routes, exception_handlers={TwinframeError: not_found}, lifespan=lifespan)


def serve(store: ArtifactStore, host: str = "127.0.0.1", port: int = 8765) -> None:
    """Serve the UI until interrupted; a port already in use is a ConfigError, said before anything starts."""
    import socket
    import sys

    import uvicorn

    try:
        with socket.socket(socket.AF_INET6 if ":" in host else socket.AF_INET) as s:
            s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
            s.bind((host, port))
    except OSError as e:
        raise ConfigError(f"ui: cannot listen on {host}:{port} ({e.strerror}); pick another --port, "
                          "or stop what uses it") from None
    print(f"twinframe ui: http://{host}:{port}/ over {store.root} (read-only; Ctrl-C stops)", file=sys.stderr)
    uvicorn.run(create_app(store), host=host, port=port, log_level="warning")


def _diff_href(store: ArtifactStore, rec: dict) -> str:
    prev = records.previous_run(store, rec)
    return f"/diff?{urlencode({'a': prev, 'b': rec['run_id']})}" if prev else ""


def _previous_on_page(rows: list[dict], i: int) -> str:
    """The next older run of the same config among the listed rows (for a one-click diff)."""
    for r in rows[i + 1:]:
        if r["config"] == rows[i]["config"]:
            return r["run_id"]
    return ""


def _int(v, default: int) -> int:
    try:
        return int(v)
    except (TypeError, ValueError):
        return default
