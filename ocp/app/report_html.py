"""Shared pieces of the HTML reports: the page shell (plotly.js embedded once), figures as
``<div>`` blocks, key/value tables, decimation of long series.

plotly.js is embedded inline in every report (the installed plotly's ``plotly.min.js``, the
text ``plotly.offline.get_plotlyjs()`` returns, ~4.8 MB, read by ``report_plotly.plotly_js``
without importing plotly): a report is then one self-contained file that opens from file://
with no network, and can be copied or mailed alone (a shared asset beside the reports would
break when one is copied out of its folder). Series are stored as float32 (plotly's typed
arrays) and decimated to at most ``MAX_POINTS`` values per trace by keeping each bin's minimum
and maximum (peaks survive), so a job report stays well under 6 MB.

A figure is either a figure dict (the job report's, built without plotly:
``report_plotly``), written as ``plotly.io.to_html`` would write it, or a plotly ``Figure``
(the study report's), written by plotly itself.
"""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np

from models.errors import ConfigError
from ocp.app.report_plotly import figure_html, plotly_js

MAX_POINTS = 1200       # values per plotted trace (min/max per bin beyond that)
PLOT_CONFIG = {"displaylogo": False, "responsive": True, "scrollZoom": True}

CSS = """
body { font-family: system-ui, sans-serif; margin: 1.5em; color: #222; max-width: 1400px; }
h1 { font-size: 1.5em; } h2 { font-size: 1.2em; margin-top: 1.6em; border-bottom: 1px solid #ccc; }
table.kv, table.grid { border-collapse: collapse; font-size: 0.9em; }
table.kv td, table.grid td, table.grid th { border: 1px solid #ddd; padding: 2px 8px; }
table.grid th { background: #f0f0f0; cursor: pointer; position: sticky; top: 0; }
table.kv td:first-child { color: #555; }
tr.selected td { background: #ffe9a8; }
.note { color: #555; font-size: 0.9em; }
.bad { color: #b00; } .ok { color: #070; }
.scroll { max-height: 420px; overflow: auto; display: inline-block; }
pre { background: #f7f7f7; padding: 0.6em; white-space: pre-wrap; }
"""


def esc(v) -> str:
    return html.escape(str(v))


def fmt(v, digits: int = 6) -> str:
    """A number for a table cell (None / non-finite as an em dash)."""
    if v is None:
        return "\u2014"
    if isinstance(v, bool):
        return str(v)
    if isinstance(v, (int, np.integer)):
        return str(int(v))
    if isinstance(v, (float, np.floating)):
        return "\u2014" if not math.isfinite(float(v)) else f"{float(v):.{digits}g}"
    if isinstance(v, (list, dict)):
        return json.dumps(v)
    return str(v)


def kv_table(pairs) -> str:
    rows = "".join(f"<tr><td>{esc(k)}</td><td>{esc(fmt(v))}</td></tr>" for k, v in pairs)
    return f'<table class="kv">{rows}</table>'


def grid_table(columns, rows, table_id: str = "", row_attrs=None) -> str:
    """A table of ``rows`` (lists of cells, already formatted) under ``columns``."""
    head = "".join(f"<th>{esc(c)}</th>" for c in columns)
    body = []
    for i, r in enumerate(rows):
        attrs = row_attrs[i] if row_attrs else ""
        body.append(f"<tr {attrs}>" + "".join(f"<td>{esc(c)}</td>" for c in r) + "</tr>")
    tid = f' id="{esc(table_id)}"' if table_id else ""
    return f'<table class="grid"{tid}><thead><tr>{head}</tr></thead><tbody>' + \
        "".join(body) + "</tbody></table>"


def figure_div(fig, div_id: str) -> str:
    """A figure as a <div> and its script (plotly.js itself is in the page head): a figure
    dict (e.g. with animation frames as plain dicts: plotly's validation of 150 frames costs
    ~0.5 s) without importing plotly, a plotly Figure by plotly."""
    if isinstance(fig, dict):
        return figure_html(fig, div_id, PLOT_CONFIG)
    return fig.to_html(full_html=False, include_plotlyjs=False, div_id=div_id,
                       config=PLOT_CONFIG, auto_play=False)


def page(title: str, body: str, script: str = "") -> str:
    return ("<!DOCTYPE html>\n<html lang=\"en\"><head><meta charset=\"utf-8\">"
            f"<title>{esc(title)}</title><style>{CSS}</style>"
            f"<script type=\"text/javascript\">{plotly_js()}</script></head>"
            f"<body>{body}<script>{script}</script></body></html>\n")


def typed(a) -> dict:
    """A float32 series as a plotly.js typed array (what plotly's own figures write for numpy
    arrays), for figures built as plain dicts without plotly's validation."""
    import base64

    data = np.ascontiguousarray(np.asarray(a, dtype="<f4"))
    return {"dtype": "f4", "bdata": base64.b64encode(data.tobytes()).decode("ascii")}


def decimate(t: np.ndarray, y: np.ndarray, max_points: int = MAX_POINTS):
    """(t, y) with at most ``max_points`` values: every value if few enough, else the
    minimum and the maximum of each of max_points / 2 bins, in time order."""
    t = np.asarray(t, float)
    y = np.asarray(y, float)
    if t.size <= max_points:
        return t, y
    bins = max(max_points // 2, 1)
    size = math.ceil(t.size / bins)
    pad = bins * size - t.size
    yp = np.concatenate([y, np.full(pad, y[-1])]).reshape(bins, size)
    base = np.arange(bins) * size
    idx = np.concatenate([base + yp.argmin(axis=1), base + yp.argmax(axis=1), [0, t.size - 1]])
    idx = np.unique(np.clip(idx, 0, t.size - 1))
    return t[idx], y[idx]


def read_json(path: Path) -> dict:
    try:
        return json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from exc
    except ValueError as exc:
        raise ConfigError(f"{path}: not valid JSON ({exc})") from exc
