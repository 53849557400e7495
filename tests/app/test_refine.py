"""Mesh refinement of a move whose OCP passes a position limit between its nodes
(``ocp.app.refine``): found where, refined how, and the table that follows it checked from the
written CSV against the robot file's limits and a finer mesh's optimum."""

from __future__ import annotations

import csv
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest
import yaml

from ocp.app import refine
from ocp.app.job import job_from_dict
from ocp.app.pipeline import run_job
from ocp.problem.transcription import Collocation
from ocp.profile.position_limits import MAX_LIFT

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def paper_job(intervals: int, law: str = "accel_decel") -> dict:
    """The README's paper job (q5 rides its lower limit 0: on 4 intervals its OCP dips 2.2 mm
    past it between the nodes, 7x what the table's lift takes; on 50 it does not)."""
    data = yaml.safe_load((CONFIGS / "paper_6dof.yaml").read_text())
    data["robot"] = yaml.safe_load((CONFIGS / "robots" / "paper_6dof.yaml").read_text())
    data["transcription"]["intervals"] = intervals
    data["law"] = {"type": law}
    data.update(plots=False, solver={"codegen": False})
    return data


def q5_range() -> tuple[float, float]:
    robot = yaml.safe_load((CONFIGS / "robots" / "paper_6dof.yaml").read_text())
    return tuple(float(v) for v in robot["joints"][4]["limits"]["position"])


def column(path: Path, name: str) -> np.ndarray:
    with open(path) as fh:
        return np.array([float(r[name]) for r in csv.DictReader(fh)])


def test_a_move_whose_ocp_dips_past_a_position_limit_is_solved_on_a_finer_mesh(tmp_path):
    """It used to fail (the table, lifted or not, left q5's range or the law's path); now the
    move is solved again on a finer mesh and every written row is inside q5's range, at the
    cycle time of the same job on 50 intervals (1 %)."""
    s = run_job(job_from_dict(paper_job(4), "paper.yaml"), tmp_path / "coarse")
    assert s["status"] == "solved", (s.get("reason"), s.get("mesh_refinement"))
    (rnd,) = s["mesh_refinement"]
    (move,) = rnd["moves"]
    assert move["joint"] == "q5" and move["intervals_before"] == 4
    assert move["past_limit"] > move["lift_limit"] == pytest.approx(MAX_LIFT * 0.3)
    assert s["intervals"] == move["intervals_after"] > 4
    assert rnd["status"] == "Solve_Succeeded"
    lo, hi = q5_range()
    q5 = column(tmp_path / "coarse" / "setpoints.csv", "q5_position")
    tol = 1e-6 * (hi - lo)
    assert q5.min() >= lo - tol and q5.max() <= hi + tol
    ref = run_job(job_from_dict(paper_job(50), "paper.yaml"), tmp_path / "fine")
    assert ref["status"] == "solved" and "mesh_refinement" not in ref
    assert abs(s["cycle_time_s"] - ref["cycle_time_s"]) <= 0.01 * ref["cycle_time_s"]
    # every solve counts: the refinement's iterations are in the job's
    assert s["iterations"] >= rnd["iterations"] + 1
    assert [a["start"] for a in s["solve_attempts"]][-1] == "refine"


def test_a_refinement_that_fails_leaves_the_coarse_solution_and_says_so(tmp_path, monkeypatch):
    from ocp.app import cycle

    calls = []

    def failing(job, setup, warm=None, start=None, cpu_seconds=None):
        out = cycle.solve_moves(job, setup, warm=warm)
        calls.append(setup.methods[0].intervals)
        if start is not None:
            out.failure = ("solver status Restoration_Failed", "")
            out.summary["solver_status"] = "Restoration_Failed"
        return out

    monkeypatch.setattr(refine, "solve_moves", failing)
    s = run_job(job_from_dict(paper_job(4), "paper.yaml"), tmp_path)
    assert calls[0] == 4 and calls[1] > 4
    assert s["mesh_refinement"][0]["status"] == "Restoration_Failed"
    assert s["intervals"] == 4  # the mesh the kept solution is on
    assert s["status"] == "failed"  # the coarse table fails as it did before refinement
    assert not (tmp_path / "setpoints.csv").exists()


