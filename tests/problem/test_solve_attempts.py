"""solve_problem's bookkeeping: ``iterations`` is every attempt's iterations, each counted once
(the direct solve, the coarse mesh, the fine solve from it, the restart), as
``stats["attempts"]`` lists them; and the restart of the requested mesh from the last iterate
when every other attempt failed."""

import time
from pathlib import Path

import numpy as np
import pytest

from ocp.app.job import load_job
from ocp.app.stages import build_problem
from ocp.problem import solve as solve_mod
from ocp.problem.solve import solve_problem
from ocp.problem.transcription import RESTO_MAX_ITER, Collocation, TranscribedProblem

JOB = Path(__file__).resolve().parents[2] / "configs" / "paper_6dof.yaml"


def test_failed_direct_and_coarse_solves_are_counted_once():
    job = load_job(JOB)
    problem, hint = build_problem(job)
    solver = dict(job.solver, max_iter=3, codegen="off")  # too few: every attempt fails
    res = solve_problem(problem, Collocation(30, job.scheme, job.degree), solver, hint)
    attempts = res.stats["attempts"]
    assert not res.success and [a["start"] for a in attempts] == ["ik", "ik", "restart"]
    assert [a["intervals"] for a in attempts] == [30, 20, 30]
    assert res.iterations == sum(a["iterations"] for a in attempts) == 9
    # a failed restart leaves the failed attempt's result (and status) standing
    assert res.status == attempts[0]["status"] == "Maximum_Iterations_Exceeded"


def test_a_solve_out_of_cpu_time_tries_no_other_start():
    """A direct solve that spent ``max_cpu_time`` ends the solve (each attempt would get the
    whole budget again: three attempts, three times the user's limit)."""
    job = load_job(JOB)
    problem, hint = build_problem(job)
    solver = dict(job.solver, max_cpu_time=1e-3, codegen="off")
    res = solve_problem(problem, Collocation(30, job.scheme, job.degree), solver, hint)
    attempts = res.stats["attempts"]
    assert not res.success and res.status == "Maximum_CpuTime_Exceeded"
    assert [a["start"] for a in attempts] == ["ik"]


def test_no_attempt_starts_once_the_attempts_have_spent_max_cpu_time(monkeypatch):
    """The direct solve fails (max_iter) after the attempts' CPU time passed max_cpu_time: the
    coarse mesh and the restart are not tried (each attempt would get the whole budget again),
    and the status says the budget ended the search."""
    job = load_job(JOB)
    problem, hint = build_problem(job)
    solver = dict(job.solver, max_iter=3, max_cpu_time=0.3, codegen="off")
    real_solve = TranscribedProblem.solve

    def slow(self, problem, guess):
        c0 = time.process_time()
        while time.process_time() - c0 < 0.3:  # (an attempt that took the budget)
            pass
        return real_solve(self, problem, guess)

    monkeypatch.setattr(TranscribedProblem, "solve", slow)
    res = solve_problem(problem, Collocation(30, job.scheme, job.degree), solver, hint)
    attempts = res.stats["attempts"]
    assert [(a["start"], a["intervals"]) for a in attempts] == \
        [("ik", 30), ("ik", 20), ("restart", 30)]
    assert attempts[0]["status"] == "Maximum_Iterations_Exceeded"
    assert [a["status"] for a in attempts[1:]] == ["not tried: Maximum_CpuTime_Exceeded"] * 2
    assert not res.success and res.status == "Maximum_CpuTime_Exceeded"


