"""Every job, end to end, as the data-flow picture of DESIGN.md. There is one pipeline: a
target + law job is a work cycle of one stop move.

    build the moves' problems -> solve (one OCP) -> check each move's OCP
      -> table candidates per stop-to-stop section -> choose -> (every row verified)
      -> compare -> write

One move: its section's chosen candidate is the table (every row verified with the
candidate), with retimed.npz beside it for re-export. Several moves: the sections' tables are
stitched with the dwells and every row verified again with its move's payload
(``ocp.app.cycle``), the table has a ``move`` column and cycle.npz is beside it.

The stages are in ``ocp.app.stages`` (build, solve, check one move) and ``ocp.app.cycle`` (the
same over the moves, sections, stitching), the ways of making a table and the rule that
chooses in ``ocp.app.candidates``, the files in ``ocp.app.export``.
"""

from __future__ import annotations

import contextlib
import logging
import time
from pathlib import Path

import numpy as np

from ocp.app.candidates import (
    Candidate,
    TableContext,
    choose,
    fallback,
    make_candidates,
    table_summary,
)
from ocp.app.cycle import build_cycle, cycle_outputs, write_cycle
from ocp.app.job import Job
from ocp.app.refine import Checked, refine_after_table, solve_and_check
from ocp.app.stages import (  # noqa: F401  (build_problem: part of this module's API)
    build_problem,
    failed,
    job_summary,
)
from ocp.profile.tables import table_rows_problem

log = logging.getLogger(__name__)


def run_job(job: Job, out: Path, *, write: bool = True, plots: bool | None = None,
            warm=None, lean: bool = False) -> dict:
    """Run one job; returns the summary. Bad input raises ConfigError before anything is
    written; a failed solve or verification writes summary.json with status "failed" only.

    For study cases (``ocp.app.study``): ``warm`` (``ocp.problem.solve.WarmStart``) starts the
    OCP from the nearest finished case of the same structure (cold IK start if that fails);
    ``lean`` skips what neither the chosen table nor its verification needs: the TOPP-RA table
    when the law's own timing verified and is kept (``postprocess.timing: law``), and the
    job's ``compare:`` strategies. ``cycle_time_s`` and the verification figures are the same
    (the summary then has no ``retimed_cycle_time_s`` and no ``compare``)."""
    t_start = time.perf_counter()
    setup = build_cycle(job)
    summary = job_summary(job, setup.problems[0])
    if job.is_cycle:
        summary.update({"law": "cycle", "target_position": setup.problems[-1].p_target.tolist()})
    draw = write and (job.plots if plots is None else plots)
    early = _EarlyPlots(out) if draw and not job.is_cycle and not job.compare else None

    def fail(reason: str, **extra) -> dict:
        if early is not None:
            early.abort()  # before the failure's files: no figure may be written after
        return failed(summary, reason, t_start, out, write, **extra)

    # (an exception, Ctrl-C included, ends early figures: nothing once write_job took them)
    with early or contextlib.nullcontext():
        checked = solve_and_check(job, setup, warm=warm, lean=lean)
        _solved_keys(job, checked, summary)
        if checked.failure:
            return fail(checked.failure[0], hint=checked.failure[1])
        too_long = _table_too_long(job, summary)
        if too_long:
            return fail(too_long, hint=LONG_TABLE_HINT)
        setup, ctxs = checked.setup, checked.ctxs

        if job.is_cycle:
            table, move_of_row, reason = cycle_outputs(job, setup, ctxs, summary)
            while reason:  # (a shallower dip the lift could not take: ocp.app.refine)
                again = refine_after_table(job, checked, summary.get("violations", []),
                                           lean=lean)
                _mesh_keys(job, checked, summary)  # (a round not made is said too)
                if again is None:
                    break
                checked = again
                summary.pop("hint", None)
                _solved_keys(job, checked, summary)
                if checked.failure:
                    return fail(checked.failure[0], hint=checked.failure[1])
                setup, ctxs = checked.setup, checked.ctxs
                table, move_of_row, reason = cycle_outputs(job, setup, ctxs, summary)
            extra = {}
        else:
            chosen, reason = _one_section(ctxs[0], summary, early)
            extra = chosen.fail_extra if reason else {}
        if reason:
            return fail(reason, **extra)
        summary["status"] = "solved"
        if job.compare and not lean:
            _compare(job, summary)
        summary["wall_time_s"] = time.perf_counter() - t_start
        if write:
            if job.is_cycle:
                write_cycle(out, job, setup, ctxs, table, move_of_row, summary, draw)
            else:
                write_job(out, ctxs[0], chosen, summary, draw, early=early)
        return summary


