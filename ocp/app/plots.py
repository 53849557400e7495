"""PNG figures of a job and of a study (DESIGN.md, "Outputs of solve": ``plots/``).

``write_job_plots(out_dir, robot, ocp_traj, final_traj, effort_scale=, law_points=, title=)``
writes into ``out_dir/plots/``:

- ``joint_positions.png``: revolute joints [rad] in one panel, prismatic joints [m] in another
  (the paper's Fig. 3, rotation angles, and Fig. 4, arm extension);
- ``joint_velocities.png``, ``joint_accelerations.png``, ``joint_jerks.png``, ``efforts.png``:
  one subplot per joint with the dotted limits (velocity; acceleration and jerk where finite;
  ``±effort · effort_scale`` and, where the robot sets ``effort_at_max_velocity``, the
  speed-dependent torque bound along the executable profile). Jerks are finite differences of the
  accelerations;
- ``gripper_xyz.png``: tool x, y, z over time (the paper's Fig. 6);
- ``gripper_path_3d.png``: the 3-D tool path with start/target markers and the law points dashed
  (the paper's Fig. 7).

Every figure shows the executable profile (``final_traj``) solid and, when given, the OCP
solution (``ocp_traj``) thin dashed with markers at its nodes. Efforts missing from a trajectory
(``effort is None``) are computed with ``robot.inverse_dynamics``.

``write_bar_chart(path, labels, values, title, ylabel)``: one bar per label (e.g. cycle time per
strategy); a missing / non-finite value is drawn as a hatched "failed" marker.

``write_study_plots(out_dir, rows, axes, heatmap=None)`` writes into ``out_dir/plots/``:
``cycle_time_vs_<axis>.png`` per swept axis (failed cases marked), ``cycle_time_heatmap.png``
when the rows carry the two numeric ``heatmap`` columns (default ``target_x`` and ``target_y``;
a study over a workspace plane passes its in-plane coordinates), and ``solve_time_hist.png``.

matplotlib is imported inside the functions (the Agg backend, only the object-oriented
``Figure`` API: no pyplot state, so nothing is left open and concurrent threads do not share
figures). Every PNG is written to a temporary name in the same directory and renamed with
``os.replace``, so a reader never sees half a file.
"""

from __future__ import annotations

import logging
import math
import os
import re
import struct
import sys
import threading
import warnings
import zlib
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ocp.profile.trajectory import Trajectory

log = logging.getLogger(__name__)

PLOTS_DIR = "plots"
DPI = 110
FINAL_LABEL = "executable profile"
OCP_LABEL = "OCP solution (nodes)"
LIMIT_LABEL = "limit"
MAX_NODE_MARKERS = 400  # above this many OCP nodes, draw the dashed line only
#: The plot workers' niceness: they import matplotlib while the job solves and draw while it
#: writes report.html; the job itself gets the processor first (on 2 cores, three processes).
WORKER_NICE = 10
#: matplotlib settings every figure is drawn with (``_render_png``): glyphs unhinted, 13 % of
#: a job figure's drawing time (FreeType's autohinter on every text, every draw) for text
#: that looks the same at 110 dpi (results/bench/process.md, session 11)
DRAW_RC = {"text.hinting": "none"}
#: rc_context changes matplotlib's global settings: one draw at a time in this process, so
#: that two threads' contexts never interleave (and leave the settings changed)
_DRAW_LOCK = threading.Lock()


# ------------------------------------------------------------------------------------------------
# matplotlib plumbing
# ------------------------------------------------------------------------------------------------
def _mpl():
    """Import matplotlib with the Agg backend; returns (Figure, canvas class): the Agg canvas
    that draws plain text a string at a time (``ocp.app.agg_text``)."""
    import matplotlib

    if "matplotlib.pyplot" not in sys.modules:
        # Switching the backend after pyplot is imported would close the caller's figures;
        # the Figure / FigureCanvasAgg pair below renders without any backend anyway.
        matplotlib.use("Agg")
    from matplotlib.figure import Figure

    from ocp.app.agg_text import text_canvas_class

    return Figure, text_canvas_class()


def _new_figure(figsize, layout: str | None = "constrained") -> Any:
    """A Figure on an Agg canvas. The job figures pass ``layout=None`` and place their axes
    with fixed margins (``_fixed_margins``): constrained layout measured every text twice and
    was 40 % of their drawing time."""
    Figure, Canvas = _mpl()
    fig = Figure(figsize=figsize, layout=layout)
    Canvas(fig)
    return fig


def _fixed_margins(fig, top_in: float = 0.75, hspace: float = 0.35, wspace: float = 0.22,
                   right_in: float = 0.2):
    """Margins in inches (two-line suptitle on top, tick labels left and below)."""
    w, h = fig.get_size_inches()
    fig.subplots_adjust(left=0.75 / w, right=1 - right_in / w, bottom=0.5 / h,
                        top=1 - top_in / h, hspace=hspace, wspace=wspace)


def _figure_legend(fig, ax) -> None:
    """One legend for the figure (every subplot has the same styles), in the top left corner
    beside the title, off the data (``loc="best"`` per subplot searched every data point)."""
    handles, labels = ax.get_legend_handles_labels()
    if handles:
        fig.legend(handles, labels, loc="upper left", bbox_to_anchor=(0.005, 0.998),
                   fontsize=7, ncol=1, frameon=False)


#: A work cycle's marks for the job figures being drawn (``draw_job_plots`` sets them from
#: ``job_plot_data(marks=...)``): move boundaries on every time axis, vias (with their
#: tolerance zones) in the 3-D path. Drawn just before a figure is saved and removed after,
#: because the per-joint figures reuse their axes.
_MARKS: dict = {}


def _apply_marks(fig) -> list:
    added = []
    for ax in fig.axes:
        if getattr(ax, "name", "") == "3d":
            for via in _MARKS.get("vias", ()):
                added += _via_zone(ax, np.asarray(via["point"], float), float(via["tolerance"]))
            continue
        for k, (t, name) in enumerate(_MARKS.get("boundaries", ())):
            added.append(ax.axvline(t, color="0.45", lw=0.7, ls=(0, (4, 3)), zorder=0.5))
            if ax is fig.axes[0]:
                added.append(ax.text(t, 1.0, f" {name}", transform=ax.get_xaxis_transform(),
                                     fontsize=6, color="0.35", va="top", rotation=90))
    return added


def _via_zone(ax, point: np.ndarray, tolerance: float) -> list:
    """A via point, and its tolerance zone as a wire sphere."""
    out = [ax.scatter(*point, marker="D", s=22, color="C2", label="via")]
    if tolerance > 0:
        u, v = np.mgrid[0:2 * np.pi:16j, 0:np.pi:9j]
        out.append(ax.plot_wireframe(point[0] + tolerance * np.cos(u) * np.sin(v),
                                     point[1] + tolerance * np.sin(u) * np.sin(v),
                                     point[2] + tolerance * np.cos(v), color="C2", lw=0.4,
                                     alpha=0.6))
    return out


def _save(fig, path: Path) -> Path:
    """Render ``fig`` to ``path`` atomically (temporary name in the same directory, rename)."""
    path = Path(path)
    tmp = path.with_name(f".{path.name}.{os.getpid()}.{threading.get_ident()}.tmp")
    marks = _apply_marks(fig)
    try:
        tmp.write_bytes(_render_png(fig))
        os.replace(tmp, path)
    finally:
        for artist in marks:
            artist.remove()
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
    return path


