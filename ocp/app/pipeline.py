"""One job, end to end: problem -> solve -> verify -> retime -> smooth -> verify rows -> export."""

from __future__ import annotations

import logging
import platform
import time
from pathlib import Path

import numpy as np

from models.errors import SolveError

from ocp.app.job import Job
from ocp.problem.min_time import MinTimeProblem, resolve_endpoint
from ocp.problem.solve import solve_problem
from ocp.problem.transcription import Collocation

log = logging.getLogger(__name__)

HINTS = {
    "Infeasible_Problem_Detected": "the limits cannot be met on this move: raise "
    "limits.torque_scale, move the target, or use a law with more freedom (path or free)",
    "Maximum_Iterations_Exceeded": "raise solver.max_iter or start from a coarser mesh "
    "(transcription.intervals)",
    "Maximum_CpuTime_Exceeded": "raise solver.max_cpu_time or reduce transcription.intervals",
    "Restoration_Failed": "the solver got stuck: try another scheme or fewer intervals",
    "Not_Enough_Degrees_Of_Freedom": "the law leaves the robot no freedom to move (more law "
    "equations than joints can satisfy): use law free, or a robot with more joints",
}


def _fewer_directions_at(robot, q) -> bool:
    """True when the tool can move in fewer directions at ``q`` than it can anywhere (a
    one-joint arm: 1 at a point of its circle, 2 in its plane). A position target there would
    be more equations than the joints can meet at the last node, so the target is imposed as
    the joints the inverse kinematics found (for such an arm they are the target's only
    neighbourhood solution)."""
    from ocp.problem.transcription import motion_basis

    jac = np.reshape(robot.tool_jacobian(q), (3, robot.n_dof))
    sv = np.linalg.svd(jac, compute_uv=False)
    local = int(np.sum(sv > 1e-9 * max(float(sv.max(initial=0.0)), 1.0)))
    return local < motion_basis(robot).shape[1]


def build_problem(job: Job, robot=None) -> tuple[MinTimeProblem, np.ndarray | None]:
    """The MinTimeProblem of a job (IK for position endpoints); ConfigError if unreachable."""
    from ocp.profile.tables import robot_with_scaled_limits

    robot = robot or robot_with_scaled_limits(job.robot, velocity=job.velocity_scale,
                                              acceleration=job.acceleration_scale,
                                              jerk=job.jerk_scale)
    q_start, _ = resolve_endpoint(robot, job.start, "start", job.source)
    q_target, p_target = resolve_endpoint(robot, job.target, "target", job.source, seed=q_start)
    fix_joints = job.target.joints is not None or _fewer_directions_at(robot, q_target)
    problem = MinTimeProblem(
        robot=robot, law=job.law, q_start=q_start, p_target=p_target,
        q_target=q_target if fix_joints else None,
        initial_velocity=job.initial_velocity, keep_orientation=job.keep_orientation,
        effort_scale=job.torque_scale, source=job.source, limit_jerk=job.ocp_jerk)
    problem.check_feasible()
    if problem.q_target_hint is not None and job.target.joints is None:
        q_target = problem.q_target_hint  # the target joints that keep the start orientation
    return problem, q_target


def _versions() -> dict:
    import casadi
    import ruckig

    # [speed, issue 13] toppra's version from its metadata: importing toppra here cost 1 s
    # (it has no __version__: this said "?")
    from ocp.profile.retime import toppra_version

    return {"python": platform.python_version(), "casadi": casadi.__version__,
            "numpy": np.__version__, "toppra": toppra_version(),
            "ruckig": getattr(ruckig, "__version__", "?")}


