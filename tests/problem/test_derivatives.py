"""The block constraint Jacobian and Lagrangian Hessian (ocp.problem.derivatives) against
CasADi's own derivatives of the whole NLP graph (``ca.jacobian`` of g and ``ca.hessian`` of
lam_f f + lam_g . g, differentiated through every call: an independent algorithmic-
differentiation path), at random points, for every constraint group the transcription builds;
the solve with them against the solve without them; and the compiled library that carries
them."""

from __future__ import annotations

import copy
from pathlib import Path

import casadi as ca
import numpy as np
import pytest
import yaml

from models.loader import robot_from_dict
from ocp.problem.derivatives import PointCalls
from ocp.problem.min_time import MinTimeProblem
from ocp.problem.solve import solve_problem
from ocp.problem.transcription import Collocation, TranscribedProblem

ROOT = Path(__file__).resolve().parents[2]
HESS_REL = 1e-10  # the two derivatives, relative to the largest entry (rounding only)


def paper_robot(torque_speed: bool = False):
    data = yaml.safe_load((ROOT / "configs" / "robots" / "paper_6dof.yaml").read_text())
    data = copy.deepcopy(data)
    if torque_speed:  # a torque-speed line on two joints: the "ts" rows
        for j in data["joints"][:2]:
            j["limits"]["effort_at_max_velocity"] = 0.5 * j["limits"]["effort"]
    return robot_from_dict(data, "<paper robot>")


Q0 = np.array([0.0, 3.14, 4.71, 0.0, 0.0, 3.14])
TARGET = np.array([0.35, -0.25, 0.75])

# (label, MinTimeProblem keywords, collocation): together they reach every call site of the
# transcription (defects, efforts, torque-speed, jerk, law positions and velocities, the end
# tolerance, the initial velocity, the kept orientation) on both schemes
CASES = [
    ("free, jerk, torque-speed, HS", {"law": "free", "limit_jerk": True},
     Collocation(8, "hermite_simpson"), True),
    ("path, orientation kept, radau", {"law": "path", "keep_orientation": True},
     Collocation(6, "radau", 3), False),
    ("accel_decel (two phases), HS", {"law": "accel_decel"}, Collocation(8, "hermite_simpson"),
     False),
    ("constant_acceleration from a moving start, orientation kept",
     {"law": "constant_acceleration", "initial_velocity": np.array([0.1, -0.05, 0.2]),
          "keep_orientation": True}, Collocation(8, "hermite_simpson"), False),
    ("a via passed within a tolerance, moving ends", {"law": "free", "end_tolerance": 0.02,
                                                          "start_moving": True, "end_moving": True},
     Collocation(8, "radau", 2), False),
    ("target in joints", {"law": "path", "q_target": np.array([0.5, 3.0, 4.5, 0.2, 0.1, 3.0])},
     Collocation(8, "hermite_simpson"), False),
]


def transcribed(kw: dict, method: Collocation, torque_speed: bool) -> TranscribedProblem:
    problem = MinTimeProblem(paper_robot(torque_speed), q_start=Q0, p_target=TARGET, **kw)
    return TranscribedProblem(problem, method, {"codegen": "off", "expand": False},
                              build_solver=False)


@pytest.mark.parametrize("label, kw, method, torque_speed", CASES, ids=[c[0] for c in CASES])
def test_block_derivatives_equal_casadis(label, kw, method, torque_speed):
    tp = transcribed(kw, method, torque_speed)
    c = tp.cols
    f = ca.sum1(c.v["T"]) + tp.regulariser
    blocks = tp.calls.derivatives(c.w, c.p, f, tp.g)
    assert blocks is not None, f"{label}: fell back to CasADi's derivatives"
    block, jac = blocks["hess_lag"], blocks["jac_g"]
    lam_f, lam_g = ca.MX.sym("lf"), ca.MX.sym("lg", tp.ng)
    ref = ca.Function("ref", [c.w, c.p, lam_f, lam_g],
                      [ca.hessian(lam_f * f + ca.dot(lam_g, tp.g), c.w)[0]])
    ref_jac = ca.Function("ref_jac", [c.w, c.p], [tp.g, ca.jacobian(tp.g, c.w)])
    rng = np.random.default_rng(7)
    for _ in range(3):
        w = rng.uniform(-1.0, 1.0, c.w.numel())
        w[:tp.n_phases] = rng.uniform(0.5, 2.0, tp.n_phases)  # durations > 0
        p = rng.uniform(0.5, 2.0, c.p.numel())
        lf, lg = rng.uniform(0.1, 1.0), rng.normal(size=tp.ng)
        got = np.array(block(w, p, lf, lg).full())
        want = np.triu(np.array(ref(w, p, lf, lg).full()))
        assert np.allclose(got, np.triu(got)), f"{label}: not upper triangular"
        scale = np.abs(want).max()
        assert scale > 0
        assert np.abs(got - want).max() <= HESS_REL * scale, label
        (g1, j1), (g2, j2) = jac(w, p), ref_jac(w, p)
        assert np.array_equal(np.array(g1.full()), np.array(g2.full())), label
        j1, j2 = np.array(j1.full()), np.array(j2.full())
        assert np.abs(j1 - j2).max() <= HESS_REL * np.abs(j2).max(), label


