"""The stages of a work cycle (job key ``moves``) that a single move does not have, and the
moves seen as one list by the pipeline (``ocp.app.pipeline.run_job``, the one pipeline):

    build the moves' problems -> solve them as one OCP -> check every move's OCP
      -> a table per stop-to-stop section -> stitch them with the dwells -> verify every row
      with its move's payload -> write

A target + law job is a cycle of one stop move (``job_moves``): its problem is built by
``stages.build_problem`` and, like every cycle of one move, solved as that move's own OCP
(``stages.solve_ocp``, the single-move NLP: the same optimum as the cycle transcription of one
phase, with its compiled cache and the free law's point-to-point reference).

A section of one move gets the single-move table candidates (``ocp.app.candidates``); a
section that flies by vias is the OCP's own motion over the section: sampled at the cycle when
every move kept the jerk limits, else made jerk-limited by Ruckig with the OCP's timing.
TOPP-RA and Ruckig never see more than one section (Ruckig's intermediate waypoints stay off).
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from models.errors import SolveError

from ocp.app.candidates import Candidate, TableContext, choose, fallback, make_candidates
from ocp.app.job import Job
from ocp.app.stages import (
    OcpCheck,
    Solved,
    _fewer_directions_at,
    build_problem,
    check_ocp,
    ptp_reference,
    solve_ocp,
)
from ocp.problem.min_time import MinTimeProblem, resolve_endpoint
from ocp.problem.transcription import Collocation
from ocp.profile.trajectory import Trajectory

log = logging.getLogger(__name__)

CYCLE_SAMPLED = "OCP over the section (sampled)"
CYCLE_SMOOTHED = "OCP timing over the section (Ruckig)"


@dataclass
class CycleSetup:
    """The moves' problems (robot with the move's payload; start joints = the previous
    target's IK joints, the OCP's guess), meshes and IK target joints."""

    job: Job
    problems: list[MinTimeProblem]
    methods: list[Collocation]
    hints: list[np.ndarray]
    q_start: np.ndarray


def job_moves(job: Job) -> list:
    """The job's moves: its ``moves``, or for a target + law job the one stop move."""
    from ocp.app.moves import Move

    return job.moves or [Move(name=job.name, target=job.target, law=job.law)]


def move_job(job: Job, k: int) -> Job:
    """The job as seen by move k's stages (its law)."""
    if not job.is_cycle:
        return job
    return dataclasses.replace(job, law=job.moves[k].law, moves=[])


def build_cycle(job: Job) -> CycleSetup:
    """Every move's problem (start joints, IK target, payload, mesh); ConfigError if a target
    is unreachable or a law cannot be kept. A target + law job: ``stages.build_problem``."""
    from ocp.profile.tables import robot_with_scaled_limits

    if not job.is_cycle:
        problem, hint = build_problem(job)
        return CycleSetup(job, [problem], [Collocation(job.intervals, job.scheme, job.degree)],
                          [hint], problem.q_start)

    base = robot_with_scaled_limits(job.robot, velocity=job.velocity_scale,
                                    acceleration=job.acceleration_scale, jerk=job.jerk_scale)
    q0, _ = resolve_endpoint(base, job.start, "start", job.source)
    problems, methods, hints = [], [], []
    q_prev = q0
    for k, mv in enumerate(job.moves):
        robot = _robot_of(base, mv.payload)
        end = job.start if mv.to_start else mv.target
        q_t, p_t = resolve_endpoint(robot, end, f"moves[{k}].target", job.source, seed=q_prev)
        fix = end.joints is not None or _fewer_directions_at(robot, q_t)
        before = job.moves[k - 1] if k else None
        prob = MinTimeProblem(
            robot=robot, law=mv.law, q_start=q_prev, p_target=p_t,
            q_target=q_t if fix else None, effort_scale=job.torque_scale,
            source=f"{job.source}: moves[{k}]", limit_jerk=job.ocp_jerk, start_linked=k > 0,
            start_moving=bool(before and before.via), end_moving=mv.via,
            end_tolerance=mv.solved_tolerance)
        prob.check_feasible()
        problems.append(prob)
        methods.append(Collocation(mv.intervals or job.intervals, job.scheme, job.degree))
        hints.append(q_t)
        q_prev = q_t
    _check_corners(job, problems)
    return CycleSetup(job, problems, methods, hints, q0)


#: Straight lines meeting at a via must be one line: sin of the angle between them at most this
CORNER_SIN = 1e-6


