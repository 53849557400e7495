"""Physical invariants of the equations of motion: positive definite mass matrix, conservation
of energy in free motion, power balance, and the paper robot's drives holding it against gravity.

References are physics (energy conservation of a tightly integrated free motion, the power
identity dT/dt = qd^T (tau - g)), not earlier outputs of the code.
"""

from __future__ import annotations

import itertools

import casadi as ca
import numpy as np
import pytest
import yaml

from models import load_robot, robot_from_dict
from tests.conftest import ROBOT_FILES, ROOT
from tests.tolerances import (
    ENERGY_DRIFT_REL,
    GRAVITY_HOLD_RATIO,
    POWER_BALANCE_REL,
    SYMMETRY_REL,
)

PAPER_FILE = ROOT / "configs" / "robots" / "paper_6dof.yaml"
robot_files = pytest.mark.parametrize("path", ROBOT_FILES, ids=lambda p: p.stem)


def _with_gravity(path, gravity):
    data = yaml.safe_load(path.read_text())
    if gravity is not None:
        data["gravity"] = list(gravity)
    return robot_from_dict(data, f"{path.name} (gravity {gravity})")


# ---------------------------------------------------------------------------------------------
# Mass matrix
# ---------------------------------------------------------------------------------------------
@robot_files
def test_mass_matrix_symmetric_positive_definite(path):
    robot = load_robot(path)
    rng = np.random.default_rng(5)
    q = robot.random_configurations(1000, rng)
    masses = robot.mass_matrix(q)
    asym = np.linalg.norm(masses - masses.transpose(0, 2, 1), axis=(1, 2))
    assert np.max(asym / np.linalg.norm(masses, axis=(1, 2))) <= SYMMETRY_REL
    eig = np.linalg.eigvalsh(0.5 * (masses + masses.transpose(0, 2, 1)))
    assert eig.min() > 0.0, f"smallest eigenvalue {eig.min():.3e}"
    # no hidden near-singularity either: the condition number stays bounded
    assert np.max(eig[:, -1] / eig[:, 0]) < 1e7
    # qd^T M qd > 0 for random directions (a second, direct reading of definiteness)
    v = rng.normal(size=q.shape)
    assert np.all(np.einsum("ki,kij,kj->k", v, masses, v) > 0)


# ---------------------------------------------------------------------------------------------
# Free motion conserves energy
# ---------------------------------------------------------------------------------------------
def _simulate(robot, q0, qd0, duration=1.0, samples=101):
    """Free motion (tau = 0) with CVODES at tight tolerances; returns q, qd of shape (samples, n)."""
    n = robot.n_dof
    x = ca.SX.sym("x", 2 * n)
    qdd = robot.functions["forward_dynamics"](x[:n], x[n:], ca.DM.zeros(n))
    grid = np.linspace(0.0, duration, samples)
    sim = ca.integrator("free_motion", "cvodes", {"x": x, "ode": ca.vertcat(x[n:], qdd)},
                        0.0, grid[1:], {"abstol": 1e-12, "reltol": 1e-12, "max_num_steps": 100000})
    xs = np.array(sim(x0=np.concatenate([q0, qd0]))["xf"]).T
    xs = np.vstack([np.concatenate([q0, qd0]), xs])
    return xs[:, :n], xs[:, n:]


def _energies(robot, q, qd):
    e = robot.functions["energy"]
    out = np.array([[float(v) for v in e(q[k], qd[k])] for k in range(len(q))])
    return out[:, 0], out[:, 1]


@robot_files
@pytest.mark.parametrize("seed", [0, 1])
def test_free_motion_without_gravity_conserves_kinetic_energy(path, seed):
    robot = _with_gravity(path, [0.0, 0.0, 0.0])
    rng = np.random.default_rng(seed)
    q0 = robot.random_configurations(1, rng)[0]
    qd0 = rng.uniform(-0.5, 0.5, robot.n_dof) * robot.limits.velocity
    q, qd = _simulate(robot, q0, qd0)
    kinetic, potential = _energies(robot, q, qd)
    assert np.max(np.abs(potential)) == 0.0
    drift = np.max(np.abs(kinetic - kinetic[0])) / kinetic[0]
    assert drift <= ENERGY_DRIFT_REL, f"kinetic energy drift {drift:.3e}"
    # the motion is not trivial: velocities change direction under the Coriolis coupling
    assert np.max(np.abs(qd - qd0)) > 0.05 * np.max(np.abs(qd0))


