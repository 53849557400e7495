"""Solve a MinTimeProblem: cached transcription, IK guess, coarse-to-fine continuation."""

from __future__ import annotations

import logging
import time

import numpy as np

from ocp.problem.guess import initial_guess
from ocp.problem.min_time import MinTimeProblem
from ocp.problem.build import transcribe
from ocp.problem.transcription import Collocation, OcpResult, TranscribedProblem

log = logging.getLogger(__name__)

COARSE_INTERVALS = 20


def guess_from_result(problem: MinTimeProblem, res: OcpResult, tp: TranscribedProblem) -> dict:
    """Resample a solution onto ``tp``'s mesh (law states recomputed from the gripper path)."""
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


def solve_problem(problem: MinTimeProblem, method: Collocation, solver: dict,
                  q_end_hint=None) -> OcpResult:
    """Solve on the requested mesh from the IK guess; if that fails, solve a coarser mesh
    (COARSE_INTERVALS, or half the requested one if that is not finer) and start the requested
    mesh from its solution.

    Measured on the example jobs (50 intervals), the direct solve takes 13-27 iterations, the
    coarse-to-fine route 50-190 in total, so continuation is the fallback, not the default.
    ``iterations`` and ``solve_time`` count every attempt; ``stats["attempts"]`` lists them."""
    t0 = time.perf_counter()
    tp = transcribe(problem, method, solver)
    res = tp.solve(problem, initial_guess(problem, tp, q_end_hint))
    attempts = [{"intervals": method.intervals, "start": "ik", "status": res.status,
                 "iterations": res.iterations}]
    n_coarse = COARSE_INTERVALS if method.intervals > COARSE_INTERVALS else \
        max(method.intervals // 2, 2 * problem.n_phases)
    if not res.success and n_coarse < method.intervals:
        log.info("direct solve failed (%s); trying coarse-to-fine continuation", res.status)
        ctp = transcribe(problem, Collocation(n_coarse, method.scheme, method.degree), solver)
        coarse = ctp.solve(problem, initial_guess(problem, ctp, q_end_hint))
        attempts.append({"intervals": n_coarse, "start": "ik", "status": coarse.status,
                         "iterations": coarse.iterations})
        log.info("coarse solve (%d intervals): %s, T = %.4f s", n_coarse, coarse.status,
                 coarse.cycle_time)
        spent_iter = res.iterations + coarse.iterations
        spent_time = res.solve_time + coarse.solve_time
        if coarse.success:
            res = tp.solve(problem, guess_from_result(problem, coarse, tp))
            attempts.append({"intervals": method.intervals, "start": "coarse",
                             "status": res.status, "iterations": res.iterations})
        res.iterations += spent_iter
        res.solve_time += spent_time
    res.stats["attempts"] = attempts
    res.stats["wall_time_s"] = time.perf_counter() - t0
    return res