def _check_corners(job: Job, problems: list[MinTimeProblem]) -> None:
    """ConfigError for a via between two straight-line (path) moves that turns: the gripper's
    velocity there would lie along both lines, so it must be zero (a stop in disguise, whose
    rows IPOPT cannot satisfy in a well-posed way: such a cycle ran into the restoration phase
    and failed after 60 s)."""
    from models.errors import ConfigError

    for k, mv in enumerate(job.moves[:-1]):
        after = job.moves[k + 1]
        if not (mv.via and mv.law == "path" and after.law == "path"):
            continue
        d0 = problems[k].p_target - problems[k].p_start
        d1 = problems[k + 1].p_target - problems[k + 1].p_start
        n0, n1 = float(np.linalg.norm(d0)), float(np.linalg.norm(d1))
        if n0 == 0.0 or n1 == 0.0:
            continue  # (a zero-length move is reported by its own check)
        cos = float(d0 @ d1) / (n0 * n1)
        sin = float(np.linalg.norm(np.cross(d0, d1))) / (n0 * n1)
        if cos > 0 and sin <= CORNER_SIN:
            continue
        angle = float(np.degrees(np.arctan2(sin, cos)))
        raise ConfigError(
            f"{job.source}: moves[{k}].via: True, expected a stop: moves[{k}] and "
            f"moves[{k + 1}] are straight lines (law path) that meet there at {angle:.3g}°, "
            "so the gripper's velocity at the via would lie along both and must be zero; "
            f"make moves[{k}] a stop (via: false), or give one of them law free")


def _robot_of(robot, payload: dict | None):
    if payload is None:
        return robot
    return robot.with_payload(payload["mass"], payload["com"], payload["inertia"])


# ------------------------------------------------------------------------------------------------
# the stages over the moves (``ocp.app.pipeline.run_job`` runs them)
# ------------------------------------------------------------------------------------------------
@dataclass
class MovesSolved:
    """What ``solve_moves`` returns: each move's ``Solved`` (its part of the OCP), the summary
    keys of the solve, and (reason, hint) if it failed."""

    moves: list[Solved]
    summary: dict
    failure: tuple[str, str] | None = None


def solve_moves(job: Job, setup: CycleSetup, warm=None, start: MovesSolved | None = None,
                cpu_seconds: float | None = None) -> MovesSolved:
    """One move: its own OCP (``stages.solve_ocp``); several: one OCP of all
    (``ocp.problem.cycle.solve_cycle``), split into the moves' parts. Either is warm-started
    from ``warm`` in a study, or started from ``start``, the moves solved on another mesh
    (``ocp.app.refine``: the CPU time left, ``cpu_seconds``, bounds that solve)."""
    first = None if start is None else [s.res for s in start.moves]
    if len(setup.problems) == 1:
        mjob = move_job(job, 0)
        solved = solve_ocp(mjob, setup.problems[0], setup.hints[0], method=setup.methods[0],
                           warm=warm, start=None if first is None else first[0],
                           cpu_seconds=cpu_seconds)
        return MovesSolved([solved], solved.summary(mjob, setup.problems[0]),
                           None if solved.ok else solved.failure(mjob))
    from ocp.problem.cycle import solve_cycle

    res = solve_cycle(setup.problems, setup.methods, job.solver, setup.hints, warm=warm,
                      start=first, cpu_seconds=cpu_seconds)
    summary = {"ocp_cycle_time_s": res.cycle_time, "ocp_durations_s": res.durations.tolist(),
               "solve_time_s": res.solve_time, "setup_time_s": res.setup_time,
               "iterations": res.iterations, "solver_status": res.status,
               "compiled_nlp": False, "solve_attempts": res.stats.get("attempts", [])}
    failure = None if res.success else (f"solver status {res.status}",
                                        _cycle_failure_hint(res.status,
                                                            res.stats.get("attempts", [])))
    return MovesSolved([Solved(part, m) for part, m in zip(res.parts, setup.methods)],
                       summary, failure)


def _cycle_failure_hint(status: str, attempts: list) -> str:
    """The hint of a cycle OCP that did not converge; it says so where every move solved on
    its own (the cycle is feasible, stopping at each via: the fuzzed PUMA and Panda cycles that
    failed joined solved on a finer mesh)."""
    if status == "Maximum_CpuTime_Exceeded":
        return ("the cycle's OCP ran out of solver.max_cpu_time (every attempt's CPU time "
                "together): raise solver.max_cpu_time, or reduce transcription.intervals (or "
                "a move's intervals)")
    hint = ("the cycle's OCP did not converge: change transcription.intervals (or a move's "
            "intervals) or raise solver.max_iter")
    alone = [a for a in attempts if a.get("start") == "moves alone"]
    status = str(alone[0].get("status", "")) if alone else ""
    if alone and not status.startswith(("a move alone failed", "not ")):
        hint += ("; every move solved on its own (stopping at each via), so the cycle is "
                 "feasible: a finer mesh is the likelier remedy")
    return hint