def _render_png(fig) -> bytes:
    """Draw ``fig`` at ``DPI``, as an RGB PNG: what ``savefig(dpi=DPI)`` writes (the same
    draw, no tight bounding box), without the alpha channel it would encode (a quarter of the
    bytes to compress)."""
    import matplotlib

    with _DRAW_LOCK, matplotlib.rc_context(DRAW_RC):
        fig.set_dpi(DPI)
        fig.canvas.draw()
    rgba = np.asarray(fig.canvas.buffer_rgba())
    return png_bytes(rgba[..., :3], DPI)


#: zlib level of the PNGs: 1 is 40 % of the encoding time of the default 6 (10 ms against 26
#: ms for the efforts figure), files 16 % larger
PNG_LEVEL = 1


def png_bytes(rgb: np.ndarray, dpi: float | None = None) -> bytes:
    """An 8-bit RGB PNG of ``rgb`` (height, width, 3), rows unfiltered. Pillow's encoder tries
    the five row filters on every row and keeps the best: 2-3x the encoding time (20-30 ms a
    job figure, a tenth of drawing it) for files ~8 % smaller (results/bench/process.md,
    session 15)."""
    rgb = np.asarray(rgb)
    if rgb.dtype != np.uint8 or rgb.ndim != 3 or rgb.shape[2] != 3:
        raise ValueError(f"png_bytes takes (height, width, 3) uint8, not {rgb.dtype} "
                         f"{rgb.shape}")
    h, w, _ = rgb.shape
    rows = np.empty((h, 3 * w + 1), np.uint8)
    rows[:, 0] = 0  # filter type None
    pixels = rows[:, 1:].reshape(h, w, 3)
    for k in range(3):  # a channel at a time: 1 ms, not numpy's 6 ms for 3-byte items
        pixels[..., k] = rgb[..., k]

    def chunk(kind: bytes, body: bytes) -> bytes:
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body)))

    out = [b"\x89PNG\r\n\x1a\n", chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))]
    if dpi:
        per_m = round(dpi / 0.0254)
        out.append(chunk(b"pHYs", struct.pack(">IIB", per_m, per_m, 1)))
    out += [chunk(b"IDAT", zlib.compress(rows, PNG_LEVEL)), chunk(b"IEND", b"")]
    return b"".join(out)


