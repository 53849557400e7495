"""The study report (``report.html`` of a study folder), from ``study.json``, ``study.csv``,
``line.csv`` and the case records ``cases/<digest>.json``.

- the case table: sortable (click a column head), with a status filter;
- cycle time against every swept axis (``cycle_time_vs_<axis>``) and, for a workspace plane or
  box, the workspace heat map (cycle time coloured over the two in-plane coordinates); a click
  on a case in any of them shows that case's figures beside the plots and marks its table row;
  studies keep no per-case tables, so "its figures" are its record: every study.csv value
  plus, from its record, the post-processing note, the verification figures and what limits
  its cycle (``limiting_share``, for cases solved by a version that records it);
- the line-sizing table (``line.csv``) and a bar chart of robots per variant;
- the solve-time histogram of the solved cases.
Plot ids: ``plot-axis-<column>``, ``plot-heatmap``, ``plot-solve-time``, ``plot-line``.
"""

from __future__ import annotations

import csv
import json
import logging
from pathlib import Path

import numpy as np

from models.errors import ConfigError
from ocp.app.report_html import esc, figure_div, fmt, grid_table, kv_table, page, read_json

log = logging.getLogger(__name__)

TABLE_COLUMNS = ("cycle_time_s", "ocp_cycle_time_s", "solve_time_s", "iterations",
                 "max_torque_ratio", "max_velocity_ratio", "reason")
STATUS_COLORS = {"solved": "#1f77b4", "failed": "#d62728", "infeasible": "#ff7f0e",
                 "error": "#7f7f7f", "not_run": "#cccccc"}


def _read_csv(path: Path) -> list[dict]:
    try:
        with open(path, newline="", encoding="utf-8") as fh:
            return list(csv.DictReader(fh))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from exc


def _num(v) -> float | None:
    try:
        x = float(v)
    except (TypeError, ValueError):
        return None
    return x if np.isfinite(x) else None


def plot_columns(summary: dict, columns: list[str], rows: list[dict]) -> tuple[list, tuple]:
    """(columns to plot cycle time against, heat-map columns or ()) from study.json's axes and
    study.csv's columns (the same rule as ``Study.plot_axes`` / ``Study.heatmap``)."""
    out = ["operation"] if "operation" in columns and len({r["operation"] for r in rows}) > 1 \
        else []
    heat: tuple = ()
    for a in summary.get("axes") or []:
        if not a.get("workspace"):
            if a.get("name") in columns:
                out.append(a["name"])
            continue
        end = str(a.get("key", "")).split(".")[0].split("[")[0]
        keep = ("_u", "_v") if a["workspace"] == "plane" else ("_x", "_y", "_z")
        cols = [f"{end}{k}" for k in keep if f"{end}{k}" in columns]
        out += [c for c in cols if len({r[c] for r in rows}) > 1]
        if not heat and len(cols) >= 2:
            heat = (cols[0], cols[1])
    return out, heat