def check_moves(job: Job, setup: CycleSetup, solved: MovesSolved, lean: bool = False):
    """(table contexts, OCP check figures per move, (reason, hint) of the first move whose OCP
    leaves its law's path, or None). ``lean``: the contexts of a study case
    (``TableContext.lean``)."""
    from ocp.app.stages import path_hint

    ctxs, figures = [], []
    for k, (prob, sol) in enumerate(zip(setup.problems, solved.moves)):
        # where the move really starts (a cycle's later moves: the OCP's joints)
        prob_k = dataclasses.replace(prob, q_start=sol.res.q[0]) if job.is_cycle else prob
        mjob = move_job(job, k)
        chk = check_ocp(mjob, prob_k, sol.res)
        figures.append(chk.figures)
        if chk.path_error:
            where = f"moves[{k}] ({job.moves[k].name}): " if job.is_cycle else ""
            return ctxs, figures, (where + chk.path_error,
                                   path_hint(mjob, prob_k, sol.res))
        ctxs.append(TableContext(mjob, prob_k, sol, chk, lean=lean))
    return ctxs, figures, None


def cycle_outputs(job: Job, setup: CycleSetup, ctxs, summary: dict):
    """The table of a cycle's moves: sections stitched, every row verified with its move's
    payload. Returns (table, move index per row, reason if it failed); fills ``summary``."""
    table, move_of_row, notes, reason = cycle_table(job, ctxs)
    summary.update(notes)
    if table is None:
        return None, None, reason
    ver = verify_cycle(job, setup, ctxs, table, move_of_row)
    summary.update(_cycle_figures(job, table, move_of_row, ver))
    if not ver["ok"]:
        hint = _position_dip_hint(job, ctxs, ver.get("violations", []))
        if hint:
            summary["hint"] = hint
        return table, move_of_row, ("the setpoint table failed row-by-row verification: "
                                    + "; ".join(ver.get("violations", [])[:3]))
    from ocp.app.report import cycle_limiting  # issue 14: what limits the cycle, each move

    summary.update(cycle_limiting(job, [c.problem for c in ctxs], [c.res for c in ctxs], table,
                                  move_of_row, summary["moves"]))
    return table, move_of_row, None


#: an OCP motion past a position limit by more than this (rad or m) between its nodes is
#: named in the hint of a table that fails on a position limit
DIP_HINT = 1e-6


def _position_dip_hint(job: Job, ctxs, violations: list) -> str | None:
    """The hint of a cycle table that failed on a position limit where a move's OCP motion
    itself passes a limit between its nodes (its dense check): only the nodes are bounded, so
    a finer mesh is the remedy (a via section is the OCP sampled; a paper-arm cycle on 13
    intervals dipped 1.1 mm past q5's limit, and solved on 26). None otherwise."""
    if not any(v.startswith("position of joint") for v in violations):
        return None
    dips = [(k, float(c.check.figures.get("max_position_violation") or 0.0))
            for k, c in enumerate(ctxs)]
    dips = [(k, d) for k, d in dips if d > DIP_HINT]
    if not dips:
        return None
    k, d = max(dips, key=lambda kd: kd[1])
    return (f"moves[{k}] ({job.moves[k].name}): its OCP motion passes a position limit by "
            f"{d:.3g} between its nodes (only the nodes are bounded): raise "
            f"transcription.intervals or moves[{k}].intervals")


def write_cycle(out: Path, job: Job, setup: CycleSetup, ctxs, table, move_of_row,
                summary: dict, plots: bool) -> None:
    """A solved cycle's files: the table with its ``move`` column, cycle.npz, summary.json
    (atomically, summary last), then report.html while the figures are drawn."""
    from ocp.app.export import write_outputs
    from ocp.app.report import write_job_report

    write_outputs(out, setup.problems[0].robot, table, summary,
                  settings={"cycle": float(job.cycle), "timing": "cycle"},
                  move_index=move_of_row, extra=_cycle_file(job, ctxs))
    drawing = _start_plots(out, job, setup, ctxs, table, summary["moves"]) if plots else None
    # hook (issue 14): ocp.npz + report.html while the figures are drawn; never raises
    # (failure logged, recorded)
    dwells = [m["dwell_s"] for m in summary["moves"]]
    with drawing or contextlib.nullcontext():  # interrupted: the workers end first
        report_error = write_job_report(out, ocp=_joined(ctxs, dwells)[0],
                                        robot=setup.problems[0].robot,
                                        settings={"effort_scale": float(job.torque_scale)})
        if report_error:
            summary["report_error"] = report_error
        if drawing is not None:
            drawing.wait()


# ------------------------------------------------------------------------------------------------
# the table: sections between stops, stitched with the dwells
# ------------------------------------------------------------------------------------------------
def sections(job: Job) -> list[list[int]]:
    """The moves of each stop-to-stop section (a section ends at a stop)."""
    out, cur = [], []
    for k, mv in enumerate(job.moves):
        cur.append(k)
        if not mv.via:
            out.append(cur)
            cur = []
    return out


