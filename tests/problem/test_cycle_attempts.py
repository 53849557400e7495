"""The cycle OCP's starts (``ocp.problem.cycle.solve_cycle``): first the moves solved one by
one, joined (a feasible start); else the IK guesses within ``FIRST_ATTEMPT_ITER`` iterations;
else a finer mesh; else the IK start continued; and the CPU budget over them all. References:
the same cycle solved from another start (the same NLP up to the feasible solver's
regulariser, < 1e-6 of the objective: the same optimum), the moves solved alone (a feasible
point, so the cycle's optimum is no slower), CasADi's own derivatives of a solver variant's
NLP."""

import copy
import time
from pathlib import Path

import numpy as np
import pytest

from models.loader import read_robot_file
from ocp.app.cycle import build_cycle
from ocp.app.job import job_from_dict
from ocp.app.pipeline import run_job
from ocp.problem import cycle as cycle_mod

ROBOT = read_robot_file(Path(__file__).resolve().parents[2] / "configs" / "robots" /
                        "paper_6dof.yaml")
START = [0.0, 3.14, 4.71, 0.0, 0.0, 3.14]


def pick_and_home(intervals: int, **solver) -> dict:
    """A straight-line move down to a pick, then home: on 12 intervals IPOPT stalls from the
    IK guesses (primal infeasibility ~1.3 for 3000 iterations)."""
    return {"name": "pick-home", "robot": copy.deepcopy(ROBOT), "start": {"joints": START},
            "moves": [{"name": "pick", "target": {"position": [0.35, -0.25, 0.75]},
                       "law": {"type": "path"}, "dwell": 0.3},
                      {"name": "home", "target": "start"}],
            "transcription": {"intervals": intervals}, "postprocess": {"cycle": 0.004},
            "plots": False, "solver": {"codegen": "off", **solver}}


def setup_of(data):
    job = job_from_dict(data, "cycle.yaml")
    return job, build_cycle(job)


def _first_attempt_cut_to(monkeypatch, setup, job, iterations: int) -> None:
    """The cycle NLP's first solve stops after ``iterations`` (the later ones as asked)."""
    ct = cycle_mod.transcribe_cycle(setup.problems, setup.methods, job.solver)
    real, calls = ct.solve, []

    def first_cut(problems, hints=None, guesses=None, max_iter=None, **more):
        calls.append(max_iter)
        return real(problems, hints, guesses, iterations if len(calls) == 1 else max_iter,
                    **more)

    monkeypatch.setattr(ct, "solve", first_cut)


def test_a_start_from_the_moves_alone_cut_short_is_followed_by_the_ik_start(monkeypatch):
    job, setup = setup_of(pick_and_home(8))
    direct = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    assert direct.success and [a["start"] for a in direct.stats["attempts"]] == ["moves alone"]
    cycle_mod._CACHE.clear()
    _first_attempt_cut_to(monkeypatch, setup, job, 4)  # far too few: it must fail
    res = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    attempts = res.stats["attempts"]
    assert [a["start"] for a in attempts] == ["moves alone", "ik"]
    assert attempts[0]["status"] == "Iteration_Budget_Spent" and attempts[0]["iterations"] == 4
    assert res.success and res.status == attempts[1]["status"]
    # the same NLP (up to the regulariser): the same optimum as the direct solve
    assert res.cycle_time == pytest.approx(direct.cycle_time, rel=1e-6)
    np.testing.assert_allclose(res.durations, direct.durations, rtol=1e-5)
    # every IPOPT iteration is counted: the moves alone, the cut start, the IK start
    assert res.iterations == attempts[0]["moves_iterations"] + 4 + attempts[1]["iterations"]


def test_the_moves_alone_are_a_feasible_start_no_faster_than_the_cycle():
    job, setup = setup_of(pick_and_home(8))
    alone, spent, _ = cycle_mod._moves_alone(setup.problems, setup.methods, job.solver,
                                             setup.hints)
    assert alone is not None and spent > 0
    # each starts where the last ended, the last ends home
    np.testing.assert_allclose(alone[1].q[0], alone[0].q[-1], atol=1e-9)
    np.testing.assert_allclose(alone[1].q[-1], START, atol=1e-6)
    res = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    assert res.success
    assert res.cycle_time <= sum(r.cycle_time for r in alone) * (1 + 1e-6)