def _panel_title(ax, text: str) -> None:
    """A subplot's title inside its top left corner (``set_title`` re-measures every tick label
    of the figure to place itself: a quarter of the job figures' drawing time)."""
    ax.text(0.01, 0.97, text, transform=ax.transAxes, fontsize=8.5, va="top", ha="left",
            bbox={"boxstyle": "square,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.7})


def _safe_name(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", str(text)).strip("_") or "axis"


def _suptitle(fig, what: str, title: str, final: Trajectory, ocp: Trajectory | None):
    head = f"{title}: {what}" if title else what
    times = f"executable T = {final.duration:.4g} s"
    if ocp is not None:
        times += f", OCP T = {ocp.duration:.4g} s"
    fig.suptitle(f"{head}\n{times}", fontsize=10)


def _joint_grid(fig, n: int):
    ncols = 2 if n > 3 else 1
    nrows = math.ceil(n / ncols)
    axs = np.atleast_1d(fig.subplots(nrows, ncols, sharex=True, squeeze=False)).ravel()
    for ax in axs[n:]:
        ax.set_visible(False)
    # x labels on the bottom visible axis of every column
    for c in range(ncols):
        col = [axs[r * ncols + c] for r in range(nrows) if r * ncols + c < n]
        for ax in col[:-1]:
            _no_xlabel(ax)
        if col:
            _time_label(col[-1])
            col[-1].xaxis.set_tick_params(labelbottom=True)
    return axs[:n]


def _no_xlabel(ax) -> None:
    """An axes without an x label (above another on the same time axis): its empty label
    fixed in place, or matplotlib measures the axis' spine and ticks at every draw to place
    it (8 % of a per-joint figure's drawing time)."""
    ax.xaxis.set_label_coords(0.5, 0.0)


def _time_label(ax) -> None:
    """"t [s]" a fixed 22 points below the axes (under one line of tick digits): placed by
    matplotlib, a shared x axis measures every sibling's tick labels at every draw (5 % of a
    job figure's drawing time)."""
    from matplotlib.transforms import offset_copy

    ax.set_xlabel("t [s]")
    ax.xaxis.set_label_coords(0.5, 0.0, transform=offset_copy(ax.transAxes, ax.figure,
                                                              y=-22.0, units="points"))


def _ocp_style(n_nodes: int) -> dict:
    style = {"ls": "--", "lw": 0.9, "alpha": 0.8}
    if n_nodes <= MAX_NODE_MARKERS:
        style.update(marker="o", ms=2.5)
    return style


def _color(i: int) -> str:
    return f"C{i % 10}"


# ------------------------------------------------------------------------------------------------
# derived quantities
# ------------------------------------------------------------------------------------------------
def _finite_jerk(traj: Trajectory) -> tuple[np.ndarray, np.ndarray]:
    """Forward differences of the accelerations at interval midpoints; zero-length intervals
    (repeated phase-boundary nodes) are dropped. Returns (t_mid (M,), jerk (M, n))."""
    t = traj.time
    dt = np.diff(t)
    keep = dt > 1e-12
    if t.size < 2 or not np.any(keep):
        return np.zeros(0), np.zeros((0, traj.n_dof))
    jerk = np.diff(traj.acceleration, axis=0)[keep] / dt[keep, None]
    return 0.5 * (t[:-1] + t[1:])[keep], jerk


def _effort(robot, traj: Trajectory) -> tuple[np.ndarray, bool]:
    """(effort (N, n), computed?) — the stored effort, else inverse dynamics."""
    if traj.effort is not None and np.shape(traj.effort) == traj.position.shape:
        return np.asarray(traj.effort, float), False
    return np.atleast_2d(robot.inverse_dynamics(traj.position, traj.velocity,
                                                traj.acceleration)), True


def _tool(robot, traj: Trajectory) -> np.ndarray:
    return np.atleast_2d(np.asarray(robot.tool_position(traj.position), float))


def _torque_speed_bound(robot, qd: np.ndarray, effort_scale: float) -> np.ndarray | None:
    """tau_max - k |qd| along the profile (N, n), NaN where no torque-speed limit is set."""
    lim = robot.limits
    tv = np.asarray(getattr(lim, "effort_at_max_velocity", np.full(robot.n_dof, np.nan)), float)
    if not np.any(np.isfinite(tv)):
        return None
    base = np.asarray(lim.effort, float) * effort_scale
    k = (base - tv * effort_scale) / np.asarray(lim.velocity, float)
    return np.where(np.isfinite(k), base - k * np.abs(qd), np.nan)


# ------------------------------------------------------------------------------------------------
# job figures
# ------------------------------------------------------------------------------------------------
def _joint_figure(n: int, grids: dict | None):
    """The per-joint Figure and its axes: new, or the one of ``grids`` emptied of its data
    (creating the axes and their tick artists is a third of such a figure's drawing time, so
    the four per-joint figures of a job share one)."""
    if grids is not None and n in grids:
        fig, axs = grids[n]
        for ax in axs:
            for art in [*ax.lines, *ax.texts, *ax.collections]:
                art.remove()
            ax.relim()
            ax.set_autoscaley_on(True)
            ax.set_autoscalex_on(True)
        for leg in list(fig.legends):
            leg.remove()
        return fig, axs
    fig = _new_figure((11.0, 1.0 + 2.0 * math.ceil(n / (2 if n > 3 else 1))), layout=None)
    _fixed_margins(fig, hspace=0.45)
    axs = _joint_grid(fig, n)
    if grids is not None:
        grids[n] = (fig, axs)
    return fig, axs


def _limit_lines(ax, lim: float) -> None:
    """The dotted ±limit lines across the whole axes: one Line2D in the axes' x and the data's
    y (what two ``axhline`` draw; each ``axhline`` is ~2 ms of autoscaling, 12 per figure)."""
    from matplotlib.lines import Line2D

    ax.add_artist(Line2D([0.0, 1.0, np.nan, 0.0, 1.0], [lim, lim, np.nan, -lim, -lim], ls=":",
                         color="k", lw=1.1, label=f"±{LIMIT_LABEL}",
                         transform=ax.get_yaxis_transform()))
    # the y range covers ±lim exactly (a transformed path would carry the view's rounding)
    ax.update_datalim([(0.0, -lim), (0.0, lim)], updatex=False)


def _per_joint_figure(robot, final, ocp, what, unit_of, series_final, series_ocp, limits,
                      title, path, extra=None, clip_ocp=False, grids=None):
    """One subplot per joint: final solid, OCP dashed + nodes, ± limits dotted; one legend
    (the styles are the same in every subplot), each subplot's limit in its y label."""
    n = robot.n_dof
    fig, axs = _joint_figure(n, grids)
    tf, yf = series_final
    for i, ax in enumerate(axs):
        ax.plot(tf, yf[:, i], "-", color=_color(i), lw=1.6, label=FINAL_LABEL)
        lim = limits[i] if limits is not None else np.inf
        note = ""
        if series_ocp is not None and series_ocp[0].size:
            to, yo = series_ocp
            if clip_ocp:
                span = max(float(np.max(np.abs(yf[:, i]), initial=0.0)),
                           float(lim) if np.isfinite(lim) else 0.0)
                if span > 0:
                    off = int(np.sum(np.abs(yo[:, i]) > 1.25 * span))
                    if off:
                        ax.set_ylim(-1.25 * span, 1.25 * span)
                        note = f", OCP: {off} off scale"
            ax.plot(to, yo[:, i], color="0.25", **_ocp_style(to.size), label=OCP_LABEL)
        if np.isfinite(lim):
            _limit_lines(ax, lim)
            note = f", limit ±{lim:.4g}" + note
        if extra is not None:
            extra(ax, i)
        ax.set_ylabel(f"[{unit_of(i)}]")
        kind = "revolute" if robot.is_revolute[i] else "prismatic"
        _panel_title(ax, f"{robot.joint_names[i]} ({kind}{note})")
        ax.grid(True, alpha=0.3)
        ax.locator_params(axis="y", nbins=4)
        ax.autoscale_view()
    _figure_legend(fig, axs[0])
    _suptitle(fig, what, title, final, ocp)
    return _save(fig, path)


def _positions_figure(robot, final, ocp, title, path):
    rev = np.flatnonzero(robot.is_revolute)
    pri = np.flatnonzero(~robot.is_revolute)
    groups = [(idx, unit, name) for idx, unit, name in
              ((rev, "rad", "rotation angles (revolute joints)"),
               (pri, "m", "extension (prismatic joints)")) if idx.size]
    fig, axs = _ready_or_new(("joint_positions", len(groups)),
                             lambda: _positions_axes(len(groups)))
    style = _ocp_style(ocp.time.size) if ocp is not None else {}
    for ax, (idx, unit, name) in zip(axs, groups):
        for i in idx:
            ax.plot(final.time, final.position[:, i], "-", color=_color(i), lw=1.6,
                    label=f"{robot.joint_names[i]}")
            if ocp is not None:
                ax.plot(ocp.time, ocp.position[:, i], color=_color(i), **style)
        if ocp is not None:  # one style legend entry for the OCP
            ax.plot([], [], color="0.3", **style, label=OCP_LABEL)
        ax.plot([], [], "-", color="0.3", lw=1.6, label=f"{FINAL_LABEL} (solid)")
        ax.set_ylabel(f"position [{unit}]")
        _panel_title(ax, name)
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))  # beside the axes
    _time_label(axs[-1])
    _suptitle(fig, "joint positions", title, final, ocp)
    return _save(fig, path)


def _positions_axes(n_panels: int):
    fig = _new_figure((11.5, 1.2 + 3.4 * n_panels), layout=None)
    _fixed_margins(fig, right_in=1.9)
    axs = np.atleast_1d(fig.subplots(n_panels, 1, sharex=True, squeeze=False)).ravel()
    for ax in axs[:-1]:
        _no_xlabel(ax)
    return fig, axs


def _position_panels(revolute) -> int:
    """How many panels the positions figure has: revolute joints, prismatic joints."""
    revolute = np.asarray(revolute, bool)
    return int(revolute.any()) + int((~revolute).any())


def _xyz_axes():
    fig = _new_figure((10.0, 8.0), layout=None)
    _fixed_margins(fig)
    axs = fig.subplots(3, 1, sharex=True)
    for ax in axs[:-1]:
        _no_xlabel(ax)
    return fig, axs


def _gripper_xyz_figure(p_final, final, p_ocp, ocp, title, path):
    fig, axs = _ready_or_new(("gripper_xyz",), _xyz_axes)
    style = _ocp_style(ocp.time.size) if ocp is not None else {}
    for k, (ax, name) in enumerate(zip(axs, "xyz")):
        ax.plot(final.time, p_final[:, k], "-", color=_color(k), lw=1.6, label=FINAL_LABEL)
        if p_ocp is not None:
            ax.plot(ocp.time, p_ocp[:, k], color="0.25", **style, label=OCP_LABEL)
        ax.set_ylabel(f"{name} [m]")
        _panel_title(ax, f"gripper {name}")
        ax.grid(True, alpha=0.3)
    _figure_legend(fig, axs[0])
    _time_label(axs[-1])
    _suptitle(fig, "gripper coordinates (base frame)", title, final, ocp)
    return _save(fig, path)


def _path_axes():
    import mpl_toolkits.mplot3d  # noqa: F401  (registers the 3-D projection)

    fig = _new_figure((8.5, 7.5), layout=None)
    fig.subplots_adjust(left=0.02, right=0.98, bottom=0.02, top=0.9)
    return fig, fig.add_subplot(projection="3d")


def _gripper_path_figure(p_final, final, p_ocp, ocp, law_points, title, path):
    fig, ax = _ready_or_new(("gripper_path_3d",), _path_axes)
    ax.plot(p_final[:, 0], p_final[:, 1], p_final[:, 2], "-", color="C0", lw=1.8,
            label=FINAL_LABEL)
    pts = [p_final]
    if p_ocp is not None:
        ax.plot(p_ocp[:, 0], p_ocp[:, 1], p_ocp[:, 2], color="0.3",
                **_ocp_style(ocp.time.size), label=OCP_LABEL)
        pts.append(p_ocp)
    if law_points is not None:
        lp = np.atleast_2d(np.asarray(law_points, float))
        if lp.size and lp.shape[1] == 3:
            ax.plot(lp[:, 0], lp[:, 1], lp[:, 2], "--", color="C3", lw=1.2, marker="s", ms=4,
                    label="law points")
            pts.append(lp)
    ax.scatter(*p_final[0], color="tab:green", marker="o", s=60, depthshade=False,
               label="start", zorder=5)
    ax.scatter(*p_final[-1], color="tab:red", marker="*", s=140, depthshade=False,
               label="target", zorder=5)
    ax.scatter(0.0, 0.0, 0.0, color="k", marker="^", s=30, depthshade=False, label="base origin")
    pts.append(np.zeros((1, 3)))
    allp = np.vstack(pts)
    lo, hi = allp.min(axis=0), allp.max(axis=0)
    # equal scale on the three axes; a thin axis is widened (limits and box alike) so that the
    # box stays readable
    span = 1.1 * np.maximum(hi - lo, 0.4 * max(float(np.max(hi - lo)), 1e-3))
    mid = 0.5 * (lo + hi)
    for setter, m, s in zip((ax.set_xlim, ax.set_ylim, ax.set_zlim), mid, span):
        setter(m - 0.5 * s, m + 0.5 * s)
    ax.set_box_aspect(tuple(span), zoom=0.85)
    # shadow of the executable path on the floor of the box, for depth
    ax.plot(p_final[:, 0], p_final[:, 1], np.full(len(p_final), mid[2] - 0.5 * span[2]), "-",
            color="0.6", lw=0.8, alpha=0.7, label="floor projection")
    from matplotlib.ticker import MaxNLocator

    for axis in (ax.xaxis, ax.yaxis, ax.zaxis):
        axis.set_major_locator(MaxNLocator(5))
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=7, loc="upper left")
    _suptitle(fig, "gripper path", title, final, ocp)
    return _save(fig, path)