def cycle_table(job: Job, ctxs: list[TableContext]):
    """(table, move index per row, summary notes, reason if none): the sections' tables in
    order, each stop's dwell as rows at rest (a whole number of cycles) after it."""
    cycle = float(job.cycle)
    pieces, moves_of, notes = [], [], {"sections": []}
    for sec in sections(job):
        cand, move_rows = (_single_section(ctxs[sec[0]], sec[0]) if len(sec) == 1
                           else _via_section(job, [ctxs[k] for k in sec], sec[0]))
        if move_rows is None:
            return None, None, notes, f"moves {sec}: {cand.reason}"
        notes["sections"].append({"moves": sec, "profile_timing": cand.name,
                                  "cycle_time_s": cand.duration})
        rows = len(cand.table.time)
        last = sec[-1]
        dwell_rows = int(np.ceil(job.moves[last].dwell / cycle - 1e-9))
        pieces.append((cand.table, dwell_rows))
        moves_of.append(np.concatenate([np.asarray(move_rows)[:rows],
                                        np.full(dwell_rows, last)]))
    table = _stitch(pieces, cycle)
    move_of_row = np.concatenate([m if i == 0 else m[1:] for i, m in enumerate(moves_of)])
    return table, move_of_row.astype(int), notes, None


def _stitch(pieces, cycle: float) -> Trajectory:
    """Tables that each start at rest where the last ended: the first row of each but the
    first is the previous last row (dropped); a dwell repeats the last row."""
    q, qd, qdd, eff = [], [], [], []
    for i, (tab, dwell) in enumerate(pieces):
        sl = slice(0 if i == 0 else 1, None)
        q.append(tab.position[sl])
        qd.append(tab.velocity[sl])
        qdd.append(tab.acceleration[sl])
        eff.append(tab.effort[sl])
        for arr, src in ((q, tab.position), (qd, None), (qdd, None), (eff, tab.effort)):
            if src is None:
                arr.append(np.zeros((dwell, tab.n_dof)))
            else:
                arr.append(np.repeat(src[-1:], dwell, axis=0))
    q = np.vstack(q)
    return Trajectory(np.arange(len(q)) * cycle, q, np.vstack(qd), np.vstack(qdd),
                      np.vstack(eff), label="cycle")


def _single_section(ctx: TableContext, k: int):
    """A stop-to-stop move: the single-move candidates and rule."""
    cands = make_candidates(ctx)
    chosen = choose(ctx.job, cands)
    if chosen is None:
        return fallback(cands), None
    return chosen, np.full(len(chosen.table.time), k)


#: a via section's smoothed table that breaks a limit is made again from its OCP motion slowed
#: by the factor the breach asks for, at most this many times in all (as ``sampled_profile``)
VIA_ATTEMPTS = 6
#: the slow-down after Ruckig could not track a section at all: a bang-bang OCP (jerk off)
#: rides the acceleration limit exactly, and Ruckig, once a round-off behind such a
#: reference, can never catch up (two straight lines along a gantry's diagonal: "error in step
#: 1" after 53 cycles); 2 % slower leaves it 4 % of the acceleration limit to do so
VIA_RUCKIG_SLOWDOWN = 1.02
#: the most a via section's Ruckig table is slowed (``MAX_TABLE_SLOWDOWN`` for a sampled one):
#: Ruckig cuts a via's corner less the slower it runs, by far more than a sampled table's
#: breaches ask (a gantry's 90-degree corner with a low jerk limit: 3.5x)
MAX_TRACKING_SLOWDOWN = 20.0


def _via_section(job: Job, ctxs: list[TableContext], first: int):
    """Moves that fly by vias between two stops: the OCP's motion over the section. Ruckig's
    smoothing can break the effort limit where the OCP rides it (2x on a URDF arm without
    acceleration limits: Ruckig then catches up with the filtered reference unboundedly), and
    the sampled OCP slows itself for the first move's payload only; the table is then made
    again from the OCP motion slowed by max(r_v, sqrt(r_a), cbrt(r_j), sqrt(r_tau)), each
    move's rows checked with its own payload."""
    from ocp.profile.smooth import MAX_TABLE_SLOWDOWN, sampled_profile, smooth

    robot = ctxs[0].problem.robot
    traj, starts = _joined(ctxs)
    all_jerk = all(c.problem.jerk_limited for c in ctxs)
    scale, sm, failed = 1.0, None, None
    for _ in range(VIA_ATTEMPTS):
        try:
            if all_jerk:  # (it slows itself for the first move's payload)
                sm = sampled_profile(robot, _slowed(traj, scale), job.cycle,
                                     effort_scale=job.torque_scale)
                name, slow = CYCLE_SAMPLED, sm.duration / traj.duration
            else:
                sm = smooth(robot, _slowed(traj, scale), job.cycle,
                            effort_scale=job.torque_scale)
                name, slow = CYCLE_SMOOTHED, scale
        except (SolveError, ValueError) as exc:
            failed = Candidate(CYCLE_SAMPLED if all_jerk else CYCLE_SMOOTHED,
                               reason=f"the section's table failed: {exc}"), None
            scale *= VIA_RUCKIG_SLOWDOWN
            continue
        local = _rows_moves(sm.trajectory, ctxs, starts, slow, traj.duration,
                            by_position=not all_jerk, ocp=traj)
        grow = _section_excess(job, ctxs, sm, local)
        if not all_jerk:  # Ruckig's tracking cuts the corner at a via (less when slower)
            grow = max(grow, np.cbrt(_via_miss_ratio(job, ctxs, sm.trajectory, local, first)))
        failed = None
        # (held, or past the cap: the table then fails its verification with the breach)
        if grow <= 1.0 or slow * grow * (1.0 + 1e-3) > (
                MAX_TABLE_SLOWDOWN if all_jerk else MAX_TRACKING_SLOWDOWN):
            break
        scale = slow * grow * (1.0 + 1e-3)
        log.info("via section from moves[%d]: slowed %.3gx", first, scale)
    if failed is not None:  # (the last attempt could not be made)
        return failed
    return Candidate(name, smoothed=sm, table=sm.trajectory), local + first


