"""The ways of making a job's setpoint table, behind one interface, and the rule that chooses.

Every way is a *maker*: ``maker(ctx) -> Candidate | None`` (None: the way does not apply to
this job). A candidate holds its jerk-limited table at the controller cycle, how it was timed
(``name``, the summary's ``profile_timing``), its notes for ``summary.json`` and the settings
``export.reexport`` needs, or the reason why it has none. ``verify`` checks every candidate
with the same row-by-row verification (``ocp.profile.tables.verify_table`` on the table as it
will be written, plus the law's path tolerance).

The makers, in ``MAKERS`` order (the order breaks ties):

``OCP (sampled)``
    The jerk-limited OCP (free and path laws with ``transcription.jerk``) starts and ends with
    zero acceleration: its own motion, slowed to a whole number of cycles, is a table.
``law (OCP)``
    ``accel_decel`` whose OCP held its limits: the law's own timing made jerk-limited by Ruckig,
    slowed by the least factor that keeps the path tolerance if Ruckig cuts the corners.
``TOPP-RA``
    The OCP's joint path retimed by TOPP-RA (torque, velocity, acceleration), made jerk-limited
    by Ruckig, slowed by the least factor that keeps the path tolerance if needed.
``point-to-point (Ruckig)``
    The free law: the effort-limited Ruckig point-to-point move to the same joints.

The rule (``choose``): with ``law: accel_decel`` and ``postprocess.timing: law`` the
verified candidate that keeps the law's timing; otherwise the fastest verified candidate
(ties: the earlier maker). No verified candidate: the job fails with the reason of the
fallback (the TOPP-RA table, the last resort of every law).

Adding a way of making a table is one maker function registered in ``MAKERS``.
"""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from models.errors import SolveError

from ocp.app.job import Job
from ocp.app.stages import OcpCheck, Solved, path_error, path_excess, path_figures
from ocp.problem.min_time import MinTimeProblem
from ocp.profile.smooth import ExecutableProfile, SmoothResult

log = logging.getLogger(__name__)

PATH_REPAIR_ATTEMPTS = 4
PATH_REPAIR_BISECTIONS = 3
#: A table slowed more than this to stay on the path is no repair (the OCP's cycle time would
#: mean little): the job then fails on path_tolerance with a hint instead.
MAX_PATH_SLOWDOWN = 1.5
TOPPRA = "TOPP-RA"


@dataclass
class TableContext:
    """What the makers take: the job, its problem, the solved OCP and its check. ``profile`` is
    the TOPP-RA + Ruckig attempt, made once by its maker and read by the summary."""

    job: Job
    problem: MinTimeProblem
    solved: Solved
    check: OcpCheck
    profile: ExecutableProfile | None = None
    made: list = field(default_factory=list)
    #: a study case (``run_job(lean=True)``): skip the ways that cannot be chosen and the
    #: smoothing figures no decision uses (path deviations, tracking error)
    lean: bool = False

    @property
    def res(self):
        return self.solved.res

    def law_timing_kept(self) -> bool:
        """True once a verified candidate keeps the law's timing where the job asks for it (the
        later ways then need no path repair: they cannot be chosen)."""
        return (self.job.law == "accel_decel" and self.job.timing == "law"
                and any(c.ok and c.keeps_law_timing for c in self.made))


@dataclass
class Candidate:
    """One way's table (``smoothed``, None if it has none, then ``reason`` says why).

    keeps_law_timing : the table keeps the law's own timing (``postprocess.timing: law``)
    notes : summary.json keys this way adds; settings : how ``reexport`` makes it again
    target_q : the joints the table must end at; ocp_pieces : the OCP motion it samples
    table, verification : the clamped table as written and its row-by-row figures (``verify``)
    fail_extra : summary keys of a job that fails with this candidate (a hint)
    """

    name: str
    smoothed: SmoothResult | None = None
    reason: str | None = None
    keeps_law_timing: bool = False
    notes: dict = field(default_factory=dict)
    settings: dict = field(default_factory=dict)
    target_q: np.ndarray | None = None
    ocp_pieces: object = None
    table: object = None
    verification: dict | None = None
    fail_extra: dict = field(default_factory=dict)

    @property
    def duration(self) -> float:
        return float(self.table.duration) if self.table is not None else float("inf")

    @property
    def ok(self) -> bool:
        return self.reason is None and bool(self.verification and self.verification["ok"])


