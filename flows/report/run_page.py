"""One run's page, in the flow's order: request and task spec, prompts, twins with boxes, masks and scores,
the lifted feature, the registration in 3D, the frame, the dispatch plan; then every stage's details.

The pointing flow's page shows the wheel picture with the answered quadrant and its centroid drawn,
the answer and the joint plan.
"""
from __future__ import annotations

import html as html_mod
import time
from dataclasses import dataclass
from typing import Any, Callable, Optional

import numpy as np

from twinframe.core.errors import StoreError
from twinframe.flows.engine.store import ArtifactStore
from twinframe.flows.report import scene3d
from twinframe.flows.report.html import json_script, page, plotly_loader, png_data_url, render
from twinframe.flows.report.stages import stages_section


@dataclass(frozen=True)
class Links:
    """Where a page's links go: files side by side (`twinframe report`) or the UI's routes."""

    run: Callable[[str], str] = lambda run_id: f"{run_id}.html"
    lineage: Optional[Callable[[str], str]] = None
    home: Optional[str] = None
    diff: Optional[Callable[[dict], str]] = None       # record -> link to its diff with the config's previous run


def run_report(store: ArtifactStore, rec: dict, links: Links = Links()) -> str:
    """The whole HTML page of one run record."""
    get = _getter(store, rec)
    store_arg = f" --store {store.root}"
    if rec.get("flow") == "pointing":
        body, scripts = _pointing_body(rec, get)
    else:
        body, scripts = _feature_body(rec, get)
    body = _header(rec) + body + stages_section(store, rec, links.lineage, store_arg)
    when = time.strftime("%Y-%m-%d %H:%M:%S", time.localtime(rec.get("started", 0)))
    nav = [("all runs", links.home)] if links.home else []
    diff_href = links.diff(rec) if links.diff else ""
    if diff_href:
        nav.append(("diff with the previous run of this config", diff_href))
    return page(f"twinframe run {rec.get('run_id', '')}",
                f"{rec.get('flow', '')} flow · {rec.get('config', '')} · started {when} · status {rec.get('status', '')}",
                body, scripts=scripts, nav=nav)


# ---------------------------------------------------------------------- shared pieces

HEADER = """
<section id="summary"><h2>Run</h2><div class="kv">
<span class="k">status</span><span class="status-{{ rec.status }}">{{ rec.status }}</span>
<span class="k">config</span><span class="mono">{{ rec.config }}</span>
{% if rec.overrides %}<span class="k">--set</span><span class="mono">{{ rec.overrides | join('  ') }}</span>{% endif %}
<span class="k">seconds</span><span>{{ '%.2f' % seconds }}</span>
<span class="k">stages</span><span>{{ ran }} ran, {{ cached }} cached{% if failed %}, {{ failed }} failed{% endif %}</span>
{% if rec.error %}<span class="k">error</span><span class="error">{{ rec.error }}</span>{% endif %}
</div></section>
"""


def _header(rec: dict) -> str:
    stages = rec.get("stages", [])
    return render(HEADER, rec=_Rec(rec), seconds=max(0.0, rec.get("finished", 0) - rec.get("started", 0)),
                  ran=sum(s.get("status") == "ran" for s in stages),
                  cached=sum(s.get("status") == "cached" for s in stages),
                  failed=sum(s.get("status") == "failed" for s in stages))


class _Rec(dict):
    """A record whose missing keys read as empty in templates."""

    def __getattr__(self, name):
        return self.get(name, "")


def _getter(store: ArtifactStore, rec: dict) -> Callable[[str], Any]:
    digests = {f"{s['name']}.{n}": d for s in rec.get("stages", []) for n, d in (s.get("outputs") or {}).items()}
    digests |= rec.get("inputs", {})
    cache: dict[str, Any] = {}

    def get(name: str):
        if name not in cache:
            try:
                cache[name] = store.get_artifact(digests[name]) if name in digests else None
            except StoreError:
                cache[name] = None          # gone or bad: the section says it is missing
        return cache[name]
    return get


def _missing(what: str) -> str:
    return f'<p class="missing">Not in this run: {html_mod.escape(what)} (its stage did not run, or failed).</p>'


# ---------------------------------------------------------------------- the feature flow

TASK = """
<section id="task"><h2>Request and task</h2><div class="kv">
<span class="k">request</span><span>“{{ spec.request }}”</span>
<span class="k">tool</span><span>{{ spec.tool }}</span><span class="k">target</span><span>{{ spec.target }}</span>
<span class="k">action</span><span>{{ spec.action }}</span>
<span class="k">feature</span><span>{{ spec.feature }} ({{ spec.feature_type }})</span>
<span class="k">knowledge-base task</span><span>{{ spec.task_id }}{% if spec.matched_phrase %} (matched “{{ spec.matched_phrase }}”, {{ '%.2f' % spec.match_score }}){% endif %}</span>
<span class="k">backend</span><span>{{ spec.backend }}</span>
</div></section>
<section id="prompts"><h2>Prompts</h2><div class="kv">
<span class="k">text-to-image</span><span>{{ spec.image_prompt }}</span>
<span class="k">detection query</span><span>{{ spec.detection_query }}</span>
</div></section>
"""