PUMA = read_robot_file(Path(__file__).resolve().parents[2] / "configs" / "robots" /
                       "puma560.yaml")


def puma_via_then_coarse() -> dict:
    """A fuzzed PUMA 560 cycle (a path via on 30 intervals, then two moves on 8) that failed
    from every start (1618 iterations, 73 s): the moves alone were joined by resampling them
    through their interpolants (collocation rows off by up to 0.09) and solved with IPOPT's
    cold options (every variable pushed 1e-2 off its bounds): both undo the feasibility."""
    return {"name": "puma-via", "robot": copy.deepcopy(PUMA),
            "start": {"joints": [0.4165, -1.9781, 2.0371, 1.1328, -1.3583, 2.0527]},
            "moves": [{"name": "m0", "target": {"position": [-0.0123, -0.2049, 0.0222]},
                       "law": {"type": "path"}, "via": True, "intervals": 30},
                      {"name": "m1", "target": {"joints": [-0.4762, -3.3325, 0.0662, 1.8508,
                                                           0.2213, 2.7518]},
                       "dwell": 0.293, "payload": {"mass": 0.213}},
                      {"name": "m2", "target": {"position": [-0.1592, -0.269, -0.01]}}],
            "transcription": {"intervals": 8}, "postprocess": {"cycle": 0.004},
            "plots": False, "solver": {"codegen": "off"}}


def joined_moves_alone(data):
    """(setup, cycle NLP, the moves solved alone, their joined start: one guess per move)."""
    job, setup = setup_of(data)
    ct = cycle_mod.transcribe_cycle(setup.problems, setup.methods, job.solver)
    alone, _, _ = cycle_mod._moves_alone(setup.problems, setup.methods, job.solver,
                                         setup.hints)
    assert alone is not None
    guesses = [cycle_mod.guess_from_result(p, r, tp, exact=True)
               for p, r, tp in zip(setup.problems, alone, ct.parts)]
    return setup, ct, alone, guesses


def test_the_moves_alone_joined_are_feasible_and_the_cycle_solves_from_them():
    setup, ct, alone, guesses = joined_moves_alone(puma_via_then_coarse())
    # reference: the cycle NLP's own rows at the joined point, against their bounds
    import casadi as ca

    starts = [tp.start_point(p, g) for tp, p, g in zip(ct.parts, setup.problems, guesses)]
    w0 = np.concatenate([s["w0"] for s in starts])
    par = np.concatenate([s["par"] for s in starts])
    links = [np.zeros(size) for _, size in ct.g_kinds[ct.n_part_kinds:]]
    lbg = np.concatenate([s["lbg"] for s in starts] + links)
    ubg = np.concatenate([s["ubg"] for s in starts] + links)
    g = np.array(ca.Function("g", [ct._nlp["x"], ct._nlp["p"]], [ct._nlp["g"]])(w0, par))
    g = g.ravel()
    assert np.max(np.maximum(lbg - g, 0) + np.maximum(g - ubg, 0)) < 1e-6
    res = ct.solve(setup.problems, guesses=guesses, max_iter=200, feasible=True)
    assert res.success, res.status
    # a feasible point of the same NLP: the cycle is no slower than the moves alone (dwells
    # excluded from both)
    assert res.cycle_time <= sum(r.cycle_time for r in alone) * (1 + 1e-6)


PANDA = read_robot_file(Path(__file__).resolve().parents[2] / "configs" / "robots" /
                        "panda.yaml")