@dataclass(frozen=True)
class _JointInfo:
    """What the job figures need of a robot, as plain data (it crosses to a worker process)."""

    name: str
    n_dof: int
    joint_names: tuple
    is_revolute: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    effort: np.ndarray

    def unit(self, i: int) -> str:
        return "rad" if self.is_revolute[i] else "m"

    def effort_unit(self, i: int) -> str:
        return "N m" if self.is_revolute[i] else "N"


#: The job figures, in the order they are drawn; ``JOB_FIGURE_GROUPS`` splits them between
#: three processes (on two cores the seven figures, ~0.13 s each, split 4 to 3 between two;
#: three share the processors evenly: results/bench/process.md, session 7).
JOB_FIGURES = ("joint_positions", "joint_velocities", "joint_accelerations", "joint_jerks",
               "efforts", "gripper_xyz", "gripper_path_3d")
JOB_FIGURE_GROUPS = (("joint_velocities", "joint_accelerations"), ("efforts", "joint_jerks"),
                     ("joint_positions", "gripper_xyz", "gripper_path_3d"))


def _plain(traj: Trajectory | None) -> Trajectory | None:
    """The samples of a trajectory without its interpolant (which may hold CasADi objects)."""
    if traj is None:
        return None
    return Trajectory(np.asarray(traj.time, float), np.asarray(traj.position, float),
                      np.asarray(traj.velocity, float), np.asarray(traj.acceleration, float),
                      None if traj.effort is None else np.asarray(traj.effort, float),
                      label=traj.label)


def job_plot_data(robot, ocp_traj: Trajectory | None, final_traj: Trajectory, *,
                  effort_scale: float = 1.0, law_points: np.ndarray | None = None,
                  title: str = "", marks: dict | None = None) -> dict:
    """Everything the job figures show, as numpy arrays and strings (no robot, no CasADi):
    efforts (stored, else inverse dynamics), gripper points, limits. ``draw_job_plots`` takes
    it, in this process or another one."""
    n = robot.n_dof
    for name, tr in (("final_traj", final_traj), ("ocp_traj", ocp_traj)):
        if tr is not None and tr.n_dof != n:
            raise ValueError(f"{name} has {tr.n_dof} joints, robot {robot.name!r} has {n}")
    lim = robot.limits
    info = _JointInfo(robot.name, n, tuple(robot.joint_names),
                      np.asarray(robot.is_revolute, bool), np.asarray(lim.velocity, float),
                      np.asarray(lim.acceleration, float), np.asarray(lim.jerk, float),
                      np.asarray(lim.effort, float))
    tau_f, computed_f = _effort(robot, final_traj)
    return {"info": info, "final": _plain(final_traj), "ocp": _plain(ocp_traj),
            "tau_final": tau_f, "tau_final_computed": computed_f,
            "tau_ocp": _effort(robot, ocp_traj)[0] if ocp_traj is not None else None,
            "speed_bound": _torque_speed_bound(robot, final_traj.velocity, effort_scale),
            "p_final": _tool(robot, final_traj),
            "p_ocp": _tool(robot, ocp_traj) if ocp_traj is not None else None,
            "law_points": None if law_points is None else np.asarray(law_points, float),
            "effort_scale": float(effort_scale), "title": str(title),
            "marks": dict(marks or {})}


def draw_job_plots(out_dir: Path, data: dict, names=JOB_FIGURES) -> list[Path]:
    """Draw the job figures ``names`` (of ``JOB_FIGURES``) of ``job_plot_data`` into
    ``out_dir/plots`` (created); returns the written paths."""
    plots = Path(out_dir) / PLOTS_DIR
    plots.mkdir(parents=True, exist_ok=True)
    _MARKS.clear()
    _MARKS.update(data.get("marks") or {})
    robot, final, ocp, title = data["info"], data["final"], data["ocp"], data["title"]
    rate_unit = {1: "/s", 2: "/s²", 3: "/s³"}

    def unit(order):
        return lambda i: f"{robot.unit(i)}{rate_unit[order]}"

    def ocp_series(field):
        return None if ocp is None else (ocp.time, getattr(ocp, field))

    bound = data["speed_bound"]
    grids: dict = _GRIDS if _GRIDS is not None else {}  # the per-joint figures share one

    def speed_bound(ax, i):
        if bound is not None and np.any(np.isfinite(bound[:, i])):
            ax.plot(final.time, bound[:, i], ":", color="C3", lw=1.0,
                    label="torque-speed bound")
            ax.plot(final.time, -bound[:, i], ":", color="C3", lw=1.0)

    effort_what = f"joint efforts, limits ±effort × {data['effort_scale']:g}"
    if data["tau_final_computed"]:
        effort_what += " (executable effort from inverse dynamics)"
    draw = {
        "joint_positions": lambda path: _positions_figure(robot, final, ocp, title, path),
        "joint_velocities": lambda path: _per_joint_figure(
            robot, final, ocp, "joint velocities", unit(1), (final.time, final.velocity),
            ocp_series("velocity"), robot.velocity, title, path, grids=grids),
        "joint_accelerations": lambda path: _per_joint_figure(
            robot, final, ocp, "joint accelerations", unit(2),
            (final.time, final.acceleration), ocp_series("acceleration"), robot.acceleration,
            title, path, grids=grids),
        "joint_jerks": lambda path: _per_joint_figure(
            robot, final, ocp, "joint jerks (finite differences of acceleration)", unit(3),
            _finite_jerk(final), _finite_jerk(ocp) if ocp is not None else None, robot.jerk,
            title, path, clip_ocp=True, grids=grids),
        "efforts": lambda path: _per_joint_figure(
            robot, final, ocp, effort_what, robot.effort_unit, (final.time, data["tau_final"]),
            (ocp.time, data["tau_ocp"]) if ocp is not None else None,
            robot.effort * data["effort_scale"], title, path, extra=speed_bound, grids=grids),
        "gripper_xyz": lambda path: _gripper_xyz_figure(data["p_final"], final, data["p_ocp"],
                                                        ocp, title, path),
        "gripper_path_3d": lambda path: _gripper_path_figure(
            data["p_final"], final, data["p_ocp"], ocp, data["law_points"], title, path),
    }
    written = [draw[name](plots / f"{name}.png") for name in names]
    log.debug("wrote %d job plots to %s", len(written), plots)
    return written


