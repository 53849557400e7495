"""The stages of one job before its setpoint table (``pipeline.run_job`` runs them in order):

    build_problem (job -> MinTimeProblem, IK for position endpoints)
      -> solve_ocp (IPOPT/fatrop, and for the free law the point-to-point reference)
      -> check_ocp (the solution on a 10x denser grid, forward simulation, path tolerance)

Each returns a typed result the next stage takes; ``ocp.app.candidates`` then makes the table.
The path helpers (``path_figures``, ``path_error``, ``path_excess``) are shared by the OCP check
and the table candidates: both must keep the law's path within ``postprocess.path_tolerance``.
"""

from __future__ import annotations

import logging
import platform
import time
from dataclasses import dataclass

import numpy as np

from models.errors import SolveError

from ocp.app.job import Job
from ocp.problem.min_time import MinTimeProblem, resolve_endpoint
from ocp.problem.solve import solve_problem
from ocp.problem.transcription import Collocation, OcpResult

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
PTP_RESOLVE_GAIN = 0.02  # the OCP keeps jerk <= 0.97 J: ~1 % slower than a full-jerk move
OCP_LIMIT_SLACK = 1.01   # the OCP "held its limits" when its dense ratios stay below this


# ------------------------------------------------------------------------------------------------
# build the problem
# ------------------------------------------------------------------------------------------------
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
    """The MinTimeProblem of a job (IK for position endpoints) and the IK target joints that
    seed the OCP; ConfigError if unreachable or not holdable."""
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


def versions() -> dict:
    import casadi
    import ruckig

    # toppra's version from its metadata: importing toppra here cost 1 s (issue 13), and it
    # has no __version__
    from ocp.profile.retime import toppra_version

    return {"python": platform.python_version(), "casadi": casadi.__version__,
            "numpy": np.__version__, "toppra": toppra_version(),
            "ruckig": getattr(ruckig, "__version__", "?")}


def job_summary(job: Job, problem: MinTimeProblem) -> dict:
    """The summary keys every job has, known before solving."""
    out = {"job": job.name, "source": job.source, "robot": problem.robot.name,
           "law": job.law, "intervals": job.intervals, "scheme": job.scheme,
           "degree": job.degree if job.scheme == "radau" else None,
           "torque_scale": job.torque_scale, "cycle_s": job.cycle,
           "start_joints": problem.q_start.tolist(),
           "target_position": problem.p_target.tolist(), "versions": versions(),
           # the payload (already folded into the robot's last link) and the robot file's gaps
           # (massless links, no effort or acceleration limits), as `cycleopt model` prints them
           "payload": job.payload,
           # which job these results are (export refuses a folder whose files disagree)
           "job_digest": job.digest}
    notes = getattr(job.robot, "notes", None)
    if notes:
        out["robot_notes"] = list(notes)
    return out


def failed(summary: dict, reason: str, t_start: float, out, write: bool, **extra) -> dict:
    """Mark ``summary`` failed (``reason``, no cycle time) and, if ``write``, replace the
    output folder's results by it (``export.write_failure``: no table is left behind)."""
    import time

    summary.update({"status": "failed", "reason": reason, "cycle_time_s": None, **extra})
    summary["wall_time_s"] = time.perf_counter() - t_start
    if write:
        from ocp.app.export import write_failure

        write_failure(out, summary)
    return summary


# ------------------------------------------------------------------------------------------------
# solve
# ------------------------------------------------------------------------------------------------
@dataclass
class Solved:
    """What ``solve_ocp`` returns: the OCP result, the free law's point-to-point reference
    (``ocp.profile.ptp.PtpResult`` or None) and the method it was transcribed with."""

    res: OcpResult
    method: Collocation
    ptp: object = None

    @property
    def ok(self) -> bool:
        return bool(self.res.success)

    def summary(self, job: Job, problem: MinTimeProblem) -> dict:
        res = self.res
        out = {"ocp_cycle_time_s": res.cycle_time, "ocp_durations_s": res.durations.tolist(),
               "solve_time_s": res.solve_time, "setup_time_s": res.setup_time,
               "compiled_nlp": bool(res.stats.get("compiled_nlp", False)),
               "iterations": res.iterations, "solver_status": res.status,
               "solve_attempts": list(res.stats.get("attempts", []))}
        if "ptp" in res.stats:
            out["ptp_reference"] = res.stats["ptp"]
        if res.law_acceleration is not None:
            out["law_acceleration_m_s2"] = res.law_acceleration.tolist()
            v_end = problem.v0 + res.law_acceleration * res.cycle_time
            out["law_final_speed_m_s"] = float(np.linalg.norm(v_end))
        return out

    def failure(self, job: Job) -> tuple[str, str]:
        """(reason, hint) of a failed solve."""
        hint = HINTS.get(self.res.status, "")
        if job.scheme == "radau" and job.law != "free":
            hint = ("with Radau, try transcription.scheme hermite_simpson (the default, the "
                    "better tested scheme) or another degree; " + hint)
        return f"solver status {self.res.status}", hint