def test_a_panda_cycle_with_a_path_via_solves_from_its_moves_alone():
    """(~25 s) A fuzzed Panda cycle of 5 moves (a path via on 9 intervals first) failed from
    the moves alone too, its steps ~1e17 long: in Hermite-Simpson the path law's z'' at the nodes
    and midpoints have a direction that changes no defect and nothing else. The fallback
    solver regularises z'' as the joints' accelerations are. Reference: the moves alone, a
    feasible point of the same NLP (the regulariser's share of the objective is < 1e-6)."""
    data = {"name": "panda-via", "robot": copy.deepcopy(PANDA),
            "start": {"joints": [-0.321, -1.1449, -0.7043, -1.279, -2.2175, 2.9974, 1.6413]},
            "moves": [{"name": "m0", "target": {"position": [-0.6349, -0.1102, 0.9487]},
                       "law": {"type": "path"}, "via": True, "intervals": 9},
                      {"name": "m1", "target": {"joints": [-0.4294, -1.019, -0.5343, -0.9238,
                                                           -0.4005, 2.4083, 0.3794]},
                       "via": True, "intervals": 14},
                      {"name": "m2", "target": {"position": [-0.4219, 0.2812, -0.1965]},
                       "dwell": 0.054},
                      {"name": "m3", "target": {"position": [-0.2404, 0.5483, 0.0372]},
                       "via": True},
                      {"name": "m4", "target": {"joints": [-1.9068, -0.9564, 1.1891, -1.9246,
                                                           0.7125, 0.5878, -1.6655]},
                       "dwell": 0.464, "intervals": 30, "payload": {"mass": 0.198}}],
            "transcription": {"intervals": 11}, "postprocess": {"cycle": 0.001},
            "plots": False, "solver": {"codegen": "off"}}
    setup, ct, alone, guesses = joined_moves_alone(data)
    res = ct.solve(setup.problems, guesses=guesses, max_iter=300, feasible=True)
    assert res.success, res.status
    assert res.cycle_time <= sum(r.cycle_time for r in alone) * (1 + 1e-6)


def test_a_coarse_cycle_that_fails_is_started_from_a_finer_mesh(monkeypatch):
    """The moves alone made to fail, the IK start forced to (3 iterations): the cycle on
    twice the intervals solves, and the requested mesh from it reaches the direct solve's
    optimum (same NLP)."""
    job, setup = setup_of(pick_and_home(8))
    direct = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    assert direct.success
    _first_attempt_cut_to(monkeypatch, setup, job, 3)
    monkeypatch.setattr(cycle_mod, "_moves_alone", lambda *a: (None, 0, 0.0))
    res = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    starts = [a["start"] for a in res.stats["attempts"]]
    assert starts == ["moves alone", "ik", "finer mesh"] and res.success
    assert res.stats["attempts"][2]["fine_iterations"] > 0
    assert res.cycle_time == pytest.approx(direct.cycle_time, rel=1e-6)
    assert [m.intervals for m in setup.methods] == [8, 8]  # (the requested mesh's result)
    assert len(res.parts[0].q) == len(direct.parts[0].q)


def test_when_every_attempt_fails_the_user_sees_max_iterations():
    job, setup = setup_of(pick_and_home(8, max_iter=5))
    res = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    assert not res.success and res.status == "Maximum_Iterations_Exceeded"
    starts = [a["start"] for a in res.stats["attempts"]]
    assert starts[:2] == ["moves alone", "ik"]


@pytest.mark.slow
def test_a_stalled_cycle_solves_and_its_table_verifies(tmp_path):
    """(10 s) The job that failed from the IK guesses after 3000 iterations (53 s): solved,
    its table verified, and its OCP T within 1 % of the same cycle on 20 intervals."""
    s = run_job(job_from_dict(pick_and_home(12), "cycle.yaml"), tmp_path / "12")
    assert s["status"] == "solved", s.get("reason")
    assert [a["start"] for a in s["solve_attempts"]] == ["moves alone"]
    fine = run_job(job_from_dict(pick_and_home(20), "cycle.yaml"), tmp_path / "20")
    assert fine["status"] == "solved"
    assert s["ocp_cycle_time_s"] == pytest.approx(fine["ocp_cycle_time_s"], rel=1e-2)


