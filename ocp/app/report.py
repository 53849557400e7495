"""The interactive report of a job or a study folder, and what limits a job's cycle.

Hooks (called by the pipeline and the study runner):

- ``job_limiting(job, problem, res, table, jerk_limit)``: ``summary["limiting"]`` and
  ``summary["limiting_share"]`` (``ocp.profile.limiting``) of the verified table;
  ``cycle_limiting(...)`` the same for a work cycle, with ``segment_share`` per move;
- ``write_job_report(out, ocp=res.trajectory, robot=robot, settings=...)``: after a solved
  job's outputs are written: ``ocp.npz`` (the OCP solution's samples and the robot) and
  ``report.html``, both atomically; never raises (a failure is logged and returned as a
  string, the solved job stands);
- ``write_study_report(out)``: the study's ``report.html`` after its tables; never raises.

``write_report(directory)`` (``cycleopt report DIR``) rewrites the report of a job folder
(``summary.json``) or a study folder (``study.json``) from the files alone, without solving;
a folder that is neither raises ConfigError. The pages are built by ``report_job`` (figure
dicts, without importing plotly: ``report_plotly``) and ``report_study`` (plotly, imported
there).
"""

from __future__ import annotations

import dataclasses
import logging
from pathlib import Path

import numpy as np

from models.errors import ConfigError, reraise_interrupt

log = logging.getLogger(__name__)

STUDY_FILE = "study.json"


# ------------------------------------------------------------------------------------------------
# what limits the cycle
# ------------------------------------------------------------------------------------------------
def law_curve(problem, res) -> np.ndarray | None:
    """The law's geometric path (P, 3) [m] as a polyline; None for the free law."""
    if problem.law in ("path", "accel_decel"):
        return np.vstack([problem.p_start, problem.p_target])
    if problem.law == "constant_acceleration":
        from ocp.problem.verify import law_points

        return law_points(problem, res, np.linspace(0.0, res.cycle_time, 2001))
    return None


def job_limiting(job, problem, res, table, jerk_limit=None, segments=None) -> dict:
    """``{"limiting": [...], "limiting_share": {...}}`` of the verified ``table`` (efforts,
    scaled limits of ``problem.robot``, the verified jerk limits, and the law's path tolerance
    where the law has a path). A failure is logged and recorded as ``limiting_error``: it is a
    figure about a solved job, never a reason to fail it."""
    from ocp.profile.limiting import distance_to_polyline, limiting

    try:
        robot = problem.robot
        residual = None
        curve = law_curve(problem, res)
        if curve is not None:
            residual = distance_to_polyline(robot.tool_position(table.position), curve)
        eff = table.effort if table.effort is not None else np.reshape(
            robot.inverse_dynamics(table.position, table.velocity, table.acceleration),
            table.position.shape)
        out = limiting(robot, dataclasses.replace(table, effort=eff),
                       effort_scale=job.torque_scale, jerk_limit=jerk_limit,
                       path_residual=residual, path_tolerance=job.path_tolerance,
                       segments=segments)
    except (ValueError, ArithmeticError, RuntimeError, TypeError) as exc:
        log.warning("limiting figures skipped: %s", exc)
        return {"limiting_error": f"{type(exc).__name__}: {exc}"}
    return {k: v for k, v in out.items() if k in ("limiting", "limiting_share",
                                                  "limiting_closest", "segment_share")}


def cycle_limiting(job, problems, results, table, move_of_row, moves: list[dict]) -> dict:
    """``job_limiting`` of a work cycle's table: each row's path residual against its own
    move's law (none for free moves), the base robot's limits, and the shares per move
    (``segment_share``: one segment per move, from its start to its arrival plus dwell)."""
    from ocp.profile.limiting import distance_to_polyline, limiting
    from ocp.profile.tables import jerk_limits

    try:
        robot = problems[0].robot
        tool = robot.tool_position(table.position)
        residual = np.zeros(table.time.size)
        for k, (prob, res) in enumerate(zip(problems, results)):
            rows = np.flatnonzero(np.asarray(move_of_row) == k)
            curve = law_curve(prob, res)
            if curve is not None and rows.size:
                residual[rows] = distance_to_polyline(tool[rows], curve)
        segs = [(m["start_s"], m["end_s"] + (m.get("dwell_s") or 0.0)) for m in moves
                if m.get("start_s") is not None and m.get("end_s") is not None]
        out = limiting(robot, table, effort_scale=job.torque_scale,
                       jerk_limit=jerk_limits(robot)[0], path_residual=residual,
                       path_tolerance=job.path_tolerance, segments=segs)
    except (ValueError, ArithmeticError, RuntimeError, TypeError, KeyError) as exc:
        log.warning("limiting figures of the cycle skipped: %s", exc)
        return {"limiting_error": f"{type(exc).__name__}: {exc}"}
    return out


# ------------------------------------------------------------------------------------------------
# hooks
# ------------------------------------------------------------------------------------------------
def write_job_report(out, ocp=None, robot=None, settings: dict | None = None) -> str | None:
    """ocp.npz (``ocp``: the OCP solution's Trajectory, ``robot``: the job's robot with its
    scaled limits, ``settings``: ``effort_scale``, ``default_jerk``) and report.html of a
    solved job's folder. Returns None, or the reason the report was not written (logged as a
    warning); never raises for a report failure."""
    from ocp.app.export import OCP_FILE, atomic_write, ocp_npz

    out = Path(out)
    try:
        if ocp is not None and robot is not None:
            atomic_write(out / OCP_FILE, ocp_npz(robot, ocp, settings=settings))
        write_report(out)
    except Exception as exc:  # a report failure must not fail a solved job
        reraise_interrupt(exc)
        log.warning("report.html of %s not written: %s: %s", out, type(exc).__name__, exc,
                    exc_info=log.isEnabledFor(logging.DEBUG))
        return f"{type(exc).__name__}: {exc}"
    return None


def write_study_report(out) -> str | None:
    """report.html of a study folder (after its tables); None or the reason it failed."""
    try:
        write_report(Path(out))
    except Exception as exc:
        reraise_interrupt(exc)
        log.warning("study report.html of %s not written: %s: %s", out, type(exc).__name__,
                    exc, exc_info=log.isEnabledFor(logging.DEBUG))
        return f"{type(exc).__name__}: {exc}"
    return None


def write_report(directory) -> Path:
    """Rewrite ``report.html`` of a job or study output folder from its files; returns its
    path. ConfigError when the folder is neither (or its files cannot be read)."""
    from ocp.app.export import REPORT_FILE, SUMMARY_FILE, atomic_write

    d = Path(directory)
    if not d.is_dir():
        raise ConfigError(f"{d}: no such output folder (expected a job's or a study's output)")
    if (d / STUDY_FILE).is_file():
        from ocp.app.report_study import study_report_html

        html = study_report_html(d)
    elif (d / SUMMARY_FILE).is_file():
        from ocp.app.report_job import job_report_html

        html = job_report_html(d)
    else:
        raise ConfigError(f"{d}: neither {SUMMARY_FILE} (a job's output) nor {STUDY_FILE} "
                          "(a study's output) found")
    path = atomic_write(d / REPORT_FILE, html)
    log.info("report: wrote %s (%.1f MB)", path, path.stat().st_size / 1e6)
    return path