def _slowed(traj: Trajectory, s: float) -> Trajectory:
    """``traj`` run ``s`` times slower: q(t / s), qd(t / s) / s, qdd(t / s) / s^2."""
    if s == 1.0:
        return traj

    def interp(t):
        q, qd, qdd = traj.sample(np.asarray(t, float) / s)
        return q, qd / s, qdd / s**2

    return Trajectory(traj.time * s, traj.position, traj.velocity / s,
                      traj.acceleration / s**2, None, label=traj.label, interpolant=interp)


def _rows_moves(tab: Trajectory, ctxs, starts, slow: float, duration: float,
                by_position: bool = False, ocp: Trajectory | None = None) -> np.ndarray:
    """Per row of a section's table, the index of its move in the section; the rows' efforts
    are made again with that move's robot (its payload: the table's are the first move's).

    A sampled table is the OCP motion run ``slow`` times slower: its rows map by time. Ruckig's
    table (``by_position``) tracks the OCP with a lag that is not uniform (it fell 0.6 s behind
    a 0.68 s section: the move column cut at the OCP's arrival left move 0 0.26 m short of its
    via); there a move starts at the row nearest (joint space) to the OCP's joints at that
    move's start, searched in order from the previous boundary."""
    if by_position and ocp is not None and len(ctxs) > 1:
        local = np.zeros(len(tab.time), dtype=int)
        lo = 0
        for i in range(1, len(ctxs)):
            q_b, _, _ = ocp.sample(np.array([starts[i]]))
            dist = np.linalg.norm(tab.position[lo:] - np.reshape(q_b, (1, -1)), axis=1)
            lo += int(np.argmin(dist))
            local[lo:] = i
    else:
        t_ocp = np.minimum(tab.time / slow, duration)
        local = np.clip(np.searchsorted(starts, t_ocp, side="right") - 1, 0, len(ctxs) - 1)
    effort = np.array(tab.effort, dtype=float)
    for i in range(1, len(ctxs)):
        sel = local == i
        if sel.any():
            effort[sel] = ctxs[i].problem.robot.inverse_dynamics(
                tab.position[sel], tab.velocity[sel], tab.acceleration[sel])
    tab.effort = effort
    return local


def _via_miss_ratio(job: Job, ctxs, tab: Trajectory, local, first: int) -> float:
    """The largest (distance of a via's move from its via) / (its tolerance + path_tolerance)
    over the section's vias (1: none missed), measured as ``_via_misses`` does."""
    tool = ctxs[0].problem.robot.tool_position(tab.position)
    worst = 1.0
    for k, ctx in enumerate(ctxs[:-1]):
        miss = _via_distance(tool, local, k, ctx.problem.p_target)
        worst = max(worst, miss / (job.moves[first + k].tolerance + job.path_tolerance))
    return worst


def _section_excess(job: Job, ctxs, sm, local) -> float:
    """How much slower the section must run for its table to keep every limit (1: none
    broken): the kinematic ratios of the table's verification, the effort's from each row's
    own move's efforts (``_rows_moves``)."""
    from ocp.profile.smooth import slowdown_factor

    lim = ctxs[0].problem.robot.limits.effort * job.torque_scale
    r_tau = float(np.max(np.abs(sm.trajectory.effort) / lim)) if np.all(lim > 0) else 1.0
    return slowdown_factor(sm.verification or {}, r_tau)