def _case_details(d: Path, row: dict) -> dict:
    """The figures of one case: its study.csv values and parts of its record."""
    det = {k: v for k, v in row.items() if v not in ("", None)}
    p = d / "cases" / f"{row.get('digest')}.json"
    if p.is_file():
        try:
            rec = json.loads(p.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            det["record"] = f"unreadable: {exc}"
            return det
        s = rec.get("summary") or {}
        for key in ("postprocess", "profile_timing", "hint"):
            if s.get(key):
                det[key] = s[key]
        if "limiting_share" in s:
            from ocp.profile.limiting import describe

            det["limiting"] = describe(s["limiting_share"])
        for k, v in sorted((s.get("verification") or {}).items()):
            if isinstance(v, (int, float)) and not isinstance(v, bool):
                det[f"verification.{k}"] = v
    return det


def _marker_traces(rows, x_of, y_of, name_of=None):
    """One scatter trace per status; customdata = case index (for the click)."""
    import plotly.graph_objects as go

    traces = []
    for status in STATUS_COLORS:
        mine = [r for r in rows if r["status"] == status]
        if not mine:
            continue
        solved = status == "solved"
        traces.append(go.Scatter(
            x=[x_of(r) for r in mine], y=[y_of(r) for r in mine], mode="markers", name=status,
            customdata=[int(r["case"]) for r in mine],
            text=[(r.get("reason") or "")[:120] for r in mine],
            marker={"color": STATUS_COLORS[status], "size": 9 if solved else 11,
                    "symbol": "circle" if solved else "x"},
            hovertemplate="case %{customdata}<br>x = %{x}<br>%{y}<br>%{text}<extra>" + status
            + "</extra>"))
    return traces


def axis_figure(rows, column: str):
    import plotly.graph_objects as go

    solved = [_num(r["cycle_time_s"]) for r in rows if _num(r["cycle_time_s"]) is not None]
    floor = min(solved) * 0.95 if solved else 0.0

    def x_of(r):
        v = _num(r.get(column))
        return v if v is not None else str(r.get(column))

    def y_of(r):  # unsolved cases sit on the floor of the axis, with their reason
        v = _num(r["cycle_time_s"])
        return v if v is not None else floor

    fig = go.Figure(_marker_traces(rows, x_of, y_of))
    fig.update_layout(height=380, title=f"cycle time vs {column} (click a case)",
                      xaxis_title=column, yaxis_title="cycle time [s]",
                      margin={"l": 60, "r": 20, "t": 50, "b": 50})
    return fig


def heatmap_figure(rows, cu: str, cv: str):
    """Cycle time coloured over the workspace coordinates (one square per case; unsolved cases
    as crosses)."""
    import plotly.graph_objects as go

    ok = [r for r in rows if r["status"] == "solved" and _num(r["cycle_time_s"]) is not None]
    fig = go.Figure()
    fig.add_trace(go.Scatter(
        x=[_num(r[cu]) for r in ok], y=[_num(r[cv]) for r in ok], mode="markers",
        name="solved", customdata=[int(r["case"]) for r in ok],
        marker={"color": [_num(r["cycle_time_s"]) for r in ok], "colorscale": "Viridis",
                "size": 22, "symbol": "square", "showscale": True,
                "colorbar": {"title": "cycle [s]"}},
        hovertemplate=f"case %{{customdata}}<br>{cu} = %{{x}}<br>{cv} = %{{y}}<br>"
        "cycle %{marker.color:.4f} s<extra></extra>"))
    bad = [r for r in rows if r not in ok]
    for tr in _marker_traces(bad, lambda r: _num(r[cu]), lambda r: _num(r[cv])):
        fig.add_trace(tr)
    fig.update_layout(height=520, title="workspace heat map: cycle time (click a case)",
                      xaxis_title=f"{cu} [m]", yaxis_title=f"{cv} [m]",
                      yaxis={"scaleanchor": "x"}, margin={"l": 60, "r": 20, "t": 50, "b": 50})
    return fig


def solve_time_figure(rows):
    import plotly.graph_objects as go

    t = [_num(r["solve_time_s"]) for r in rows if r["status"] == "solved"]
    t = [v for v in t if v is not None]
    fig = go.Figure(go.Histogram(x=t, nbinsx=max(5, min(40, len(t))), name="solved cases",
                                 marker={"color": "#1f77b4"}))
    fig.update_layout(height=320, title=f"solve time of {len(t)} solved cases",
                      xaxis_title="solve time [s]", yaxis_title="cases", bargap=0.05,
                      margin={"l": 60, "r": 20, "t": 50, "b": 50})
    return fig


def line_figure(lrows, label_cols):
    import plotly.graph_objects as go

    labels = [", ".join(f"{c}={r[c]}" for c in label_cols) or f"variant {r['variant']}"
              for r in lrows]
    robots = [_num(r.get("robots")) or 0 for r in lrows]
    fig = go.Figure(go.Bar(x=labels, y=robots, text=[r.get("status") for r in lrows],
                           hovertemplate="%{x}: %{y} robots (%{text})<extra></extra>"))
    fig.update_layout(height=340, title="robots needed per variant", yaxis_title="robots",
                      margin={"l": 60, "r": 20, "t": 50, "b": 80})
    return fig


SCRIPT = """
const CASES = %s;
function showCase(i) {
  const d = CASES[i]; if (!d) return;
  let h = '<table class="kv">';
  for (const [k, v] of Object.entries(d)) {
    const t = document.createElement('td'); t.textContent = String(v);
    h += '<tr><td>' + k.replace(/</g, '&lt;') + '</td>' + t.outerHTML + '</tr>'; }
  document.getElementById('case-details').innerHTML = '<h3>case ' + i + '</h3>' + h + '</table>';
  document.querySelectorAll('#cases tbody tr').forEach(r => r.classList.toggle(
    'selected', r.dataset.case === String(i)));
  const row = document.querySelector('#cases tbody tr[data-case="' + i + '"]');
  if (row) row.scrollIntoView({block: 'nearest'});
}
document.querySelectorAll('.plotly-graph-div').forEach(g => {
  if (g.on) g.on('plotly_click', e => {
    const p = e.points && e.points[0];
    if (p && p.customdata !== undefined) showCase(p.customdata); }); });
document.querySelectorAll('#cases tbody tr').forEach(r => r.addEventListener(
  'click', () => showCase(Number(r.dataset.case))));
function sortBy(col) {
  const tb = document.querySelector('#cases tbody');
  const th = document.querySelectorAll('#cases thead th')[col];
  const dir = th.dataset.dir === 'asc' ? -1 : 1; th.dataset.dir = dir > 0 ? 'asc' : 'desc';
  const key = r => { const s = r.children[col].textContent; const x = parseFloat(s);
    return isNaN(x) ? s : x; };
  Array.from(tb.rows).sort((a, b) => { const x = key(a), y = key(b);
    if (typeof x === typeof y) return (x < y ? -1 : x > y ? 1 : 0) * dir;
    return (typeof x === 'number' ? -1 : 1) * dir; }).forEach(r => tb.appendChild(r));
}
document.querySelectorAll('#cases thead th').forEach((th, i) =>
  th.addEventListener('click', () => sortBy(i)));
document.getElementById('status-filter').addEventListener('change', e => {
  const v = e.target.value;
  document.querySelectorAll('#cases tbody tr').forEach(r => {
    r.style.display = (v === 'all' || r.dataset.status === v) ? '' : 'none'; }); });
"""


def study_report_html(directory) -> str:
    """The report page of a study folder (see the module docstring)."""
    d = Path(directory)
    summary = read_json(d / "study.json")
    if not (d / "study.csv").is_file():
        raise ConfigError(f"{d / 'study.csv'}: missing; {d} is not a complete study output")
    rows = _read_csv(d / "study.csv")
    columns = list(rows[0].keys()) if rows else []
    axes, heat = plot_columns(summary, columns, rows)
    title = f"cycleopt study {summary.get('name', d.name)}"
    counts = [(s, summary.get(s)) for s in ("cases", "solved", "failed", "infeasible", "error",
                                            "not_run") if summary.get(s) is not None]
    body = [f"<h1>{esc(title)}</h1>",
            f'<p class="note">{esc(d)}; written from study.json, study.csv, line.csv and '
            "cases/*.json. Click a case in a plot or the table to see its figures.</p>",
            "<h2>Summary</h2>",
            kv_table(counts + [("mode", summary.get("mode")),
                               ("wall time [s]", summary.get("wall_time_s")),
                               ("cases per minute", summary.get("cases_per_minute")),
                               ("complete", summary.get("complete"))])]
    body.append('<h2>Cases</h2><div style="display:flex;gap:1.5em;align-items:flex-start">'
                '<div style="flex:2;min-width:0">')
    for c in axes:
        body.append(figure_div(axis_figure(rows, c), f"plot-axis-{c}"))
    if heat:
        body.append(figure_div(heatmap_figure(rows, *heat), "plot-heatmap"))
    body.append('</div><div id="case-details" style="flex:1;position:sticky;top:0">'
                '<p class="note">click a case</p></div></div>')
    statuses = sorted({r["status"] for r in rows})
    opts = "".join(f'<option value="{esc(s)}">{esc(s)}</option>' for s in ["all", *statuses])
    shown = ["case", "status", *[c for c in columns if c not in
                                 ("case", "digest", "status", *TABLE_COLUMNS)
                                 and c not in _RESULT_EXTRA], *TABLE_COLUMNS]
    shown = [c for c in shown if c in columns]
    cells = [[_cell(r.get(c), c) for c in shown] for r in rows]
    attrs = [f'data-case="{esc(r["case"])}" data-status="{esc(r["status"])}"' for r in rows]
    body.append(f'<p>status: <select id="status-filter">{opts}</select> '
                '<span class="note">click a column head to sort</span></p>'
                '<div class="scroll">' + grid_table(shown, cells, "cases", attrs) + "</div>")
    if (d / "line.csv").is_file():
        lrows = _read_csv(d / "line.csv")
        lcols = list(lrows[0].keys()) if lrows else []
        body += ["<h2>Line sizing</h2>",
                 f"<p>takt time {esc(fmt(_takt(summary, lrows)))} s "
                 "per part</p>",
                 grid_table(lcols, [[_cell(r.get(c), c) for c in lcols] for r in lrows],
                            "line")]
        labels = [c for c in lcols if c not in ("variant", "takt_time_s", "robots",
                                                "utilisation", "status", "reason",
                                                "cycle_per_part_s")
                  and not c.endswith("_cycle_s")]
        body.append(figure_div(line_figure(lrows, labels), "plot-line"))
    body += ["<h2>Solve time</h2>", figure_div(solve_time_figure(rows), "plot-solve-time")]
    cases = {int(r["case"]): _case_details(d, r) for r in rows}
    script = SCRIPT % json.dumps(cases, default=str).replace("</", "<\\/")
    return page(title, "".join(body), script)


def _takt(summary: dict, lrows: list[dict]) -> float | None:
    t = (summary.get("line") or {}).get("takt_time_s")
    return t if t is not None else (_num(lrows[0].get("takt_time_s")) if lrows else None)


_RESULT_EXTRA = ("setup_time_s", "case_wall_s", "worker", "finished_at", "nlp_built",
                 "max_acceleration_ratio", "max_jerk_ratio", "law_residual_m")


def _cell(v, column: str) -> str:
    if v in (None, ""):
        return ""
    if column == "reason":
        return v if len(v) <= 80 else v[:77] + "..."
    x = _num(v)
    return fmt(x, 6) if x is not None and column not in ("case", "variant", "iterations") else v
