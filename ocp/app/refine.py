"""Solve the moves, check their OCP, and refine the mesh of a move whose OCP passes a position
limit between its nodes by more than a table can take.

The OCP bounds the joint positions at its nodes only (``ocp.profile.position_limits``). Where
a joint rides a limit, its motion between the nodes dips past it by the discretisation error;
the table that follows the OCP lifts a dip of up to ``MAX_LIFT`` x the joint's range back
inside, and fails the row check on a deeper one whatever the retiming, which leaves the path,
and so the dip, where it is (fuzzed cycles failed so with exit 1: a Panda elbow 6.1 mrad past
on 12 intervals, the paper arm's q5 3.55 mm past on 8). Such a dip shrinks with the mesh
(about as h^1.7: q5 0.55 mm on 24 intervals, none the table could not lift on 48), so every
move whose OCP dips deeper than the lift takes is solved again on a finer mesh, from the
solution resampled onto it, the other moves on their meshes: its intervals x (dip / aim)
^ (1 / ``ORDER``), aiming at ``TARGET`` x the lift and at least ``SHRINK`` x shallower, at most
``MAX_FACTOR`` x per round and ``MAX_REFINED`` in all; at most ``MAX_ROUNDS`` rounds, within
the CPU time left of ``solver.max_cpu_time``. A cycle's table can also fail on a shallower dip
the lift could not take (its fade needs more room than the section leaves): then one more
round refines every move that dips at all (``refine_after_table``). A refinement that does
not solve leaves the solution it started from (the job then fails on the table as before,
with the hint to raise the intervals). ``summary["mesh_refinement"]`` lists the rounds. A dip
the lift takes is left to the lift: jobs whose tables hold are solved exactly as before.
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field

import numpy as np

from ocp.app.cycle import CycleSetup, MovesSolved, check_moves, solve_moves
from ocp.app.job import Job
from ocp.problem.transcription import Collocation
from ocp.problem.verify import dense_times
from ocp.profile.position_limits import MAX_LIFT

#: rounds of refinement at most (each solves the whole cycle again)
MAX_ROUNDS = 2
#: a refined move's intervals at most this many times its mesh's, per round
MAX_FACTOR = 4
#: the most intervals refinement gives a move (the NLP grows with the mesh)
MAX_REFINED = 200
#: the dip a refined mesh aims at, as a share of what the lift takes
TARGET = 0.5
#: ... and at most this many times shallower than the dip it refines
SHRINK = 4.0
#: after a table failed on a position limit: the dips refined, as a share of what the lift
#: takes (the row check's tolerance, 1e-6 x the range)
AFTER_TABLE = 1e-3
#: the order the dip is assumed to shrink with the interval length (measured ~1.7; lower
#: asks for more intervals)
ORDER = 1.5
#: samples per interval of the search for a dip (the OCP check's grid has 10)
SAMPLES = 20


@dataclass
class Dip:
    """Move ``move``'s OCP motion past joint ``joint``'s limit by ``depth`` ([rad] or [m])
    between its nodes, more than the lift takes (``allowed``)."""

    move: int
    joint: str
    depth: float
    allowed: float


@dataclass
class Checked:
    """What ``solve_and_check`` returns: the setup and the moves as finally solved, the table
    contexts and OCP check figures (None where the solve failed), why the job fails here
    ((reason, hint) or None), the refinement rounds, and when (this process's CPU time) the
    job's ``solver.max_cpu_time`` ends."""

    setup: CycleSetup
    solved: MovesSolved
    ctxs: list
    checks: list | None
    failure: tuple[str, str] | None
    rounds: list[dict] = field(default_factory=list)
    cpu_end: float = math.inf


def solve_and_check(job: Job, setup: CycleSetup, warm=None, lean: bool = False) -> Checked:
    """Solve the moves (``solve_moves``) and check their OCP (``check_moves``), refining the
    mesh of the moves that dip past a position limit (module docstring)."""
    cpu_end = time.process_time() + float(job.solver.get("max_cpu_time", 300.0))
    solved = solve_moves(job, setup, warm=warm)
    rounds: list[dict] = []
    while True:
        out = _checked(job, setup, solved, rounds, cpu_end, lean)
        if out.failure or len(rounds) >= MAX_ROUNDS:
            return out
        dips = deep_dips(setup, solved)
        finer = _round(job, setup, solved, dips, rounds, cpu_end) if dips else None
        if finer is None:
            return out
        setup, solved = finer


def refine_after_table(job: Job, checked: Checked, violations: list,
                       lean: bool = False) -> Checked | None:
    """A cycle whose table failed on a position limit where a move's OCP passes it between
    its nodes by less than the lift takes, but the lift could not (its fade needs more room
    than the section leaves: a UR10 wrist 5 mrad past, 0.3 s before a stop): one more round
    for such moves (every dip past the row check's tolerance, ``SHRINK`` x shallower), checked
    again; None if no round was made or it did not solve."""
    if not any(str(v).startswith("position of joint") for v in violations) or \
            len(checked.rounds) >= MAX_ROUNDS:
        return None
    dips = deep_dips(checked.setup, checked.solved, least=AFTER_TABLE)
    finer = _round(job, checked.setup, checked.solved, dips, checked.rounds,
                   checked.cpu_end) if dips else None
    if finer is None:
        return None
    return _checked(job, *finer, checked.rounds, checked.cpu_end, lean)


def _checked(job, setup, solved, rounds, cpu_end, lean) -> Checked:
    if solved.failure:
        return Checked(setup, solved, [], None, solved.failure, rounds, cpu_end)
    ctxs, checks, path_failure = check_moves(job, setup, solved, lean=lean)
    return Checked(setup, solved, ctxs, checks, path_failure, rounds, cpu_end)


def _round(job, setup, solved, dips, rounds, cpu_end):
    """One refinement round (recorded in ``rounds``): (setup, solved) on the finer meshes, or
    None if it was not tried or did not solve (its iterations then count in ``solved``)."""
    methods = finer_methods(setup.methods, dips)
    record = {"moves": [_dip_record(job, d, setup.methods, methods) for d in dips]}
    rounds.append(record)
    left = cpu_end - time.process_time()
    if methods == setup.methods or left <= 0:
        record["status"] = ("not tried: Maximum_CpuTime_Exceeded" if left <= 0 else
                            f"not tried: every such move has {MAX_REFINED} intervals")
        return None
    finer = dataclasses.replace(setup, methods=methods)
    again = solve_moves(job, finer, start=solved, cpu_seconds=left)
    record.update(status=again.summary.get("solver_status"),
                  iterations=again.summary.get("iterations"),
                  solve_time_s=again.summary.get("solve_time_s"))
    if again.failure:  # the coarser solution stands (its table may still hold)
        _count_into(solved.summary, again.summary)
        return None
    _count_into(again.summary, solved.summary, before=True)
    return finer, again


def deep_dips(setup: CycleSetup, solved: MovesSolved, least: float = 1.0) -> list[Dip]:
    """Per move, the joint whose OCP motion passes a position limit by the most (relative to
    what the lift takes), where that is more than ``least`` x what the lift takes."""
    out = []
    for k, (prob, sol) in enumerate(zip(setup.problems, solved.moves)):
        res, lim = sol.res, prob.robot.limits
        if res.trajectory is None:
            continue
        q = np.asarray(res.trajectory.sample(dense_times(res, SAMPLES))[0], float)
        lo = np.asarray(lim.position_lower, float)
        hi = np.asarray(lim.position_upper, float)
        span = hi - lo
        ok = np.isfinite(span) & (span > 0)
        if not ok.any():
            continue
        past = np.maximum(np.max(lo - q, axis=0), np.max(q - hi, axis=0))
        allowed = MAX_LIFT * np.where(ok, span, 1.0)
        share = np.where(ok, past / allowed, 0.0)  # (a joint without a range: never past)
        j = int(np.argmax(share))
        if share[j] > least:
            out.append(Dip(k, prob.robot.joint_names[j], float(past[j]), float(allowed[j])))
    return out


def finer_methods(methods: list[Collocation], dips: list[Dip]) -> list[Collocation]:
    """The moves' methods with the dipping moves' intervals raised (module docstring)."""
    out = list(methods)
    for d in dips:
        m = methods[d.move]
        aim = min(TARGET * d.allowed, d.depth / SHRINK)
        want = math.ceil(m.intervals * (d.depth / aim) ** (1.0 / ORDER))
        n = min(want, MAX_FACTOR * m.intervals, max(MAX_REFINED, m.intervals))
        out[d.move] = Collocation(max(n, m.intervals), m.scheme, m.degree)
    return out


def _dip_record(job: Job, d: Dip, before: list, after: list) -> dict:
    name = job.moves[d.move].name if job.is_cycle else job.name
    return {"move": d.move, "name": name, "joint": d.joint, "past_limit": d.depth,
            "lift_limit": d.allowed, "intervals_before": before[d.move].intervals,
            "intervals_after": after[d.move].intervals}


def _count_into(summary: dict, other: dict, before: bool = False) -> None:
    """Every solve counts: ``other``'s iterations, times and attempts added to ``summary``'s
    (``before``: its attempts came first)."""
    for key in ("iterations", "solve_time_s", "setup_time_s"):
        if isinstance(summary.get(key), (int, float)) and isinstance(other.get(key), (int, float)):
            summary[key] += other[key]
    mine, theirs = list(summary.get("solve_attempts", [])), list(other.get("solve_attempts", []))
    summary["solve_attempts"] = theirs + mine if before else mine + theirs