def _path_error(job: Job, problem: MinTimeProblem, figures: dict, what: str) -> str | None:
    """Why ``what`` (OCP check or table verification figures) leaves the law's path or the kept
    orientation by more than the job's tolerances, or None."""
    res_m = figures.get("law_residual_m")
    if problem.law != "free" and res_m is not None and res_m > job.path_tolerance:
        return (f"{what} leaves the law's path by {res_m * 1e3:.3f} mm "
                f"(postprocess.path_tolerance {job.path_tolerance * 1e3:g} mm)")
    ori = figures.get("orientation_residual_rad")
    if ori is not None and ori > job.orientation_tolerance:
        return (f"{what} turns the tool by {ori:.4g} rad from its start orientation "
                f"(postprocess.orientation_tolerance {job.orientation_tolerance:g} rad)")
    return None


PTP_RESOLVE_GAIN = 0.02  # the OCP keeps jerk <= 0.97 J: ~1 % slower than a full-jerk move


def _free_law_with_ptp(job: Job, problem: MinTimeProblem, method, res):
    """The free law's OCP against the effort-limited Ruckig point-to-point move to the same
    joints (``compare.ptp_move``, an independent feasible motion). If that move is more than
    PTP_RESOLVE_GAIN faster (beyond what the OCP's jerk margin OCP_JERK_MARGIN costs), the OCP
    landed in a poorer local optimum: it is solved again from the move (its motion at the
    mesh's nodes) and that solution kept if it is really better (by 1e-3). Returns (ptp result
    or None, OCP result); ``stats["ptp"]`` says what happened."""
    from ocp.profile.ptp import ptp_move
    from ocp.problem.build import transcribe

    q_end = problem.q_target if problem.q_target is not None else res.q[-1]
    try:
        ptp = ptp_move(problem.robot, problem.q_start, q_end, job.cycle,
                       effort_scale=job.torque_scale)
    except (SolveError, ValueError, RuntimeError) as exc:
        log.info("point-to-point reference failed: %s", exc)
        return None, res
    info = {"status": ptp.status, "cycle_time_s": ptp.duration,
            "continuous_duration_s": ptp.continuous_duration}
    if ptp.ok and ptp.continuous_duration is not None and \
            ptp.continuous_duration < res.cycle_time * (1 - PTP_RESOLVE_GAIN):
        tp = transcribe(problem, method, job.solver)
        T = float(ptp.table.duration)
        times = tp.mesh.node_times(np.full(tp.n_phases, T / tp.n_phases))
        q, qd, qdd = ptp.table.sample(times)
        qd[0] = qd[-1] = 0.0
        again = tp.solve(problem, {"T": np.full(tp.n_phases, T / tp.n_phases), "q": q, "qd": qd,
                                   "qdd": qdd[tp.mesh.control_nodes]})
        info.update({"resolved_status": again.status, "resolved_cycle_time_s": again.cycle_time,
                     "resolved_iterations": again.iterations})
        if again.success and again.cycle_time < res.cycle_time * (1 - 1e-3):
            again.iterations += res.iterations
            again.solve_time += res.solve_time
            again.stats["attempts"] = list(res.stats.get("attempts", [])) + [
                {"intervals": method.intervals, "start": "ptp", "status": again.status,
                 "iterations": again.iterations - res.iterations}]
            again.stats["wall_time_s"] = res.stats.get("wall_time_s")
            res = again
    res.stats["ptp"] = info
    return ptp, res


def _path_figures(problem: MinTimeProblem, res, table) -> dict:
    """law_residual_m (and orientation_residual_rad with orientation: keep) of a table."""
    from ocp.problem.verify import distance_to_law_path, orientation_residual

    robot = problem.robot
    out = {"law_residual_m": distance_to_law_path(problem, res,
                                                  robot.tool_position(table.position))}
    if problem.keep_orientation:
        out["orientation_residual_rad"] = orientation_residual(robot, problem.q_start,
                                                               table.position)
    return out


PATH_REPAIR_ATTEMPTS = 4
PATH_REPAIR_BISECTIONS = 3
#: A table slowed more than this to stay on the path is no repair (the OCP's cycle time would
#: mean little): the job then fails on path_tolerance with a hint instead.
MAX_PATH_SLOWDOWN = 1.5