def write_job_plots(out_dir: Path, robot, ocp_traj: Trajectory | None, final_traj: Trajectory,
                    *, effort_scale: float = 1.0, law_points: np.ndarray | None = None,
                    title: str = "") -> list[Path]:
    """Write the job figures into ``out_dir/plots`` (created) in this process; returns the
    written paths.

    ``final_traj`` is the executable profile (solid), ``ocp_traj`` the OCP solution (dashed, nodes
    marked) or None; ``law_points`` (M, 3) [m] the gripper law's points, drawn dashed in the 3-D
    path. Limits are the robot's (efforts times ``effort_scale``).
    """
    data = job_plot_data(robot, ocp_traj, final_traj, effort_scale=effort_scale,
                         law_points=law_points, title=title)
    return draw_job_plots(out_dir, data)


# ------------------------------------------------------------------------------------------------
# job figures in worker processes (off the command's critical path)
# ------------------------------------------------------------------------------------------------
#: In a plot worker process: the per-joint Figures kept from one job figure to the next, made
#: (``_prepare``) before the job's data arrives. None in any other process: a fresh grid per
#: ``draw_job_plots`` call, so that threads never share a Figure.
_GRIDS: dict | None = None
#: In a plot worker process: the other figures made (``_prepare``) before the job's data
#: arrives, by key, each taken (``_ready_or_new``) by the one figure it was made for.
_READY: dict | None = None
#: The job figures with one subplot per joint (they share one Figure, ``_joint_figure``).
PER_JOINT_FIGURES = ("joint_velocities", "joint_accelerations", "joint_jerks", "efforts")


def _ready_or_new(key: tuple, build):
    """The (figure, axes) made in advance for ``key`` in this plot worker, else ``build()``."""
    if _READY is not None and key in _READY:
        return _READY.pop(key)
    return build()


def _worker_main(conns, groups, shape, parent_pid=None, inherited=()) -> None:
    """A plot worker process for one or more groups of figures, one connection each. It imports
    matplotlib at once (while the job still solves), makes every group's figures (with more
    than one group: ``_lead``, as soon as it knows the robot's shape) and then, with fork,
    forks one process per further group: they share that import (0.4-0.5 s of CPU each, issue
    13) and those figures. Each process draws what its connection sends: ``(out_dir, data,
    names)`` -> ``("ok", [paths], [warnings as text])`` or ``("error", text)``; ``None`` or a
    closed connection ends it.

    ``shape``: the robot's ``{"prepare": n_dof, "revolute": [...]}`` if known now (else a
    later message brings it). ``inherited``: the job's own ends of these connections, which a
    forked process holds copies of; closed first, so that the job's end, whenever it comes,
    closes them for good."""
    import signal

    # a terminal's Ctrl-C reaches the whole process group: the job answers it (one line,
    # exit 130) and ends its workers; they must not die on it with a traceback of their own
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    for conn in inherited:
        conn.close()
    _die_with(parent_pid)
    try:
        os.nice(WORKER_NICE)
    except (AttributeError, OSError):  # (no nice on this platform)
        pass
    try:
        _import_matplotlib()
    except ImportError:
        return
    pending, shape, firsts, prepared = _lead(conns, groups, shape)
    forked = []
    leader = os.getpid()
    while len(pending) > 1:
        conn, group = pending.pop()
        try:
            pid = os.fork()
        except OSError:  # no process to spare: this one draws that group too, afterwards
            pending.append((conn, group))
            break
        if pid == 0:  # the new process serves this connection only
            code = 1
            try:
                _die_with(leader)
                _serve(conn, group, shape, firsts.get(id(conn), _UNREAD), prepared)
                code = 0
            finally:
                os._exit(code)
        forked.append(pid)
        conn.close()
    if forked:
        _end_forks_with_this_process(forked)
    for conn, group in pending:
        _serve(conn, group, shape, firsts.get(id(conn), _UNREAD), prepared)
    for pid in forked:
        try:
            os.waitpid(pid, 0)
        except ChildProcessError:
            pass


#: no message read yet from a connection (``_serve``)
_UNREAD = object()


def _lead(conns, groups, shape):
    """What a worker of several groups does before it forks: learn the robot's shape, drop the
    connections stopped already (the job failed, or draws no figures) and make every remaining
    group's figures. Returns ([(conn, group) to serve], shape, {id(conn): a message read},
    prepared?)."""
    pending = list(zip(conns, groups))
    if len(pending) < 2:
        return pending, shape, {}, False
    shape, firsts = _shape_for_all(conns, shape)
    for conn, _ in pending:
        if firsts.get(id(conn), _UNREAD) is None:
            conn.close()
    pending = [(c, g) for c, g in pending if not c.closed]
    if pending:
        _prepare_all([g for _, g in pending], shape)
    return pending, shape, firsts, bool(pending)


def _shape_for_all(conns, shape) -> tuple[dict | None, dict]:
    """The robot's shape, for a leader that prepares every group's figures before it forks:
    ``shape`` if given, else the first message of the connections as they come, until one is
    the shape (``prepare_plot_workers`` sends it to each), a job's data arrives (nothing to
    prepare then: the figures are drawn now) or every connection has spoken. Returns (shape,
    {id(conn): a first message that was not a shape, left for ``_serve``}); a connection not
    read is read by its ``_serve``."""
    from multiprocessing.connection import wait

    firsts = {}
    unread = list(conns)
    while shape is None and unread and not any(isinstance(m, tuple) for m in firsts.values()):
        for conn in wait(unread):
            unread.remove(conn)
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                msg = None
            if isinstance(msg, dict) and msg.get("prepare"):
                shape = shape or msg
            else:
                firsts[id(conn)] = msg
    return shape, firsts


def _prepare_all(groups, shape) -> None:
    """Every group's figures, made in this process before it forks: the per-joint grid that two
    groups use is made once (0.17 s of CPU), not once in each of their processes, while the job
    still computes its table (results/bench/process.md, session 16)."""
    global _GRIDS, _READY
    _GRIDS, _READY = {}, {}
    if shape and shape.get("prepare"):
        for group in groups:
            try:
                _prepare(group, int(shape["prepare"]), shape.get("revolute"))
            except Exception as exc:  # noqa: BLE001 - that group makes its figures at the draw
                log.info("figures of %s not made in advance: %s", ", ".join(group), exc)


def _die_with(parent_pid) -> None:
    """Linux: this process is killed when ``parent_pid``, the process that started it, ends,
    even by SIGKILL, which runs no exit handler: a plot worker never outlives its job."""
    if parent_pid is None:
        return
    try:
        import ctypes
        import signal

        ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
    except (OSError, AttributeError):  # not Linux: the closed connection ends it instead
        return
    if os.getppid() != parent_pid:  # it ended before the request took effect
        os._exit(1)


def _end_forks_with_this_process(pids) -> None:
    """A worker that is terminated (``multiprocessing`` ends daemonic workers so when the job
    is interrupted or fails) takes the processes it forked with it: none of them may go on
    writing figures into a folder the job has given up."""
    import signal

    def end(signum, frame):
        for pid in pids:
            try:
                os.kill(pid, signal.SIGKILL)
            except OSError:
                pass
        os._exit(128 + signum)

    signal.signal(signal.SIGTERM, end)