def test_a_mesh_whose_attempts_all_fail_is_restarted_from_its_last_iterate(monkeypatch):
    """The first two solves (direct IK start on 30 intervals, the coarse mesh) are forced to
    fail (run by an NLP of the same mesh with max_iter=8); the restart of the 30-interval
    mesh from the direct solve's last iterate then solves it, to the T of the direct solve
    that is not forced to fail."""
    job = load_job(JOB)
    problem, hint = build_problem(job)
    solver = dict(job.solver, codegen="off")
    method = Collocation(30, job.scheme, job.degree)
    plain = solve_problem(problem, method, solver, hint)
    assert plain.success and [a["start"] for a in plain.stats["attempts"]] == ["ik"]

    real_solve, calls = TranscribedProblem.solve, []

    def failing_first_two(self, problem, guess):
        calls.append(self.mesh.n_nodes)
        if len(calls) <= 2:
            capped = solve_mod.transcribe(problem, self.method, {**solver, "max_iter": 8})
            return real_solve(capped, problem, guess)
        return real_solve(self, problem, guess)

    monkeypatch.setattr(TranscribedProblem, "solve", failing_first_two)
    res = solve_problem(problem, method, solver, hint)
    attempts = res.stats["attempts"]
    assert [(a["start"], a["intervals"]) for a in attempts] == \
        [("ik", 30), ("ik", 20), ("restart", 30)]
    assert [a["status"] for a in attempts[:2]] == ["Maximum_Iterations_Exceeded"] * 2
    assert res.success and attempts[-1]["status"] == res.status
    assert res.iterations == sum(a["iterations"] for a in attempts)
    # the same T (the joints the law leaves free are pinned by the tiny regulariser only)
    assert res.cycle_time == pytest.approx(plain.cycle_time, rel=1e-6)
    assert np.isclose(res.durations.sum(), res.cycle_time)


def test_ipopt_stops_a_solve_stuck_in_restoration():
    """A solve that stays in IPOPT's restoration phase stops after RESTO_MAX_ITER successive
    iterations (then the next attempt starts) instead of running on to max_iter."""
    job = load_job(JOB)
    problem, _ = build_problem(job)
    tp = solve_mod.transcribe(problem, Collocation(10, job.scheme, job.degree),
                              dict(job.solver, codegen="off"))
    opts = tp._warm_source[1]
    assert opts["ipopt.max_resto_iter"] == RESTO_MAX_ITER < opts["ipopt.max_iter"]


def test_a_start_from_another_mesh_comes_first_and_out_of_time_ends_the_solve():
    """``start`` (a solution on another mesh, ``ocp.app.refine``) is the first attempt
    ("refine"): it reaches the optimum of the requested mesh's own solve from the IK guess; once
    it has spent ``max_cpu_time``, no IK start follows (it would get the whole budget again)."""
    job = load_job(JOB)
    problem, hint = build_problem(job)
    solver = dict(job.solver, codegen="off")
    coarse = solve_problem(problem, Collocation(10, job.scheme, job.degree), solver, hint)
    direct = solve_problem(problem, Collocation(30, job.scheme, job.degree), solver, hint)
    assert coarse.success and direct.success
    res = solve_problem(problem, Collocation(30, job.scheme, job.degree), solver, hint,
                        start=coarse)
    assert [a["start"] for a in res.stats["attempts"]] == ["refine"] and res.success
    assert res.cycle_time == pytest.approx(direct.cycle_time, rel=1e-6)
    tight = dict(solver, max_cpu_time=1e-3)
    res = solve_problem(problem, Collocation(30, job.scheme, job.degree), tight, hint,
                        start=coarse)
    assert [a["start"] for a in res.stats["attempts"]] == ["refine"]
    assert not res.success and res.status == "Maximum_CpuTime_Exceeded"


def test_a_move_longer_than_a_thousand_seconds_is_solved():
    """A phase's duration was bounded by 1000 s: a slow arm's long move came out
    "Infeasible_Problem_Detected" with a hint about torques. Velocity-limited (the velocity
    limits scaled down, the accelerations not), T scales as 1 / velocity_scale: 25 x the
    80 s at 1e-2, ~2000 s, at 4e-4."""
    from ocp.app.job import job_from_dict, read_job_dict

    times = {}
    for scale in (1e-2, 4e-4):
        data = read_job_dict(JOB)
        data["limits"] = {"velocity_scale": scale}
        job = job_from_dict(data, "slow.yaml")
        problem, hint = build_problem(job)
        res = solve_problem(problem, Collocation(20, job.scheme, job.degree),
                            dict(job.solver, codegen="off"), hint)
        assert res.success, (scale, res.status)
        times[scale] = res.cycle_time
    assert times[4e-4] > 1000.0
    assert times[4e-4] == pytest.approx(25.0 * times[1e-2], rel=1e-3)