def test_no_refinement_once_the_cpu_budget_is_spent(tmp_path, monkeypatch):
    clock = iter(np.arange(0.0, 1e9, 1e6))  # every reading 1e6 s of CPU later
    monkeypatch.setattr(refine, "time", SimpleNamespace(process_time=lambda: next(clock)))
    s = run_job(job_from_dict(paper_job(4), "paper.yaml"), tmp_path)
    assert s["mesh_refinement"][0]["status"] == "not tried: Maximum_CpuTime_Exceeded"
    assert s["status"] == "failed" and s["intervals"] == 4


def _solved(q_of_t, duration: float, nodes: int):
    """A stand-in of ``MovesSolved`` whose one move follows ``q_of_t``."""
    traj = SimpleNamespace(sample=lambda t: (q_of_t(np.asarray(t)), None, None))
    res = SimpleNamespace(trajectory=traj, cycle_time=duration,
                          node_times=np.linspace(0.0, duration, nodes))
    return SimpleNamespace(moves=[SimpleNamespace(res=res)])


def _setup(lower, upper, names=("a", "b")):
    lim = SimpleNamespace(position_lower=np.array(lower, float),
                          position_upper=np.array(upper, float))
    robot = SimpleNamespace(limits=lim, joint_names=list(names))
    return SimpleNamespace(problems=[SimpleNamespace(robot=robot)])


def test_a_dip_is_found_and_measured_between_the_nodes():
    """Joint b passes its upper limit 1 by a half sine of height d between the nodes (d
    known): reported with depth d and what the lift takes (MAX_LIFT x its range 2); a dip the
    lift takes, an infinite range and joint a (inside) are not."""
    d = 5 * MAX_LIFT * 2.0

    def q(t):
        return np.stack([0.2 * t, 1.0 + d * np.sin(np.pi * t)], axis=1)

    (dip,) = refine.deep_dips(_setup([-1, -1], [1, 1]), _solved(q, 1.0, 3))
    assert (dip.move, dip.joint) == (0, "b")
    assert dip.depth == pytest.approx(d, rel=1e-12)
    assert dip.allowed == pytest.approx(MAX_LIFT * 2.0)
    assert refine.deep_dips(_setup([-1, -1], [1, 1 + 0.9 * d]), _solved(q, 1.0, 3)) == []
    assert refine.deep_dips(_setup([-1, -np.inf], [1, np.inf]), _solved(q, 1.0, 3)) == []


def test_a_refined_mesh_is_capped():
    m = [Collocation(4, "hermite_simpson"), Collocation(190, "hermite_simpson"),
         Collocation(300, "hermite_simpson")]
    dips = [refine.Dip(k, "q", 1e3, 1e-3) for k in range(3)]
    out = refine.finer_methods(m, dips)
    assert [c.intervals for c in out] == [4 * refine.MAX_FACTOR, refine.MAX_REFINED, 300]
    # a small excess asks for a few more intervals, as (dip / aim) ** (1 / ORDER), aiming at
    # TARGET x the lift or SHRINK x shallower, whichever is shallower
    for depth in (1.0, 3.0):
        aim = min(refine.TARGET * 1.0, depth / refine.SHRINK)
        one = refine.finer_methods(m[:1], [refine.Dip(0, "q", depth, 1.0)])[0].intervals
        assert one == int(np.ceil(4 * (depth / aim) ** (1 / refine.ORDER)))


