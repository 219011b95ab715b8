"""A batch's page: a sortable table of its runs (status, result, confidence, seconds, thumbnail, why it failed)."""
from __future__ import annotations

import time

from twinframe.core.errors import ConfigError, StoreError
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.report.html import page, png_data_url, render
from twinframe.flows.report.records import find_run
from twinframe.flows.report.run_page import Links

TABLE = """
<section id="batch"><h2>{{ rows | length }} runs, {{ failed }} failed</h2>
<p>Click a column to sort; a run's id opens its page.</p>
<table class="sortable" id="batch-runs"><thead><tr>
<th class="sortable">#</th><th class="sortable">status</th><th class="sortable">run</th><th class="sortable">label</th>
<th class="sortable">result</th><th class="sortable">confidence</th><th class="sortable">seconds</th>
<th>thumbnail</th><th class="sortable">why it failed</th></tr></thead><tbody>
{% for r in rows %}<tr data-run="{{ r.run_id }}">
<td data-sort="{{ loop.index }}">{{ loop.index }}</td>
<td class="status-{{ r.status }}">{{ r.status }}</td>
<td class="mono">{% if r.run_id %}<a href="{{ r.href }}">{{ r.run_id }}</a>{% else %}-{% endif %}</td>
<td>{{ r.label }}</td><td class="mono">{{ r.result }}</td>
<td data-sort="{{ r.confidence if r.confidence is not none else -1 }}">{{ '%.3f' % r.confidence if r.confidence is not none else '' }}</td>
<td data-sort="{{ r.seconds }}">{{ '%.2f' % r.seconds }}</td>
<td>{% if r.thumb %}<img class="thumb" alt="thumbnail of {{ r.run_id }}" src="{{ r.thumb }}">{% endif %}</td>
<td class="error">{{ r.error }}</td></tr>
{% endfor %}</tbody></table></section>
"""


def batch_report(store: ArtifactStore, batch: dict, links: Links = Links()) -> str:
    rows = []
    for r in batch.get("runs", []):
        rows.append({"run_id": r.get("run_id", ""), "status": r.get("status", ""), "label": r.get("label", ""),
                     "result": _result(r), "confidence": (r.get("frame") or {}).get("confidence"),
                     "seconds": float(r.get("seconds", 0.0)), "error": r.get("error", ""),
                     "href": links.run(r["run_id"]) if r.get("run_id") else "", "thumb": _thumbnail(store, r)})
    failed = sum(r["status"] != "ok" for r in rows)
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(batch.get("started", 0)))
    nav = [("all runs", links.home)] if links.home else []
    return page(f"twinframe batch {batch.get('name', '')}", f"batch {batch.get('batch_id', '')} · started {when}",
                render(TABLE, rows=rows, failed=failed), nav=nav)


def _result(row: dict) -> str:
    if row.get("frame"):
        f = row["frame"]
        return f"{f['feature_type']} at [{', '.join(f'{v:+.3f}' for v in f['origin'])}]"
    return row.get("quadrant", "") or "-"


def _thumbnail(store: ArtifactStore, row: dict) -> str:
    """The frame picture of a feature run (else its contact sheet or first twin), or a pointing run's wheel picture."""
    if not row.get("run_id"):
        return ""
    try:
        rec = find_run(store, row["run_id"])
    except ConfigError:
        return ""
    for stage, output in (("frame", "picture"), ("score", "sheet")):
        for s in rec.get("stages", []):
            digest = (s.get("outputs") or {}).get(output) if s["name"] == stage else None
            if digest:
                try:
                    return png_data_url(store.get_artifact(digest).rgb, max_side=160)
                except StoreError:
                    return ""
    twins = next(((s.get("outputs") or {}).get("twins") for s in rec.get("stages", []) if s["name"] == "twin"), None)
    digest = rec.get("inputs", {}).get("input.image")
    try:
        if twins:                    # a run that stopped early: its first twin image
            return png_data_url(store.get_artifact(twins).views[0].rgb, max_side=160)
        if digest:                   # a pointing run: the wheel picture
            return png_data_url(store.get_artifact(digest).rgb, max_side=160)
    except StoreError:
        return ""
    return ""
