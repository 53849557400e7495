"""Solve a MinTimeProblem: cached transcription, IK guess, coarse-to-fine continuation."""

from __future__ import annotations

import logging
import time
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from models.errors import is_interrupt

from ocp.problem.build import transcribe
from ocp.problem.guess import initial_guess
from ocp.problem.min_time import MinTimeProblem
from ocp.problem.transcription import Collocation, OcpResult, TranscribedProblem

log = logging.getLogger(__name__)

COARSE_INTERVALS = 20


def guess_from_result(problem: MinTimeProblem, res: OcpResult, tp: TranscribedProblem,
                      exact: bool = False) -> dict:
    """A solution as a start on ``tp``'s mesh: resampled (law states recomputed from the
    gripper path); ``exact``: its own node values where the meshes are the same
    (``_same_mesh``: a solution stays a solution). A failed solve is restarted from the
    resampled iterate on purpose (``_restart``)."""
    if exact and _same_mesh(res, tp):
        return _node_guess(problem, res, tp)
    return _resampled(problem, res, tp)


def _resampled(problem: MinTimeProblem, res: OcpResult, tp: TranscribedProblem) -> dict:
    """A solution resampled onto ``tp``'s mesh (law states recomputed from the gripper path)."""
    times = tp.mesh.node_times(res.durations)
    q, qd, qdd = res.trajectory.sample(times)
    ctrl = tp.mesh.control_nodes
    guess = {"T": res.durations, "q": q, "qd": qd, "qdd": qdd[ctrl]}
    p0, pT = problem.p_start, problem.p_target
    if problem.law in ("path", "accel_decel"):
        d = pT - p0
        ll = float(d @ d) or 1.0
        robot = problem.robot
        guess["z"] = (((robot.tool_position(q) - p0) @ d) / ll)[:, None]
        guess["zd"] = (((robot.tool_jacobian_batch(q, qd)) @ d) / ll)[:, None]
        zdd_nodes = np.gradient(guess["zd"][:, 0], times)
        guess["zdd"] = zdd_nodes[ctrl][:, None]
        if problem.law == "accel_decel":
            t1, t2 = res.durations
            s1 = guess["z"][np.searchsorted(times, t1), 0]
            guess["A"] = np.array([2 * s1 / t1**2, -2 * (1 - s1) / t2**2])
    elif problem.law == "constant_acceleration":
        w = res.law_acceleration
        guess["w"] = w
        guess["z"] = p0 + np.outer(times, problem.v0) + 0.5 * np.outer(times**2, w)
        guess["zd"] = problem.v0 + np.outer(times, w)
    return guess


def _same_mesh(res: OcpResult, tp: TranscribedProblem) -> bool:
    """Whether ``res`` was solved on ``tp``'s mesh: the same node and control times."""
    times = np.asarray(res.node_times, float)
    return (len(res.durations) == tp.mesh.n_phases and times.shape[0] == tp.mesh.n_nodes
            and np.shape(res.qdd_controls)[0] == tp.mesh.n_controls
            and np.allclose(tp.mesh.node_times(res.durations), times, rtol=0, atol=1e-12)
            and np.allclose(times[tp.mesh.control_nodes], res.control_times, rtol=0,
                            atol=1e-12))


def _node_guess(problem: MinTimeProblem, res: OcpResult, tp: TranscribedProblem) -> dict:
    """The solution's own node values: a solution of one move is then a point that satisfies
    this mesh's collocation equations (resampling through the interpolant broke them by up
    to 0.09 in scaled rows, which sent a cycle started from its moves solved alone into
    IPOPT's restoration phase). The law's states are the solved ones when the law is the
    same, else recomputed from the gripper path."""
    guess = {"T": np.asarray(res.durations, float), "q": np.asarray(res.q, float),
             "qd": np.asarray(res.qd, float), "qdd": np.asarray(res.qdd_controls, float)}
    law = res.law_nodes or {}
    wanted = {"path": ("z", "zd", "zdd"), "accel_decel": ("z", "zd", "A")}.get(problem.law)
    if wanted is not None and all(k in law for k in wanted) \
            and np.shape(law["z"]) == (tp.mesh.n_nodes, tp.m - tp.n):
        guess.update({k: np.asarray(law[k], float) for k in wanted})
        return guess
    if wanted is None and problem.law != "constant_acceleration":
        return guess
    full = _resampled(problem, res, tp)
    return {**full, **{k: guess[k] for k in ("T", "q", "qd", "qdd")}}