@robot_files
@pytest.mark.parametrize("seed", [0, 1])
def test_free_motion_with_gravity_conserves_total_energy(path, seed):
    robot = load_robot(path)
    assert np.linalg.norm(robot.gravity) > 9.0
    rng = np.random.default_rng(10 + seed)
    q0 = robot.random_configurations(1, rng)[0]
    qd0 = rng.uniform(-0.3, 0.3, robot.n_dof) * robot.limits.velocity
    q, qd = _simulate(robot, q0, qd0)
    kinetic, potential = _energies(robot, q, qd)
    total = kinetic + potential
    exchanged = np.ptp(potential)  # energy moved between T and P during the fall
    assert exchanged > 0.5 * kinetic[0], "gravity did no work: the test would be vacuous"
    scale = kinetic.max() + exchanged
    drift = np.max(np.abs(total - total[0])) / scale
    assert drift <= ENERGY_DRIFT_REL, f"total energy drift {drift:.3e} (scale {scale:.3g} J)"


# ---------------------------------------------------------------------------------------------
# Power balance
# ---------------------------------------------------------------------------------------------
def _d_dt(fun, step=1e-4):
    """4th-order central difference of fun(t) at t = 0."""
    return (-fun(2 * step) + 8 * fun(step) - 8 * fun(-step) + fun(-2 * step)) / (12 * step)


@robot_files
def test_power_balance_dT_dt_equals_qd_times_tau_minus_gravity(path):
    """Along q(t) = q + t qd + t^2/2 qdd: dT/dt = qd^T (tau_ID(q, qd, qdd) - g(q)).

    T is the energy function (Lagrange form), tau and g the Newton-Euler ones."""
    robot = load_robot(path)
    energy = robot.functions["energy"]
    rng = np.random.default_rng(21)
    qs = robot.random_configurations(100, rng)
    qds = rng.uniform(-1, 1, qs.shape) * robot.limits.velocity
    qdds = rng.normal(size=qs.shape) * 3.0
    taus = robot.inverse_dynamics(qs, qds, qdds)
    gs = robot.gravity_torque(qs)
    worst = 0.0
    for q, qd, qdd, tau, g in zip(qs, qds, qdds, taus, gs):
        def kinetic(t, q=q, qd=qd, qdd=qdd):
            return float(energy(q + t * qd + 0.5 * t * t * qdd, qd + t * qdd)[0])

        lhs = _d_dt(kinetic)
        rhs = qd @ (tau - g)
        scale = np.abs(qd) @ (np.abs(tau) + np.abs(g))
        worst = max(worst, abs(lhs - rhs) / scale)
    assert worst <= POWER_BALANCE_REL, f"power balance rel error {worst:.3e}"


@robot_files
def test_qd_M_dot_minus_2C_qd_vanishes(path):
    """qd^T (dM/dt - 2 C) qd = 0 with C qd = h(q, qd) - g(q) and dM/dt = dM/dq . qd."""
    robot = load_robot(path)
    bias = robot.functions["bias"]
    rng = np.random.default_rng(22)
    qs = robot.random_configurations(100, rng)
    qds = rng.uniform(-1, 1, qs.shape) * robot.limits.velocity
    gs = robot.gravity_torque(qs)
    worst = 0.0
    for q, qd, g in zip(qs, qds, gs):
        m_dot = _d_dt(lambda t, q=q, qd=qd: robot.mass_matrix(q + t * qd))
        c_qd = np.array(bias(q, qd)).ravel() - g
        lhs = qd @ m_dot @ qd - 2 * qd @ c_qd
        scale = abs(qd @ m_dot @ qd) + 2 * np.abs(qd) @ np.abs(c_qd)
        worst = max(worst, abs(lhs) / scale)
    assert worst <= POWER_BALANCE_REL, f"skew symmetry rel error {worst:.3e}"