def _joined(ctxs: list[TableContext], dwells=None):
    """The moves' OCP motions one after the other, each ``dwells[k]`` [s] at rest after its
    move (default none): (Trajectory, start time of each move)."""
    durs = np.array([c.res.cycle_time for c in ctxs])
    gaps = np.zeros(len(ctxs)) if dwells is None else np.asarray(dwells, float)
    starts = np.concatenate([[0.0], np.cumsum(durs + gaps)[:-1]])
    trajs = [c.res.trajectory for c in ctxs]

    def interp(t):
        t = np.atleast_1d(np.asarray(t, float))
        which = np.clip(np.searchsorted(starts, t, side="right") - 1, 0, len(trajs) - 1)
        n = trajs[0].n_dof
        q, qd, qdd = np.zeros((t.size, n)), np.zeros((t.size, n)), np.zeros((t.size, n))
        for k in np.unique(which):
            sel = which == k
            q[sel], qd[sel], qdd[sel] = trajs[k].sample(t[sel] - starts[k])
        return q, qd, qdd

    times = np.concatenate([np.append(tr.time[(0 if k == 0 else 1):] + starts[k],
                                      [starts[k] + tr.duration + gaps[k]] if gaps[k] else [])
                            for k, tr in enumerate(trajs)])
    q, qd, qdd = interp(times)
    return Trajectory(times, q, qd, qdd, None, label="cycle ocp", interpolant=interp), starts


# ------------------------------------------------------------------------------------------------
# verification of the whole table
# ------------------------------------------------------------------------------------------------
def verify_cycle(job: Job, setup: CycleSetup, ctxs, table: Trajectory, move_of_row) -> dict:
    """Every row: the limits, time = k cycle, rest at both ends, the cycle's start and end
    joints (``verify_table``), each row's effort recomputed with its move's payload; each
    move's law path; each via passed within its tolerance (+ path_tolerance, the table
    being sampled at the controller cycle)."""
    from ocp.app.stages import path_error, path_figures
    from ocp.profile.tables import jerk_limits, verify_table

    base = setup.problems[0].robot
    efforts = [(np.flatnonzero(move_of_row == k), p.robot) for k, p in enumerate(setup.problems)]
    ver = verify_table(base, table, job.cycle, start_q=setup.q_start,
                       target_q=ctxs[-1].res.q[-1], effort_scale=job.torque_scale,
                       jerk_limit=jerk_limits(base)[0], effort_robots=efforts)
    worst, moves = 0.0, []
    for k, ctx in enumerate(ctxs):
        rows = np.flatnonzero(move_of_row == k)
        sub = Trajectory(table.time[rows], table.position[rows], table.velocity[rows],
                         table.acceleration[rows])
        fig = path_figures(ctx.problem, ctx.res, sub) if rows.size else {"law_residual_m": 0.0}
        error = path_error(ctx.job, ctx.problem, fig, f"moves[{k}] of the setpoint table")
        if error:
            ver["ok"] = False
            ver.setdefault("violations", []).insert(0, error)
        worst = max(worst, fig["law_residual_m"] if ctx.problem.law != "free" else 0.0)
        moves.append({"move": k, "name": job.moves[k].name, **fig,
                      **_move_ratios(ctx.problem.robot, table, rows, job.torque_scale)})
    ver["law_residual_m"] = worst
    ver["moves"] = moves  # the figures of each move's rows (its own payload's efforts)
    ver["vias"] = _via_misses(job, setup, table, ver, move_of_row)
    return ver


def _move_ratios(robot, table: Trajectory, rows, effort_scale: float) -> dict:
    """Largest |effort| / limit (inverse dynamics with the move's robot), |velocity| / limit
    and |acceleration| / limit over a move's rows."""
    from ocp.profile.tables import effort_limits

    if not rows.size:
        return {}
    lim = robot.limits
    q, qd, qdd = table.position[rows], table.velocity[rows], table.acceleration[rows]
    tau = np.reshape(robot.inverse_dynamics(q, qd, qdd), q.shape)
    acc = np.where(np.isfinite(lim.acceleration), lim.acceleration, np.inf)
    return {"rows": int(rows.size),
            "max_torque_ratio": float(np.max(np.abs(tau) / effort_limits(robot, qd,
                                                                         effort_scale))),
            "max_velocity_ratio": float(np.max(np.abs(qd) / lim.velocity)),
            "max_acceleration_ratio": float(np.max(np.abs(qdd) / acc))}


def _via_misses(job: Job, setup: CycleSetup, table: Trajectory, ver: dict,
                move_of_row) -> list[dict]:
    """Per via: the distance of the via's own move's tool path (its rows and the next move's
    first, joined by straight lines) from the via point, against tolerance +
    postprocess.path_tolerance. (Measured over the whole table, a via missed by 79 mm passed
    because another move of the cycle came within 5 mm of the point.)"""
    tool = setup.problems[0].robot.tool_position(table.position)
    out = []
    for k, mv in enumerate(job.moves):
        if not mv.via:
            continue
        miss = _via_distance(tool, move_of_row, k, setup.problems[k].p_target)
        allowed = mv.tolerance + job.path_tolerance
        out.append({"move": k, "name": mv.name, "distance_m": miss, "allowed_m": allowed})
        if miss > allowed:
            ver["ok"] = False
            ver.setdefault("violations", []).insert(0, (
                f"moves[{k}] ({mv.name}): the table passes its via {miss * 1e3:.2f} mm away "
                f"(tolerance {mv.tolerance * 1e3:g} mm + path_tolerance "
                f"{job.path_tolerance * 1e3:g} mm)"))
    return out