Maker = Callable[[TableContext], "Candidate | None"]


# ------------------------------------------------------------------------------------------------
# the makers
# ------------------------------------------------------------------------------------------------
def ocp_sampled(ctx: TableContext) -> Candidate | None:
    from ocp.profile.smooth import sampled_profile
    from ocp.profile.trajectory import QuarticPieces

    if not ctx.problem.jerk_limited:
        return None
    job, res = ctx.job, ctx.res
    cand = Candidate("OCP (sampled)")
    try:
        cand.smoothed = sampled_profile(ctx.problem.robot, res.trajectory, job.cycle,
                                        effort_scale=job.torque_scale)
    except (SolveError, ValueError) as exc:
        log.info("OCP-sampled table failed (%s); retiming instead", exc)
        cand.reason = f"sampling the OCP failed: {exc}"
        return cand
    if not cand.smoothed.ok:
        log.info("OCP-sampled table failed verification: %s", cand.smoothed.message)
        cand.reason = f"the OCP sampled at the cycle failed verification: {cand.smoothed.message}"
        return cand
    if isinstance(res.trajectory.interpolant, QuarticPieces):
        cand.ocp_pieces = res.trajectory.interpolant
        cand.settings = {"timing": "ocp", "cycle": float(job.cycle),
                         "effort_scale": float(job.torque_scale)}
    return _on_the_law_path(ctx, cand)


def law_timed(ctx: TableContext) -> Candidate | None:
    """``accel_decel``: the law's own timing, jerk-limited. Between its nodes the OCP may
    exceed a limit by its discretisation error: then the same motion slowed by the factor that
    brings the dense check back within the limits."""
    from ocp.profile.smooth import smooth
    from ocp.profile.trajectory import time_scaled

    job, res, robot = ctx.job, ctx.res, ctx.problem.robot
    if ctx.problem.jerk_limited or job.law != "accel_decel" or not ctx.check.limits_held:
        return None
    chk = ctx.check
    cand = Candidate("law (OCP)", keeps_law_timing=True,
                     reason="no law-timed table verified")
    r = max(chk.ratio("max_velocity_ratio"), np.sqrt(chk.ratio("max_acceleration_ratio")),
            np.sqrt(chk.ratio("max_torque_ratio")), 1.0)
    for scale in dict.fromkeys((1.0, r * (1 + 1e-4), r * 1.003)):
        try:
            traj = res.trajectory if scale == 1.0 else time_scaled(res.trajectory, scale)
            sm = smooth(robot, traj, job.cycle, effort_scale=job.torque_scale,
                        diagnostics=not ctx.lean)
        except (SolveError, ValueError) as exc:
            log.info("law-timed smoothing failed (%s)", exc)
            continue
        if sm.ok:
            cand.smoothed, cand.reason = sm, None
            cand.notes["law_time_scale"] = scale
            break
    if cand.smoothed is None:
        return cand
    excess = path_excess(job, ctx.problem, res, cand.smoothed.trajectory)
    if excess > 1.0:
        # Ruckig tracking the law's acceleration steps strays from the path: the same law,
        # slowed by the least factor that keeps it on the path
        scale0 = float(cand.notes.get("law_time_scale", 1.0))
        best, scale, tried = least_slowdown(ctx, res.trajectory, excess, {}, start=scale0)
        cand.notes["law_path_repair"] = {"time_scale": scale, "attempts": tried}
        if best is not None:
            cand.smoothed = best
            cand.notes["law_time_scale"] = scale
    return _on_the_law_path(ctx, cand)


