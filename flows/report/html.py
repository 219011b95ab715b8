"""The page skeleton every report shares: Jinja2 templates with autoescape, embedded PNGs, the style, the scripts.

A report is one file that works offline: pictures are data URLs, data is inline JSON, and the 3D view's
library (plotly.js, as the plotly package ships it) is embedded gzip-compressed and unpacked by the
browser's own DecompressionStream, which keeps the demo run's page well under 5 MB.
"""
from __future__ import annotations

import base64
import contextlib
import functools
import gzip
import json
import os
import tempfile
from importlib import resources
from pathlib import Path
from typing import Any

import jinja2
import numpy as np

from twinframe.core.errors import ConfigError

STYLE = """
:root { --ink:#1d2330; --mute:#5b6475; --line:#d9dde5; --bg:#f7f8fa; --ok:#1c7c43; --bad:#b3261e; --acc:#2456c7; }
* { box-sizing: border-box; }
body { font: 14px/1.45 system-ui, -apple-system, Segoe UI, Roboto, sans-serif; color: var(--ink); margin: 0; background: var(--bg); }
header { background: #fff; border-bottom: 1px solid var(--line); padding: 14px 24px; }
header h1 { font-size: 20px; margin: 0 0 4px; } header .sub { color: var(--mute); }
nav a { margin-right: 14px; }
main { padding: 16px 24px 40px; max-width: 1280px; }
section { background: #fff; border: 1px solid var(--line); border-radius: 8px; padding: 14px 18px; margin: 14px 0; }
section h2 { font-size: 16px; margin: 0 0 10px; }
a { color: var(--acc); }
table { border-collapse: collapse; width: 100%; }
th, td { text-align: left; padding: 4px 8px; border-bottom: 1px solid var(--line); vertical-align: top; }
th { background: #f0f2f6; font-weight: 600; }
th.sortable { cursor: pointer; user-select: none; } th.sortable::after { content: " \\2195"; color: var(--mute); }
code, pre, .mono { font-family: ui-monospace, SFMono-Regular, Menlo, Consolas, monospace; font-size: 12.5px; }
pre { background: #f3f4f7; padding: 8px; border-radius: 6px; overflow-x: auto; max-height: 420px; white-space: pre-wrap; }
.kv { display: grid; grid-template-columns: max-content 1fr; gap: 2px 14px; }
.kv .k { color: var(--mute); }
.status-ran, .status-ok { color: var(--ok); font-weight: 600; } .status-cached { color: var(--acc); font-weight: 600; }
.status-failed { color: var(--bad); font-weight: 600; }
.views { display: grid; grid-template-columns: repeat(auto-fill, minmax(240px, 1fr)); gap: 12px; }
figure { margin: 0; border: 1px solid var(--line); border-radius: 6px; padding: 8px; }
figure.chosen { border: 2px solid var(--ok); }
figcaption { font-size: 13px; margin-top: 6px; }
.layers { position: relative; display: inline-block; width: 100%; }
.layers img, .layers svg { display: block; width: 100%; height: auto; }
.layers .over { position: absolute; left: 0; top: 0; }
details.stage { border-top: 1px solid var(--line); padding: 6px 0; }
details.stage > summary { cursor: pointer; }
details.stage .body { padding: 8px 0 4px 18px; }
.error { color: var(--bad); }
#scene3d { width: 100%; height: 560px; }
.thumb { height: 56px; border: 1px solid var(--line); border-radius: 4px; }
.filters input, .filters select { margin-right: 8px; }
.changed { background: #fff4d6; }
"""

SORT_SCRIPT = """
document.querySelectorAll('table.sortable').forEach(function (table) {
  table.querySelectorAll('th.sortable').forEach(function (th, col) {
    th.addEventListener('click', function () {
      var body = table.tBodies[0], rows = Array.from(body.rows);
      var dir = th.dataset.dir === 'asc' ? -1 : 1; th.dataset.dir = dir === 1 ? 'asc' : 'desc';
      rows.sort(function (a, b) {
        var x = a.cells[col].dataset.sort || a.cells[col].textContent, y = b.cells[col].dataset.sort || b.cells[col].textContent;
        var nx = parseFloat(x), ny = parseFloat(y);
        if (!isNaN(nx) && !isNaN(ny)) return dir * (nx - ny);
        return dir * x.localeCompare(y);
      });
      rows.forEach(function (r) { body.appendChild(r); });
    });
  });
});
"""