LONG_TABLE_HINT = ("raise postprocess.cycle; or, if the robot's velocity and acceleration "
                   "limits are slower than meant, check their units (rad/s, m/s, rad/s^2)")


def _table_too_long(job: Job, summary: dict) -> str | None:
    """Why the solved motion (the OCP's duration and the dwells) cannot be a setpoint table
    (more than MAX_TABLE_ROWS rows), or None: checked before any row is made (a move of 9600 s
    at 4 ms took 8.5 min, 12 GB and wrote 2.8 GB of files)."""
    total = float(summary.get("ocp_cycle_time_s") or 0.0) + sum(m.dwell for m in job.moves)
    why = table_rows_problem(total, job.cycle)
    return "the motion: " + why if why else None


def _solved_keys(job: Job, checked: Checked, summary: dict) -> None:
    """The summary keys of the solve and the OCP check (``refine.solve_and_check``)."""
    summary.update(checked.solved.summary)
    _mesh_keys(job, checked, summary)
    if checked.checks is not None:
        summary["ocp_verification"] = checked.checks if job.is_cycle else checked.checks[0]


def _mesh_keys(job: Job, checked: Checked, summary: dict) -> None:
    """The meshes the moves were solved on (a move's may be finer than the job asked for:
    ``ocp.app.refine``): ``intervals`` of a single move, ``move_intervals`` of a cycle, and
    ``mesh_refinement`` where a round was tried."""
    methods = checked.setup.methods
    if job.is_cycle:
        summary["move_intervals"] = [m.intervals for m in methods]
    else:
        summary["intervals"] = methods[0].intervals
    if checked.rounds:
        summary["mesh_refinement"] = checked.rounds


class _EarlyPlots:
    """The job figures, started as soon as the chosen table is known (``make_candidates``'
    ``on_decided``: the law's timing kept), while the other tables are made and the files
    written: that is ~0.1 s the second core was idle for (issue 13). An earlier run's outputs
    are removed first (``clear_outputs``: no earlier summary may stand beside this run's
    figures); ``write_job`` takes the handle over once the files are written (``take``);
    anything else ends the workers and removes their figures (``abort``)."""

    def __init__(self, out: Path):
        self.out, self.chosen, self.handle = Path(out), None, None

    def __enter__(self) -> _EarlyPlots:
        return self

    def __exit__(self, *exc) -> None:
        self.abort()

    def start(self, ctx: TableContext, chosen: Candidate) -> None:
        from ocp.app.export import clear_outputs

        clear_outputs(self.out)
        self.chosen, self.handle = chosen, _start_plots(self.out, ctx, chosen, {})

    def drawing(self, chosen: Candidate) -> bool:
        """True when the figures of ``chosen`` are being drawn (choose's rule: always the
        candidate the figures were started for)."""
        return self.handle is not None and chosen is self.chosen

    def take(self, chosen: Candidate):
        """The handle drawing ``chosen``, now the caller's to wait for (else None)."""
        if not self.drawing(chosen):
            self.abort()
            return None
        handle, self.handle = self.handle, None
        return handle

    def abort(self) -> None:
        if self.handle is not None:
            self.handle.abort()
            self.handle = None
            from ocp.app.export import remove_plots

            remove_plots(self.out)  # (a figure the workers had half written, or all of them)