# ------------------------------------------------------------------------------------------------
# warm starts (studies): each case from the nearest finished case of its structure
# ------------------------------------------------------------------------------------------------
WARM_STORE_SIZE = 256  # solutions kept per structure and scope (the most recent)


@dataclass
class _Stored:
    features: np.ndarray
    label: object
    point: object  # transcription.SolutionPoint


class WarmStore:
    """The solutions of finished cases in this process, per (scope, NLP structure): a bounded
    store (the ``WARM_STORE_SIZE`` most recent per key) that ``nearest`` searches by the
    distance between the cases' feature vectors (their swept values, normalised)."""

    def __init__(self, size: int = WARM_STORE_SIZE):
        self.size = size
        self._by_key: dict = {}

    def nearest(self, key, features) -> _Stored | None:
        entries = self._by_key.get(key)
        if not entries:
            return None
        f = np.asarray(features, dtype=float)
        best, best_d = None, np.inf
        for e in reversed(entries):  # ties: the most recent
            if e.features.shape != f.shape:
                continue
            d = float(np.sum((e.features - f) ** 2))
            if d < best_d:
                best, best_d = e, d
        return best

    def add(self, key, features, label, point) -> None:
        entries = self._by_key.setdefault(key, deque(maxlen=self.size))
        entries.append(_Stored(np.asarray(features, dtype=float), label, point))

    def clear(self) -> None:
        self._by_key.clear()

    def __len__(self) -> int:
        return sum(len(v) for v in self._by_key.values())


#: the store of this process (study workers are long-lived: it serves every case they run)
WARM_STORE = WarmStore()


@dataclass
class WarmStart:
    """A request to warm-start one solve, and what came of it.

    ``scope`` (e.g. the study file) and the NLP's structure key select the store's entries;
    ``features`` (the case's swept values, normalised) find the nearest; ``label`` names this
    case for later ones (e.g. its case index). ``solve_problem`` fills in ``source`` (the label
    it started from, None: cold), ``status`` ("cold": no neighbour or no warm-capable NLP;
    "warm": solved from the neighbour; "fallback": the warm solve failed with ``reason``, the
    cold IK start was used) and ``store``s the solution when the solve succeeds."""

    features: object = ()
    label: object = None
    scope: object = None
    store: WarmStore = field(default_factory=lambda: WARM_STORE)
    source: object = None
    status: str = "cold"
    reason: str = ""
    iterations: int = 0  # of the warm attempt (also when it failed)
    setup_time: float = 0.0  # building the warm-start solver, if this solve had to (once)
    store_key: object = None  # set by solve_problem: (scope, the NLP's structure key)

    def key(self, tp) -> tuple:
        return (self.scope, getattr(tp, "cache_key", None) or id(tp))

    def keep(self, res: OcpResult) -> None:
        """Store a successful solution (of the NLP ``solve_problem`` used) for the next
        cases."""
        if self.store_key is not None and res.success and \
                getattr(res, "point", None) is not None:
            self.store.add(self.store_key, self.features, self.label, res.point)


def _warm_attempt(problem, tp, guess, warm: WarmStart) -> OcpResult | None:
    """The solve from the nearest stored neighbour, or None (no neighbour, or the warm solve
    failed: ``warm.status`` says which)."""
    if not getattr(tp, "warm_starts", False):
        return None
    near = warm.store.nearest(warm.key(tp), warm.features)
    if near is None:
        return None
    warm.source = near.label
    first = getattr(tp, "_warm", None) is None
    try:
        res = tp.solve_warm(problem, near.point, guess)
        if first:
            warm.setup_time = float(getattr(tp, "warm_setup_time", 0.0))
    except (ValueError, RuntimeError) as exc:  # a point of another size, an IPOPT error
        warm.status, warm.reason = "fallback", f"{type(exc).__name__}: {exc}"
        log.info("warm start from %s failed (%s); cold start", near.label, warm.reason)
        return None
    warm.iterations = res.iterations
    if not res.success:
        warm.status, warm.reason = "fallback", f"solver status {res.status}"
        log.info("warm start from %s: %s; cold start", near.label, res.status)
        return res
    warm.status = "warm"
    return res