def test_after_a_table_failed_on_a_position_limit_every_dipping_move_is_refined(monkeypatch):
    """A cycle's table failed on a position limit the lift could not take: the moves whose OCP
    dips past a limit at all (here joint b of move 0 by a tenth of what the lift takes; move 1
    stays inside) get one more round, SHRINK x shallower; a failure of another kind, or no
    round left, gets none."""
    d = 0.1 * MAX_LIFT * 2.0

    def q(t):
        return np.stack([0.2 * t, 1.0 + d * np.sin(np.pi * t)], axis=1)

    from ocp.app.cycle import CycleSetup

    setup = CycleSetup(None, _setup([-1, -1], [1, 1]).problems * 2,
                       [Collocation(10, "hermite_simpson"), Collocation(12, "hermite_simpson")],
                       [None, None], np.zeros(2))
    solved = _solved(q, 1.0, 3)
    solved.moves.append(_solved(lambda t: 0.0 * q(t), 1.0, 3).moves[0])
    solved.summary = {"iterations": 10, "solve_time_s": 1.0, "setup_time_s": 0.1,
                      "solve_attempts": []}
    calls = []

    def solve_moves(job, finer, start=None, cpu_seconds=None):
        calls.append(([m.intervals for m in finer.methods], start is solved))
        return SimpleNamespace(summary={"solver_status": "Solve_Succeeded", "iterations": 5,
                                        "solve_time_s": 0.5, "setup_time_s": 0.1,
                                        "solve_attempts": []}, failure=None, moves=solved.moves)

    monkeypatch.setattr(refine, "solve_moves", solve_moves)
    monkeypatch.setattr(refine, "check_moves", lambda *a, **k: (["ctx"], ["chk"], None))
    job = SimpleNamespace(is_cycle=True, name="c", moves=[SimpleNamespace(name="m0"),
                                                         SimpleNamespace(name="m1")])
    checked = refine.Checked(setup, solved, [], [], None)
    assert refine.refine_after_table(job, checked, ["the path: 6 mm"]) is None
    again = refine.refine_after_table(job, checked, ["position of joint b at row 3 ..."])
    expect = int(np.ceil(10 * refine.SHRINK ** (1 / refine.ORDER)))
    assert calls == [([expect, 12], True)]
    assert again is not None and again.ctxs == ["ctx"] and again.failure is None
    (rnd,) = checked.rounds
    assert [m["move"] for m in rnd["moves"]] == [0] and rnd["moves"][0]["joint"] == "b"
    assert again.solved.summary["iterations"] == 15  # both solves count
    checked.rounds.extend([{}] * refine.MAX_ROUNDS)
    assert refine.refine_after_table(job, checked, ["position of joint b"]) is None


def test_a_path_failure_near_a_singular_configuration_says_so():
    """A stand-in arm whose tool Jacobian loses a direction at t = 0.3 s (singular values 1
    and eps there): the hint names that time and says a mesh is unlikely to help; a well-conditioned arm
    gets the mesh hint."""
    from ocp.app.stages import SINGULAR_RATIO, near_singular, path_hint

    def jac(eps_of):  # (N, n) -> (N, 3, n), as Robot.tool_jacobian takes a batch
        return lambda q: np.stack([np.diag([1.0, 1.0, eps_of(float(qi[0]))]) for qi in q])

    traj = SimpleNamespace(sample=lambda t: (np.stack([t, t, t], axis=1), None, None))
    res = SimpleNamespace(trajectory=traj, cycle_time=1.0, node_times=np.linspace(0, 1, 11))
    dip = lambda x: max(abs(x - 0.3), 1e-4)
    bad = SimpleNamespace(robot=SimpleNamespace(n_dof=3, tool_jacobian=jac(dip)))
    hint = near_singular(bad, res)
    assert hint is not None and "t = 0.3 s" in hint and "finer mesh is unlikely" in hint
    good = SimpleNamespace(robot=SimpleNamespace(n_dof=3, tool_jacobian=jac(
        lambda x: 2 * SINGULAR_RATIO)))
    assert near_singular(good, res) is None
    job = SimpleNamespace(scheme="hermite_simpson")
    assert "raise transcription.intervals" in path_hint(job, good, res)
    assert path_hint(job, bad, res) == hint