def solve_ocp(job: Job, problem: MinTimeProblem, q_target_hint, method=None,
              warm=None, start: OcpResult | None = None,
              cpu_seconds: float | None = None) -> Solved:
    """The OCP on the job's mesh (or ``method``; from an IK guess along the law, a coarser mesh
    only if that fails); for the free law also the point-to-point reference
    (``_free_law_with_ptp``). ``warm`` (``ocp.problem.solve.WarmStart``, studies): start from
    the nearest finished case of the same structure first, and keep this solution for the
    next ones. ``start``: the move solved on another mesh, the first start
    (``ocp.app.refine``), within ``cpu_seconds`` of CPU time if given."""
    method = method or Collocation(job.intervals, job.scheme, job.degree)
    cpu_end = None if cpu_seconds is None else time.process_time() + cpu_seconds
    res = solve_problem(problem, method, job.solver, q_end_hint=q_target_hint, warm=warm,
                        start=start, cpu_end=cpu_end)
    ptp = None
    if job.law == "free" and not problem.keep_orientation and res.success:
        ptp, res = _free_law_with_ptp(job, problem, method, res)
    if warm is not None:
        warm.keep(res)
    return Solved(res, method, ptp)


def _free_law_with_ptp(job: Job, problem: MinTimeProblem, method, res):
    """The free law's OCP against the effort-limited Ruckig point-to-point move to the same
    joints (``ptp_move``, an independent feasible motion). If that move is more than
    PTP_RESOLVE_GAIN faster (beyond what the OCP's jerk margin OCP_JERK_MARGIN costs), the OCP
    landed in a poorer local optimum: it is solved again from the move (its motion at the
    mesh's nodes) and that solution kept if it is really better (by 1e-3). Returns (ptp result
    or None, OCP result); ``stats["ptp"]`` says what happened."""
    ptp = ptp_reference(job, problem, res)
    if ptp is None:
        return None, res
    info = {"status": ptp.status, "cycle_time_s": ptp.duration,
            "continuous_duration_s": ptp.continuous_duration}
    if ptp.ok and ptp.continuous_duration is not None and \
            ptp.continuous_duration < res.cycle_time * (1 - PTP_RESOLVE_GAIN):
        again = _resolve_from_move(job, problem, method, ptp.table)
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


def ptp_reference(job: Job, problem: MinTimeProblem, res: OcpResult):
    """The effort-limited Ruckig point-to-point move from the start to the OCP's target joints
    (``ocp.profile.ptp.ptp_move``), or None if it cannot be made (logged)."""
    from ocp.profile.ptp import ptp_move

    q_end = problem.q_target if problem.q_target is not None else res.q[-1]
    try:
        return ptp_move(problem.robot, problem.q_start, q_end, job.cycle,
                        effort_scale=job.torque_scale)
    except (SolveError, ValueError, RuntimeError) as exc:
        log.info("point-to-point reference failed: %s", exc)
        return None


def _resolve_from_move(job: Job, problem: MinTimeProblem, method, table) -> OcpResult:
    """The OCP solved again from a feasible motion (its states at the mesh's nodes)."""
    from ocp.problem.build import transcribe

    tp = transcribe(problem, method, job.solver)
    T = float(table.duration)
    times = tp.mesh.node_times(np.full(tp.n_phases, T / tp.n_phases))
    q, qd, qdd = table.sample(times)
    qd[0] = qd[-1] = 0.0
    return tp.solve(problem, {"T": np.full(tp.n_phases, T / tp.n_phases), "q": q, "qd": qd,
                              "qdd": qdd[tp.mesh.control_nodes]})