def _serve(conn, group, shape, first=_UNREAD, prepared: bool = False) -> None:
    """Prepare ``group``'s figures (for the robot ``shape``, given now or in a later
    ``{"prepare": n_dof, "revolute": [...]}`` message), then draw the one request ``conn``
    sends. ``first``: a message read already (``_shape_for_all``); ``prepared``: the figures
    were made by ``_prepare_all`` in this process or the one it was forked from (else this
    process starts with none, whatever the process it was forked from held)."""
    global _GRIDS, _READY
    if not prepared:
        _GRIDS, _READY = {}, {}
    msg = first
    while True:
        if shape and shape.get("prepare"):
            _prepare(group, int(shape["prepare"]), shape.get("revolute"))
        if msg is _UNREAD:
            try:
                msg = conn.recv()
            except (EOFError, OSError):
                return
        if not isinstance(msg, dict):
            break
        shape, msg = msg, _UNREAD
    if msg is None:
        return
    out_dir, data, names = msg
    try:
        paths, warned = _draw_recording_warnings(out_dir, data, [names])
        conn.send(("ok", [str(p) for p in paths], warned))
    except Exception as exc:  # noqa: BLE001 - reported to the parent, which raises it
        conn.send(("error", f"{type(exc).__name__}: {exc}"))
    finally:
        conn.close()


def _draw_recording_warnings(out_dir, data, groups) -> tuple[list[Path], list[str]]:
    """``draw_job_plots`` of each of ``groups``: (the written paths, the warnings it raised as
    text, for ``_report_warnings``). Only where nothing else runs meanwhile: recording
    warnings is process-wide."""
    written = []
    with warnings.catch_warnings(record=True) as caught:
        for names in groups:
            written += draw_job_plots(out_dir, data, names)
    return written, [f"{w.category.__name__}: {w.message}" for w in caught]


#: matplotlib's warning for a character its font cannot draw (once per glyph and figure)
_NO_GLYPH = re.compile(r"Glyph (\d+) \(.+\) missing from font\(s\) (.+?)\.?$")


def _report_warnings(texts) -> None:
    """The plot workers' warnings, each said once, in this process's log: the characters
    the font cannot draw in one line (matplotlib warns once per glyph, figure and worker)."""
    glyphs, fonts, others = [], set(), []
    for text in texts:
        found = _NO_GLYPH.search(text)
        if found:
            glyph = f"{chr(int(found.group(1)))} (U+{int(found.group(1)):04X})"
            if glyph not in glyphs:
                glyphs.append(glyph)
            fonts.add(found.group(2))
        elif text not in others:
            others.append(text)
    if glyphs:
        log.warning("the figures' font (%s) has no glyph for %s: drawn as empty boxes",
                    ", ".join(sorted(fonts)), ", ".join(glyphs))
    for text in others:
        log.warning("while drawing the figures: %s", text)


def _prepare(group, n: int, revolute=None) -> None:
    """``group``'s figures for a robot of ``n`` joints (``revolute``: which are, if known),
    made before the job's data arrives: their axes and tick artists, ~0.05 s a figure that the
    worker spends while the job computes its table instead of after (results/bench/process.md,
    session 15). Not drawn: a throw-away draw took 0.19 s of CPU to save 0.05 s of the first
    figure's drawing (session 11)."""
    if any(name in PER_JOINT_FIGURES for name in group) and n not in _GRIDS:
        _pretick(_joint_figure(n, _GRIDS)[0])
    builders = {"gripper_xyz": (("gripper_xyz",), _xyz_axes),
                "gripper_path_3d": (("gripper_path_3d",), _path_axes)}
    if revolute is not None and len(revolute) == n:
        panels = _position_panels(revolute)
        builders["joint_positions"] = (("joint_positions", panels),
                                       lambda: _positions_axes(panels))
    for name in group:
        key, build = builders.get(name, (None, None))
        if key is not None and key not in _READY:
            _READY[key] = build()
            _pretick(_READY[key][0])


#: tick artists made in advance per axis: what a job figure's axis usually draws (matplotlib
#: makes more at the draw if it needs them)
PRETICKS = {"x": 9, "y": 7, "z": 7}


def _pretick(fig) -> None:
    for ax in fig.axes:
        for name, count in PRETICKS.items():
            axis = getattr(ax, f"{name}axis", None)
            if axis is not None:
                axis.get_major_ticks(count)


def _import_matplotlib() -> None:
    """What a plot worker imports before anything else: matplotlib, its Agg canvas and the 3-D
    axes. No throw-away figure is drawn any more: it took first-draw costs (~0.1 s of CPU) off
    the job's figures, but on the workers' start, which the job's figures wait for now; a
    paired run of the whole command without it: -7 % wall (results/bench/process.md,
    session 16)."""
    _mpl()
    import mpl_toolkits.mplot3d  # noqa: F401


class _Process:
    """A started plot worker process and how many of its connections are still open."""

    def __init__(self, proc, n_open: int):
        self.proc, self.n_open = proc, n_open

    def release(self, wait: float = 2.0) -> None:
        """One connection closed; with the last, wait for the process (and its forks) to end,
        at most ``wait`` seconds before it is terminated."""
        self.n_open -= 1
        if self.n_open > 0:
            return
        self.proc.join(timeout=wait)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join()


class _Worker:
    """This process's end of one plot worker: the connection for one group of figures."""

    def __init__(self, conn, group, process: _Process):
        self.conn, self.group, self.process = conn, tuple(group), process

    def stop(self, wait: float = 2.0) -> None:
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.conn.close()
        self.process.release(wait)


def _shape(n_dof, revolute) -> dict | None:
    """The robot as the plot workers need it to make its figures in advance."""
    if not n_dof:
        return None
    return {"prepare": int(n_dof),
            "revolute": None if revolute is None else [bool(r) for r in revolute]}


def _start_workers(ctx, groups, shape=None) -> list[_Worker]:
    """Plot workers for ``groups``: one process that forks the others (fork start method), else
    one process per group."""
    shared = ctx.get_start_method() == "fork" and hasattr(os, "fork")
    batches = [list(groups)] if shared else [[g] for g in groups]
    workers = []
    for batch in batches:
        pairs = [ctx.Pipe() for _ in batch]
        # a forked process would hold copies of this process's ends (and of the idle workers'):
        # it closes them (a spawned one gets only what it is given)
        inherited = [p for p, _ in pairs] + [w.conn for w in _IDLE] if shared else []
        proc = ctx.Process(target=_worker_main, args=([c for _, c in pairs], batch, shape,
                                                      os.getpid(), inherited),
                           daemon=True, name="cycleopt-plots")
        proc.start()
        process = _Process(proc, len(batch))
        for (parent, child), group in zip(pairs, batch):
            child.close()
            workers.append(_Worker(parent, group, process))
    return workers


_IDLE: list[_Worker] = []


def _context():
    import multiprocessing as mp

    # fork: the worker starts in milliseconds with numpy and this module already imported;
    # where fork is unavailable (Windows, macOS default) spawn works the same, only slower
    return mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")


def prestart_plot_workers(count: int = len(JOB_FIGURE_GROUPS), n_dof: int | None = None,
                          revolute=None) -> None:
    """Start plot workers for the first ``count`` figure groups now, so that they import
    matplotlib (and, given the robot's ``n_dof`` and which joints are ``revolute``, make its
    figures' axes) while this process solves; ``start_job_plots`` uses them. Harmless if never
    used (``stop_plot_workers``, also at exit)."""
    import atexit

    if not _IDLE:
        atexit.register(stop_plot_workers)
    try:
        if not _IDLE:
            _IDLE.extend(_start_workers(_context(), JOB_FIGURE_GROUPS[:count],
                                        _shape(n_dof, revolute)))
    except OSError as exc:  # no processes to spare: start_job_plots draws in process
        log.info("plot workers not started: %s", exc)