def test_rows_outside_the_form_fall_back_to_casadis_hessian():
    """A row nonlinear in w outside a call, a row nonlinear in a call's output, and an argument
    nonlinear in w each leave the derivatives to CasADi (None), instead of wrong ones."""
    x = ca.SX.sym("x", 2)
    fn = ca.Function("sq", [x], [x[0] ** 2 * x[1]])
    w, p = ca.MX.sym("w", 3), ca.MX.sym("p")
    f = w[0]

    def hess(build):
        calls = PointCalls()
        return calls.derivatives(w, p, f, build(calls))

    assert hess(lambda calls: calls(fn, 1, w[0:2])[0] + p * w[2]) is not None  # the form
    assert hess(lambda calls: calls(fn, 1, w[0:2])[0] + w[2] ** 2) is None
    assert hess(lambda calls: calls(fn, 1, w[0:2])[0] ** 2) is None
    assert hess(lambda calls: calls(fn, 1, w[2] * w[0:2])[0]) is None
    assert hess(lambda calls: w[2] * calls(fn, 1, w[0:2])[0]) is None


def test_solve_with_the_block_derivatives_reaches_the_same_minimum():
    """The same NLP solved with CasADi's derivatives and with the block ones: the same T."""
    problem = MinTimeProblem(paper_robot(), law="free", q_start=Q0, p_target=TARGET)
    method = Collocation(12, "hermite_simpson")
    times = {}
    for block in (False, True):
        solver = {"codegen": "off", "expand": False, "block_derivatives": block, "tol": 1e-9}
        res = solve_problem(problem, method, solver)
        assert res.success, res.status
        times[block] = res.cycle_time
    assert times[True] == pytest.approx(times[False], rel=1e-7)


def test_compiled_library_carries_the_block_derivatives(tmp_path, monkeypatch):
    """``codegen: on`` compiles the block derivatives (the library's key says so), and the
    compiled ``nlp_hess_l`` and ``nlp_jac_g`` equal CasADi's of the whole graph."""
    from models import codegen

    monkeypatch.setenv("CYCLEOPT_CACHE", str(tmp_path))
    problem = MinTimeProblem(paper_robot(), law="free", q_start=Q0, p_target=TARGET)
    tp = TranscribedProblem(problem, Collocation(6, "hermite_simpson"),
                            {"codegen": True, "expand": False})
    if not tp.compiled:
        pytest.fail("no C compiler: the compiled path cannot be checked here")
    key = codegen.cache_key(tp.oracle, codegen.NLP_FLAGS, codegen.BLOCK_DERIVATIVES)
    assert (tmp_path / f"nlp_{key}.so").is_file()
    compiled = tp.solver.get_function("nlp_hess_l")
    c = tp.cols
    f = ca.sum1(c.v["T"]) + tp.regulariser
    lam_f, lam_g = ca.MX.sym("lf"), ca.MX.sym("lg", tp.ng)
    ref = ca.Function("ref", [c.w, c.p, lam_f, lam_g],
                      [ca.hessian(lam_f * f + ca.dot(lam_g, tp.g), c.w)[0]])
    rng = np.random.default_rng(3)
    w = rng.uniform(-1.0, 1.0, c.w.numel())
    w[:tp.n_phases] = 1.0
    p = rng.uniform(0.5, 2.0, c.p.numel())
    lg = rng.normal(size=tp.ng)
    got = np.array(compiled(w, p, 0.7, lg).full())
    want = np.triu(np.array(ref(w, p, 0.7, lg).full()))
    assert np.abs(got - want).max() <= HESS_REL * np.abs(want).max()
    got = np.array(tp.solver.get_function("nlp_jac_g")(w, p)[1].full())
    want = np.array(ca.Function("j", [c.w, c.p], [ca.jacobian(tp.g, c.w)])(w, p).full())
    assert np.abs(got - want).max() <= HESS_REL * np.abs(want).max()
