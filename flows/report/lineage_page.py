"""The lineage of an artifact as a graph: the stages that made it and their inputs, back to the run's inputs (SVG)."""
from __future__ import annotations

import html as html_mod

from twinframe.flows.report.html import page, render

_W, _H, _GX, _GY = 210, 46, 70, 22


def lineage_svg(chain: list[dict], target: str) -> str:
    """Nodes (one per artifact; sources are the inputs with no producer) in columns by depth, arrows to consumers."""
    nodes: dict[str, dict] = {e["digest"]: {"label": f"{e['stage']}.{e['output']}", "run": e["run_id"]} for e in chain}
    edges = []
    for e in chain:
        for name, d in e["inputs"].items():
            nodes.setdefault(d, {"label": name, "run": ""})
            edges.append((d, e["digest"]))
    depth: dict[str, int] = {}

    def level(d: str, seen=()) -> int:
        if d not in depth:
            ups = [a for a, b in edges if b == d and a not in seen]
            depth[d] = 1 + max((level(a, (*seen, d)) for a in ups), default=-1)
        return depth[d]

    for d in nodes:
        level(d)
    columns: dict[int, list[str]] = {}
    for d in sorted(nodes, key=lambda d: (depth[d], nodes[d]["label"])):
        columns.setdefault(depth[d], []).append(d)
    pos = {d: (20 + c * (_W + _GX), 20 + r * (_H + _GY)) for c, ds in columns.items() for r, d in enumerate(ds)}
    width = 40 + (max(columns, default=0) + 1) * (_W + _GX)
    height = 40 + max((len(v) for v in columns.values()), default=1) * (_H + _GY)
    parts = [f'<svg id="lineage" xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
             f'viewBox="0 0 {width} {height}"><defs><marker id="arrow" viewBox="0 0 10 10" refX="10" refY="5" '
             'markerWidth="7" markerHeight="7" orient="auto"><path d="M0,0 L10,5 L0,10 z" fill="#5b6475"/></marker></defs>']
    for a, b in edges:
        (x0, y0), (x1, y1) = pos[a], pos[b]
        parts.append(f'<line class="edge" x1="{x0 + _W}" y1="{y0 + _H / 2}" x2="{x1}" y2="{y1 + _H / 2}" '
                     'stroke="#5b6475" stroke-width="1.5" marker-end="url(#arrow)"/>')
    for d, n in nodes.items():
        x, y = pos[d]
        fill = "#fff4d6" if d == target else ("#eef2fb" if n["run"] else "#f3f4f7")
        label = html_mod.escape(n["label"])
        parts.append(f'<g class="node" data-digest="{d}"><rect x="{x}" y="{y}" width="{_W}" height="{_H}" rx="6" '
                     f'fill="{fill}" stroke="#2456c7"/><text x="{x + 8}" y="{y + 19}" font-size="13" '
                     f'font-family="system-ui">{label}</text><text x="{x + 8}" y="{y + 36}" font-size="11" '
                     f'font-family="monospace" fill="#5b6475">{d[7:19]}</text></g>')
    parts.append("</svg>")
    return "".join(parts)


TEMPLATE = """
<section id="lineage-graph"><h2>Lineage of {{ target[:19] }}</h2>
<p>Each box is an artifact (stage.output and its digest); arrows run from what a stage read to what it made.</p>
<div style="overflow-x:auto">{{ svg | safe }}</div>
<table><thead><tr><th>artifact</th><th>made by</th><th>run</th><th>from</th></tr></thead><tbody>
{% for e in chain %}<tr><td class="mono">{{ e.digest[7:19] }}</td><td>{{ e.stage }}.{{ e.output }}</td>
<td class="mono"><a href="{{ run_href(e.run_id) }}">{{ e.run_id }}</a></td>
<td class="mono">{% for k, v in e.inputs.items() %}{{ k }}={{ v[7:19] }} {% endfor %}</td></tr>{% endfor %}
</tbody></table></section>
"""


def lineage_page(chain: list[dict], target: str, run_href, home: str = "/") -> str:
    return page("twinframe lineage", target, render(TEMPLATE, chain=chain, target=target, run_href=run_href,
                                                    svg=lineage_svg(chain, target)), nav=[("all runs", home)])