VIEWS = """
<section id="twins"><h2>Twin images: boxes, masks and scores</h2>
<p>Box in red, mask in blue; the chosen view is framed in green.{% if scores %} Scored by {{ scores.backend }}.{% endif %}</p>
<div class="views">
{% for v in views %}
<figure class="twin{% if v.chosen %} chosen{% endif %}" data-view="{{ v.i }}">
 <div class="layers">
  <img class="twin-image" alt="twin view {{ v.i }}" src="{{ v.image }}" width="{{ v.w }}" height="{{ v.h }}">
  {% if v.mask %}<img class="over mask" alt="mask {{ v.i }}" src="{{ v.mask }}">{% endif %}
  <svg class="over boxes" viewBox="0 0 {{ v.w }} {{ v.h }}" preserveAspectRatio="none">
  {% if v.box %}<rect class="box" x="{{ v.box[0] }}" y="{{ v.box[1] }}" width="{{ v.box[2] - v.box[0] }}"
   height="{{ v.box[3] - v.box[1] }}" fill="none" stroke="#dc1e1e" stroke-width="2.5"/>{% endif %}
  </svg>
 </div>
 <figcaption><b>view {{ v.i }}</b>{% if v.chosen %} · <b class="status-ok">chosen</b>{% endif %}
 {% if v.score is not none %} · score {{ '%.2f' % v.score }}{% endif %}
 {% if v.box_conf is not none %} · box {{ '%.2f' % v.box_conf }}{% endif %}
 <div>{{ v.reason }}</div>{% if v.box_reason %}<div class="mute">detect: {{ v.box_reason }}</div>{% endif %}
 {% if v.mask_reason %}<div class="mute">segment: {{ v.mask_reason }}</div>{% endif %}</figcaption>
</figure>
{% endfor %}
</div></section>
"""

FEATURE = """
<section id="feature"><h2>Lifted feature</h2><div class="kv">
<span class="k">feature type</span><span>{{ tf.feature_type }}</span>
<span class="k">from view</span><span>{{ tf.view }}</span>
<span class="k">feature points</span><span>{{ n_points }} (twin frame), spanning {{ '%.4f' % span }} m</span>
<span class="k">twin mesh</span><span>{{ n_verts }} vertices, {{ n_faces }} faces</span>
<span class="k">backend</span><span>{{ tf.backend }}</span>
</div></section>
"""

REGISTRATION = """
<section id="registration"><h2>Registration</h2>
<div class="kv"><span class="k">method</span><span>{{ reg.method }}</span>
<span class="k">fitness</span><span>{{ '%.3f' % reg.fitness }}</span>
<span class="k">inlier RMSE</span><span>{{ '%.5f' % reg.inlier_rmse_m }} m</span>
<span class="k">twin2cloud</span><span class="mono">{{ twin2cloud }}</span></div>
<p>Drag to rotate, scroll to zoom; click a legend entry to hide it. Clouds are downsampled for the page.</p>
<div id="scene3d"></div>
</section>
"""

FRAME = """
<section id="frame"><h2>Task frame</h2>
<table class="mono"><tbody>
<tr><th>feature type</th><td>{{ f.feature_type }}</td></tr>
{% for name in ['origin', 'x_axis', 'y_axis', 'z_axis'] %}
<tr><th>{{ name }}</th><td>[{{ f[name] | map('round', 5) | join(', ') }}]{% if name == 'origin' %} {{ f.units }}{% endif %}</td></tr>
{% endfor %}
<tr><th>confidence</th><td>{{ '%.3f' % f.confidence }}</td></tr>
<tr><th>points, fit residual</th><td>{{ f.n_points }}, {{ '%.5f' % f.fit_residual_m }} m</td></tr>
<tr><th>extent</th><td>{{ '%.4f' % f.extent_m }} m</td></tr>
<tr><th>frame name</th><td>{{ f.frame_name }}</td></tr>
</tbody></table>
{% if picture %}<p><img alt="frame picture" src="{{ picture }}" style="max-width:100%"></p>{% endif %}
</section>
"""