def _via_distance(tool, move_of_row, k: int, point) -> float:
    """Distance of move ``k``'s tool path (its rows and the next move's first, joined by
    straight lines; a move without rows of its own: the rows around where it is) from
    ``point``, its via."""
    rows = np.flatnonzero(move_of_row == k)
    if not rows.size:
        rows = np.array([max(int(np.searchsorted(move_of_row, k)) - 1, 0)])
    seg = tool[rows[0]:min(rows[-1] + 2, len(tool))]
    if len(seg) < 2:
        seg = np.vstack([seg, seg])
    a, d = seg[:-1], seg[1:] - seg[:-1]
    s = np.clip(np.einsum("ij,ij->i", point - a, d) / np.maximum(
        np.einsum("ij,ij->i", d, d), 1e-300), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + s[:, None] * d - point, axis=1)))


def _cycle_figures(job: Job, table: Trajectory, move_of_row, ver: dict) -> dict:
    """summary.json keys of a cycle's table: cycle time (dwells included), the moves' times."""
    cycle = float(job.cycle)
    moves = []
    for k, mv in enumerate(job.moves):
        rows = np.flatnonzero(move_of_row == k)
        dwell_rows = int(np.ceil(mv.dwell / cycle - 1e-9)) if not mv.via else 0
        start = float(table.time[rows[0]]) if rows.size else None
        end = float(table.time[rows[-1 - dwell_rows]]) if rows.size > dwell_rows else start
        if k > 0 and rows.size:
            start = float(table.time[max(rows[0] - 1, 0)])  # the move starts at the last row
        moves.append({"name": mv.name, "start_s": start, "end_s": end,
                      "dwell_s": dwell_rows * cycle, "via": mv.via, "law": mv.law,
                      "payload_kg": (mv.payload or {}).get("mass", _job_payload_kg(job)),
                      "duration_s": None if start is None or end is None else end - start,
                      "tolerance_m": mv.tolerance})
    return {"cycle_time_s": float(table.duration), "moves": moves,
            "verification": {k: v for k, v in ver.items() if k != "violations"},
            "violations": ver.get("violations", []), "profile_timing": "cycle"}


def _job_payload_kg(job: Job) -> float:
    payload = getattr(job, "payload", None)
    return float(payload["mass"]) if payload else 0.0


def _start_plots(out: Path, job: Job, setup: CycleSetup, ctxs, table, moves: list[dict]):
    """Start the job figures of the cycle's table over its moves' OCP motions (joined, without
    the dwells), with the moves' boundaries on the time axes and the vias (tolerance zones) in
    3-D; returns the handle to wait on (None without the plots module)."""
    try:
        from ocp.app.plots import start_job_plots

        traj, _ = _joined(ctxs, [m["dwell_s"] for m in moves])
        lines = [c.problem.p_start + np.outer(np.linspace(0, 1, 20),
                                              c.problem.p_target - c.problem.p_start)
                 for c in ctxs if c.problem.law in ("path", "accel_decel")]
        points = np.vstack(lines) if lines else None
        marks = {"boundaries": [(m["end_s"], m["name"]) for m in moves[:-1]
                                if m["end_s"] is not None],
                 "vias": [{"point": setup.problems[k].p_target.tolist(),
                           "tolerance": mv.tolerance}
                          for k, mv in enumerate(job.moves) if mv.via]}
        return start_job_plots(out, setup.problems[0].robot, traj, table,
                               effort_scale=job.torque_scale, law_points=points,
                               title=f"{job.name} (cycle of {len(job.moves)} moves)",
                               marks=marks)
    except ImportError:
        log.warning("plots skipped")
        return None


# ------------------------------------------------------------------------------------------------
# re-export at another cycle (``cycleopt export`` on a cycle's folder)
# ------------------------------------------------------------------------------------------------
def _cycle_file(job: Job, ctxs) -> dict[str, bytes]:
    """cycle.npz: the resolved job and every move's OCP motion (Hermite-Simpson pieces and
    phase durations), so that ``reexport_cycle`` makes the table again without solving."""
    import io
    import json

    from ocp.profile.trajectory import QuarticPieces

    arrays = {"job_json": np.array(json.dumps(job.raw, default=str)),
              "job_digest": np.array(job.digest)}
    for k, ctx in enumerate(ctxs):
        pieces = ctx.res.trajectory.interpolant
        if not isinstance(pieces, QuarticPieces):
            return {}  # Radau: no storable motion; reexport says so
        arrays.update(pieces.to_arrays(prefix=f"m{k}_"))
        arrays[f"m{k}_durations"] = np.asarray(ctx.res.durations, float)
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    from ocp.app.export import CYCLE_FILE

    return {CYCLE_FILE: buf.getvalue()}