BASE = """<!doctype html>
<html lang="en"><head><meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>{{ title }}</title>
<style>{{ style | safe }}</style>
</head><body>
<header><h1>{{ title }}</h1><div class="sub">{{ subtitle }}</div>
{% if nav %}<nav>{% for label, href in nav %}<a href="{{ href }}">{{ label }}</a>{% endfor %}</nav>{% endif %}
</header>
<main>{{ body | safe }}</main>
<script>{{ sort_script | safe }}</script>
{{ scripts | safe }}
</body></html>
"""

_ENV = jinja2.Environment(autoescape=True, undefined=jinja2.StrictUndefined, trim_blocks=True, lstrip_blocks=True)
_ENV.filters["short"] = lambda d: (d or "")[7:19]
_ENV.filters["tojson_compact"] = lambda v: json.dumps(v, sort_keys=True, indent=1, default=str)


def render(template: str, **ctx: Any) -> str:
    """A fragment from a template string; values are HTML-escaped unless marked safe."""
    return _ENV.from_string(template).render(**ctx)


def page(title: str, subtitle: str, body: str, *, scripts: str = "", nav: list[tuple[str, str]] = ()) -> str:
    return render(BASE, title=title, subtitle=subtitle, body=body, scripts=scripts, nav=list(nav), style=STYLE,
                  sort_script=SORT_SCRIPT)


def png_data_url(rgb: np.ndarray, max_side: int = 0) -> str:
    """An (H, W, 3) uint8 RGB or (H, W, 4) RGBA image as a `data:image/png;base64,...` URL."""
    import cv2

    img = np.asarray(rgb)
    if max_side and max(img.shape[:2]) > max_side:
        scale = max_side / max(img.shape[:2])
        img = cv2.resize(img, (round(img.shape[1] * scale), round(img.shape[0] * scale)), interpolation=cv2.INTER_AREA)
    code = cv2.COLOR_RGBA2BGRA if img.ndim == 3 and img.shape[2] == 4 else cv2.COLOR_RGB2BGR
    ok, buf = cv2.imencode(".png", cv2.cvtColor(img.astype(np.uint8), code), [cv2.IMWRITE_PNG_COMPRESSION, 6])
    if not ok:
        raise ConfigError(f"a picture of shape {img.shape} could not be encoded as PNG for the report")
    return "data:image/png;base64," + base64.b64encode(buf.tobytes()).decode()


def json_script(element_id: str, value: Any) -> str:
    """Data for the page's scripts, inline and safe inside <script> (no `</` can end it early)."""
    text = json.dumps(value, separators=(",", ":")).replace("</", "<\\/")
    return f'<script type="application/json" id="{element_id}">{text}</script>'


@functools.lru_cache(maxsize=1)
def plotly_loader() -> str:
    """plotly.js from the plotly package, gzip + base64 inline, and a script that unpacks it as `twinframePlotly`."""
    packed = base64.b64encode(_packed_plotly()).decode()
    return ('<script type="application/octet-stream" id="plotly-gz">' + packed + "</script>\n<script>\n"
            "window.twinframePlotly = (async function () {\n"
            "  var packed = await fetch('data:application/gzip;base64,' + document.getElementById('plotly-gz').textContent);\n"
            "  var stream = packed.body.pipeThrough(new DecompressionStream('gzip'));\n"
            "  var s = document.createElement('script'); s.text = await new Response(stream).text();\n"
            "  document.head.appendChild(s); return window.Plotly;\n"
            "})();\n</script>")


def _packed_plotly() -> bytes:
    """plotly.min.js gzipped, kept in the user's cache folder per plotly version (compressing takes ~0.5 s)."""
    try:
        from importlib.metadata import version
        js_file = resources.files("plotly") / "package_data" / "plotly.min.js"
        js_version = version("plotly")
        js = js_file.read_bytes()
    except (ModuleNotFoundError, FileNotFoundError, ImportError):
        raise ConfigError("the report's 3D view needs the plotly package, which is not installed; "
                          "reinstall twinframe (make setup, or pip install twinframe)") from None
    cache = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache") / "twinframe" / f"plotly-{js_version}.min.js.gz"
    with contextlib.suppress(OSError):
        packed = cache.read_bytes()
        if gzip.decompress(packed) == js:
            return packed
    packed = gzip.compress(js, compresslevel=6, mtime=0)
    with contextlib.suppress(OSError):                 # no cache folder: compress again next time
        cache.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=cache.parent, prefix=".tmp-")
        with os.fdopen(fd, "wb") as f:
            f.write(packed)
        os.replace(tmp, cache)
    return packed
