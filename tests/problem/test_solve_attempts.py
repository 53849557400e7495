"""solve_problem's bookkeeping: ``iterations`` is every attempt's iterations, each counted once
(the direct solve, the coarse mesh, the fine solve from it), as ``stats["attempts"]`` lists
them."""

from pathlib import Path

from ocp.app.job import load_job
from ocp.app.stages import build_problem
from ocp.problem.solve import solve_problem
from ocp.problem.transcription import Collocation

JOB = Path(__file__).resolve().parents[2] / "configs" / "paper_6dof.yaml"


def test_failed_direct_and_coarse_solves_are_counted_once():
    job = load_job(JOB)
    problem, hint = build_problem(job)
    solver = dict(job.solver, max_iter=3, codegen="off")  # too few: every attempt fails
    res = solve_problem(problem, Collocation(30, job.scheme, job.degree), solver, hint)
    attempts = res.stats["attempts"]
    assert not res.success and [a["start"] for a in attempts] == ["ik", "ik"]
    assert [a["intervals"] for a in attempts] == [30, 20]
    assert res.iterations == sum(a["iterations"] for a in attempts) == 6