def toppra_ruckig(ctx: TableContext) -> Candidate:
    """TOPP-RA + Ruckig (``executable_profile``); slowed to keep the path if needed."""
    from ocp.profile.smooth import executable_profile

    job, robot = ctx.job, ctx.problem.robot
    cand = Candidate(TOPPRA)
    try:
        extra = {"diagnostics": False} if ctx.lean else {}  # study cases: figures no one reads
        ctx.profile = executable_profile(robot, ctx.res.trajectory, job.cycle,
                                         effort_scale=job.torque_scale, **extra)
    except SolveError as exc:
        cand.reason = f"post-processing failed: {exc}"
        cand.fail_extra = {"ocp_limits_held": ctx.check.limits_held}
        return cand
    prof = ctx.profile
    cand.smoothed, cand.settings = prof.smoothed, dict(prof.settings)
    if prof.ok and not ctx.law_timing_kept():
        cand.smoothed = _keep_on_path(ctx, cand)
    elif prof.ok:  # (it was called "gave no table that verifies", which it had)
        cand.reason = ("not a candidate: the law-timed table verified, and postprocess.timing: "
                       "law keeps the law's timing (timing: fastest would compare them)")
    else:
        cand.reason = "TOPP-RA + Ruckig gave no table that verifies"
    return cand


def point_to_point(ctx: TableContext) -> Candidate | None:
    """The free law's point-to-point reference (``stages.solve_ocp``), if it verified."""
    ptp = ctx.solved.ptp
    if ptp is None or not ptp.ok or ptp.table is None:
        return None
    job, n = ctx.job, ctx.problem.robot.n_dof
    duration = float(ptp.duration)
    cand = Candidate("point-to-point (Ruckig)", target_q=ptp.table.position[-1])
    cand.smoothed = SmoothResult(
        ptp.table, float(job.cycle), duration, ctx.res.cycle_time,
        duration - ctx.res.cycle_time, 0.0, np.zeros(n), 0.0, 0.0, 0.0,
        dict(ptp.verification or {}), "ok", prefilter="none (point-to-point)",
        limit_scale=float(ptp.scale), jerk_limit=ptp.jerk_limit)
    cand.settings = {"timing": "ptp", "cycle": float(job.cycle),
                     "effort_scale": float(job.torque_scale),
                     "ptp_start_q": ptp.table.position[0].tolist(),
                     "ptp_target_q": ptp.table.position[-1].tolist()}
    return cand


MAKERS: list[Maker] = [ocp_sampled, law_timed, toppra_ruckig, point_to_point]


# ------------------------------------------------------------------------------------------------
# staying on the law's path
# ------------------------------------------------------------------------------------------------
def _on_the_law_path(ctx: TableContext, cand: Candidate) -> Candidate:
    """A candidate that keeps the timing but still strays from the law's path (or the kept
    orientation) is no candidate: the TOPP-RA table is used instead."""
    stray = path_error(ctx.job, ctx.problem,
                       path_figures(ctx.problem, ctx.res, cand.smoothed.trajectory),
                       "the law-timed table")
    if stray:
        log.info("%s; using the TOPP-RA table", stray)
        cand.notes["law_timed_rejected"] = stray
        cand.reason = stray
        return cand
    cand.notes["law_timed_profile"] = {
        "cycle_time_s": cand.smoothed.duration,
        "max_gripper_deviation_mm": cand.smoothed.max_gripper_deviation_mm}
    return cand


def _keep_on_path(ctx: TableContext, cand: Candidate) -> SmoothResult:
    """The TOPP-RA + Ruckig table, made again from the TOPP-RA motion slowed by the least factor
    that keeps it within the path (and orientation) tolerances if it leaves them
    (``least_slowdown``; ``notes["path_repair"]`` says by how much). Else the original stands
    (and fails the check, with a hint)."""
    from ocp.profile.retime import retimed_trajectory

    prof = ctx.profile
    ratio = path_excess(ctx.job, ctx.problem, ctx.res, prof.smoothed.trajectory)
    if ratio <= 1.0 or prof.retimed.motion is None:
        return prof.smoothed
    base = retimed_trajectory(ctx.problem.robot, prof.retimed.motion)
    best, scale, tried = least_slowdown(ctx, base, ratio, prof.smooth_kwargs)
    cand.notes["path_repair"] = {"time_scale": scale, "attempts": tried}
    return best if best is not None else prof.smoothed