def test_a_study_case_warm_started_from_its_neighbour_reaches_the_cold_optimum():
    """Studies: a cycle case starts from the nearest finished case of the same structure (its
    moves' motions). Reference: the same case solved cold (same NLP, so the same optimum); the
    warm start must also take fewer iterations, and a case with no stored neighbour is cold."""
    from ocp.problem.solve import WarmStart, WarmStore

    store = WarmStore()
    base = pick_and_home(8)
    job, setup = setup_of(base)
    first = WarmStart(features=[0.0], label=0, scope="t", store=store)
    res0 = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints, first)
    assert res0.success and first.status == "cold" and len(store) == 1
    other = copy.deepcopy(base)
    other["moves"][0]["target"]["position"] = [0.33, -0.27, 0.76]
    other["moves"][0]["payload"] = {"mass": 3.0}
    job, setup = setup_of(other)
    cold = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    ws = WarmStart(features=[1.0], label=1, scope="t", store=store)
    warm = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints, ws)
    assert ws.status == "warm" and ws.source == 0 and warm.success
    assert [a["start"] for a in warm.stats["attempts"]] == ["warm"]
    assert warm.cycle_time == pytest.approx(cold.cycle_time, rel=1e-6)
    assert warm.iterations < cold.iterations, (warm.iterations, cold.iterations)
    assert len(store) == 2


def test_a_neighbours_multipliers_are_rescaled_to_the_new_case():
    """A neighbour's multipliers (a study's warm start) are re-scaled by the ratio of the
    cases' t_ref sums and by each part's row and variable scales: the same case, with the
    same parameters and t_ref, gets IPOPT's multipliers back unchanged, one per row and
    variable of the cycle NLP (links included); scaled otherwise, it gets the multipliers
    IPOPT finds at that scaling."""
    job, setup = setup_of(pick_and_home(8))
    ct = cycle_mod.transcribe_cycle(setup.problems, setup.methods, job.solver)
    res = ct.solve(setup.problems, setup.hints)
    assert res.success and res.point is not None
    starts = [{"par": par, "t_ref": t} for par, t in zip(res.point.pars, res.point.t_refs)]
    same = ct._warm_duals(res.point, starts)
    np.testing.assert_allclose(same["lam_x0"], res.point.lam_x, rtol=1e-12, atol=0)
    np.testing.assert_allclose(same["lam_g0"], res.point.lam_g, rtol=1e-12, atol=0)
    assert np.size(same["lam_g0"]) == ct.ng
    # reference: IPOPT's own multipliers of the same optimum scaled otherwise. Solved again
    # from its node values, the case is scaled by the optimal durations instead of the IK
    # guess's (t_ref 1.94 -> 0.78 s); the first solve's multipliers re-scaled to it must be
    # the second solve's (unscaled they are off by up to 19)
    guesses = [cycle_mod.guess_from_result(p, r, tp, exact=True)
               for p, r, tp in zip(setup.problems, res.parts, ct.parts)]
    again = ct.solve(setup.problems, guesses=guesses)
    assert again.success
    assert abs(sum(again.point.t_refs) / sum(res.point.t_refs) - 1) > 0.3
    starts = [{"par": par, "t_ref": t} for par, t in zip(again.point.pars, again.point.t_refs)]
    moved = ct._warm_duals(res.point, starts)
    for key, ref in (("lam_x0", again.point.lam_x), ("lam_g0", again.point.lam_g)):
        np.testing.assert_allclose(moved[key], ref, rtol=0, atol=1e-5 * np.abs(ref).max() + 1e-9)


def test_a_cpu_budget_stops_the_solver_mid_solve():
    """``cpu_end``: IPOPT is stopped at its next iteration once the CPU time is spent (the
    solver's own ``max_cpu_time`` is fixed when it is built)."""
    job, setup = setup_of(pick_and_home(8))
    ct = cycle_mod.transcribe_cycle(setup.problems, setup.methods, job.solver)
    res = ct.solve(setup.problems, setup.hints, cpu_end=time.process_time())
    assert not res.success and res.status == "Maximum_CpuTime_Exceeded"
    assert res.iterations <= 1
    assert ct.solve(setup.problems, setup.hints).success  # (the budget is per call)