def solve_problem(problem: MinTimeProblem, method: Collocation, solver: dict,
                  q_end_hint=None, warm: WarmStart | None = None,
                  cpu_end: float | None = None, start: OcpResult | None = None) -> OcpResult:
    """Solve on the requested mesh from the IK guess; if that fails, solve a coarser mesh
    (COARSE_INTERVALS, or half the requested one if that is not finer) and start the requested
    mesh from its solution.

    Measured on the example jobs (50 intervals), the direct solve takes 13-27 iterations, the
    coarse-to-fine route 50-190 in total, so continuation is the fallback, not the default.
    ``iterations`` and ``solve_time`` count every attempt; ``stats["attempts"]`` lists them.

    If every attempt fails, the requested mesh is solved once more from the last iterate on it
    (``_restart``: attempt ``"restart"``).

    ``warm`` (studies): first solve from the nearest finished case of the same structure
    (``WarmStart``; the same NLP as the cold solve: t_ref, parameters and bounds from the IK
    guess); if that fails, everything above from the IK guess, as without ``warm``.

    No further attempt starts once the attempts so far have spent ``solver["max_cpu_time"]``
    of CPU time (each IPOPT run has that limit too), or once this process's CPU time passes
    ``cpu_end`` (a caller's budget: a cycle's moves solved alone): the result then has the
    status ``Maximum_CpuTime_Exceeded``, and the attempt not tried says so.

    ``start``: a solution of the same problem on another mesh (``ocp.app.refine``: the coarser
    one), resampled onto this one and solved from first (attempt ``"refine"``); if that
    fails, everything above from the IK guess."""
    t0, c0 = time.perf_counter(), time.process_time()
    budget = float(solver.get("max_cpu_time", 300.0))

    def time_left(name: str, intervals: int) -> bool:
        now = time.process_time()
        if now - c0 < budget and (cpu_end is None or now < cpu_end):
            return True
        attempts.append({"intervals": intervals, "start": name,
                         "status": "not tried: Maximum_CpuTime_Exceeded", "iterations": 0})
        return False

    tp = transcribe(problem, method, solver)
    guess = initial_guess(problem, tp, q_end_hint)
    attempts = []
    spent_iter, spent_time = 0, 0.0
    res = _early_attempt(problem, tp, guess, method, warm, start, attempts)
    if res is not None and (res.success or res.status in OUT_OF_TIME
                            or not time_left("ik", method.intervals)):
        return _finished(res, attempts, t0)
    if res is not None:
        spent_iter, spent_time = res.iterations, res.solve_time
    res = tp.solve(problem, guess)
    res.iterations += spent_iter
    res.solve_time += spent_time
    attempts.append({"intervals": method.intervals, "start": "ik", "status": res.status,
                     "iterations": res.iterations - spent_iter})
    n_coarse = COARSE_INTERVALS if method.intervals > COARSE_INTERVALS else \
        max(method.intervals // 2, 2 * problem.n_phases)
    if not res.success and n_coarse < method.intervals and res.status not in OUT_OF_TIME \
            and time_left("ik", n_coarse):
        log.info("direct solve failed (%s); trying coarse-to-fine continuation", res.status)
        ctp = transcribe(problem, Collocation(n_coarse, method.scheme, method.degree), solver)
        coarse = ctp.solve(problem, initial_guess(problem, ctp, q_end_hint))
        attempts.append({"intervals": n_coarse, "start": "ik", "status": coarse.status,
                         "iterations": coarse.iterations})
        log.info("coarse solve (%d intervals): %s, T = %.4f s", n_coarse, coarse.status,
                 coarse.cycle_time)
        # every attempt counts once: the direct solve (res) is kept when the coarse one failed
        spent_iter, spent_time = coarse.iterations, coarse.solve_time
        if coarse.success and time_left("coarse", method.intervals):
            spent_iter += res.iterations
            spent_time += res.solve_time
            res = tp.solve(problem, guess_from_result(problem, coarse, tp))
            attempts.append({"intervals": method.intervals, "start": "coarse",
                             "status": res.status, "iterations": res.iterations})
        res.iterations += spent_iter
        res.solve_time += spent_time
    if not res.success and _restartable(res) and time_left("restart", method.intervals):
        res = _restart(problem, tp, res, attempts, method.intervals)
    return _finished(res, attempts, t0)


def _finished(res: OcpResult, attempts: list, t0: float) -> OcpResult:
    """``res`` with its attempts and wall time in ``stats``; a failure that left an attempt
    untried for want of CPU time says so in its status."""
    if not res.success and attempts[-1]["status"].startswith("not tried"):
        res.status = "Maximum_CpuTime_Exceeded"  # (the budget ended the search)
    res.stats["attempts"] = attempts
    res.stats["wall_time_s"] = time.perf_counter() - t0
    return res


#: IPOPT statuses that end a solve's attempts: the user's time budget is spent (each attempt
#: would get the whole ``max_cpu_time`` again) or the user stopped it
OUT_OF_TIME = ("Maximum_CpuTime_Exceeded", "Maximum_WallTime_Exceeded", "User_Requested_Stop")
#: IPOPT statuses after which no restart is tried: the user's time budget is spent, the last
#: iterate holds no numbers to start from, or IPOPT ended at a point of local infeasibility
#: (a restart from it would most likely end there again: an infeasible job fails without it)
NO_RESTART = OUT_OF_TIME + ("Invalid_Number_Detected", "Infeasible_Problem_Detected")


def _early_attempt(problem, tp, guess, method, warm: WarmStart | None,
                   start: OcpResult | None, attempts: list) -> OcpResult | None:
    """The attempt before the IK guess's, if any (listed in ``attempts``): from a study's
    nearest finished case (``warm``), else from another mesh's solution (``start``)."""
    if warm is not None:
        warm.store_key = warm.key(tp) if getattr(tp, "warm_starts", False) else None
        res = _warm_attempt(problem, tp, guess, warm)
        if res is not None:
            attempts.append({"intervals": method.intervals, "start": "warm",
                             "from": warm.source, "status": res.status,
                             "iterations": res.iterations})
            return res
    if start is None:
        return None
    res, status = _from_another_mesh(problem, tp, start)
    attempts.append({"intervals": method.intervals, "start": "refine", "status": status,
                     "iterations": 0 if res is None else res.iterations})
    return res


def _from_another_mesh(problem: MinTimeProblem, tp: TranscribedProblem,
                       start: OcpResult) -> tuple[OcpResult | None, str]:
    """(the problem solved on ``tp``'s mesh from ``start``, a solution on another mesh,
    resampled; its status). An error in that start is a failed attempt (result None): the IK
    start follows."""
    try:
        res = tp.solve(problem, guess_from_result(problem, start, tp))
    except (ValueError, RuntimeError, ArithmeticError) as exc:
        if is_interrupt(exc):
            raise
        log.info("start from the other mesh failed: %s: %s", type(exc).__name__, exc)
        return None, f"error: {type(exc).__name__}"
    return res, res.status


def _restartable(res: OcpResult) -> bool:
    """A failed solve whose last iterate (on the requested mesh) can start another one."""
    if res.status in NO_RESTART or res.trajectory is None:
        return False
    d = np.asarray(res.durations, float)
    return bool(np.all(np.isfinite(d)) and np.all(d > 0) and np.all(np.isfinite(res.q))
                and np.all(np.isfinite(res.qd)))


def _restart(problem: MinTimeProblem, tp: TranscribedProblem, failed: OcpResult,
             attempts: list, intervals: int) -> OcpResult:
    """The last resort: the requested mesh once more, from the last iterate of the failed
    solve on it (``guess_from_result``: its motion resampled, the law's states recomputed from
    it, the NLP scaled by its T instead of the slow IK guess's).

    IPOPT can stall near a solution: the PUMA 560 path law at 12 intervals (on an AMD EPYC,
    not on the Intel machines) came within 0.05 % of the optimal T with a primal infeasibility
    of ~3e-6 it could not reduce (multipliers ~400, nearly dependent law and defect rows), and
    stayed in the restoration phase until ``max_iter``. Restarted with the same NLP, scaling
    and iterate it stalls again; from the resampled, re-scaled iterate it converges in 14
    iterations. Jobs whose earlier attempts solve never get here. The restart's iterations and
    time add to the failed attempts'; if it fails too, the failed attempt's result stands, so
    a failed job reports what it reported before."""
    log.info("solve failed (%s); restarting the %d-interval mesh from its last iterate "
             "(T = %.4f s)", failed.status, intervals, failed.cycle_time)
    again = tp.solve(problem, guess_from_result(problem, failed, tp))
    attempts.append({"intervals": intervals, "start": "restart", "status": again.status,
                     "iterations": again.iterations})
    keep = again if again.success else failed
    other = failed if again.success else again
    keep.iterations += other.iterations
    keep.solve_time += other.solve_time
    return keep
