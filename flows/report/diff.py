"""What changed between two runs of one config: settings, inputs and code versions, and which stages re-ran for it."""
from __future__ import annotations

from twinframe.flows.report.html import page, render


def diff_runs(a: dict, b: dict) -> dict:
    """{"same_config", "overrides": (a, b), "stages": [{name, status_b, reason_b, changes: [(what, field, old, new)]}]}."""
    stages_a = {s["name"]: s for s in a.get("stages", [])}
    out = []
    for sb in b.get("stages", []):
        sa = stages_a.get(sb["name"], {})
        pa, pb = sa.get("key_parts") or {}, sb.get("key_parts") or {}
        changes = []
        if pa.get("code") != pb.get("code") and (pa or pb):
            changes.append(("code version", sb["name"], pa.get("code", ""), pb.get("code", "")))
        prefix = {"settings": f"stages.{sb['name']}.", "backend": "backends.", "reads": "", "inputs": ""}
        label = {"settings": "setting", "backend": "backend", "reads": "setting", "inputs": "input"}
        for part in ("settings", "backend", "reads", "inputs"):
            old, new = pa.get(part) or {}, pb.get(part) or {}
            for k in sorted(set(old) | set(new)):
                if old.get(k) != new.get(k):
                    changes.append((label[part], prefix[part] + k, _text(old.get(k)), _text(new.get(k))))
        out.append({"name": sb["name"], "status_a": sa.get("status", "(not run)"), "status_b": sb.get("status", ""),
                    "reason_b": sb.get("reason", ""), "changes": changes})
    return {"same_config": a.get("config") == b.get("config"), "overrides": (a.get("overrides", []), b.get("overrides", [])),
            "stages": out}


DIFF = """
<section id="diff"><h2>From run <a href="{{ href(a.run_id) }}">{{ a.run_id }}</a> to run <a href="{{ href(b.run_id) }}">{{ b.run_id }}</a></h2>
{% if not d.same_config %}<p class="error">These runs are of different configs ({{ a.config }} and {{ b.config }}); every difference below may come from that.</p>{% endif %}
<div class="kv"><span class="k">config</span><span class="mono">{{ b.config }}</span>
<span class="k">--set before</span><span class="mono">{{ d.overrides[0] | join('  ') or '(none)' }}</span>
<span class="k">--set after</span><span class="mono">{{ d.overrides[1] | join('  ') or '(none)' }}</span></div>
<h3>What changed</h3>
{% set any = namespace(n=0) %}
<table id="changes"><thead><tr><th>stage</th><th>what</th><th>field</th><th>before</th><th>after</th></tr></thead><tbody>
{% for s in d.stages %}{% for what, field, old, new in s.changes %}{% set any.n = any.n + 1 %}
<tr class="changed"><td>{{ s.name }}</td><td>{{ what }}</td><td class="mono">{{ field }}</td><td class="mono">{{ old }}</td><td class="mono">{{ new }}</td></tr>
{% endfor %}{% endfor %}
{% if any.n == 0 %}<tr><td colspan="5">nothing: same settings, inputs and code</td></tr>{% endif %}
</tbody></table>
<h3>Which stages re-ran</h3>
<table id="reruns"><thead><tr><th>stage</th><th>before</th><th>after</th><th>why</th></tr></thead><tbody>
{% for s in d.stages %}<tr><td>{{ s.name }}</td><td class="status-{{ s.status_a }}">{{ s.status_a }}</td>
<td class="status-{{ s.status_b }}">{{ s.status_b }}</td><td>{{ s.reason_b }}</td></tr>{% endfor %}
</tbody></table></section>
"""


def diff_page(a: dict, b: dict, href, home: str = "/") -> str:
    return page("twinframe diff", f"{a['run_id']} -> {b['run_id']}",
                render(DIFF, a=a, b=b, d=diff_runs(a, b), href=href), nav=[("all runs", home)])


def _text(v) -> str:
    if v is None:
        return "(absent)"
    text = str(v)
    return text if len(text) <= 120 else text[:120] + " ..."