def least_slowdown(ctx: TableContext, base, ratio: float, smooth_kwargs: dict,
                   start: float = 1.0):
    """Ruckig's jerk-limited tracking strays from the law's path roughly in proportion to the
    motion's speed squared (the filter cuts the corners of the joint path). Smooth ``base``
    slowed by s, grown by max(1.1, 1.1 sqrt(excess)) up to PATH_REPAIR_ATTEMPTS times (s at most
    MAX_PATH_SLOWDOWN x ``start``) until the table verifies and holds the tolerances, then
    bisected PATH_REPAIR_BISECTIONS times towards the least such s. Returns (SmoothResult or
    None, s or None, attempts)."""
    from ocp.profile.smooth import smooth
    from ocp.profile.trajectory import time_scaled

    job, problem, res = ctx.job, ctx.problem, ctx.res
    tried = []

    def attempt(scale):
        try:
            kw = {"diagnostics": not ctx.lean, **smooth_kwargs}
            cand = smooth(problem.robot, time_scaled(base, scale), job.cycle,
                          effort_scale=job.torque_scale, **kw)
        except (SolveError, ValueError) as exc:
            tried.append({"scale": scale, "status": str(exc)[:200]})
            return None, np.inf
        r = path_excess(job, problem, res, cand.trajectory) if cand.ok else np.inf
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


# ------------------------------------------------------------------------------------------------
# verify, choose
# ------------------------------------------------------------------------------------------------
def verify(ctx: TableContext, cand: Candidate) -> Candidate:
    """The row-by-row verification of the table as it will be written (clamped onto the
    limits), with the law's path figures; a table that leaves the path fails."""
    from ocp.profile.tables import clamp_to_limits, verify_table

    if cand.smoothed is None:
        return cand
    job, problem = ctx.job, ctx.problem
    cand.table = clamp_to_limits(problem.robot, cand.smoothed.trajectory)
    target_q = cand.target_q if cand.target_q is not None else ctx.res.q[-1]
    ver = verify_table(problem.robot, cand.table, job.cycle, start_q=problem.q_start,
                       target_q=target_q, effort_scale=job.torque_scale,
                       jerk_limit=cand.smoothed.jerk_limit)
    ver.update(path_figures(problem, ctx.res, cand.table))
    error = path_error(job, problem, ver, "the setpoint table")
    if error:
        ver["ok"] = False
        ver.setdefault("violations", []).insert(0, error)
        cand.fail_extra["hint"] = (
            "the jerk-limited table cuts the corners of the OCP's joint path"
            + (" even slowed down (summary path_repair)" if cand.notes.get("path_repair")
               else "")
            + ": raise postprocess.path_tolerance, or limits that let the arm follow the line "
            "(acceleration and jerk limits)")
    cand.verification = ver
    if not ver["ok"] and (cand.reason is None or cand.name == TOPPRA):
        cand.reason = ("the setpoint table failed row-by-row verification: "
                       + "; ".join(ver.get("violations", [])[:3]))
    return cand


def make_candidates(ctx: TableContext, makers: list[Maker] | None = None,
                    on_decided=None) -> list[Candidate]:
    """Every applicable way's candidate, verified, in maker order. Once a verified candidate
    keeps the law's timing where the job asks for it (``law_timing_kept``: ``choose`` takes
    it whatever the later ways give): ``on_decided(candidate)`` is called with it at once (the
    job's figures start while the other ways are made), and for ``ctx.lean`` (study cases)
    the later ways are not made (they cost a TOPP-RA retiming and Ruckig passes per case)."""
    decided = False
    for maker in makers or MAKERS:
        if ctx.lean and ctx.law_timing_kept():
            log.debug("lean: %s skipped (the law's timing is kept)", maker.__name__)
            continue
        cand = maker(ctx)
        if cand is not None:
            ctx.made.append(verify(ctx, cand))
        if on_decided is not None and not decided and ctx.law_timing_kept():
            decided = True
            on_decided(choose(ctx.job, ctx.made))
    return list(ctx.made)


def choose(job: Job, candidates: list[Candidate]) -> Candidate | None:
    """The rule of the module docstring; None when no candidate verified."""
    verified = [c for c in candidates if c.ok]
    if job.law == "accel_decel" and job.timing == "law":
        keeping = [c for c in verified if c.keeps_law_timing]
        if keeping:
            return keeping[0]
    return min(verified, key=lambda c: c.duration) if verified else None


def fallback(candidates: list[Candidate]) -> Candidate:
    """The candidate a failed job reports: TOPP-RA's (every law's last resort)."""
    return next((c for c in candidates if c.name == TOPPRA), candidates[-1])


