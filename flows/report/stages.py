"""The part of every run page that explains the run: each stage ran or cached and why, its time, its key, its outputs."""
from __future__ import annotations

from twinframe.core.errors import StoreError
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.report.html import render

STAGES = """
<section id="stages"><h2>Stages</h2>
<p>Click a stage for its cache key, its outputs and, when a model backend ran, what it was asked and said.</p>
{% for s in stages %}
<details class="stage" data-stage="{{ s.name }}">
<summary><b>{{ s.name }}</b> &middot; <span class="status-{{ s.status }}">{{ s.status }}</span>
 &middot; {{ '%.3f' % s.seconds }} s &middot; {{ s.reason }}</summary>
<div class="body">
 {% if s.key %}<div class="kv"><span class="k">cache key</span><span class="mono">{{ s.key }}</span>
 <span class="k">code version</span><span class="mono">{{ s.parts.code }}</span></div>{% endif %}
 {% for label, rows in s.part_tables %}
 <h4>{{ label }}</h4>
 <table class="mono"><tbody>{% for k, v in rows %}<tr><td>{{ k }}</td><td>{{ v }}</td></tr>{% endfor %}</tbody></table>
 {% endfor %}
 {% if s.outputs %}<h4>outputs</h4>
 <table><thead><tr><th>output</th><th>digest</th><th>inspect</th></tr></thead><tbody>
 {% for name, digest in s.outputs %}
 <tr><td>{{ name }}</td><td class="mono">{{ digest }}</td>
 <td><code class="copy">twinframe artifacts show {{ digest | short }}{{ store_arg }}</code>
 {% if lineage_href %} &middot; <a class="lineage" href="{{ lineage_href(digest) }}?run={{ run_id }}">lineage</a>{% endif %}</td></tr>
 {% endfor %}</tbody></table>{% endif %}
 {% if s.modellog %}<h4>model log ({{ s.modellog.backend }}, {{ s.modellog.exchanges | length }} exchanges)</h4>
 {% for ex in s.modellog.exchanges %}<pre class="modellog">{{ ex | tojson_compact }}</pre>{% endfor %}{% endif %}
</div></details>
{% endfor %}
</section>
"""


def stages_section(store: ArtifactStore, rec: dict, lineage_href=None, store_arg: str = "") -> str:
    """HTML for the stage list of a run record. `lineage_href(digest)` links outputs to a lineage page."""
    stages = []
    for s in rec.get("stages", []):
        parts = s.get("key_parts") or {}
        tables = []
        prefix = {"settings": f"stages.{s['name']}.", "backend": "backends.", "reads": "", "inputs": ""}
        for label in ("settings", "backend", "reads", "inputs"):
            rows = [(prefix[label] + k, _short_value(v)) for k, v in sorted((parts.get(label) or {}).items())]
            if rows:
                tables.append((label, rows))
        stages.append({"name": s["name"], "status": s.get("status", ""), "seconds": s.get("seconds", 0.0),
                       "reason": s.get("reason", ""), "key": s.get("key"), "parts": parts, "part_tables": tables,
                       "outputs": sorted((s.get("outputs") or {}).items()),
                       "modellog": _modellog(store, (s.get("outputs") or {}).get("modellog"))})
    return render(STAGES, stages=stages, lineage_href=lineage_href, store_arg=store_arg, run_id=rec.get("run_id", ""))


def _modellog(store: ArtifactStore, digest):
    if not digest:
        return None
    try:
        log = store.get_artifact(digest)
    except StoreError:
        return None
    return log if log.exchanges else None


def _short_value(v) -> str:
    text = str(v)
    return text if len(text) <= 300 else text[:300] + " ..."