# ------------------------------------------------------------------------------------------------
# check the OCP solution
# ------------------------------------------------------------------------------------------------
@dataclass
class OcpCheck:
    """What ``check_ocp`` returns: the dense-grid figures (``verify_ocp``), whether the OCP held
    its effort and velocity limits between its nodes (``limits_held``, within 1 %), and why it
    leaves the law's path or kept orientation (``path_error``, None if it does not)."""

    figures: dict
    limits_held: bool
    path_error: str | None = None

    def ratio(self, key: str) -> float:
        """A dense-grid ratio; 0 when the robot has no such limit."""
        return float(self.figures.get(key) or 0.0)


def check_ocp(job: Job, problem: MinTimeProblem, res: OcpResult) -> OcpCheck:
    from ocp.problem.verify import verify_ocp

    figures = verify_ocp(problem, res, simulate=job.simulate)  # the drift is opt-in
    check = OcpCheck(figures, False)
    check.limits_held = (check.ratio("max_torque_ratio") <= OCP_LIMIT_SLACK
                         and check.ratio("max_velocity_ratio") <= OCP_LIMIT_SLACK)
    check.path_error = path_error(job, problem, figures, "the OCP solution (between its nodes)")
    return check


def path_hint(job: Job, problem: MinTimeProblem | None = None,
              res: OcpResult | None = None) -> str:
    """The hint of an OCP that leaves its law's path between its nodes: a finer mesh, unless
    the motion passes near a singular configuration of the arm (``near_singular``)."""
    singular = near_singular(problem, res) if problem is not None and res is not None else None
    if singular:
        return singular
    hint = ("the law holds at the collocation points only; between them the motion strays: "
            "raise transcription.intervals")
    if job.scheme == "radau":
        hint += " or use transcription.scheme hermite_simpson"
    return hint


#: the tool's position Jacobian is "near singular" where its smallest singular value is below
#: this share of its largest (a fuzzed paper-arm path move: 2e-4 between nodes that strayed
#: 0.24-0.42 m from the line, on 17 to 136 intervals alike)
SINGULAR_RATIO = 1e-2


def near_singular(problem: MinTimeProblem, res: OcpResult, samples: int = 10) -> str | None:
    """A hint naming where the OCP's motion passes near a singular configuration (the
    tool cannot move in some direction there, so the line cannot be followed through it: the
    fuzzed move above strayed as far on 136 intervals, its T growing from 7.6 to 279 s), or
    None."""
    robot = problem.robot
    if res.trajectory is None or robot.n_dof < 3:
        return None
    from ocp.problem.verify import dense_times

    t = dense_times(res, samples)
    q = np.asarray(res.trajectory.sample(t)[0], float)
    jac = np.reshape(robot.tool_jacobian(q), (len(q), 3, robot.n_dof))  # (one mapped call)
    sv = np.linalg.svd(jac, compute_uv=False)
    ratios = np.where(sv[:, 0] > 0, sv[:, -1] / np.where(sv[:, 0] > 0, sv[:, 0], 1.0), 0.0)
    i = int(np.argmin(ratios))
    if ratios[i] >= SINGULAR_RATIO:
        return None
    return (f"the motion passes near a singular configuration of the arm at t = {t[i]:.3g} s "
            "(smallest / largest singular value of the tool's position Jacobian "
            f"{ratios[i]:.2g}), where the line cannot be followed and a finer mesh is unlikely "
            "to help: move the line away from it (another start or target, or a via off the "
            "line), or use law free")


# ------------------------------------------------------------------------------------------------
# the law's path (shared by the OCP check and the table candidates)
# ------------------------------------------------------------------------------------------------
def path_error(job: Job, problem: MinTimeProblem, figures: dict, what: str) -> str | None:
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


def path_figures(problem: MinTimeProblem, res: OcpResult, table) -> dict:
    """law_residual_m (and orientation_residual_rad with orientation: keep) of a table."""
    from ocp.problem.verify import distance_to_law_path, orientation_residual

    robot = problem.robot
    out = {"law_residual_m": distance_to_law_path(problem, res,
                                                  robot.tool_position(table.position))}
    if problem.keep_orientation:
        out["orientation_residual_rad"] = orientation_residual(robot, problem.q_start,
                                                               table.position)
    return out


def path_excess(job: Job, problem: MinTimeProblem, res: OcpResult, traj) -> float:
    """max(law residual / path_tolerance, orientation residual / orientation_tolerance) of a
    table: above 1 it leaves the law's path (or the kept orientation)."""
    fig = path_figures(problem, res, traj)
    r = [fig["law_residual_m"] / job.path_tolerance if problem.law != "free" else 0.0]
    if "orientation_residual_rad" in fig:
        r.append(fig["orientation_residual_rad"] / job.orientation_tolerance)
    return max(r)