def _path_excess(job: Job, problem: MinTimeProblem, res, traj) -> float:
    """max(law residual / path_tolerance, orientation residual / orientation_tolerance) of a
    table: above 1 it leaves the law's path (or the kept orientation)."""
    fig = _path_figures(problem, res, traj)
    r = [fig["law_residual_m"] / job.path_tolerance if problem.law != "free" else 0.0]
    if "orientation_residual_rad" in fig:
        r.append(fig["orientation_residual_rad"] / job.orientation_tolerance)
    return max(r)


def _least_slowdown(job: Job, problem: MinTimeProblem, res, base, ratio: float,
                    smooth_kwargs: dict, start: float = 1.0):
    """Ruckig's jerk-limited tracking strays from the law's path roughly in proportion to the
    motion's speed squared (the filter cuts the corners of the joint path). Smooth ``base``
    slowed by s, grown by max(1.1, 1.1 sqrt(excess)) up to PATH_REPAIR_ATTEMPTS times (s at most
    MAX_PATH_SLOWDOWN x ``start``) until the table verifies and holds the tolerances, then
    bisected PATH_REPAIR_BISECTIONS times towards the least such s. Returns (SmoothResult or None, s or None, attempts)."""
    from ocp.profile.smooth import smooth
    from ocp.profile.trajectory import time_scaled

    tried = []

    def attempt(scale):
        try:
            cand = smooth(problem.robot, time_scaled(base, scale), job.cycle,
                          effort_scale=job.torque_scale, **smooth_kwargs)
        except (SolveError, ValueError) as exc:
            tried.append({"scale": scale, "status": str(exc)[:200]})
            return None, np.inf
        r = _path_excess(job, problem, res, cand.trajectory) if cand.ok else np.inf
        tried.append({"scale": scale, "status": cand.status, "path_ratio": r,
                      "duration_s": cand.duration})
        return cand, r

    lo, hi, best = start, start, None
    cap = start * MAX_PATH_SLOWDOWN
    for _ in range(PATH_REPAIR_ATTEMPTS):  # grow the slow-down until the table holds the path
        if hi >= cap:
            return None, None, tried
        hi = min(hi * max(1.1, 1.1 * np.sqrt(ratio if np.isfinite(ratio) else 4.0)), cap)
        best, ratio = attempt(hi)
        if best is not None and ratio <= 1.0:
            break
        lo = hi
    else:
        return None, None, tried
    for _ in range(PATH_REPAIR_BISECTIONS):  # then the least slow-down that does
        mid = np.sqrt(lo * hi)
        cand, r = attempt(mid)
        if cand is not None and r <= 1.0:
            best, hi = cand, mid
        else:
            lo = mid
    return best, hi, tried


def _keep_on_path(job: Job, problem: MinTimeProblem, res, retimed, smoothed, prof, summary):
    """The TOPP-RA + Ruckig table, made again from the TOPP-RA motion slowed by the least factor
    that keeps it within the path (and orientation) tolerances if it leaves them
    (``_least_slowdown``; ``summary["path_repair"]`` says by how much). Else the original
    stands (and fails the check, with a hint)."""
    from ocp.profile.retime import retimed_trajectory

    ratio = _path_excess(job, problem, res, smoothed.trajectory)
    if ratio <= 1.0 or retimed.motion is None:
        return smoothed
    base = retimed_trajectory(problem.robot, retimed.motion)
    best, scale, tried = _least_slowdown(job, problem, res, base, ratio, prof.smooth_kwargs)
    summary["path_repair"] = {"time_scale": scale, "attempts": tried}
    return best if best is not None else smoothed


def _path_hint(job: Job) -> str:
    hint = ("the law holds at the collocation points only; between them the motion strays: "
            "raise transcription.intervals")
    if job.scheme == "radau":
        hint += " or use transcription.scheme hermite_simpson"
    return hint