# ---------------------------------------------------------------------------------------------
# The paper robot can hold itself against gravity
# ---------------------------------------------------------------------------------------------
def test_paper_robot_drives_hold_it_against_gravity():
    robot = load_robot(PAPER_FILE)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    rng = np.random.default_rng(2024)
    q = robot.random_configurations(5000, rng)
    corners = np.array(list(itertools.product(*zip(lo, hi))))
    assert corners.shape == (2 ** robot.n_dof, robot.n_dof)
    ratio = np.abs(robot.gravity_torque(np.vstack([q, corners]))) / robot.limits.effort
    assert np.all(np.isfinite(ratio))
    worst = ratio.max(axis=0)
    assert worst.max() < GRAVITY_HOLD_RATIO, (
        f"gravity torque / effort per joint {np.round(worst, 3).tolist()}")
    # the check has teeth: the shoulder really carries a substantial gravity load
    assert worst[1] > 0.2


def test_function_table_made_on_first_use_and_pickled():
    """A robot's Functions are made when first used, each once; every name is listed before;
    an unknown one is a KeyError; a robot pickles (a study sends robots to its workers) with
    functions still to be made, and the copy's Lagrange torques equal the original's RNEA
    torques (two formulations: the paper's matrix Lagrange form and Newton-Euler)."""
    import pickle

    robot = load_robot(ROOT / "configs" / "robots" / "paper_6dof.yaml")
    table = robot.functions
    assert "inverse_dynamics_lagrange" in list(table) and len(table) == len(list(table))
    assert table["tool_position"] is table["tool_position"]
    with pytest.raises(KeyError):
        table["no_such_function"]
    copy = pickle.loads(pickle.dumps(robot))
    rng = np.random.default_rng(3)
    q, qd, qdd = (rng.uniform(-1, 1, robot.n_dof) for _ in range(3))
    lag = np.array(copy.functions["inverse_dynamics_lagrange"](q, qd, qdd)).ravel()
    np.testing.assert_allclose(lag, robot.inverse_dynamics(q, qd, qdd), rtol=1e-9, atol=1e-9)


def test_function_table_shared_by_threads():
    """Threads asking a geometry's table (shared, ``lru_cache``) for a Function not made yet
    all get the same one, none a KeyError; its torques equal RNEA's (the reference)."""
    from concurrent.futures import ThreadPoolExecutor

    from models.dynamics import build_functions

    robot = load_robot(ROOT / "configs" / "robots" / "paper_6dof.yaml")
    table = build_functions(robot.geometry)
    with ThreadPoolExecutor(8) as pool:
        got = list(pool.map(lambda _: table["inverse_dynamics_lagrange"], range(32)))
    assert all(f is got[0] for f in got)
    q, qd, qdd = np.full(6, 0.3), np.full(6, -0.2), np.full(6, 0.5)
    np.testing.assert_allclose(np.array(got[0](q, qd, qdd, robot.theta)).ravel(),
                               robot.inverse_dynamics(q, qd, qdd), rtol=1e-9, atol=1e-9)


def test_function_table_makes_each_function_once_on_first_use():
    """``FunctionTable``: a builder runs when its name is first looked up, once; listing the
    names, their count and ``in`` make nothing."""
    from models.dynamics import FunctionTable

    calls = []

    def builder(name):
        calls.append(name)
        x = ca.SX.sym("x")
        return ca.Function(name, [x], [2 * x])

    import functools

    later = {name: functools.partial(builder, name) for name in ("a", "b")}
    table = FunctionTable({"ready": ca.Function("ready", [], [1])}, later)
    assert sorted(table) == ["a", "b", "ready"] and len(table) == 3 and "b" in table
    assert "c" not in table and calls == []
    assert float(table["a"](3.0)) == 6.0 and table["a"] is table["a"]
    assert calls == ["a"]