DISPATCH = """
<section id="dispatch"><h2>Dispatch</h2>
{% if plan %}<div class="kv"><span class="k">arm</span><span>{{ plan.arm }}</span>
<span class="k">target (base)</span><span class="mono">[{{ plan.target_base_m | map('round', 4) | join(', ') }}] m</span>
<span class="k">orientation residual</span><span>{{ '%.1f' % plan.orientation_residual_deg }} deg</span></div>{% endif %}
{% if log %}<div class="kv"><span class="k">link</span><span class="mono">{{ log.link }} ({{ log.protocol }})</span>
<span class="k">executed</span><span>{{ 'yes' if log.executed else 'no (dry run)' }}; completed {{ 'yes' if log.completed else 'no' }}</span>
{% if log.errors %}<span class="k">errors</span><span class="error">{{ log.errors | join('; ') }}</span>{% endif %}</div>
<table class="mono"><thead><tr><th>#</th><th>pose</th><th>joint_rad</th><th>servo_deg</th><th>time_ms</th><th>frame</th></tr></thead><tbody>
{% for c in log.commands %}<tr><td>{{ loop.index }}</td><td>{{ c.pose }}</td><td>{{ c.joint_rad | map('round', 3) | join(', ') }}</td>
<td>{{ c.servo_deg | map('round', 1) | join(', ') }}</td><td>{{ c.time_ms }}</td><td>{{ log.frames[loop.index0] if loop.index0 < log.frames | length else '' }}</td></tr>{% endfor %}
</tbody></table>
<h4>sent ({{ log.sent | length }})</h4>{% if log.sent %}<pre>{% for s in log.sent %}{{ s.frame }}
{% endfor %}</pre>{% else %}<p>nothing was sent{{ ' (dry run)' if not log.executed else '' }}.</p>{% endif %}{% endif %}
</section>
"""


def _feature_body(rec: dict, get) -> tuple[str, str]:
    parts = []
    spec = get("interpret.taskspec")
    parts.append(render(TASK, spec=spec) if spec is not None else _section("task", "Request and task",
                                                                            _missing("task spec")))
    twins, dets, masks, scores = get("twin.twins"), get("detect.detections"), get("segment.masks"), get("score.scores")
    parts.append(_views(twins, dets, masks, scores) if twins is not None else
                 _section("twins", "Twin images", _missing("twin images")))
    tf = get("reconstruct.twin_feature")
    if tf is not None:
        fp = np.asarray(tf.feature_points)
        parts.append(render(FEATURE, tf=tf, n_points=len(fp), span=float(np.ptp(fp, axis=0).max()) if len(fp) else 0.0,
                            n_verts=len(tf.mesh.vertices), n_faces=len(tf.mesh.faces)))
    else:
        parts.append(_section("feature", "Lifted feature", _missing("lifted feature")))
    reg, frame = get("register.registration"), get("frame.frame")
    scripts = ""
    if reg is not None:
        T = np.asarray(reg.transforms["twin2cloud"])
        parts.append(render(REGISTRATION, reg=reg, twin2cloud="; ".join(" ".join(f"{v:+.4f}" for v in row) for row in T)))
        scripts = (json_script("scene-data", scene3d.registration_figure(reg, tf, frame)) + plotly_loader() +
                   "<script>window.twinframePlotly.then(function (P) { var fig = JSON.parse("
                   "document.getElementById('scene-data').textContent);"
                   " return P.newPlot('scene3d', fig.data, fig.layout, {responsive: true, displaylogo: false}); })"
                   ".then(function () { document.getElementById('scene3d').dataset.drawn = 'yes'; });</script>")
    else:
        parts.append(_section("registration", "Registration", _missing("registration")))
    if frame is not None:
        pic = get("frame.picture")
        parts.append(render(FRAME, f=frame, picture=png_data_url(pic.rgb) if pic is not None else ""))
    else:
        parts.append(_section("frame", "Task frame", _missing("frame")))
    parts.append(_dispatch(get))
    return "".join(parts), scripts


def _views(twins, dets, masks, scores) -> str:
    boxes = {b.view: b for b in dets.boxes} if dets is not None else {}
    cands = {c.view: c for c in scores.candidates} if scores is not None else {}
    views = []
    for i, v in enumerate(twins.views):
        h, w = v.rgb.shape[:2]
        box, cand = boxes.get(i), cands.get(i)
        mask = masks.masks[i] if masks is not None and i < len(masks.masks) else None
        views.append({"i": i, "w": w, "h": h, "image": png_data_url(v.rgb), "mask": _mask_layer(mask),
                      "box": [round(c, 1) for c in box.box_xyxy] if box is not None and box.box_xyxy else None,
                      "box_conf": box.confidence if box is not None and box.box_xyxy else None,
                      "box_reason": box.reason if box is not None and not box.box_xyxy else "",
                      "mask_reason": masks.reasons[i] if masks is not None and mask is None and i < len(masks.reasons) else "",
                      "score": cand.score if cand else None, "reason": cand.reason if cand else "",
                      "chosen": scores is not None and scores.chosen == i})
    return render(VIEWS, views=views, scores=scores)


