"""One job, end to end, as the data-flow picture of DESIGN.md:

    build the problem -> solve -> check the OCP -> make table candidates -> choose
      -> (every row verified with the candidate) -> compare -> write

The stages before the table are in ``ocp.app.stages``, the ways of making the table and the
rule that chooses in ``ocp.app.candidates``, the files in ``ocp.app.export``.
"""

from __future__ import annotations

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
from ocp.app.job import Job
from ocp.app.stages import (  # noqa: F401  (build_problem: part of this module's API)
    build_problem,
    check_ocp,
    failed,
    job_summary,
    path_hint,
    solve_ocp,
)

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
    if job.is_cycle:  # several moves: the same stages, per move and section (ocp.app.cycle)
        from ocp.app.cycle import run_cycle

        return run_cycle(job, out, write=write, plots=plots,
                         compare=None if lean else _compare)
    t_start = time.perf_counter()
    problem, q_target_hint = build_problem(job)
    summary = job_summary(job, problem)

    def fail(reason: str, **extra) -> dict:
        return failed(summary, reason, t_start, out, write, **extra)

    solved = solve_ocp(job, problem, q_target_hint, warm=warm)
    summary.update(solved.summary(job, problem))
    if not solved.ok:
        reason, hint = solved.failure(job)
        return fail(reason, hint=hint)

    check = check_ocp(job, problem, solved.res)
    summary["ocp_verification"] = check.figures
    if check.path_error:
        return fail(check.path_error, hint=path_hint(job))

    ctx = TableContext(job, problem, solved, check, lean=lean)
    candidates = make_candidates(ctx)
    chosen = choose(job, candidates)
    reported = chosen or fallback(candidates)
    summary.update(table_summary(ctx, reported, candidates))
    if chosen is None:
        return fail(reported.reason, **reported.fail_extra)

    # hook (issue 14, report engineer): what limits the cycle -> summary limiting,
    # limiting_share (ocp.app.report.job_limiting; never raises)
    from ocp.app.report import job_limiting

    summary.update(job_limiting(job, problem, solved.res, chosen.table,
                                chosen.smoothed.jerk_limit if chosen.smoothed else None))
    summary["status"] = "solved"
    if job.compare and not lean:
        _compare(job, summary)
    summary["wall_time_s"] = time.perf_counter() - t_start
    if write:
        write_job(out, ctx, chosen, summary, job.plots if plots is None else plots)
    return summary


def write_job(out: Path, ctx: TableContext, chosen: Candidate, summary: dict,
              plots: bool) -> None:
    """The files of a solved job: tables, retimed.npz, summary.json (atomically, summary
    last), then the figures."""
    from ocp.app.export import write_outputs

    job, robot, prof = ctx.job, ctx.problem.robot, ctx.profile
    settings = dict(prof.settings) if prof is not None else {
        "cycle": float(job.cycle), "effort_scale": float(job.torque_scale), "margin": 1.0}
    settings.update(chosen.settings)
    write_outputs(out, robot, chosen.table, summary,
                  retimed=prof.retimed if prof is not None else None, settings=settings,
                  ocp_pieces=chosen.ocp_pieces)
    if plots:
        _write_plots(out, ctx, chosen, summary)
    # hook (issue 14, report engineer): ocp.npz + report.html from the folder's files; never
    # raises, a failure is logged and recorded (summary.json is not rewritten)
    from ocp.app.report import write_job_report

    report_error = write_job_report(out, ocp=ctx.res.trajectory, robot=robot,
                                    settings={"effort_scale": float(job.torque_scale)})
    if report_error:
        summary["report_error"] = report_error


def _write_plots(out: Path, ctx: TableContext, chosen: Candidate, summary: dict) -> None:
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
        start_job_plots(out, problem.robot, res.trajectory, chosen.table,
                        effort_scale=job.torque_scale, law_points=lp,
                        title=f"{job.name} ({job.law})").wait()
    except ImportError:  # plots module not available
        log.warning("plots skipped")


def _compare(job: Job, summary: dict) -> None:
    """summary["compare"]: the job's ``compare:`` strategies (ocp.app.compare). A failure of
    the comparison is recorded in summary["compare_error"]; it never fails the job."""
    from ocp.app.compare import compare_strategies

    t0 = time.perf_counter()
    try:
        res = compare_strategies(job, base_summary=summary, run=run_job)
    except Exception as exc:  # any failure here: the job itself is solved, keep it
        log.warning("compare failed: %s", exc, exc_info=True)
        summary["compare_error"] = f"{type(exc).__name__}: {exc}"
        return
    finally:
        summary["compare_wall_time_s"] = time.perf_counter() - t0
    summary["compare"] = res["entries"]
    summary["compare_best"] = res["best"]