def _one_section(ctx: TableContext, summary: dict,
                 early: _EarlyPlots | None = None) -> tuple[Candidate, str | None]:
    """A job of one move: its section's candidates, the chosen one (or the fallback whose
    reason fails the job) and what limits it; fills ``summary``. ``early``: the figures start
    when the choice is certain."""
    candidates = make_candidates(
        ctx, on_decided=(lambda cand: early.start(ctx, cand)) if early is not None else None)
    chosen = choose(ctx.job, candidates)
    reported = chosen or fallback(candidates)
    summary.update(table_summary(ctx, reported, candidates))
    if chosen is None:
        return reported, reported.reason
    # hook (issue 14, report engineer): what limits the cycle -> summary limiting,
    # limiting_share (ocp.app.report.job_limiting; never raises)
    from ocp.app.report import job_limiting

    summary.update(job_limiting(ctx.job, ctx.problem, ctx.res, chosen.table,
                                chosen.smoothed.jerk_limit if chosen.smoothed else None))
    return chosen, None


def write_job(out: Path, ctx: TableContext, chosen: Candidate, summary: dict,
              plots: bool, early: _EarlyPlots | None = None) -> None:
    """The files of a solved job: tables, retimed.npz, summary.json (atomically, summary
    last), then the figures (``early``: the figures started already, if they are these)."""
    from ocp.app.export import write_outputs

    job, robot, prof = ctx.job, ctx.problem.robot, ctx.profile
    settings = dict(prof.settings) if prof is not None else {
        "cycle": float(job.cycle), "effort_scale": float(job.torque_scale), "margin": 1.0}
    settings.update(chosen.settings)
    # a failure here leaves ``early`` to the caller, which ends the workers and removes
    # their figures: no figure of this run beside an earlier run's files
    write_outputs(out, robot, chosen.table, summary,
                  retimed=prof.retimed if prof is not None else None, settings=settings,
                  ocp_pieces=chosen.ocp_pieces,
                  keep_plots=early is not None and early.drawing(chosen))
    # the figures are drawn by worker processes while this one writes ocp.npz + report.html
    # (issue 14: from the folder's files; never raises, a failure is logged and recorded,
    # summary.json is not rewritten); the command returns when both are complete
    drawing = early.take(chosen) if early is not None else None
    if drawing is None and plots:
        drawing = _start_plots(out, ctx, chosen, summary)
    from ocp.app.report import write_job_report

    with drawing or contextlib.nullcontext():  # interrupted: the workers end first
        report_error = write_job_report(out, ocp=ctx.res.trajectory, robot=robot,
                                        settings={"effort_scale": float(job.torque_scale)})
        if report_error:
            summary["report_error"] = report_error
        if drawing is not None:
            drawing.wait()


def _start_plots(out: Path, ctx: TableContext, chosen: Candidate, summary: dict):
    """The job figures being drawn (a ``JobPlots`` handle to wait on), or None."""
    from ocp.problem.verify import law_points

    job, problem, res = ctx.job, ctx.problem, ctx.res
    if summary.get("compare"):
        from ocp.app.compare import write_compare_chart

        write_compare_chart(Path(out) / "plots" / "compare.png", summary["compare"],
                            f"{job.name}: cycle time per strategy")  # never raises
    try:
        from ocp.app.plots import start_job_plots  # drawn by worker processes (issue 13)

        lp = law_points(problem, res, np.linspace(0, res.cycle_time, 200))
        if problem.law == "path":
            lp = problem.p_start + np.outer(np.linspace(0, 1, 50),
                                            problem.p_target - problem.p_start)
        return start_job_plots(out, problem.robot, res.trajectory, chosen.table,
                               effort_scale=job.torque_scale, law_points=lp,
                               title=f"{job.name} ({job.law})")
    except ImportError:  # plots module not available
        log.warning("plots skipped")
        return None


def _compare(job: Job, summary: dict) -> None:
    """summary["compare"]: the job's ``compare:`` strategies (ocp.app.compare). A failure of
    the comparison is recorded in summary["compare_error"]; it never fails the job."""
    from ocp.app.compare import compare_strategies

    t0 = time.perf_counter()
    try:
        res = compare_strategies(job, base_summary=summary, run=run_job)
    except Exception as exc:  # any failure here: the job itself is solved, keep it
        from models.errors import reraise_interrupt

        reraise_interrupt(exc)
        log.warning("compare failed: %s", exc, exc_info=True)
        summary["compare_error"] = f"{type(exc).__name__}: {exc}"
        return
    finally:
        summary["compare_wall_time_s"] = time.perf_counter() - t0
    summary["compare"] = res["entries"]
    summary["compare_best"] = res["best"]