def reexport_cycle(directory: Path, cycle: float | None, fmt: str, summary: dict) -> Path:
    """A cycle's table at another controller cycle (and/or format), made again from the
    stored OCP motions by the same sections and rules, verified before it is written."""
    import json

    from models.errors import ConfigError, VerificationError
    from ocp.app.export import (CYCLE_FILE, FORMATS, _cycle_tag, atomic_write,
                                check_table_rows, setpoints_csv, setpoints_json, setpoints_npz)
    from ocp.app.job import job_from_dict
    from ocp.app.stages import OCP_LIMIT_SLACK

    if fmt not in FORMATS:
        raise ConfigError(f"export: format = {fmt!r}, expected one of {', '.join(FORMATS)}")
    path = Path(directory) / CYCLE_FILE
    try:
        z = np.load(path, allow_pickle=False)
        raw = json.loads(str(z["job_json"]))
    except (OSError, ValueError, KeyError) as exc:
        raise ConfigError(f"{path}: missing or damaged ({type(exc).__name__}); a Radau cycle "
                          "stores no motion: solve the job again") from exc
    stored = str(z["job_digest"]) if "job_digest" in z else None
    if stored != (summary.get("files") or {}).get("job_digest"):
        raise ConfigError(f"{path}: its job ({stored}) is not the one summary.json describes "
                          f"({(summary.get('files') or {}).get('job_digest')}): the folder mixes "
                          "two runs; solve the job again")
    source = str(summary.get("source", path))
    if cycle is not None:  # --cycle is checked as such (as a single move's export does), not
        # as the stored job's postprocess.cycle: that key and file are not where the value is
        from ocp.app.job import cycle_problem

        if not (math.isfinite(cycle) and cycle > 0):
            raise ConfigError(f"export: cycle = {cycle}, must be a positive number of seconds")
        solved = job_from_dict(raw, source)
        why = cycle_problem(solved.robot, float(cycle), solved.acceleration_scale,
                            solved.jerk_scale)
        if why:
            raise ConfigError(f"export: --cycle = {cycle}, {why}")
        check_table_rows(summary, float(cycle))
        raw.setdefault("postprocess", {})["cycle"] = float(cycle)
    job = job_from_dict(raw, source)
    setup = build_cycle(job)
    ctxs = []
    for k, prob in enumerate(setup.problems):
        part = _stored_part(z, k, prob.robot)
        figures = (summary.get("ocp_verification") or [{}] * len(setup.problems))[k]
        chk = OcpCheck(figures, float(figures.get("max_torque_ratio") or 0) <= OCP_LIMIT_SLACK
                       and float(figures.get("max_velocity_ratio") or 0) <= OCP_LIMIT_SLACK)
        prob_k = dataclasses.replace(prob, q_start=part.q[0])
        ptp = _ptp_reference(job, prob_k, part) if len(setup.problems) == 1 else None
        ctxs.append(TableContext(move_job(job, k), prob_k, Solved(part, setup.methods[k], ptp),
                                 chk))
    table, move_of_row, _notes, reason = cycle_table(job, ctxs)
    if table is None:
        raise VerificationError(f"{directory}: no table at cycle {job.cycle}: {reason}")
    ver = verify_cycle(job, setup, ctxs, table, move_of_row)
    if not ver["ok"]:
        raise VerificationError(f"{directory}: the table at cycle {job.cycle} failed "
                                "verification: " + "; ".join(ver.get("violations", [])[:3]))
    robot = setup.problems[0].robot
    data = {"csv": lambda: setpoints_csv(robot, table, move_of_row).encode(),
            "json": lambda: setpoints_json(robot, table, job.cycle).encode(),
            "npz": lambda: setpoints_npz(robot, table)}[fmt]()
    out = Path(directory) / f"setpoints_{_cycle_tag(job.cycle)}.{fmt}"
    atomic_write(out, data)
    return out


def _ptp_reference(job: Job, problem: MinTimeProblem, part):
    """A cycle of one free move was solved with the point-to-point reference
    (``stages.solve_ocp``), which may be its table: made again at the export's cycle."""
    if problem.law != "free" or problem.keep_orientation:
        return None
    return ptp_reference(job, problem, part)


def _stored_part(z, k: int, robot):
    """Move k's OCP motion from cycle.npz as an OcpResult (what the table stage reads)."""
    from ocp.problem.transcription import OcpResult
    from ocp.profile.trajectory import QuarticPieces

    pieces = QuarticPieces.from_arrays(z, prefix=f"m{k}_")
    traj = pieces.trajectory(robot)
    durations = np.asarray(z[f"m{k}_durations"], float)
    return OcpResult(True, "stored", float(durations.sum()), durations, traj.time,
                     traj.position, traj.velocity, traj.acceleration, traj.effort, traj.time,
                     0, 0.0, 0.0, None, traj)