def prepare_plot_workers(n_dof: int, revolute=None) -> None:
    """Tell the idle plot workers the robot's number of joints (and which are ``revolute``):
    they make its figures' axes while this process solves (``prestart_plot_workers`` before
    the job was loaded)."""
    shape = _shape(n_dof, revolute)
    for worker in _IDLE if shape else ():
        try:
            worker.conn.send(shape)
        except (OSError, ValueError):  # a dead worker: JobPlots finds out and draws here
            pass


def stop_plot_workers() -> None:
    """End the idle plot workers. They have nothing to finish (they only ever write while a
    ``JobPlots`` waits for them): one still importing matplotlib is terminated, so that a job
    that fails early (bad input, exit 2) does not wait for it."""
    idle = list(_IDLE)
    _IDLE.clear()
    for worker in idle:
        worker.stop(wait=0.05)


def _take_workers(groups) -> tuple[list, list]:
    """(worker, names) for each group: an idle worker prepared for it, else any idle one;
    the groups left without one."""
    taken, missing = [], []
    for names in groups:
        match = [w for w in _IDLE if w.group == tuple(names)] or _IDLE[:1]
        if match:
            _IDLE.remove(match[0])
            taken.append((match[0], tuple(names)))
        else:
            missing.append(tuple(names))
    return taken, missing


class JobPlots:
    """Job figures being drawn by worker processes; ``wait()`` returns when every file is
    written (or raises RuntimeError naming the figure that failed)."""

    def __init__(self, out_dir: Path, data: dict, groups):
        self._jobs = []
        self._local = []
        taken, missing = _take_workers(groups)
        if missing:
            try:
                taken += list(zip(_start_workers(_context(), missing), missing))
            except OSError as exc:
                log.info("no plot worker (%s): drawing in process", exc)
                self._local += missing
        for worker, names in taken:
            try:
                worker.conn.send((str(out_dir), data, names))
            except (OSError, ValueError) as exc:  # the worker died: draw here instead
                log.info("plot worker gone (%s): drawing in process", exc)
                worker.stop()
                self._local.append(names)
                continue
            self._jobs.append((worker, names))
        self._out_dir, self._data = out_dir, data
        self._result: list[Path] | None = None

    def __enter__(self) -> JobPlots:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        if exc_type is not None:
            self.abort()

    def abort(self) -> None:
        """End the workers at once (the job was interrupted or failed before ``wait``): none
        may go on writing into a folder the job is about to remove. After ``wait`` returned,
        nothing is left to end (its result stays)."""
        if self._result is not None:
            return
        for process in {id(w.process): w.process for w, _ in self._jobs}.values():
            process.proc.terminate()  # (its forks go with it: _end_forks_with_this_process)
            process.proc.join()
        for worker, _ in self._jobs:
            worker.conn.close()
        self._jobs = []
        self._local = []
        self._result = []

    def wait(self) -> list[Path]:
        if self._result is not None:
            return self._result
        # (the CLI draws alone at this point: no other thread's warning is recorded)
        written, warned = _draw_recording_warnings(self._out_dir, self._data, self._local)
        errors = []
        for worker, names in self._jobs:
            try:
                status, value, *notes = worker.conn.recv()
            except (EOFError, OSError):
                status, value, notes = "error", "the plot worker exited", []
            if status == "ok":
                written += [Path(p) for p in value]
                warned += notes[0] if notes else []
            else:
                errors.append(f"{', '.join(names)}: {value}")
        for worker, _ in self._jobs:
            worker.stop()
        _report_warnings(warned)
        if errors:
            raise RuntimeError("job plots failed: " + "; ".join(errors))
        self._result = written
        return written


def start_job_plots(out_dir: Path, robot, ocp_traj: Trajectory | None, final_traj: Trajectory,
                    *, effort_scale: float = 1.0, law_points: np.ndarray | None = None,
                    title: str = "", groups=JOB_FIGURE_GROUPS,
                    marks: dict | None = None) -> JobPlots:
    """Start drawing the job figures (``write_job_plots``) in worker processes, one per group
    of figures (the ones ``prestart_plot_workers`` started, else new ones), and return at once
    with a handle: ``handle.wait()`` returns the written paths when all are complete. The data
    is computed here first (``job_plot_data``), so the workers need no robot."""
    data = job_plot_data(robot, ocp_traj, final_traj, effort_scale=effort_scale,
                         law_points=law_points, title=title, marks=marks)
    return JobPlots(Path(out_dir), data, groups)


# ------------------------------------------------------------------------------------------------
# comparison and study figures
# ------------------------------------------------------------------------------------------------
def _number(v) -> float | None:
    """A finite float, or None (for None, NaN, inf, bools, strings, lists)."""
    if isinstance(v, (bool, np.bool_)) or v is None:
        return None
    if isinstance(v, (int, float, np.integer, np.floating)):
        f = float(v)
        return f if math.isfinite(f) else None
    return None


def _label(v) -> str:
    if isinstance(v, (list, tuple, np.ndarray)):
        return "[" + ", ".join(_label(x) for x in v) + "]"
    if isinstance(v, (float, np.floating)):
        return f"{float(v):.4g}"
    return str(v)