# ------------------------------------------------------------------------------------------------
# what the summary says about the table
# ------------------------------------------------------------------------------------------------
def table_summary(ctx: TableContext, cand: Candidate, candidates: list[Candidate]) -> dict:
    """summary.json keys of the table ``cand`` (the chosen one, or the fallback of a failed
    job): its figures, every candidate's notes, and the list of candidates."""
    prof, sm = ctx.profile, cand.smoothed
    out = {"profile_timing": cand.name, "ocp_jerk_limited": ctx.problem.jerk_limited}
    for c in candidates:
        out.update(c.notes)
    out["table_candidates"] = [
        {"name": c.name, "status": "verified" if c.ok else "rejected", "reason": c.reason,
         "cycle_time_s": c.duration if c.table is not None else None} for c in candidates]
    if sm is None:
        return out
    ver = cand.verification or {}
    retimed = prof.retimed if prof is not None else None
    out.update({
        "cycle_time_s": cand.duration,
        "retimed_cycle_time_s": retimed.duration if retimed is not None else None,
        "smoothing_overhead_s": sm.overhead_s,
        "max_joint_deviation": sm.max_joint_deviation_max,
        "max_gripper_deviation_mm": sm.max_gripper_deviation_mm,
        "position_lift": dict(getattr(sm, "position_lift", {}) or {}),
        "torque_margin": prof.margin if prof is not None else 1.0,
        "postprocess_attempts": prof.attempts if prof is not None else [],
        "warnings": prof.warnings if prof is not None else _jerk_warnings(sm),
        "verification": {k: v for k, v in ver.items() if k != "violations"},
        "violations": ver.get("violations", []),
        "postprocess": explain(ctx, cand),
    })
    return out


def _jerk_warnings(sm: SmoothResult) -> list[str]:
    if not sm.default_jerk_joints:
        return []
    return [f"smooth: joints {sm.default_jerk_joints} have no jerk limit; used "
            f"{sm.jerk_limit.tolist()}"]


def explain(ctx: TableContext, cand: Candidate) -> str:
    """The summary's ``postprocess`` text: how the chosen table was made, against the others."""
    job, res, prof = ctx.job, ctx.res, ctx.profile
    t_ocp, t_table = res.cycle_time, cand.duration
    t_retimed = prof.retimed.duration if prof is not None and prof.retimed is not None \
        else float("nan")
    if cand.name == "OCP (sampled)":
        other = ("TOPP-RA + Ruckig along the same path failed" if np.isnan(t_retimed) else
                 f"TOPP-RA along the same path (without jerk limits) took {t_retimed:.4f} s "
                 f"before Ruckig's jerk-limited smoothing")
        return (f"the OCP kept the jerk limits and starts and ends with zero acceleration: its "
                f"own motion ({t_ocp:.4f} s), slowed to a whole number of controller cycles "
                f"({t_table:.4f} s), is the table; " + other)
    if cand.name == "law (OCP)":
        text = (f"the executable profile keeps the law's timing ({t_ocp:.4f} s), made "
                f"jerk-limited by Ruckig ({t_table:.4f} s); ")
        if prof is None and ctx.lean:
            return text + ("TOPP-RA along the same path was not computed (a study case: the "
                           "law's timing is kept)")
        return text + (f"TOPP-RA along the same path (without the law's timing) would take "
                       f"{t_retimed:.4f} s before smoothing (postprocess.timing: fastest "
                       f"takes the faster verified table)")
    text = _explain_retimed(job, t_ocp, t_retimed, ctx.check.limits_held)
    repair = cand.notes.get("path_repair") or {}
    if cand.name == TOPPRA and repair.get("time_scale"):
        text += (f" Ruckig's table of the TOPP-RA motion left the law's path by more than "
                 f"postprocess.path_tolerance; the motion was slowed by "
                 f"{repair['time_scale']:.4f} so that it stays within it.")
    if cand.name == "point-to-point (Ruckig)":
        ptp = ctx.solved.ptp
        text += (f" The jerk-limited point-to-point move to the same joints (Ruckig, limits "
                 f"scaled by {ptp.scale:.4g} until every effort holds) takes "
                 f"{ptp.duration:.4f} s, faster than that table: it is the setpoint table.")
    return text


def _explain_retimed(job: Job, t_ocp: float, t_retimed: float, ocp_ok: bool) -> str:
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
