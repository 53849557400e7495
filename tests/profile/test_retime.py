"""ocp.profile.retime: TOPP-RA along a fixed path, checked against closed-form minimum times and a dense
inverse-dynamics check of the returned (exact) trajectory.

The reference trajectories are synthetic (no OCP): rest-to-rest quintics in joint space between
random configurations, optionally with a sin^2 bump that curves the path and makes it start
with non-zero acceleration like a minimum-time OCP solution does.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import numpy as np
import pytest
import toppra
import yaml
from scipy.optimize import brentq

from models import SolveError, load_robot
from ocp.profile.retime import (
    DENSE_TOL,
    BatchedTorqueConstraint,
    RetimedMotion,
    geometric_path,
    path_parameter,
    retime,
)
from ocp.profile.trajectory import Trajectory

ROBOTS = Path(__file__).resolve().parents[2] / "configs" / "robots"
CLOSED_FORM_REL = 1e-2          # TOPP-RA duration vs closed form (brief: 1e-2 relative)
KNOT_ABS = 1e-12                # path through the samples


# ------------------------------------------------------------------------------------------------
# synthetic references (also used by test_smooth.py and test_export.py)
# ------------------------------------------------------------------------------------------------
def robot_file(name: str) -> dict:
    return yaml.safe_load((ROBOTS / f"{name}.yaml").read_text())


def rest_to_rest(robot, seed: int, *, duration: float = 2.0, samples: int = 151,
                 bump: float = 0.1, q0=None, q1=None) -> Trajectory:
    """Quintic q0 -> q1 plus bump * range * sin^2(pi t / T) (zero at both ends), exact qd, qdd."""
    rng = np.random.default_rng(seed)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    span = hi - lo
    if q0 is None:
        q0 = lo + span * (0.25 + 0.5 * rng.random(robot.n_dof))
    if q1 is None:
        q1 = lo + span * (0.25 + 0.5 * rng.random(robot.n_dof))
    b = bump * span * rng.standard_normal(robot.n_dof)
    t = np.linspace(0.0, duration, samples)
    s = t / duration
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    pd = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    pdd = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    w = np.sin(np.pi * s) ** 2
    wd = np.pi * np.sin(2 * np.pi * s) / duration
    wdd = 2 * np.pi**2 * np.cos(2 * np.pi * s) / duration**2
    dq = np.asarray(q1) - np.asarray(q0)
    return Trajectory(t, q0 + np.outer(p, dq) + np.outer(w, b), np.outer(pd, dq) + np.outer(wd, b),
                      np.outer(pdd, dq) + np.outer(wdd, b), label=f"synthetic seed {seed}")


def trapezoid_time(d: float, v: float, a: float) -> float:
    """Minimum rest-to-rest time of a double integrator with |v| <= v, |a| <= a."""
    return d / v + v / a if d > v * v / a else 2.0 * np.sqrt(d / a)


def _single_joint(robot, q0, joint: int, d: float, samples: int = 11) -> Trajectory:
    q1 = np.array(q0, float)
    q1[joint] += d
    s = np.linspace(0.0, 1.0, samples)
    p = 10 * s**3 - 15 * s**4 + 6 * s**5
    z = np.zeros((samples, robot.n_dof))
    return Trajectory(s, np.asarray(q0) + np.outer(p, q1 - q0), z, z)


PAPER_Q0 = np.array([0.0, 3.0, 4.0, 0.0, 0.1, 3.0])


# ------------------------------------------------------------------------------------------------
# closed-form references
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("joint", [0, 2, 4])
@pytest.mark.parametrize("d", [0.05, 0.3, 1.2])
def test_single_joint_kinematic_limits_match_trapezoid(joint, d):
    """Only velocity and acceleration limits (efforts x 1e3): T = d/v + v/a or 2 sqrt(d/a)."""
    robot = load_robot(ROBOTS / "paper_6dof.yaml")
    lim = robot.limits
    res = retime(robot, _single_joint(robot, PAPER_Q0, joint, d), effort_scale=1e3)
    expected = trapezoid_time(d, lim.velocity[joint], lim.acceleration[joint])
    assert res.status == "ok"
    assert res.duration == pytest.approx(expected, rel=CLOSED_FORM_REL), \
        f"joint {joint} d {d}: TOPP-RA {res.duration} vs closed form {expected}"


@pytest.mark.parametrize("seed", [11, 12])
def test_straight_line_synchronised_matches_trapezoid(seed):
    """Every joint moves on a straight joint-space line q0 + dq sigma: the path speed is limited
    by min_j v_j / |dq_j| and min_j a_j / |dq_j| (closed form in sigma with d = 1)."""
    robot = load_robot(ROBOTS / "puma560.yaml")
    rng = np.random.default_rng(seed)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    q0 = lo + (hi - lo) * (0.3 + 0.4 * rng.random(6))
    q1 = lo + (hi - lo) * (0.3 + 0.4 * rng.random(6))
    tr = rest_to_rest(robot, seed, q0=q0, q1=q1, bump=0.0, samples=21)
    res = retime(robot, tr, effort_scale=1e3)
    dq = np.abs(q1 - q0)
    expected = trapezoid_time(1.0, np.min(robot.limits.velocity / dq),
                              np.min(robot.limits.acceleration / dq))
    assert res.duration == pytest.approx(expected, rel=CLOSED_FORM_REL), f"seed {seed}"


@pytest.mark.parametrize("d", [0.3, 1.0, 3.0])
def test_single_joint_torque_limit_matches_closed_form(d):
    """Base joint of the paper arm (vertical axis, other joints fixed): tau_1 = M11 qdd exactly
    (no gravity, no velocity terms), so with effort_1 = 60 N m the closed form applies with
    a = 60 / M11 (about 5.5 rad/s^2, below the 10 rad/s^2 limit)."""
    data = robot_file("paper_6dof")
    data["joints"][0]["limits"]["effort"] = 60.0
    robot = load_robot(data)
    m11 = robot.mass_matrix(PAPER_Q0)[0, 0]
    res = retime(robot, _single_joint(robot, PAPER_Q0, 0, d))
    expected = trapezoid_time(d, robot.limits.velocity[0], 60.0 / m11)
    assert res.duration == pytest.approx(expected, rel=CLOSED_FORM_REL)
    assert res.max_torque_ratio == pytest.approx(1.0, abs=DENSE_TOL)


@pytest.mark.parametrize("d", [0.3, 1.0, 3.0])
def test_torque_speed_limit_matches_closed_form(d):
    """Linear torque-speed limit tau_max - k |qd| on the base joint: I dv/dt = tau_max - k v while
    accelerating and the time reverse while braking, v(t) = (tau/k)(1 - exp(-k t / I)); a cruise
    at v_max when the accelerating phase reaches it."""
    data = robot_file("paper_6dof")
    data["joints"][0]["limits"].update(effort=60.0, effort_at_max_velocity=20.0)
    robot = load_robot(data)
    inertia = robot.mass_matrix(PAPER_Q0)[0, 0]
    tmax, vmax = 60.0, robot.limits.velocity[0]
    k = (60.0 - 20.0) / vmax

    def x(t):
        return (tmax / k) * (t - (inertia / k) * (1.0 - np.exp(-k * t / inertia)))

    t_acc = -(inertia / k) * np.log(1.0 - k * vmax / tmax)
    if x(t_acc) >= d / 2:
        expected = 2.0 * brentq(lambda t: x(t) - d / 2, 0.0, 100.0)
    else:
        expected = 2.0 * t_acc + (d - 2.0 * x(t_acc)) / vmax
    res = retime(robot, _single_joint(robot, PAPER_Q0, 0, d), gridpoints=400)
    assert res.status == "ok"
    # the tangent-line form is conservative, so TOPP-RA may only be slower
    assert expected * (1 - 1e-6) <= res.duration <= expected * (1 + CLOSED_FORM_REL)


# ------------------------------------------------------------------------------------------------
# dense check of the returned trajectory
# ------------------------------------------------------------------------------------------------
CASES = [("paper_6dof", 0.45, 2), ("paper_6dof", 1.0, 3), ("puma560", 0.35, 1),
         ("puma560", 0.4, 5)]


@pytest.mark.parametrize("name,effort_scale,seed", CASES)
def test_retime_holds_limits_on_a_dense_grid(name, effort_scale, seed):
    robot = load_robot(ROBOTS / f"{name}.yaml")
    ref = rest_to_rest(robot, seed)
    res = retime(robot, ref, effort_scale=effort_scale)
    msg = f"{name} effort_scale {effort_scale} seed {seed}"
    assert res.status == "ok", msg + res.message
    tr = res.trajectory
    # independent of retime's own check: the interpolant on a uniform time grid 20x denser
    t = np.linspace(0.0, res.duration, 20 * tr.time.size)
    q, qd, qdd = tr.sample(t)
    tau = robot.inverse_dynamics(q, qd, qdd)
    lim = robot.limits
    assert np.max(np.abs(tau) / (lim.effort * effort_scale)) <= 1 + DENSE_TOL, msg
    assert np.max(np.abs(qd) / lim.velocity) <= 1 + DENSE_TOL, msg
    assert np.max(np.abs(qdd) / lim.acceleration) <= 1 + DENSE_TOL, msg
    # the stored samples agree with the interpolant and efforts with inverse dynamics
    q_s, qd_s, _ = tr.sample(tr.time)
    assert np.allclose(q_s, tr.position, rtol=0, atol=1e-12), msg
    assert np.allclose(qd_s, tr.velocity, rtol=0, atol=1e-9), msg
    assert np.allclose(tr.effort, robot.inverse_dynamics(tr.position, tr.velocity,
                                                         tr.acceleration), atol=1e-9), msg
    # rest to rest, same end points
    assert np.array_equal(tr.position[0], ref.position[0]), msg
    assert np.array_equal(tr.position[-1], ref.position[-1]), msg
    assert np.all(tr.velocity[[0, -1]] == 0.0), msg
    assert np.all(np.diff(tr.time) > 0), msg
    # the reference is a feasible timing of the same path, TOPP-RA can only be faster
    ref_tau = robot.inverse_dynamics(ref.position, ref.velocity, ref.acceleration)
    feasible = (np.max(np.abs(ref_tau) / (lim.effort * effort_scale)) <= 1
                and np.max(np.abs(ref.velocity) / lim.velocity) <= 1
                and np.max(np.abs(ref.acceleration) / lim.acceleration) <= 1)
    if feasible:
        assert res.duration <= ref.duration * (1 + DENSE_TOL), msg


def test_path_passes_through_the_samples():
    robot = load_robot(ROBOTS / "puma560.yaml")
    ref = rest_to_rest(robot, 7)
    s, keep = path_parameter(robot, ref.position)
    path = geometric_path(s, ref.position[keep])
    assert keep.size == ref.time.size
    assert np.max(np.abs(path(s) - ref.position)) <= KNOT_ABS
    assert s[0] == 0.0 and s[-1] == 1.0 and np.all(np.diff(s) > 0)


def test_repeated_samples_are_dropped_and_the_last_one_kept():
    """OCP output often repeats a point (interval ends, a final sample at rest)."""
    robot = load_robot(ROBOTS / "puma560.yaml")
    ref = rest_to_rest(robot, 8, samples=31)
    q = np.vstack([ref.position[:1], ref.position, ref.position[-1:] + 1e-16])
    s, keep = path_parameter(robot, q)
    assert np.all(np.diff(s) > 0) and keep[0] == 0 and keep[-1] == q.shape[0] - 1
    assert keep.size == ref.time.size
    z = np.zeros_like(q)
    res = retime(robot, Trajectory(np.arange(q.shape[0], dtype=float), q, z, z))
    assert np.array_equal(res.trajectory.position[-1], q[-1])


def test_dense_check_failure_is_reported_and_refinement_fixes_it():
    robot = load_robot(ROBOTS / "paper_6dof.yaml")
    ref = rest_to_rest(robot, 2)
    coarse = retime(robot, ref, gridpoints=np.linspace(0.0, 1.0, 6), max_refinements=0)
    worst = max(coarse.max_torque_ratio, coarse.max_velocity_ratio, coarse.max_acceleration_ratio)
    assert coarse.status == "dense_check_failed" and worst > 1 + DENSE_TOL
    assert "dense check still exceeds" in coarse.message
    refined = retime(robot, ref, gridpoints=np.linspace(0.0, 1.0, 6), max_refinements=10)
    assert refined.status == "ok" and refined.refinements > 0
    assert refined.gridpoints > 6


def test_infeasible_torque_raises_solve_error():
    robot = load_robot(ROBOTS / "paper_6dof.yaml")
    with pytest.raises(SolveError, match=r"holding the arm .* at joint q\d"):
        retime(robot, rest_to_rest(robot, 1), effort_scale=0.3)


def test_motion_that_does_not_move_is_trivial():
    robot = load_robot(ROBOTS / "puma560.yaml")
    q = np.tile(np.zeros(6), (5, 1))
    res = retime(robot, Trajectory(np.arange(5.0), q, q, q))
    assert res.status == "trivial" and res.duration == 0.0 and res.trajectory.time.size == 1


def test_retimed_motion_round_trips_exactly():
    robot = load_robot(ROBOTS / "puma560.yaml")
    res = retime(robot, rest_to_rest(robot, 3))
    t = np.linspace(0.0, res.duration, 777)
    for other in (RetimedMotion.from_arrays(res.motion.to_arrays()),
                  pickle.loads(pickle.dumps(res.motion))):
        for a, b in zip(res.motion(t), other(t)):
            assert np.array_equal(a, b)


def test_batched_torque_constraint_equals_toppra_joint_torque_constraint():
    """Our batched coefficients against toppra's own per-point implementation."""
    robot = load_robot(ROBOTS / "puma560.yaml")
    ref = rest_to_rest(robot, 4)
    s, keep = path_parameter(robot, ref.position)
    path = geometric_path(s, ref.position[keep])
    grid = np.linspace(0.0, 1.0, 41)
    lim = np.c_[-robot.limits.effort, robot.limits.effort]
    ours = BatchedTorqueConstraint(robot.inverse_dynamics, lim)
    theirs = toppra.constraint.JointTorqueConstraint(
        robot.inverse_dynamics, lim, np.zeros(6),
        discretization_scheme=toppra.constraint.DiscretizationType.Interpolation)
    a1, b1, c1, f1, g1, _, _ = ours.compute_constraint_params(path, grid)
    a2, b2, c2, f2, g2, _, _ = theirs.compute_constraint_params(path, grid)
    rng = np.random.default_rng(0)
    for u, x in rng.normal(size=(5, 2)) * [3.0, 1.0]:
        r1 = np.einsum("km,im->ik", f1, a1 * u + b1 * x**2 + c1) - g1
        r2 = np.einsum("km,im->ik", f2, a2 * u + b2 * x**2 + c2) - g2
        assert np.allclose(r1, r2, rtol=1e-12, atol=1e-9)