def test_max_cpu_time_is_the_whole_cycle_solves_budget(monkeypatch):
    """Every attempt's CPU time counts against ``solver.max_cpu_time``: once the moves alone
    have spent it, no other start runs (the IK start stops at its first iteration, to have a
    result to report) and the user sees the CPU budget's status (each attempt used to get the
    whole budget again: a Panda cycle took 405 s at 300)."""
    budget = 1.5
    job, setup = setup_of(pick_and_home(8, max_cpu_time=budget))
    real = cycle_mod._moves_alone

    def slow_moves_alone(problems, methods, solver, hints, share):
        # (the moves alone taking the whole budget: their share is half of it)
        while share.left() > -0.5 * budget - 0.01:
            pass
        return real(problems, methods, solver, hints, share)

    monkeypatch.setattr(cycle_mod, "_moves_alone", slow_moves_alone)
    c0 = time.process_time()
    res = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    spent = time.process_time() - c0
    assert not res.success and res.status == "Maximum_CpuTime_Exceeded"
    attempts = res.stats["attempts"]
    assert [a["start"] for a in attempts] == ["moves alone", "ik"]
    assert attempts[0]["status"] == "not finished: Maximum_CpuTime_Exceeded"
    assert attempts[1]["status"] == "Maximum_CpuTime_Exceeded" and attempts[1]["iterations"] <= 1
    # (+ the IK guesses, made before the start stops; without the budget the IK start
    # would run to its end and solve: the status above)
    assert spent < budget + 3.0, spent


@pytest.mark.parametrize("variant", ["feasible", "warm"])
def test_a_solver_variants_derivatives_are_those_of_its_own_nlp(variant):
    """The fallback and warm-start solvers reuse the first solver's derivative functions (the
    feasible one adding its regulariser's): at a random point they equal CasADi's own
    derivatives of the variant's NLP, built from scratch (objective with the regulariser)."""
    import casadi as ca

    job, setup = setup_of(pick_and_home(8))
    ct = cycle_mod.transcribe_cycle(setup.problems, setup.methods, job.solver)
    solver = ct.feasible_solver() if variant == "feasible" else ct.warm_solver()
    x, p, f, g = (ct._nlp[k] for k in ("x", "p", "f", "g"))
    if variant == "feasible":
        f = f + ct._law_regulariser()
    lam_f, lam_g = ca.MX.sym("lam_f"), ca.MX.sym("lam_g", g.numel())
    lagrangian = lam_f * f + ca.dot(lam_g, g)
    ref_hess = ca.Function("h", [x, p, lam_f, lam_g], [ca.hessian(lagrangian, x)[0]]).expand()
    ref_grad = ca.Function("gf", [x, p], [f, ca.gradient(f, x)]).expand()
    rng = np.random.default_rng(3)
    xv, pv = rng.uniform(0.5, 1.5, x.numel()), rng.uniform(0.5, 1.5, p.numel())
    lf, lg = 0.7, rng.normal(size=g.numel())
    h = np.array(ca.densify(solver.get_function("nlp_hess_l")(xv, pv, lf, lg)))
    h_ref = np.array(ca.densify(ref_hess(xv, pv, lf, lg)))
    np.testing.assert_allclose(h, np.triu(h_ref), rtol=1e-10, atol=1e-10 * np.abs(h_ref).max())
    f_val, grad = solver.get_function("nlp_grad_f")(xv, pv)
    f_ref, grad_ref = ref_grad(xv, pv)
    assert float(f_val) == pytest.approx(float(f_ref), rel=1e-12)
    np.testing.assert_allclose(np.array(grad).ravel(), np.array(grad_ref).ravel(), rtol=1e-10,
                               atol=1e-12)