def _mask_layer(mask) -> str:
    if mask is None:
        return ""
    m = np.asarray(mask, bool)
    rgba = np.zeros((*m.shape, 4), np.uint8)
    rgba[m] = (40, 90, 255, 110)
    return png_data_url(rgba)


def _dispatch(get) -> str:
    plan, log = get("dispatch.plan"), get("dispatch.log")
    if plan is None and log is None:
        return ""
    return render(DISPATCH, plan=plan, log=log)


def _section(sid: str, title: str, inner: str) -> str:
    return f'<section id="{sid}"><h2>{html_mod.escape(title)}</h2>{inner}</section>'


# ---------------------------------------------------------------------- the pointing flow

POINTING = """
<section id="answer"><h2>Request and answer</h2><div class="kv">
<span class="k">request</span><span>“{{ answer.request }}”</span>
<span class="k">quadrant</span><span class="mono" id="quadrant-label">{{ answer.label }}</span>
<span class="k">raw answer</span><span>{{ answer.raw_answer }}</span>
{% if answer.reason %}<span class="k">reason</span><span>{{ answer.reason }}</span>{% endif %}
<span class="k">backend</span><span>{{ answer.backend }}</span>
{% if target %}<span class="k">centroid (base)</span><span class="mono">[{{ target.target_base_m | map('round', 4) | join(', ') }}] m,
 stand-off {{ '%.3f' % target.standoff_m }} m</span>{% endif %}
</div></section>
<section id="wheel"><h2>The wheel</h2>
<p>{{ drawn_note }}</p>
<div class="layers" style="max-width: {{ w }}px">
 <img class="wheel-image" alt="wheel picture" src="{{ image }}" width="{{ w }}" height="{{ h }}">
 <svg class="over" viewBox="0 0 {{ w }} {{ h }}" preserveAspectRatio="none">
 {% if wedge %}<path class="quadrant" d="{{ wedge }}" fill="rgba(255,255,255,0.25)" stroke="#111" stroke-width="3"/>
 <circle class="centroid" cx="{{ centroid[0] }}" cy="{{ centroid[1] }}" r="7" fill="#111" stroke="#fff" stroke-width="2"/>{% endif %}
 </svg>
</div></section>
"""


def _pointing_body(rec: dict, get) -> tuple[str, str]:
    answer, target, image = get("quadrant.answer"), get("centroid.target"), get("input.image")
    parts = []
    if answer is None or image is None:
        parts.append(_section("answer", "Request and answer", _missing("quadrant answer")))
    else:
        rgb = np.asarray(image.rgb)
        h, w = rgb.shape[:2]
        wedge, centroid, note = _quadrant_drawing(rgb, answer)
        parts.append(render(POINTING, answer=answer, target=target, image=png_data_url(rgb), w=w, h=h,
                            wedge=wedge, centroid=centroid, drawn_note=note))
    parts.append(_dispatch(get))
    return "".join(parts), ""


_QUADRANT_SIGNS = {"upper_left": (-1, 1), "upper_right": (1, 1), "lower_left": (-1, -1), "lower_right": (1, -1)}


def _quadrant_drawing(rgb: np.ndarray, answer) -> tuple[str, list[float], str]:
    """An SVG wedge over the answered quadrant and the centroid at 4r/(3 pi) along both axes, in pixels."""
    if answer.label not in _QUADRANT_SIGNS:
        return "", [0.0, 0.0], f"the answer ({answer.label}) names no quadrant, so nothing is drawn."
    from twinframe.tasks.models.offline.colour_quadrant import ColourQuadrant

    backend = ColourQuadrant()
    found = backend.analyse(rgb, answer.request)
    if found.axes_px == (0.0, 0.0):
        return "", [0.0, 0.0], "the wheel could not be located in the picture, so nothing is drawn."
    scale = max(rgb.shape[:2]) / min(max(rgb.shape[:2]), backend.settings.max_side_px)
    cx, cy = found.centre_px[0] * scale, found.centre_px[1] * scale
    r = 0.5 * (found.axes_px[0] + found.axes_px[1]) * scale
    sx, sy = _QUADRANT_SIGNS[answer.label]
    ex, ey = (cx + sx * r, cy), (cx, cy - sy * r)
    sweep = 1 if (sx * sy) > 0 else 0
    wedge = f"M {cx:.1f} {cy:.1f} L {ex[0]:.1f} {ex[1]:.1f} A {r:.1f} {r:.1f} 0 0 {1 - sweep} {ey[0]:.1f} {ey[1]:.1f} Z"
    d = 4 * r / (3 * np.pi)
    centroid = [round(cx + sx * d, 1), round(cy - sy * d, 1)]
    return wedge, centroid, ("The answered quadrant (outlined) and its centroid (dot), 4r/(3π) from the centre along "
                             "both axes, on the wheel as the colour backend locates it in the picture.")
