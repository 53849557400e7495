"""The job report (``report.html`` of a job folder), built from the folder's files alone:
``summary.json``, the table (``setpoints.csv``, else ``.json``, else ``.npz``), the robot and
settings of ``retimed.npz`` (the job's scaled limits), ``ocp.npz`` (the OCP solution, and the
robot where there is no retimed.npz); ``plots/`` is not read (the PNGs stay beside it).

Sections: summary (cycle times, post-processing, verification, what limits the cycle, compare
chart), the table over the OCP solution (positions, velocities, accelerations, jerks, efforts
with their limits, the limiting band under the time axis), the gripper path in 3-D with the
arm as a stick figure and an animation of the whole table, and, for a work cycle (``moves`` in
the summary), the timeline of moves and dwells. Plot ids (for the browser test):
``plot-summary-compare``, ``plot-table``, ``plot-3d``, ``plot-moves``.

The figures are plain figure dicts (``report_plotly``: plotly's default template, the layout
of ``make_subplots``), written as plotly would write them, and no plotly module is imported:
plotly's import, ``make_subplots``, its validation and ``to_html`` were 0.3-0.6 s of each
solved job (speed issue 13). tests/app/test_report_dicts.py checks them against plotly.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.errors import ConfigError
from ocp.app.report_html import (
    MAX_POINTS,
    decimate,
    esc,
    figure_div,
    fmt,
    grid_table,
    kv_table,
    page,
    read_json,
    typed,
)
from ocp.app.report_plotly import figure_dict, stacked_subplots
from ocp.profile.trajectory import Trajectory

log = logging.getLogger(__name__)

MAX_FRAMES = 150         # animation frames of the stick figure (rows evenly picked)
TABLE_VALUES = 7200      # plotted table values per quantity over all joints (6 joints: 1200)
QUANTITIES = ("position", "velocity", "acceleration", "jerk", "effort")
COLORS = ("#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b", "#e377c2",
          "#7f7f7f", "#bcbd22", "#17becf")
BAND_COLORS = {"effort": "#d62728", "velocity": "#1f77b4", "acceleration": "#2ca02c",
               "jerk": "#9467bd", "position": "#8c564b", "path": "#ff7f0e"}


@dataclass
class JobFolder:
    path: Path
    summary: dict
    names: list[str]
    table: Trajectory | None
    robot: object | None          # models.Robot with the job's scaled limits, or None
    settings: dict
    ocp: Trajectory | None
    ocp_nodes: tuple[np.ndarray, np.ndarray] | None

    @property
    def effort_scale(self) -> float:
        return float(self.settings.get("effort_scale") or self.summary.get("torque_scale")
                     or 1.0)


def _read_table(d: Path):
    from ocp.app.export import read_setpoints_csv, read_setpoints_json, read_setpoints_npz

    for name, reader in (("setpoints.csv", read_setpoints_csv),
                         ("setpoints.json", read_setpoints_json),
                         ("setpoints.npz", read_setpoints_npz)):
        if (d / name).is_file():
            return reader(d / name)
    return None, None


def load_job_folder(directory) -> JobFolder:
    """The files of a job folder (ConfigError if summary.json cannot be read)."""
    from ocp.app.export import OCP_FILE, RETIMED_FILE, read_ocp_npz, read_retimed
    d = Path(directory)
    summary = read_json(d / "summary.json")
    names, table = (None, None)
    if summary.get("status") == "solved":
        names, table = _read_table(d)
    robot, settings = None, {}
    if (d / RETIMED_FILE).is_file():
        robot, _m, settings, _s, _t = read_retimed(d / RETIMED_FILE)
    ocp = nodes = None
    if (d / OCP_FILE).is_file():  # a work cycle has no retimed.npz: its robot is here
        ocp, nt, nq, ocp_robot, ocp_settings = read_ocp_npz(d / OCP_FILE)
        nodes = (nt, nq)
        robot = robot or ocp_robot
        settings = {**ocp_settings, **settings}
    if robot is not None and names is not None and list(robot.joint_names) != list(names):
        raise ConfigError(f"{d}: the table's joints {names} are not the stored robot's "
                          f"{robot.joint_names}")
    return JobFolder(d, summary, list(names or (robot.joint_names if robot else [])), table,
                     robot, settings, ocp, nodes)


# ------------------------------------------------------------------------------------------------
# limits and limiting
# ------------------------------------------------------------------------------------------------
def _jerk_limit(f: JobFolder) -> np.ndarray | None:
    from ocp.profile.tables import jerk_limits

    if f.robot is None:
        return None
    return jerk_limits(f.robot, f.settings.get("default_jerk"))[0]


def limiting_of(f: JobFolder) -> tuple[list, dict, str]:
    """(intervals, shares, where from): the summary's, else computed from the table and the
    stored robot (without the path tolerance, which needs the law)."""
    if "limiting" in f.summary:
        return f.summary["limiting"], f.summary.get("limiting_share") or {}, "summary.json"
    if f.table is None or f.robot is None:
        return [], {}, "not available (no table or no stored robot)"
    from ocp.profile.limiting import limiting

    res = limiting(f.robot, f.table, effort_scale=f.effort_scale, jerk_limit=_jerk_limit(f))
    return res["limiting"], res["limiting_share"], "computed from the table (no path tolerance)"


def _jerk(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Finite differences of the acceleration column at the interval midpoints."""
    dt = np.diff(traj.time)
    keep = dt > 1e-12
    j = np.diff(traj.acceleration, axis=0)[keep] / dt[keep, None]
    return 0.5 * (traj.time[:-1] + traj.time[1:])[keep], j