def run_job(job: Job, out: Path, *, write: bool = True, plots: bool | None = None) -> dict:
    """Run one job; returns the summary. Bad input raises ConfigError before anything is
    written; a failed solve or verification writes summary.json with status "failed" only."""
    from ocp.app.export import write_failure, write_outputs

    t_start = time.perf_counter()
    problem, q_target_hint = build_problem(job)
    robot = problem.robot
    summary: dict = {"job": job.name, "source": job.source, "robot": robot.name,
                     "law": job.law, "intervals": job.intervals, "scheme": job.scheme,
                     "degree": job.degree if job.scheme == "radau" else None,
                     "torque_scale": job.torque_scale, "cycle_s": job.cycle,
                     "start_joints": problem.q_start.tolist(),
                     "target_position": problem.p_target.tolist(), "versions": _versions()}

    def fail(reason: str, **extra) -> dict:
        summary.update({"status": "failed", "reason": reason, "cycle_time_s": None, **extra})
        summary["wall_time_s"] = time.perf_counter() - t_start
        if write:
            write_failure(out, summary)
        return summary

    method = Collocation(job.intervals, job.scheme, job.degree)
    res = solve_problem(problem, method, job.solver, q_end_hint=q_target_hint)
    ptp = None
    if job.law == "free" and not problem.keep_orientation and res.success:
        ptp, res = _free_law_with_ptp(job, problem, method, res)
    summary.update({"ocp_cycle_time_s": res.cycle_time, "ocp_durations_s": res.durations.tolist(),
                    "solve_time_s": res.solve_time, "setup_time_s": res.setup_time,
                    "compiled_nlp": bool(res.stats.get("compiled_nlp", False)),
                    "iterations": res.iterations, "solver_status": res.status})
    if "ptp" in res.stats:
        summary["ptp_reference"] = res.stats["ptp"]
    if res.law_acceleration is not None:
        summary["law_acceleration_m_s2"] = res.law_acceleration.tolist()
        v_end = problem.v0 + res.law_acceleration * res.cycle_time
        summary["law_final_speed_m_s"] = float(np.linalg.norm(v_end))
    if not res.success:
        hint = HINTS.get(res.status, "")
        if job.scheme == "radau" and job.law != "free":
            hint = ("with Radau, try transcription.scheme hermite_simpson (the default, the "
                    "better tested scheme) or another degree; " + hint)
        return fail(f"solver status {res.status}", hint=hint)

    from ocp.problem.verify import distance_to_law_path, verify_ocp

    ocp_check = verify_ocp(problem, res, simulate=job.simulate)  # [speed] drift opt-in
    summary["ocp_verification"] = ocp_check
    path_error = _path_error(job, problem, ocp_check, "the OCP solution (between its nodes)")
    if path_error:
        return fail(path_error, hint=_path_hint(job))
    def ratio(key):  # None when the robot has no such limit
        return float(ocp_check.get(key) or 0.0)

    ocp_ok = ratio("max_torque_ratio") <= 1.01 and ratio("max_velocity_ratio") <= 1.01

    from ocp.profile.smooth import executable_profile, sampled_profile, smooth
    from ocp.profile.tables import verify_table

    law_timed = None
    if problem.jerk_limited:
        # the OCP kept the jerk limits and starts and ends with zero acceleration: its own
        # motion, sampled at the controller cycle, is a candidate table (kept if every row
        # verifies and it is not slower than the TOPP-RA + Ruckig one)
        try:
            law_timed = sampled_profile(robot, res.trajectory, job.cycle,
                                        effort_scale=job.torque_scale)
            if not law_timed.ok:
                log.info("OCP-sampled table failed verification: %s", law_timed.message)
                law_timed = None
        except (SolveError, ValueError) as exc:
            log.info("OCP-sampled table failed (%s); retiming instead", exc)
            law_timed = None
    elif job.law == "accel_decel" and ocp_ok:
        # the law's timing is the point of this law: make the OCP motion itself executable
        # (jerk-limited at the controller cycle) and keep it if every row verifies
        # (between its nodes the OCP may exceed a limit by its discretisation error: then the
        # same motion slowed by the factor that brings the dense check back within the limits)
        from ocp.profile.trajectory import time_scaled

        r = max(ratio("max_velocity_ratio"), np.sqrt(ratio("max_acceleration_ratio")),
                np.sqrt(ratio("max_torque_ratio")), 1.0)
        for scale in dict.fromkeys((1.0, r * (1 + 1e-4), r * 1.003)):
            try:
                traj = res.trajectory if scale == 1.0 else time_scaled(res.trajectory, scale)
                law_timed = smooth(robot, traj, job.cycle, effort_scale=job.torque_scale)
                if law_timed.ok:
                    summary["law_time_scale"] = scale
                    break
                law_timed = None
            except (SolveError, ValueError) as exc:
                log.info("law-timed smoothing failed (%s)", exc)
                law_timed = None
    if law_timed is not None and not problem.jerk_limited and \
            _path_excess(job, problem, res, law_timed.trajectory) > 1.0:
        # the law-timed table strays from the path (Ruckig tracking the law's acceleration
        # steps): the same law, slowed by the least factor that keeps it on the path
        scale0 = float(summary.get("law_time_scale", 1.0))
        best, scale, tried = _least_slowdown(
            job, problem, res, res.trajectory,
            _path_excess(job, problem, res, law_timed.trajectory), {}, start=scale0)
        summary["law_path_repair"] = {"time_scale": scale, "attempts": tried}
        if best is not None:
            law_timed = best
            summary["law_time_scale"] = scale
    if law_timed is not None:
        # a candidate that keeps the timing but still strays from the law's path is no
        # candidate: the TOPP-RA table is used instead
        stray = _path_error(job, problem, _path_figures(problem, res, law_timed.trajectory),
                            "the law-timed table")
        if stray:
            log.info("%s; using the TOPP-RA table", stray)
            summary["law_timed_rejected"] = stray
            law_timed = None
    try:
        prof = executable_profile(robot, res.trajectory, job.cycle, effort_scale=job.torque_scale)
    except SolveError as exc:
        if law_timed is None:
            return fail(f"post-processing failed: {exc}", ocp_limits_held=ocp_ok)
        log.info("TOPP-RA + Ruckig failed (%s); the OCP-timed table stands", exc)
        prof = None
    if prof is None:
        from ocp.profile.smooth import ExecutableProfile

        prof = ExecutableProfile(None, law_timed, 1.0, [], "ok", float(job.cycle),
                                 float(job.torque_scale), {})
    retimed, smoothed = prof.retimed, prof.smoothed
    if law_timed is not None:
        summary["law_timed_profile"] = {"cycle_time_s": law_timed.duration,
                                        "max_gripper_deviation_mm":
                                        law_timed.max_gripper_deviation_mm}
        keep_law = job.law == "accel_decel" and job.timing == "law"
        if prof.ok and law_timed.duration > smoothed.duration and not keep_law:
            law_timed = None  # the retimed profile is faster and also verified: use it
        else:
            smoothed = law_timed
            prof.status = "ok"
    summary["profile_timing"] = ("TOPP-RA" if law_timed is None else
                                 "OCP (sampled)" if problem.jerk_limited else "law (OCP)")
    if ptp is not None and ptp.ok and ptp.table is not None and \
            ptp.duration < smoothed.trajectory.duration - 0.5 * job.cycle:
        # free law: the jerk-limited point-to-point move verifies and is faster than the
        # table made from the OCP's motion (a local optimum, or a scheme without jerk rows)
        from dataclasses import replace as _replace

        smoothed = _replace(smoothed, trajectory=ptp.table, jerk_limit=ptp.jerk_limit,
                            duration=float(ptp.duration),
                            overhead_s=float(ptp.duration) - res.cycle_time,
                            max_joint_deviation=np.zeros(robot.n_dof),
                            max_joint_deviation_max=0.0, max_gripper_deviation_mm=0.0)
        summary["profile_timing"] = "point-to-point (Ruckig)"
    if summary["profile_timing"] == "TOPP-RA" and retimed is not None and prof.ok:
        smoothed = _keep_on_path(job, problem, res, retimed, smoothed, prof, summary)
    summary["ocp_jerk_limited"] = problem.jerk_limited
    from ocp.profile.tables import clamp_to_limits

    table = clamp_to_limits(robot, smoothed.trajectory)
    q_end = res.q[-1]
    if summary["profile_timing"] == "point-to-point (Ruckig)":
        q_end = ptp.table.position[-1]  # the joints it was planned to (same gripper target)
    ver = verify_table(robot, table, job.cycle, start_q=problem.q_start, target_q=q_end,
                       effort_scale=job.torque_scale, jerk_limit=smoothed.jerk_limit)
    ver.update(_path_figures(problem, res, table))
    path_error = _path_error(job, problem, ver, "the setpoint table")
    if path_error:
        ver["ok"] = False
        ver.setdefault("violations", []).insert(0, path_error)
    summary.update({
        "cycle_time_s": table.duration,
        "retimed_cycle_time_s": retimed.duration if retimed is not None else None,
        "smoothing_overhead_s": smoothed.overhead_s,
        "max_joint_deviation": smoothed.max_joint_deviation_max,
        "max_gripper_deviation_mm": smoothed.max_gripper_deviation_mm,
        "torque_margin": prof.margin,
        "postprocess_attempts": prof.attempts,
        "warnings": prof.warnings,
        "verification": {k: v for k, v in ver.items() if k != "violations"},
        "violations": ver.get("violations", []),
    })
    summary["postprocess"] = _explain(job, res.cycle_time,
                                      retimed.duration if retimed is not None else float("nan"),
                                      ocp_ok, law_timed is not None, problem.jerk_limited,
                                      table.duration)
    if (summary.get("path_repair") or {}).get("time_scale"):
        summary["postprocess"] += (
            f" Ruckig's table of the TOPP-RA motion left the law's path by more than "
            f"postprocess.path_tolerance; the motion was slowed by "
            f"{summary['path_repair']['time_scale']:.4f} so that it stays within it.")
    if summary["profile_timing"] == "point-to-point (Ruckig)":
        summary["postprocess"] += (
            f" The jerk-limited point-to-point move to the same joints (Ruckig, limits scaled "
            f"by {ptp.scale:.4g} until every effort holds) takes {ptp.duration:.4f} s, faster "
            f"than that table: it is the setpoint table.")
    if not (prof.ok or summary["profile_timing"] == "point-to-point (Ruckig)") or not ver["ok"]:
        extra = {}
        if path_error:
            extra["hint"] = ("the jerk-limited table cuts the corners of the OCP's joint path"
                             + (" even slowed down (summary path_repair)"
                                if summary.get("path_repair") else "")
                             + ": raise postprocess.path_tolerance, or limits that let the "
                             "arm follow the line (acceleration and jerk limits)")
        return fail("the setpoint table failed row-by-row verification: "
                    + "; ".join(ver.get("violations", [])[:3]), **extra)
    summary["status"] = "solved"
    if job.compare:
        _compare(job, summary)
    summary["wall_time_s"] = time.perf_counter() - t_start
    if write:
        from ocp.profile.trajectory import QuarticPieces

        settings = dict(prof.settings)
        pieces = None
        if summary["profile_timing"] == "OCP (sampled)" and \
                isinstance(res.trajectory.interpolant, QuarticPieces):
            pieces = res.trajectory.interpolant
            settings.update({"timing": "ocp", "cycle": float(job.cycle),
                             "effort_scale": float(job.torque_scale)})
        if summary["profile_timing"] == "point-to-point (Ruckig)":
            settings.update({"timing": "ptp", "cycle": float(job.cycle),
                             "effort_scale": float(job.torque_scale),
                             "ptp_start_q": table.position[0].tolist(),
                             "ptp_target_q": table.position[-1].tolist()})
        write_outputs(out, robot, table, summary, retimed=retimed, settings=settings,
                      ocp_pieces=pieces)
        if summary.get("compare") and (job.plots if plots is None else plots):
            from ocp.app.compare import write_compare_chart

            write_compare_chart(Path(out) / "plots" / "compare.png", summary["compare"],
                                f"{job.name}: cycle time per strategy")  # never raises
        if job.plots if plots is None else plots:
            from ocp.problem.verify import law_points

            try:
                from ocp.app.plots import start_job_plots  # [speed] worker processes

                lp = law_points(problem, res, np.linspace(0, res.cycle_time, 200))
                if problem.law == "path":
                    lp = problem.p_start + np.outer(np.linspace(0, 1, 50),
                                                    problem.p_target - problem.p_start)
                start_job_plots(out, robot, res.trajectory, table, effort_scale=job.torque_scale,
                                law_points=lp, title=f"{job.name} ({job.law})").wait()  # [speed]
            except ImportError:  # plots module not available
                log.warning("plots skipped")
    return summary