def test_a_slow_feasible_start_gives_way_to_the_next_start(monkeypatch):
    """The start from the moves alone may take half the CPU time left, a start from a finer
    mesh the CPU time of ATTEMPT_SHARE_ITER iterations at the IK start's pace; past its share
    the next start is tried (here each share cut to nothing: the moves alone stop before the
    first, the finer mesh's start at its first iteration) and the whole budget is not spent
    on it."""
    job, setup = setup_of(pick_and_home(8))
    monkeypatch.setattr(cycle_mod, "MOVES_ALONE_SHARE", 0.0)
    res = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    attempts = res.stats["attempts"]
    assert [a["start"] for a in attempts] == ["moves alone", "ik"]
    assert attempts[0]["status"] == "not finished: Attempt_Time_Spent"
    assert res.success and res.status == attempts[1]["status"]
    # the finer mesh's start: the IK start cut to 3 iterations, the moves alone failing
    cycle_mod._CACHE.clear()
    _first_attempt_cut_to(monkeypatch, setup, job, 3)
    monkeypatch.setattr(cycle_mod, "_moves_alone", lambda *a: (None, 0, 0.0))
    monkeypatch.setattr(cycle_mod, "MIN_ATTEMPT_CPU", 0.0)
    monkeypatch.setattr(cycle_mod, "ATTEMPT_SHARE_ITER", 0)
    res = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    attempts = res.stats["attempts"]
    assert [a["start"] for a in attempts] == ["moves alone", "ik", "finer mesh", "ik, continued"]
    assert attempts[2]["status"] == "Attempt_Time_Spent" and attempts[2]["iterations"] <= 1
    assert res.success and res.status == attempts[3]["status"]


def test_a_move_alone_that_raises_leaves_the_ik_start(monkeypatch):
    """The moves alone are a start of the cycle's own making: an error in one (here any
    solve_problem call raising) is one more failed start, not the job's failure."""
    job, setup = setup_of(pick_and_home(8))

    def broken(*a, **k):
        raise RuntimeError("Error in Function::call for 'mintime'")

    monkeypatch.setattr(cycle_mod, "solve_problem", broken)
    res = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    attempts = res.stats["attempts"]
    assert [a["start"] for a in attempts][:2] == ["moves alone", "ik"]
    assert attempts[0]["status"] == "a move alone failed" and res.success


def test_slow_moves_alone_leave_the_ik_start_the_other_half(monkeypatch):
    """The moves alone (solved one by one, then joined) may take half the CPU budget; past it
    they stop and the IK start gets the rest (it used to be armed with all that was left,
    and a moves-alone start that ran out took the IK start's chance with it)."""
    budget = 6.0  # (the IK start solves this cycle in ~1 s of its 3)
    job, setup = setup_of(pick_and_home(8, max_cpu_time=budget))
    real = cycle_mod._moves_alone

    def slow_moves_alone(problems, methods, solver, hints, share):
        assert share.left() <= 0.5 * budget + 1e-6
        while share.left() > 0:  # (the moves alone taking their whole share)
            pass
        return real(problems, methods, solver, hints, share)

    monkeypatch.setattr(cycle_mod, "_moves_alone", slow_moves_alone)
    res = cycle_mod.solve_cycle(setup.problems, setup.methods, job.solver, setup.hints)
    attempts = res.stats["attempts"]
    assert [a["start"] for a in attempts] == ["moves alone", "ik"]
    assert attempts[0]["status"] == "not finished: Attempt_Time_Spent"
    assert res.success and res.status == attempts[1]["status"]


def test_a_cycle_started_from_its_solution_on_a_coarser_mesh_reaches_the_finer_optimum():
    """``start`` (mesh refinement, ``ocp.app.refine``): the cycle solved on 8 intervals,
    resampled onto 16 and solved from there in one attempt ("refine"), reaches the optimum the
    16-interval cycle reaches from its default start (the same NLP up to the feasible
    solver's regulariser), in fewer iterations than that start took."""
    job, coarse_setup = setup_of(pick_and_home(8))
    coarse = cycle_mod.solve_cycle(coarse_setup.problems, coarse_setup.methods, job.solver,
                                   coarse_setup.hints)
    assert coarse.success
    job, fine_setup = setup_of(pick_and_home(16))
    direct = cycle_mod.solve_cycle(fine_setup.problems, fine_setup.methods, job.solver,
                                   fine_setup.hints)
    res = cycle_mod.solve_cycle(fine_setup.problems, fine_setup.methods, job.solver,
                                fine_setup.hints, start=coarse.parts)
    assert res.success and [a["start"] for a in res.stats["attempts"]] == ["refine"]
    assert len(res.parts[0].node_times) == len(direct.parts[0].node_times)
    assert res.cycle_time == pytest.approx(direct.cycle_time, rel=1e-6)
    assert res.iterations < direct.iterations + direct.stats["attempts"][0].get(
        "moves_iterations", 0)