def _series(traj: Trajectory, quantity: str):
    if quantity == "jerk":
        return _jerk(traj)
    return traj.time, getattr(traj, quantity)


def _limit_lines(f: JobFolder, quantity: str, j: int):
    """(t, upper) of joint j's limit for ``quantity`` (lower = -upper, or the position range);
    None where there is none."""
    r, t = f.robot, f.table
    if r is None or t is None:
        return None
    lim = r.limits
    ends = np.array([0.0, t.duration])
    if quantity == "position":
        return ends, np.full(2, lim.position_upper[j]), np.full(2, lim.position_lower[j])
    if quantity == "effort":
        from ocp.profile.tables import effort_limits

        e = effort_limits(r, t.velocity, f.effort_scale)[:, j]
        if np.allclose(e, e[0]):
            return ends, np.full(2, e[0]), np.full(2, -e[0])
        return t.time, e, -e
    val = {"velocity": lim.velocity, "acceleration": lim.acceleration,
           "jerk": _jerk_limit(f)}[quantity][j]
    if not np.isfinite(val):
        return None
    return ends, np.full(2, val), np.full(2, -val)


def _unit(f: JobFolder, quantity: str) -> str:
    if f.robot is None:
        return "SI"
    base = "rad or m" if not f.robot.is_revolute.all() and f.robot.is_revolute.any() else (
        "rad" if f.robot.is_revolute.all() else "m")
    if quantity == "effort":
        return "N m or N" if "or" in base else ("N m" if base == "rad" else "N")
    suffix = {"position": "", "velocity": "/s", "acceleration": "/s\u00b2", "jerk": "/s\u00b3"}
    return f"{base}{suffix[quantity]}"