def _compare(job: Job, summary: dict) -> None:
    """summary["compare"]: the job's ``compare:`` strategies (ocp.app.compare). A failure of the
    comparison is recorded in summary["compare_error"]; it never fails the job."""
    from ocp.app.compare import compare_strategies

    t0 = time.perf_counter()
    try:
        res = compare_strategies(job, base_summary=summary)
    except Exception as exc:  # any failure here: the job itself is solved, keep it
        log.warning("compare failed: %s", exc, exc_info=True)
        summary["compare_error"] = f"{type(exc).__name__}: {exc}"
        return
    finally:
        summary["compare_wall_time_s"] = time.perf_counter() - t0
    summary["compare"] = res["entries"]
    summary["compare_best"] = res["best"]


def _explain(job: Job, t_ocp: float, t_retimed: float, ocp_ok: bool,
             law_timed: bool = False, jerk_limited: bool = False,
             t_table: float = float("nan")) -> str:
    if law_timed and jerk_limited:
        other = ("TOPP-RA + Ruckig along the same path failed" if np.isnan(t_retimed) else
                 f"TOPP-RA along the same path (without jerk limits) took {t_retimed:.4f} s "
                 f"before Ruckig's jerk-limited smoothing")
        return (f"the OCP kept the jerk limits and starts and ends with zero acceleration: its "
                f"own motion ({t_ocp:.4f} s), slowed to a whole number of controller cycles "
                f"({t_table:.4f} s), is the table; " + other)
    if law_timed:
        return (f"the executable profile keeps the law's timing ({t_ocp:.4f} s), made "
                f"jerk-limited by Ruckig ({t_table:.4f} s); TOPP-RA along the same path (without "
                f"the law's timing) would take {t_retimed:.4f} s before smoothing "
                f"(postprocess.timing: fastest takes the faster verified table)")
    if job.law in ("free", "path"):
        what = "shortened" if t_retimed < t_ocp else "lengthened"
        return (f"TOPP-RA retimed the OCP path and {what} the cycle from {t_ocp:.4f} s to "
                f"{t_retimed:.4f} s; Ruckig made it jerk-limited at the controller cycle")
    extra = ("" if ocp_ok else " (the OCP solution broke a limit by more than 1 % between its "
             "nodes: the retimed profile repairs it)")
    if job.law == "constant_acceleration":
        return ("the law's timing ends at the target with non-zero speed; the executable profile "
                f"follows the same path rest to rest, retimed by TOPP-RA ({t_retimed:.4f} s vs "
                f"the law's {t_ocp:.4f} s)" + extra)
    return (f"the law's timing ({t_ocp:.4f} s) could not be kept (or postprocess.timing is "
            f"fastest); TOPP-RA retimes the "
            f"same path within every limit ({t_retimed:.4f} s)" + extra)