def write_bar_chart(path, labels: Sequence[str], values: Sequence, title: str,
                    ylabel: str) -> Path:
    """One bar per label; a None / non-finite value is drawn as a hatched 'failed' stub."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    labels = [_label(x) for x in labels]
    if len(labels) != len(values):
        raise ValueError(f"{len(labels)} labels but {len(values)} values")
    nums = [_number(v) for v in values]
    fig = _new_figure((max(5.0, 1.0 + 0.9 * len(labels)), 4.5))
    ax = fig.subplots()
    x = np.arange(len(labels))
    good = [v for v in nums if v is not None]
    top = max(good) if good else 1.0
    for k, v in enumerate(nums):
        if v is None:
            ax.bar(x[k], 0.04 * top, color="none", edgecolor="tab:red", hatch="xx")
            ax.text(x[k], 0.05 * top, "failed", ha="center", va="bottom", color="tab:red",
                    fontsize=8)
        else:
            ax.bar(x[k], v, color=_color(k), edgecolor="k", lw=0.5)
            ax.text(x[k], v, f"{v:.4g}", ha="center", va="bottom", fontsize=8)
    if good:
        ax.axhline(min(good), ls=":", color="k", lw=1.0, label=f"best {min(good):.4g}")
        ax.legend(fontsize=8, loc="lower right")
    ax.set_ylim(0.0, 1.15 * top)
    ax.set_xticks(x, labels, rotation=20 if max(map(len, labels), default=0) > 8 else 0,
                  ha="right" if max(map(len, labels), default=0) > 8 else "center")
    ax.set_ylabel(ylabel)
    ax.set_title(title, fontsize=10)
    ax.grid(True, axis="y", alpha=0.3)
    return _save(fig, path)


def _solved(row: dict) -> bool:
    return row.get("status") == "solved" and _number(row.get("cycle_time_s")) is not None


def _axis_figure(rows: list[dict], axis: str, path: Path) -> Path:
    vals = [row.get(axis) for row in rows]
    numeric = all(_number(v) is not None for v in vals)
    fig = _new_figure((8.0, 4.8))
    ax = fig.subplots()
    if numeric:
        xs = np.array([_number(v) for v in vals])
    else:
        cats: list[str] = []
        for v in vals:
            if _label(v) not in cats:
                cats.append(_label(v))
        xs = np.array([cats.index(_label(v)) for v in vals], float)
    ok = np.array([_solved(r) for r in rows], bool)
    ct = np.array([_number(r.get("cycle_time_s")) if _solved(r) else np.nan for r in rows])
    if ok.any():
        ax.scatter(xs[ok], ct[ok], color="C0", s=22, zorder=3, label=f"solved ({ok.sum()})")
        ux = np.unique(xs[ok])
        best = [np.nanmin(ct[ok][xs[ok] == u]) for u in ux]
        if numeric and ux.size > 1:
            ax.plot(ux, best, "-", color="C0", lw=1.2, alpha=0.7, label="best per value")
        elif not numeric:
            ax.scatter(ux, best, s=110, facecolors="none", edgecolors="k", lw=1.2, zorder=4,
                       label="best per value")
    if (~ok).any():
        # failed cases at the bottom of the axes (x in data, y in axes coordinates)
        ax.scatter(xs[~ok], np.full((~ok).sum(), 0.03), marker="x", color="tab:red", s=40,
                   transform=ax.get_xaxis_transform(), zorder=4, clip_on=False,
                   label=f"failed ({(~ok).sum()})")
    if not numeric:
        ax.set_xticks(np.arange(len(cats)), cats, rotation=20 if len(cats) > 4 else 0,
                      ha="right" if len(cats) > 4 else "center", fontsize=8)
        ax.set_xlim(-0.5, len(cats) - 0.5)
    if ok.any():
        lo, hi = float(np.nanmin(ct[ok])), float(np.nanmax(ct[ok]))
        pad = 0.1 * (hi - lo) if hi > lo else 0.1 * max(abs(hi), 1e-3)
        ax.set_ylim(lo - 1.5 * pad, hi + pad)
    ax.set_xlabel(axis)
    ax.set_ylabel("cycle time [s]")
    ax.set_title(f"cycle time against {axis} ({len(rows)} cases)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8, loc="best")
    return _save(fig, path)


def _edges(u: np.ndarray) -> np.ndarray:
    if u.size == 1:
        return np.array([u[0] - 0.05, u[0] + 0.05])
    mid = 0.5 * (u[1:] + u[:-1])
    return np.concatenate([[u[0] - (mid[0] - u[0])], mid, [u[-1] + (u[-1] - mid[-1])]])


def _heatmap_figure(rows: list[dict], path: Path,
                    columns: tuple[str, str] = ("target_x", "target_y")) -> Path | None:
    cx, cy = columns
    cells = [(_number(r.get(cx)), _number(r.get(cy)), r) for r in rows]
    cells = [(x, y, r) for x, y, r in cells if x is not None and y is not None]
    if len(cells) < 2:
        return None
    ux = np.unique([c[0] for c in cells])
    uy = np.unique([c[1] for c in cells])
    best = np.full((uy.size, ux.size), np.nan)
    tried = np.zeros((uy.size, ux.size), int)
    for x, y, r in cells:
        i, j = int(np.searchsorted(uy, y)), int(np.searchsorted(ux, x))
        tried[i, j] += 1
        if _solved(r):
            v = _number(r["cycle_time_s"])
            best[i, j] = v if np.isnan(best[i, j]) else min(best[i, j], v)
    fig = _new_figure((8.0, 6.5))
    ax = fig.subplots()
    masked = np.ma.masked_invalid(best)
    mesh = ax.pcolormesh(_edges(ux), _edges(uy), masked, cmap="viridis", shading="flat")
    fig.colorbar(mesh, ax=ax, label="cycle time [s]")
    fail_i, fail_j = np.nonzero((tried > 0) & np.isnan(best))
    if fail_i.size:
        ax.scatter(ux[fail_j], uy[fail_i], marker="x", color="tab:red", s=60,
                   label=f"all failed ({fail_i.size} cells)")
        ax.legend(fontsize=8, loc="upper right")
    if ux.size * uy.size <= 150:
        finite = best[np.isfinite(best)]
        mid = 0.5 * (finite.min() + finite.max()) if finite.size else 0.0
        for i in range(uy.size):
            for j in range(ux.size):
                if np.isfinite(best[i, j]):
                    ax.text(ux[j], uy[i], f"{best[i, j]:.3g}", ha="center", va="center",
                            fontsize=7, color="k" if best[i, j] > mid else "w")
    ax.set_aspect("equal", adjustable="box")
    ax.set_xlabel(_coordinate_label(cx))
    ax.set_ylabel(_coordinate_label(cy))
    multi = bool(np.any(tried > 1))
    ax.set_title("cycle time over the workspace grid"
                 + (" (best over the other swept axes)" if multi else ""), fontsize=10)
    return _save(fig, path)


def _coordinate_label(column: str) -> str:
    """``target_x`` -> ``target x [m]``; ``target_u`` -> ``target u (along the plane) [m]``."""
    end, _, c = column.rpartition("_")
    if end and c in ("x", "y", "z"):
        return f"{end} {c} [m]"
    if end and c in ("u", "v"):
        return f"{end} {c} (along the plane's {c} edge) [m]"
    return column


def _solve_time_figure(rows: list[dict], path: Path) -> Path | None:
    data = [(_number(r.get("solve_time_s")), r.get("status") == "solved") for r in rows]
    data = [(t, s) for t, s in data if t is not None]
    if not data:
        return None
    t = np.array([d[0] for d in data])
    s = np.array([d[1] for d in data], bool)
    fig = _new_figure((7.5, 4.5))
    ax = fig.subplots()
    bins = np.histogram_bin_edges(t, bins=min(30, max(5, int(np.sqrt(t.size)) + 1)))
    ax.hist([t[s], t[~s]], bins=bins, stacked=True, color=["C0", "tab:red"],
            label=[f"solved ({s.sum()})", f"failed ({(~s).sum()})"], edgecolor="k", lw=0.4)
    ax.axvline(float(np.median(t)), ls=":", color="k", label=f"median {np.median(t):.3g} s")
    ax.set_xlabel("solve time [s]")
    ax.set_ylabel("cases")
    ax.set_title(f"solve time ({t.size} cases, total {t.sum():.4g} s)", fontsize=10)
    ax.grid(True, alpha=0.3)
    ax.legend(fontsize=8)
    return _save(fig, path)


def write_study_plots(out_dir, rows: list[dict], axes: list[str],
                      heatmap: tuple[str, str] | None = None) -> list[Path]:
    """Write the study figures into ``out_dir/plots`` (created); returns the written paths.

    ``rows``: one dict per case with ``status`` ('solved'/'failed'), ``cycle_time_s``,
    ``solve_time_s`` and one key per swept axis (a number, string or list). An axis whose values
    are all numbers is drawn on a numeric x axis, otherwise as categories. ``heatmap``: the two
    numeric columns of the workspace map (default ``target_x``, ``target_y``).
    """
    plots = Path(out_dir) / PLOTS_DIR
    plots.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if not rows:
        return written
    used: set[str] = set()
    for axis in axes:
        name = f"cycle_time_vs_{_safe_name(axis)}"
        while name in used:
            name += "_"
        used.add(name)
        written.append(_axis_figure(rows, axis, plots / f"{name}.png"))
    for p in (_heatmap_figure(rows, plots / "cycle_time_heatmap.png",
                              heatmap or ("target_x", "target_y")),
              _solve_time_figure(rows, plots / "solve_time_hist.png")):
        if p is not None:
            written.append(p)
    log.debug("wrote %d study plots to %s", len(written), plots)
    return written
