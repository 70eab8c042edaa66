"""Self-contained HTML report: every figure embedded, every number in a table.

The report is built from :class:`Section` objects (title, paragraphs, tables,
figures). Figures are PNG files or bytes and are embedded as base64 data
URIs, so the single HTML file can be mailed or archived. A small inline
script records on ``<body>`` how many images the browser decoded
(``data-images-decoded`` / ``data-images-total``), which the rendering test
reads back from headless Chromium.
"""

from __future__ import annotations

import base64
import html
import json
from dataclasses import dataclass, field
from pathlib import Path

_CSS = """
body{font-family:system-ui,sans-serif;margin:2em auto;max-width:1100px;color:#222}
h1{border-bottom:2px solid #345}h2{margin-top:2em;color:#345}
table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #bbb;padding:3px 8px;
text-align:right}th{background:#eef}td.text{text-align:left}
img{max-width:100%;border:1px solid #ddd;margin:.5em 0}
.level1{background:#cfc}.level2{background:#ffc}.level3{background:#fcc}
pre{background:#f6f6f6;padding:.6em;overflow-x:auto}
"""

_SCRIPT = """
window.addEventListener('load', function () {
  var imgs = document.images, ok = 0;
  for (var i = 0; i < imgs.length; i++) { if (imgs[i].complete && imgs[i].naturalWidth > 0) ok++; }
  document.body.setAttribute('data-images-decoded', ok);
  document.body.setAttribute('data-images-total', imgs.length);
});
"""


@dataclass
class Table:
    """A table: header row, rows of cells, optional per-row CSS class (e.g. ``level1``)."""

    header: list
    rows: list
    row_classes: list | None = None
    caption: str = ""


@dataclass
class Section:
    """One report section."""

    title: str
    paragraphs: list = field(default_factory=list)
    tables: list = field(default_factory=list)
    figures: list = field(default_factory=list)   # (caption, path-or-bytes)
    data: dict | None = None                      # shown as JSON


def _cell(value):
    if isinstance(value, float):
        text = f"{value:.4g}"
    else:
        text = str(value)
    cls = "" if isinstance(value, (int, float)) else ' class="text"'
    return f"<td{cls}>{html.escape(text)}</td>"


def _table(t: Table):
    out = ["<table>"]
    if t.caption:
        out.append(f"<caption>{html.escape(t.caption)}</caption>")
    out.append("<tr>" + "".join(f"<th>{html.escape(str(h))}</th>" for h in t.header) + "</tr>")
    for i, row in enumerate(t.rows):
        cls = t.row_classes[i] if t.row_classes else ""
        attr = f' class="{html.escape(cls)}"' if cls else ""
        out.append(f"<tr{attr}>" + "".join(_cell(v) for v in row) + "</tr>")
    out.append("</table>")
    return "\n".join(out)


def _figure(caption, image):
    data = Path(image).read_bytes() if not isinstance(image, (bytes, bytearray)) else bytes(image)
    if not data.startswith(b"\x89PNG"):
        raise ValueError(f"figure {caption!r} is not a PNG image")
    uri = "data:image/png;base64," + base64.b64encode(data).decode("ascii")
    return (f'<figure><img alt="{html.escape(caption)}" src="{uri}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def render_html(title, sections, footer=""):
    """The report as one HTML string."""
    body = [f"<h1>{html.escape(title)}</h1>"]
    for s in sections:
        body.append(f"<h2>{html.escape(s.title)}</h2>")
        body += [f"<p>{html.escape(p)}</p>" for p in s.paragraphs]
        body += [_table(t) for t in s.tables]
        body += [_figure(c, img) for c, img in s.figures]
        if s.data is not None:
            body.append("<pre>" + html.escape(json.dumps(s.data, indent=2, default=str)) + "</pre>")
    if footer:
        body.append(f"<hr><p>{html.escape(footer)}</p>")
    return ("<!DOCTYPE html><html><head><meta charset='utf-8'>"
            f"<title>{html.escape(title)}</title><style>{_CSS}</style>"
            f"<script>{_SCRIPT}</script></head><body>" + "\n".join(body) + "</body></html>")


def write_report(path, title, sections, footer=""):
    """Write the self-contained report; returns the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_html(title, sections, footer), encoding="utf-8")
    return path


def key_value_table(data, caption=""):
    """A dict as a two-column table (nested dicts flattened to ``a.b``); None: a table saying so."""
    rows = []

    def walk(prefix, value):
        if isinstance(value, dict):
            for k, v in value.items():
                walk(f"{prefix}.{k}" if prefix else str(k), v)
        else:
            rows.append([prefix, "—" if value is None else value])

    walk("", data if data is not None else {"(none)": None})
    return Table(["item", "value"], rows, caption=caption)


def mu_basis(ev):
    """What a μ number is the maximum over, from a result's ``mu_evaluation`` (one sentence)."""
    if not ev:
        return "μ not evaluated"
    w = ev.get("weights") or "the weighted plant file"
    return (f"max over {ev['points']} frozen points ({ev['grid']}), {ev['omega_points']} "
            f"frequencies {ev['omega_min_rad_s']:.3g}–{ev['omega_max_rad_s']:.3g} rad/s, "
            f"weights {w}")


def miss_reason(miss):
    """Why a grid point is not Level 1, from a ``misses[]`` entry (docs/cli.md "JSON results")."""
    if miss is None:
        return ""
    if miss.get("error"):
        return f"not rated: {miss['error']}"
    ops = {"max": ">", "min": "<"}
    return "; ".join(f"{c['criterion']} {c['value']:.4g} {ops[c['bound']]} {c['limit']:.4g} "
                     f"(by {c['amount']:.2g})"
                     for c in miss.get("failed", [])) or f"Level {miss.get('level')}"


def misses_by_condition(result):
    """``{condition values: miss}`` of an analyze result, to put each reason beside its point."""
    hq = result.get("hq") or [{}]
    keys = [k for k in hq[0] if k in (result.get("misses") or [{}])[0]
            and k not in ("level", "patch", "failed", "error")]
    return keys, {tuple(m[k] for k in keys): m for m in result.get("misses", [])}


def level_class(level):
    """CSS row class for a handling-quality Level (1, 2, 3 or None)."""
    return {1: "level1", 2: "level2"}.get(level, "level3")