# ------------------------------------------------------------------------------------------------
# figures
# ------------------------------------------------------------------------------------------------
def table_figure(f: JobFolder, intervals: list) -> dict:
    """Positions, velocities, accelerations, jerks, efforts (table solid, OCP dashed, limits
    dotted) and the limiting band, on one shared time axis; a figure dict built without
    plotly (its validation of ~150 traces, then make_subplots, were most of the report's
    time, issue 13)."""
    rows = len(QUANTITIES) + 1
    points = max(200, min(MAX_POINTS, TABLE_VALUES // max(len(f.names), 1)))
    titles = [f"{q} [{_unit(f, q)}]" + (" (finite differences of the acceleration)"
                                        if q == "jerk" else "") for q in QUANTITIES]
    layout = stacked_subplots([1] * len(QUANTITIES) + [0.8],
                              titles + ["what limits the cycle (within 1 %)"], 0.03)
    traces: list[dict] = []
    for r, q in enumerate(QUANTITIES, start=1):
        traces += _quantity_traces(f, q, _axes(r), points)
        if q == "jerk":  # the OCP's jerk spikes at its acceleration steps: scale to the table
            top = _jerk_range(f)
            if top > 0:
                _axis(layout, "y", r)["range"] = [-1.1 * top, 1.1 * top]
    traces += _band(layout, intervals, rows)
    _axis(layout, "x", rows)["title"] = {"text": "time [s]"}
    layout.update(height=260 * len(QUANTITIES) + 260, hovermode="closest",
                  margin={"l": 60, "r": 20, "t": 40, "b": 40},
                  legend={"title": {"text": "joints (click to hide)"}})
    return figure_dict(traces, layout)


def _axes(row: int) -> dict:
    """The x and y axis references of subplot ``row`` (1-based) of a one-column grid."""
    k = "" if row == 1 else str(row)
    return {"xaxis": f"x{k}", "yaxis": f"y{k}"}


def _axis(layout: dict, xy: str, row: int) -> dict:
    """The layout's x or y axis of subplot ``row`` (1-based; see stacked_subplots)."""
    return layout[f"{xy}axis{'' if row == 1 else row}"]


def _line(t, y, **kw) -> dict:
    return {"type": "scatter", "mode": "lines", "x": typed(t), "y": typed(y), **kw}


def _quantity_traces(f: JobFolder, q: str, axes: dict, points: int) -> list[dict]:
    """One quantity's subplot: per joint the table, the OCP and the limit lines."""
    out = []
    for j, name in enumerate(f.names):
        color = COLORS[j % len(COLORS)]
        t, y = _series(f.table, q)
        out.append(_line(*decimate(t, y[:, j], points), name=name, legendgroup=name,
                         showlegend=q == QUANTITIES[0],
                         line={"color": color, "width": 1.6},
                         hovertemplate=f"{name} {q}: %{{y:.5g}}<br>t = %{{x:.4f}} s"
                         "<extra>table</extra>", **axes))
        if f.ocp is not None:
            t, y = _series(f.ocp, q)
            out.append(_line(*decimate(t, y[:, j]), name=f"{name} (OCP)", legendgroup=name,
                             showlegend=False,
                             line={"color": color, "width": 1, "dash": "dash"},
                             hovertemplate=f"{name} {q}: %{{y:.5g}}<br>"
                             "t = %{x:.4f} s<extra>OCP</extra>", **axes))
        lim = _limit_lines(f, q, j)
        if lim is not None:
            tl, hi, lo = lim
            for bound in (hi, lo):
                out.append(_line(*decimate(tl, bound), legendgroup=name, showlegend=False,
                                 name=f"{name} limit",
                                 line={"color": color, "width": 1, "dash": "dot"},
                                 hovertemplate=f"{name} {q} limit: %{{y:.5g}}"
                                 "<extra></extra>", **axes))
    return out


def _jerk_range(f: JobFolder) -> float:
    """Largest |jerk| of the table or finite jerk limit (the OCP's steps left out)."""
    top = float(np.abs(_jerk(f.table)[1]).max(initial=0.0))
    jl = _jerk_limit(f)
    if jl is not None and np.isfinite(jl).any():
        top = max(top, float(np.max(jl[np.isfinite(jl)])))
    return top


def _band(layout: dict, intervals: list, row: int) -> list[dict]:
    """The limiting band's traces (subplot ``row``); sets its category axis in ``layout``."""
    labels = sorted({f"{iv['joint']} {iv['quantity']}" for iv in intervals})
    by_q: dict[str, list] = {}
    for iv in intervals:
        by_q.setdefault(iv["quantity"], []).append(iv)
    out = []
    for q, ivs in by_q.items():
        width = np.array([max(iv["to_s"] - iv["from_s"], 1e-6) for iv in ivs])
        out.append({
            "type": "bar", "base": typed([iv["from_s"] for iv in ivs]), "x": typed(width),
            "orientation": "h", "y": [f"{iv['joint']} {iv['quantity']}" for iv in ivs],
            "name": f"binds: {q}", "marker": {"color": BAND_COLORS.get(q, "#444")},
            "customdata": [[iv["from_s"], iv["to_s"], iv["ratio"]] for iv in ivs],
            "hovertemplate": "%{y}<br>%{customdata[0]:.4f} s to %{customdata[1]:.4f} s<br>"
            "ratio %{customdata[2]:.4f}<extra></extra>", **_axes(row)})
    if not labels:  # an empty band still shows its axis (and says why in the title)
        out.append({"type": "scatter", "x": [0.0], "y": ["none"], "mode": "markers",
                    "name": "no binding limit", "marker": {"opacity": 0}, **_axes(row)})
    _axis(layout, "y", row).update(categoryorder="array", categoryarray=labels)
    layout["barmode"] = "overlay"
    return out


def _frame_rows(n_rows: int) -> np.ndarray:
    return np.unique(np.linspace(0, n_rows - 1, min(MAX_FRAMES, n_rows)).round().astype(int))


def _scatter3d(x, y, z, **kw) -> dict:
    return {"type": "scatter3d", "x": x, "y": y, "z": z, **kw}


def _path_traces(f: JobFolder, tool: np.ndarray) -> list[dict]:
    """The gripper's path (table, OCP), the law's line, and the start and target markers."""
    td = decimate(np.arange(tool.shape[0]), tool[:, 0])[0].astype(int)
    out = [_scatter3d(*(typed(tool[td, i]) for i in range(3)), mode="lines",
                      name="gripper (table)", line={"color": "#1f77b4", "width": 5})]
    if f.ocp is not None:
        p = np.reshape(f.robot.tool_position(f.ocp.position), (-1, 3))
        out.append(_scatter3d(*(typed(p[:, i]) for i in range(3)), mode="lines",
                              name="gripper (OCP)",
                              line={"color": "#ff7f0e", "width": 3, "dash": "dash"}))
    tgt = f.summary.get("target_position")
    if tgt is not None and f.summary.get("law") in ("path", "accel_decel"):
        out.append(_scatter3d(*([float(tool[0, i]), float(tgt[i])] for i in range(3)),
                              mode="lines", name="law's path",
                              line={"color": "#999", "width": 2, "dash": "dot"}))
    out.append(_scatter3d(*(tool[[0, -1], i].tolist() for i in range(3)),
                          mode="markers+text", text=["start", "target"], name="start/target",
                          marker={"size": 4, "color": ["#2ca02c", "#d62728"]}))
    return out


def _animation_controls(times: np.ndarray) -> dict:
    """Play and pause buttons and a slider over the frames (named by their time)."""
    steps = [{"method": "animate", "label": f"{t:.3f}",
              "args": [[f"{t:.4f}"], {"mode": "immediate", "frame": {
                  "duration": 0, "redraw": True}, "transition": {"duration": 0}}]}
             for t in times]
    play = {"label": "\u25b6 play", "method": "animate",
            "args": [None, {"frame": {"duration": 40, "redraw": True}, "fromcurrent": True,
                            "transition": {"duration": 0}, "mode": "immediate"}]}
    pause = {"label": "\u275a\u275a pause", "method": "animate",
             "args": [[None], {"frame": {"duration": 0, "redraw": False}, "mode": "immediate",
                               "transition": {"duration": 0}}]}
    return {"updatemenus": [{"type": "buttons", "direction": "left", "x": 0.0, "y": 0.0,
                             "xanchor": "left", "yanchor": "top", "showactive": False,
                             "buttons": [play, pause]}],
            "sliders": [{"active": 0, "steps": steps, "x": 0.18, "len": 0.8, "y": 0.0,
                         "currentvalue": {"prefix": "t = ", "suffix": " s"}}]}


def path_figure(f: JobFolder) -> dict:
    """The gripper path in 3-D (table, OCP, law line), the arm as a stick figure from the
    joint frames, and an animation of the whole table (play, pause, slider); a figure dict."""
    from models.frames import frame_origins

    r, t = f.robot, f.table
    tool = np.reshape(r.tool_position(t.position), (-1, 3))
    traces = _path_traces(f, tool)
    rows = _frame_rows(t.time.size)
    pts = frame_origins(r, t.position[rows])  # (F, n + 2, 3)
    stick = len(traces)
    traces.append(_scatter3d(*(pts[0, :, i].tolist() for i in range(3)),
                             mode="lines+markers", name="arm (joint frames)",
                             line={"color": "#333", "width": 7},
                             marker={"size": 4, "color": "#333"}))
    frames = [{"name": f"{t.time[k]:.4f}", "traces": [stick],
               "data": [{"type": "scatter3d", **{a: np.round(p[:, i], 6).tolist()
                                                 for i, a in enumerate("xyz")}}]}
              for k, p in zip(rows, pts)]
    allp = np.vstack([pts.reshape(-1, 3), tool])
    span = float(np.max(allp.max(axis=0) - allp.min(axis=0))) or 1.0
    scene = {"aspectmode": "data"}
    for i, a in enumerate("xyz"):
        scene[f"{a}axis"] = {"title": {"text": f"{a} [m]"},
                             "range": [float(allp[:, i].min() - 0.05 * span),
                                       float(allp[:, i].max() + 0.05 * span)]}
    layout = {"height": 720, "margin": {"l": 0, "r": 0, "t": 30, "b": 0}, "scene": scene,
              **_animation_controls(t.time[rows])}
    return figure_dict(traces, layout, frames)


def compare_figure(entries: list) -> dict:
    """The cycle time of each compared strategy (a failed one greyed, at 0, with its reason)."""
    labels = [e["strategy"] if e.get("strategy") != "job" else f"job ({e.get('law')})"
              for e in entries]
    vals = [e.get("cycle_time_s") if e.get("status") == "solved" else None for e in entries]
    text = [fmt(v, 5) + " s" if v is not None else f"failed: {e.get('reason', '')[:60]}"
            for v, e in zip(vals, entries)]
    bar = {"type": "bar", "x": labels, "y": [v if v is not None else 0.0 for v in vals],
           "text": text, "marker": {"color": ["#1f77b4" if v is not None else "#ccc"
                                              for v in vals]},
           "hovertemplate": "%{x}: %{text}<extra></extra>"}
    return figure_dict([bar], {"height": 360, "yaxis": {"title": {"text": "cycle time [s]"}},
                               "title": {"text": "cycle time per strategy"},
                               "margin": {"l": 60, "r": 20, "t": 50, "b": 40}})


def moves_figure(moves: list) -> dict:
    """Timeline of a work cycle: each move's motion (start_s to end_s) and dwell (end_s to
    end_s + dwell_s); a via (fly-by) marked with a diamond at its end. A figure dict."""
    names = [str(m.get("name", i)) for i, m in enumerate(moves)]
    start = np.array([float(m["start_s"]) for m in moves])
    end = np.array([float(m["end_s"]) for m in moves])
    dwell = np.array([float(m.get("dwell_s") or 0.0) for m in moves])
    via = [i for i, m in enumerate(moves) if m.get("via")]
    traces = [
        {"type": "bar", "base": start.tolist(), "x": (end - start).tolist(), "y": names,
         "orientation": "h", "name": "move", "marker": {"color": "#1f77b4"},
         "hovertemplate": "%{y}: %{base:.4f} s to %{x:.4f} s long<extra>move</extra>"},
        {"type": "bar", "base": end.tolist(), "x": dwell.tolist(), "y": names,
         "orientation": "h", "name": "dwell", "marker": {"color": "#bbbbbb"},
         "hovertemplate": "%{y}: dwell %{x:.4f} s<extra></extra>"},
        {"type": "scatter", "x": end[via].tolist(), "y": [names[i] for i in via],
         "mode": "markers", "name": "via (fly-by)",
         "marker": {"symbol": "diamond", "size": 11, "color": "#d62728"}}]
    return figure_dict(traces, {
        "barmode": "overlay", "height": 140 + 40 * len(moves),
        "xaxis": {"title": {"text": "time [s]"}}, "yaxis": {"autorange": "reversed"},
        "title": {"text": "moves and dwells"}, "margin": {"l": 100, "r": 20, "t": 50, "b": 40}})


# ------------------------------------------------------------------------------------------------
# the page
# ------------------------------------------------------------------------------------------------
def _summary_section(f: JobFolder, share: dict, where: str) -> str:
    from ocp.profile.limiting import describe

    s = f.summary
    head = [("status", s.get("status")), ("cycle time (table) [s]", s.get("cycle_time_s")),
            ("OCP cycle time [s]", s.get("ocp_cycle_time_s")),
            ("TOPP-RA cycle time [s]", s.get("retimed_cycle_time_s")),
            ("profile timing", s.get("profile_timing")), ("law", s.get("law")),
            ("robot", s.get("robot")), ("controller cycle [s]", s.get("cycle_s")),
            ("solve time [s]", s.get("solve_time_s")), ("iterations", s.get("iterations")),
            ("solver status", s.get("solver_status")), ("torque scale", s.get("torque_scale"))]
    parts = [kv_table([(k, v) for k, v in head if v is not None])]
    if s.get("status") != "solved":
        parts.append(f'<p class="bad">failed: {esc(s.get("reason", ""))}</p>')
        if s.get("hint"):
            parts.append(f"<p>hint: {esc(s['hint'])}</p>")
    if s.get("postprocess"):
        parts.append(f"<h3>post-processing</h3><p>{esc(s['postprocess'])}</p>")
    parts += _refinement_notes(s.get("mesh_refinement") or [])
    ver = s.get("verification") or {}
    if ver:
        parts.append("<h3>verification of every row</h3>"
                     + kv_table(sorted((k, v) for k, v in ver.items())))
    if share:
        rows = sorted(((j, q, v) for j, d in share.items() for q, v in d.items()),
                      key=lambda x: -x[2])
        parts.append(f"<h3>what limits the cycle</h3><p><b>{esc(describe(share))}</b> "
                     f'<span class="note">(share of the cycle during which a limit is within '
                     f"1 % of binding; from {esc(where)})</span></p>"
                     + grid_table(["joint", "quantity", "share of the cycle"],
                                  [[j, q, f"{100 * v:.1f} %"] for j, q, v in rows]))
    elif s.get("status") == "solved":
        text = describe({}, closest=s.get("limiting_closest"))
        parts.append(f"<h3>what limits the cycle</h3><p>{esc(text)} "
                     f'<span class="note">({esc(where)})</span></p>')
    segs = s.get("segment_share") or []
    moves = s.get("moves") or []
    names = [m.get("name", i) for i, m in enumerate(moves)] if len(moves) == len(segs) else \
        [None] * len(segs)
    if segs:
        parts.append("<h3>what limits each segment</h3>" + grid_table(
            ["move", "from [s]", "to [s]", "limited by"],
            [[n if n is not None else i, fmt(seg["start_s"], 4), fmt(seg["end_s"], 4),
              describe(seg.get("share") or {}, closest=seg.get("closest"))]
             for i, (n, seg) in enumerate(zip(names, segs))]))
    for w in s.get("warnings") or []:
        parts.append(f'<p class="note">warning: {esc(w)}</p>')
    return "".join(parts)


def _refinement_notes(rounds: list) -> list[str]:
    """A paragraph per mesh refinement round (``ocp.app.refine``): which move, why, how."""
    out = []
    for r in rounds if isinstance(rounds, list) else []:
        moves = r.get("moves") if isinstance(r, dict) else None
        for m in moves if isinstance(moves, list) else []:
            if not isinstance(m, dict):
                continue
            out.append(
                f'<p class="note">mesh refined: {esc(m.get("name"))} '
                f'{esc(m.get("intervals_before"))} &rarr; {esc(m.get("intervals_after"))} '
                f'intervals (its OCP passed {esc(m.get("joint"))}\'s position limit by '
                f'{esc(fmt(m.get("past_limit"), 3))} between its nodes; the table may lift '
                f'{esc(fmt(m.get("lift_limit"), 3))}): {esc(r.get("status"))}</p>')
    return out


def job_report_html(directory) -> str:
    """The report page of a job folder (see the module docstring)."""
    f = load_job_folder(directory)
    s = f.summary
    intervals, share, where = limiting_of(f)
    title = f"cycleopt job {s.get('job', f.path.name)}"
    body = [f"<h1>{esc(title)}</h1>",
            # no folder path: a run writes its result in a staging folder that is then swapped
            # in, and a page rewritten later (cycleopt report) must be the same page
            '<p class="note">written from the job folder\'s files '
            "(summary.json, setpoints, retimed.npz, ocp.npz); zoom, pan and hover in every "
            "plot, double-click to reset.</p>",
            "<h2>Summary</h2>", _summary_section(f, share, where)]
    if s.get("compare"):
        body += ["<h2>Compare</h2>", figure_div(compare_figure(s["compare"]),
                                                 "plot-summary-compare")]
    if s.get("moves"):
        body += ["<h2>Work cycle</h2>", figure_div(moves_figure(s["moves"]), "plot-moves")]
    if f.table is not None:
        body += ["<h2>Setpoint table over the OCP solution</h2>",
                 '<p class="note">table solid, OCP solution dashed, limits dotted (the job\'s '
                 "scaled limits); a long series is decimated to the minimum and maximum of "
                 "each of its bins (peaks kept). The band at the bottom shows where each limit binds "
                 "(within 1 %)."
                 + (" A work cycle's OCP is drawn with the dwells at rest (the OCP itself "
                    "has none; its own time is ocp_cycle_time_s)." if s.get("moves") else "")
                 + "</p>",
                 figure_div(table_figure(f, intervals), "plot-table")]
        if f.robot is not None:
            body += ["<h2>Gripper path and arm</h2>",
                     '<p class="note">the arm drawn through its joint frame origins; play, '
                     "pause or drag the slider to move through the table.</p>",
                     figure_div(path_figure(f), "plot-3d")]
        else:
            body.append('<p class="note">no retimed.npz: the robot is not stored, so no 3-D '
                        "view.</p>")
    return page(title, "".join(body))
