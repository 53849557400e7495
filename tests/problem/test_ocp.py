"""The minimum-time OCP (ocp.problem.min_time / ocp.problem.transcription / ocp.problem.solve) against answers it does not
compute itself.

References, none of them produced by the code under test:

* closed-form minimum times of double integrators (one joint, no gravity, or a Cartesian gantry):
  bang-bang T = 2 sqrt(d m / F), trapezoid T = d / v + v / a, and the forms of each gripper law
  (tests/data/cases.yaml lists them with a remark each);
* the paper arm's free-law move: the gripper's azimuth is q1 + const (every joint after q1 keeps
  the tool in the y-z plane of frame 1), so q1 must turn by atan2(0.35, 0.25) and T >= the
  velocity/acceleration trapezoid of q1; the other joints are not binding, so T* equals it;
* TOPP-RA (ocp.profile.retime, a second solver) on the OCP's own joint path;
* for accel_decel, a brute-force reference: the law's timing has two parameters (T1, T2), so along
  an IK path of the segment the minimum T follows from a bisection per T1 / T and a 1-D search,
  with every limit checked on a dense grid (numpy / scipy only).

Run ``python tests/problem/test_ocp.py`` to measure the mesh-convergence tables and write
results/bench/convergence.md (the tests themselves write nothing outside tmp_path).
"""

from __future__ import annotations

import copy
import math
import re
import time
from pathlib import Path

import numpy as np
import pytest
import yaml
from scipy.interpolate import CubicSpline
from scipy.optimize import brentq, minimize_scalar

from models import load_robot
from models.errors import ConfigError
from models.kinematics import inverse_kinematics
from models.loader import robot_from_dict
from ocp.problem.guess import initial_guess
from ocp.app.job import job_from_dict, load_job
from ocp.problem.min_time import MinTimeProblem
from ocp.profile.retime import retime
from ocp.problem.solve import solve_problem
from ocp.problem.transcription import Collocation

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "configs" / "robots"
CASES_FILE = ROOT / "tests" / "data" / "cases.yaml"

# ----- named tolerances ---------------------------------------------------------------------------
ANALYTIC_REL = 1e-3          # OCP T vs a closed form (brief)
CONVERGED_REL = 1e-4         # paper free law at 80 intervals vs the q1 trapezoid
TOPPRA_GAP_REL = 1e-2        # OCP path law vs TOPP-RA on the OCP's joint path (brief)
ORDER_SLACK = 1e-3           # law ordering T_a <= T_b (1 + slack) (brief)
REFERENCE_REL = 1e-2         # accel_decel OCP vs the exact two-parameter reference (PUMA)
LAW_ABS_M = 1e-6             # gripper distance from where the law puts it, at nodes [m]

SOLVER_TIGHT = {"name": "ipopt", "max_iter": 3000, "tol": 1e-10, "print_level": 0,
                "max_cpu_time": 20.0}
SOLVER = {"name": "ipopt", "max_iter": 3000, "tol": 1e-8, "print_level": 0, "max_cpu_time": 60.0}

CONVERGENCE_MESHES = (10, 20, 40, 80)

PAPER_Q0 = np.array([0.0, 3.14, 4.71, 0.0, 0.0, 3.14])
PAPER_TARGET = np.array([0.35, -0.25, 0.75])
PUMA_Q0 = np.array([0.0, -0.8, 1.2, 0.0, 0.5, 0.0])
PUMA_STEP = np.array([0.05, 0.1, -0.05])

# Fixed bug, kept as the reason these tests exist: the law used to be imposed at every HS node
# (midpoints too). On a non-redundant arm that ties the joint accelerations to sigma's second
# differences through an undamped recurrence; they zig-zagged and T stayed ~5 % above TOPP-RA
# (PUMA path law) and 9.5 % above a feasible accel_decel motion (paper arm, 1.0330 s vs 0.9432 s).


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------
def one_joint_robot(type, mass, effort, velocity=1e3, acceleration=None, inertia=None, com=None,
                    armature=None, gravity=(0.0, 0.0, 0.0), position=(-10.0, 10.0), tool=None):
    """A one-joint robot in the robot-file format (DESIGN.md), built by the real loader."""
    limits = {"position": [float(x) for x in position], "velocity": float(velocity),
              "effort": float(effort)}
    if acceleration is not None:
        limits["acceleration"] = float(acceleration)
    link = {"mass": float(mass)}
    if inertia is not None:
        link["inertia"] = [float(x) for x in inertia]
    if com is not None:
        link["com"] = [float(x) for x in com]
    joint = {"name": "j1", "type": type, "limits": limits, "link": link}
    if armature is not None:
        joint["armature"] = float(armature)
    data = {"name": f"one-{type}", "gravity": [float(g) for g in gravity], "joints": [joint]}
    if tool is not None:
        data["tool"] = {"offset": [float(x) for x in tool]}
    return robot_from_dict(data, "<test one-joint robot>")


def solve_joint_move(robot, q0, q1, law="free", intervals=20, scheme="hermite_simpson",
                     degree=3, solver=SOLVER_TIGHT, initial_velocity=None):
    """Solve the move q0 -> q1 (target given in joints, gripper target = its tool position)."""
    q0, q1 = np.atleast_1d(np.asarray(q0, float)), np.atleast_1d(np.asarray(q1, float))
    problem = MinTimeProblem(robot, law, q0, robot.tool_position(q1), q_target=q1,
                             initial_velocity=None if initial_velocity is None
                             else np.asarray(initial_velocity, float))
    return problem, solve_problem(problem, Collocation(intervals, scheme, degree), solver)


def trapezoid_time(d: float, v: float, a: float) -> float:
    """Minimum rest-to-rest time of a double integrator, |qd| <= v, |qdd| <= a."""
    d = abs(d)
    return d / v + v / a if d > v * v / a else 2.0 * math.sqrt(d / a)


def rel(value: float, expected: float) -> float:
    return (value - expected) / expected


def paper_robot():
    return load_robot(ROBOTS / "paper_6dof.yaml")


def paper_free_law_time(robot) -> float:
    """T* of the paper move, free law: q1's trapezoid through atan2(0.35, 0.25) (see docstring)."""
    dq1 = math.atan2(PAPER_TARGET[0], -PAPER_TARGET[1]) - PAPER_Q0[0]
    return trapezoid_time(dq1, robot.limits.velocity[0], robot.limits.acceleration[0])


def reachable_end(robot, q0, target):
    """IK joints of the target (the solver's end-point hint); the target must be reachable."""
    q_end, dist = inverse_kinematics(robot, target, seed=q0)
    assert dist <= 1e-9, f"{robot.name}: target {target} unreachable by {dist} m"
    return q_end


def puma_move():
    robot = load_robot(ROBOTS / "puma560.yaml")
    return robot, PUMA_Q0.copy(), robot.tool_position(PUMA_Q0) + PUMA_STEP


def tool_velocity(robot, q, qd):
    return robot.tool_jacobian(q) @ qd


def convergence_rows(times: dict, exact: float | None):
    """[(N, T, error vs exact, |T_N - T_N/2|, observed order)] for meshes 10, 20, 40, 80.

    The observed order from three meshes is log2(|T_2N - T_N| / |T_4N - T_2N|)."""
    meshes = sorted(times)
    rows = []
    for k, n in enumerate(meshes):
        diff = abs(times[n] - times[meshes[k - 1]]) if k else None
        prev = abs(times[meshes[k - 1]] - times[meshes[k - 2]]) if k >= 2 else None
        order = math.log2(prev / diff) if diff and prev else None
        err = rel(times[n], exact) if exact is not None else None
        rows.append((n, times[n], err, diff, order))
    return rows


def format_rows(rows) -> str:
    def f(x, spec):
        return "-" if x is None else format(x, spec)
    lines = ["| intervals | T [s] | (T - T*) / T* | abs(T_N - T_N/2) [s] | observed order |",
             "|---:|---:|---:|---:|---:|"]
    for n, t, err, diff, order in rows:
        lines.append(f"| {n} | {t:.9f} | {f(err, '+.2e')} | {f(diff, '.2e')} | {f(order, '.2f')} |")
    return "\n".join(lines)


# ----- paper move, cached per (law, intervals, scheme) ------------------------------------------
_PAPER: dict = {}


def paper_solution(law: str, intervals: int = 20, scheme: str = "hermite_simpson"):
    key = (law, intervals, scheme)
    if key not in _PAPER:
        robot = paper_robot()
        problem = MinTimeProblem(robot, law, PAPER_Q0.copy(), PAPER_TARGET.copy())
        hint = reachable_end(robot, PAPER_Q0, PAPER_TARGET)
        t0 = time.perf_counter()
        res = solve_problem(problem, Collocation(intervals, scheme, 3), SOLVER, q_end_hint=hint)
        _PAPER[key] = (robot, problem, res, time.perf_counter() - t0)
    return _PAPER[key]


# ----- accel_decel reference: two parameters, brute force ---------------------------------------
def ik_segment_path(robot, q0, p_target, samples: int = 401) -> CubicSpline:
    """Joint path q(sigma) of the straight gripper segment: Newton steps with the Jacobian's
    pseudo-inverse from the previous sample (the minimum-norm branch through q0); a C2 spline."""
    p0 = robot.tool_position(q0)
    sig = np.linspace(0.0, 1.0, samples)
    q = np.zeros((samples, robot.n_dof))
    qk = np.array(q0, float)
    for k, s in enumerate(sig):
        for _ in range(50):
            err = p0 + (p_target - p0) * s - robot.tool_position(qk)
            if np.linalg.norm(err) < 1e-13:
                break
            qk = qk + np.linalg.pinv(robot.tool_jacobian(qk), rcond=1e-10) @ err
        q[k] = qk
    return CubicSpline(sig, q, axis=0)


def accel_decel_limit_ratio(robot, path: CubicSpline, t1: float, t2: float,
                            samples: int = 1501) -> float:
    """max |value| / limit (effort, velocity, acceleration) of the accel_decel motion (T1, T2)
    along ``path``, on ``samples`` times plus both sides of the switch."""
    T = t1 + t2
    a1, a2 = 2.0 / (t1 * T), 2.0 / (t2 * T)
    t = np.linspace(0.0, T, samples)
    first = t <= t1
    sig = np.where(first, 0.5 * a1 * t**2, 1.0 - 0.5 * a2 * (T - t) ** 2)
    sd = np.where(first, a1 * t, a2 * (T - t))
    sdd = np.where(first, a1, -a2)
    sig, sd, sdd = (np.append(sig, t1 / T), np.append(sd, a1 * t1), np.append(sdd, -a2))
    q1, q2 = path(sig, 1), path(sig, 2)
    qd = q1 * sd[:, None]
    qdd = q1 * sdd[:, None] + q2 * (sd**2)[:, None]
    tau = robot.inverse_dynamics(path(sig), qd, qdd)
    lim = robot.limits
    return float(max(np.max(np.abs(tau) / lim.effort), np.max(np.abs(qd) / lim.velocity),
                     np.max(np.abs(qdd) / lim.acceleration)))


def accel_decel_reference(robot, q0, p_target):
    """(T, T1 / T) of the fastest accel_decel motion along ``ik_segment_path``.

    For a fixed split T1 / T, velocities scale as 1 / T and accelerations as 1 / T^2, and the
    torque is a convex combination of the gravity torque and the torque at a shorter T, so the
    feasible set in T is an interval [T_min, inf): bisection (brentq). Then a 1-D search over the
    split. An upper bound on the law's optimum for a redundant arm (one IK branch), the optimum
    itself for a non-redundant one."""
    path = ik_segment_path(robot, q0, p_target)

    def t_min(frac):
        def excess(T):
            return accel_decel_limit_ratio(robot, path, frac * T, (1 - frac) * T) - 1.0
        hi = 0.1
        while excess(hi) > 0:
            hi *= 2
        return brentq(excess, hi / 2 if hi > 0.1 else 1e-3, hi, xtol=1e-10)

    fracs = np.linspace(0.05, 0.95, 19)
    values = [t_min(f) for f in fracs]
    i = int(np.argmin(values))
    best = minimize_scalar(t_min, bounds=(fracs[max(i - 1, 0)], fracs[min(i + 1, 18)]),
                           method="bounded", options={"xatol": 1e-5})
    return float(best.fun), float(best.x)


# ------------------------------------------------------------------------------------------------
# 1. closed-form minimum times, one joint
# ------------------------------------------------------------------------------------------------
SCHEMES = ["hermite_simpson", "radau"]


@pytest.mark.parametrize("scheme", SCHEMES)
@pytest.mark.parametrize("mass, effort, d", [(2.0, 10.0, 0.5), (30.0, 1500.0, 0.12)])
def test_prismatic_bang_bang_matches_closed_form(scheme, mass, effort, d):
    """Free law, no velocity limit that binds: T* = 2 sqrt(d m / F)."""
    robot = one_joint_robot("prismatic_z", mass, effort)
    _, res = solve_joint_move(robot, 0.0, d, scheme=scheme)
    expected = 2.0 * math.sqrt(d * mass / effort)
    assert res.success, res.status
    assert abs(rel(res.cycle_time, expected)) <= ANALYTIC_REL, \
        f"{scheme}: T = {res.cycle_time:.9f} vs 2 sqrt(d m / F) = {expected:.9f}"
    # the effort limit is held at every control point and reached (bang-bang)
    ratio = np.abs(res.tau_controls[:, 0]) / effort
    assert ratio.max() <= 1 + 1e-6 and ratio.max() >= 1 - 1e-6


@pytest.mark.parametrize("scheme", SCHEMES)
def test_prismatic_velocity_limited_trapezoid(scheme):
    """d > v^2 / a with a = F / m: T* = d / v + v / a, and the cruise is at exactly v."""
    m, f, v, d = 1.0, 5.0, 1.0, 2.0
    robot = one_joint_robot("prismatic_z", m, f, velocity=v)
    _, res = solve_joint_move(robot, 0.0, d, intervals=40, scheme=scheme)
    a = f / m
    assert d > v * v / a
    expected = d / v + v / a
    assert res.success, res.status
    assert abs(rel(res.cycle_time, expected)) <= ANALYTIC_REL, \
        f"{scheme}: T = {res.cycle_time:.9f} vs d/v + v/a = {expected:.9f}"
    assert np.max(np.abs(res.qd)) == pytest.approx(v, rel=1e-6)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_revolute_z_inertia_bang_bang(scheme):
    """revolute_z, inertia I about the axis (gravity acts along it, so it does no work):
    T* = 2 sqrt(theta I / tau). Gravity is -9.81 z on purpose; the COM is on the axis."""
    inertia, tau, theta = 0.5, 10.0, 1.0
    robot = one_joint_robot("revolute_z", 3.0, tau, inertia=[0.2, 0.3, inertia, 0, 0, 0],
                            gravity=(0, 0, -9.81), tool=(0.4, 0.0, 0.0))
    _, res = solve_joint_move(robot, 0.0, theta, scheme=scheme)
    expected = 2.0 * math.sqrt(theta * inertia / tau)
    assert res.success, res.status
    assert abs(rel(res.cycle_time, expected)) <= ANALYTIC_REL, \
        f"{scheme}: T = {res.cycle_time:.9f} vs 2 sqrt(theta I / tau) = {expected:.9f}"


# ------------------------------------------------------------------------------------------------
# 2. mesh convergence (rockit's test_grid_convergence)
# ------------------------------------------------------------------------------------------------
def trapezoid_convergence(scheme):
    m, f, v, d = 1.0, 5.0, 1.0, 2.0
    robot = one_joint_robot("prismatic_z", m, f, velocity=v)
    times = {n: solve_joint_move(robot, 0.0, d, intervals=n, scheme=scheme)[1]
             for n in CONVERGENCE_MESHES}
    return times, d / v + v * m / f


def paper_free_convergence(scheme):
    times = {n: paper_solution("free", n, scheme)[2] for n in CONVERGENCE_MESHES}
    return times, paper_free_law_time(paper_robot())


def check_convergence(label, results, exact, final_rel):
    for n, res in results.items():
        assert res.success, f"{label}: {n} intervals: {res.status}"
    times = {n: r.cycle_time for n, r in results.items()}
    rows = convergence_rows(times, exact)
    table = format_rows(rows)
    orders = [r[4] for r in rows if r[4] is not None]
    print(f"\n{label}\n{table}\nobserved orders: {orders}")
    d_coarse = abs(times[20] - times[10])
    d_fine = abs(times[80] - times[40])
    assert d_fine < d_coarse, \
        f"{label}: differences do not decrease (observed orders {orders}):\n{table}"
    assert abs(rel(times[80], exact)) <= final_rel, f"{label}: 80 intervals\n{table}"


@pytest.mark.parametrize("scheme", SCHEMES)
def test_mesh_convergence_trapezoid(scheme):
    """Velocity-limited trapezoid (d = 2, v = 1, a = 5, T* = 2.2): the switches at t = 0.2 and
    2.0 lie off the mesh, so the error is O(h) with mesh-alignment noise."""
    results, exact = trapezoid_convergence(scheme)
    check_convergence(f"trapezoid, {scheme}", results, exact, ANALYTIC_REL)


@pytest.mark.parametrize("scheme", SCHEMES)
def test_mesh_convergence_paper_free_law(scheme):
    """Paper arm, free law, the README move: converges to q1's trapezoid T* and never goes below
    it by more than the discretisation (limits hold at the collocation points only)."""
    results, exact = paper_free_convergence(scheme)
    check_convergence(f"paper free law, {scheme}", results, exact, CONVERGED_REL)
    for n, res in results.items():
        assert res.cycle_time >= exact * (1 - CONVERGED_REL), f"{n} intervals"


# ------------------------------------------------------------------------------------------------
# 3. path law vs TOPP-RA on the OCP's own joint path
# ------------------------------------------------------------------------------------------------
def path_case(name):
    if name == "paper_6dof":
        robot, problem, res, _ = paper_solution("path", 20)
        return robot, res
    robot, q0, target = puma_move()
    problem = MinTimeProblem(robot, "path", q0, target)
    return robot, solve_problem(problem, Collocation(20, "hermite_simpson", 3), SOLVER,
                                q_end_hint=reachable_end(robot, q0, target))


@pytest.mark.parametrize("name", [
    "paper_6dof",
    "puma560",
])
def test_path_law_matches_toppra_on_its_path(name):
    """TOPP-RA solves the same problem (effort, velocity, acceleration limits) along the OCP's
    joint path: the two minimum times agree within 1 %."""
    robot, res = path_case(name)
    assert res.success, res.status
    rt = retime(robot, res.trajectory)
    assert rt.status == "ok", rt.message
    gap = (res.cycle_time - rt.duration) / rt.duration
    print(f"\n{name}: T_ocp = {res.cycle_time:.6f} s, T_toppra = {rt.duration:.6f} s, "
          f"gap {gap:+.3%}")
    assert abs(gap) <= TOPPRA_GAP_REL, \
        f"{name}: T_ocp = {res.cycle_time:.6f} vs TOPP-RA {rt.duration:.6f} ({gap:+.2%})"


def test_puma_path_is_on_the_segment_and_toppra_feasible():
    """Supports the PUMA gap above: TOPP-RA's faster timing keeps the gripper on the segment and
    every limit (checked here on 4001 samples of its exact interpolant), so T_toppra is a genuine
    path-law motion and the OCP's T is not the path-law optimum."""
    robot, res = path_case("puma560")
    rt = retime(robot, res.trajectory)
    t = np.linspace(0.0, rt.duration, 4001)
    q, qd, qdd = rt.trajectory.sample(t)
    lim = robot.limits
    tau = robot.inverse_dynamics(q, qd, qdd)
    assert np.max(np.abs(tau) / lim.effort) <= 1 + 1e-3
    assert np.max(np.abs(qd) / lim.velocity) <= 1 + 1e-3
    assert np.max(np.abs(qdd) / lim.acceleration) <= 1 + 1e-3
    p0 = robot.tool_position(PUMA_Q0)
    u = PUMA_STEP / np.linalg.norm(PUMA_STEP)
    rel_p = robot.tool_position(q) - p0
    off_line = np.linalg.norm(rel_p - np.outer(rel_p @ u, u), axis=1)
    assert off_line.max() <= 1e-6
    assert np.linalg.norm(rel_p[-1] - PUMA_STEP) <= 1e-9


# ------------------------------------------------------------------------------------------------
# 4. law ordering on the same move (paper arm)
# ------------------------------------------------------------------------------------------------
def test_law_ordering_on_the_paper_move():
    """free (only the end points) is a relaxation of path (on the segment), and path of
    accel_decel (on the segment with a fixed timing shape); all rest to rest:
    T_free <= T_path <= T_accel_decel. constant_acceleration ends moving, so no ordering with the
    others is implied (it is reported, not asserted)."""
    times = {}
    for law in ("free", "path", "accel_decel", "constant_acceleration"):
        _, _, res, wall = paper_solution(law, 20)
        assert res.success, f"{law}: {res.status}"
        times[law] = res.cycle_time
        print(f"\n{law:22s} T = {res.cycle_time:.6f} s ({wall:.1f} s wall)")
    assert times["free"] <= times["path"] * (1 + ORDER_SLACK), times
    assert times["path"] <= times["accel_decel"] * (1 + ORDER_SLACK), times


def test_constant_acceleration_ends_moving_at_the_law_speed():
    """Why constant_acceleration is outside the ordering: with v0 = 0 the law p0 + w t^2 / 2
    reaches the target at velocity w T = 2 (p_T - p0) / T (not at rest); checked on the joint
    solution (J(q_T) qd_T), not on the law's own states."""
    robot, problem, res, _ = paper_solution("constant_acceleration", 20)
    assert res.success, res.status
    v_end = tool_velocity(robot, res.q[-1], res.qd[-1])
    expected = 2.0 * (problem.p_target - problem.p_start) / res.cycle_time
    assert np.linalg.norm(v_end - expected) <= 1e-3 * np.linalg.norm(expected), (v_end, expected)


def test_accel_decel_switches_where_its_law_says():
    """Rest to rest with constant sigma'' on each phase: sigma(T1) = T1 / (T1 + T2) by velocity
    continuity; the gripper is there at the phase-boundary node."""
    robot, problem, res, _ = paper_solution("accel_decel", 20)
    assert res.success, res.status
    t1, t2 = res.durations
    k = int(np.argmin(np.abs(res.node_times - t1)))
    assert res.node_times[k] == pytest.approx(t1, abs=1e-12)
    p = robot.tool_position(res.q[k])
    expected = problem.p_start + (problem.p_target - problem.p_start) * t1 / (t1 + t2)
    assert np.linalg.norm(p - expected) <= LAW_ABS_M


@pytest.fixture(scope="module")
def paper_accel_decel_reference():
    robot = paper_robot()
    t0 = time.perf_counter()
    T, frac = accel_decel_reference(robot, PAPER_Q0, PAPER_TARGET)
    print(f"\npaper accel_decel reference: T = {T:.6f} s, T1/T = {frac:.4f} "
          f"({time.perf_counter() - t0:.1f} s)")
    return T, frac


def test_accel_decel_reference_is_a_path_law_motion(paper_accel_decel_reference):
    """The reference motion is rest to rest on the segment, so the path-law OCP cannot be slower
    (independent of the accel_decel transcription)."""
    T_ref, _ = paper_accel_decel_reference
    _, _, res, _ = paper_solution("path", 20)
    assert res.cycle_time <= T_ref * (1 + ORDER_SLACK)


def test_accel_decel_not_slower_than_reference_paper(paper_accel_decel_reference):
    """A dense-feasible accel_decel motion of the paper move takes T_ref; the OCP's optimum must
    not be slower (it may be faster: another IK branch, limits only at collocation points)."""
    T_ref, _ = paper_accel_decel_reference
    _, _, res, _ = paper_solution("accel_decel", 20)
    assert res.success, res.status
    assert res.cycle_time <= T_ref * (1 + ORDER_SLACK), \
        f"T_ocp = {res.cycle_time:.6f} vs reference {T_ref:.6f} ({rel(res.cycle_time, T_ref):+.2%})"


@pytest.mark.slow
def test_accel_decel_matches_reference_puma():
    """PUMA with the tool at the wrist centre: q1..q3 are fixed by the gripper point, so the
    two-parameter reference is the accel_decel optimum itself (T = 0.4569 s)."""
    robot, q0, target = puma_move()
    T_ref, _ = accel_decel_reference(robot, q0, target)
    problem = MinTimeProblem(robot, "accel_decel", q0, target)
    res = solve_problem(problem, Collocation(20, "hermite_simpson", 3),
                        {**SOLVER, "max_cpu_time": 30.0},
                        q_end_hint=reachable_end(robot, q0, target))
    assert res.success, res.status
    assert abs(rel(res.cycle_time, T_ref)) <= REFERENCE_REL, (res.cycle_time, T_ref)


# ------------------------------------------------------------------------------------------------
# 4b. Radau against Hermite-Simpson on the straight-line laws
# ------------------------------------------------------------------------------------------------
# Fixed bug, kept as the reason these tests exist: Radau imposed the law's position at every node
# (index-3 form). Paper arm, path law: T = 0.7105 / 0.6881 / 0.6827 s at 10 / 20 / 40 intervals
# against 0.6766 s (HS, 80); accel_decel did not converge (Maximum_CpuTime_Exceeded at 20 and 50);
# on a non-redundant arm (3-joint PUMA below) the NLP had more equality rows than variables.
RADAU_HS_REL = 2e-3          # Radau (d = 3, 20 intervals) vs Hermite-Simpson (brief: 0.2 %)
RADAU_MESH_REL = 5e-4        # |T_20 - T_40| / T_40 of Radau itself (index-3 form: 8e-3)
RADAU_LAW_M = 2e-5           # law residual on verify_ocp's dense grid, 20 intervals [m]
PUMA3_Q0 = np.array([0.0, -0.8, 1.2])
PUMA3_STEP = np.array([0.1, 0.15, -0.1])
HS_REFERENCE_INTERVALS = {"path": 40, "accel_decel": 50, "constant_acceleration": 40}


def puma3_robot():
    """The PUMA 560's first three joints, tool 0.1 m beyond the wrist centre: three joints for the
    three coordinates of the gripper point (non-redundant; the law leaves no joint free)."""
    data = yaml.safe_load((ROBOTS / "puma560.yaml").read_text())
    data["name"] = "puma3"
    data["joints"] = data["joints"][:3]
    data["tool"] = {"offset": [0.0, 0.0, 0.1]}
    return robot_from_dict(data, "<test puma3>")


_PUMA3: dict = {}


def puma3_solution(law: str, intervals: int = 20, scheme: str = "radau", degree: int = 3):
    key = (law, intervals, scheme, degree)
    if key not in _PUMA3:
        robot = puma3_robot()
        target = robot.tool_position(PUMA3_Q0) + PUMA3_STEP
        problem = MinTimeProblem(robot, law, PUMA3_Q0.copy(), target)
        res = solve_problem(problem, Collocation(intervals, scheme, degree), SOLVER,
                            q_end_hint=reachable_end(robot, PUMA3_Q0, target))
        _PUMA3[key] = (robot, problem, res)
    return _PUMA3[key]


def check_radau_against_hs(label, problem, rad, hs, law_m=RADAU_LAW_M):
    from ocp.problem.verify import verify_ocp

    assert hs.success, f"{label}: Hermite-Simpson {hs.status}"
    assert rad.status == "Solve_Succeeded", f"{label}: Radau {rad.status}"
    gap = rel(rad.cycle_time, hs.cycle_time)
    residual = verify_ocp(problem, rad)["law_residual_m"]
    print(f"\n{label}: T_radau = {rad.cycle_time:.6f} s ({rad.iterations} iterations), "
          f"T_hs = {hs.cycle_time:.6f} s, gap {gap:+.3%}, dense law residual {residual:.2e} m")
    assert abs(gap) <= RADAU_HS_REL, f"{label}: {rad.cycle_time:.6f} vs {hs.cycle_time:.6f}"
    assert residual <= law_m, f"{label}: dense law residual {residual:.3e} m"


@pytest.mark.parametrize("law", ["path", "accel_decel", "constant_acceleration"])
def test_radau_matches_hermite_simpson_paper(law):
    """Paper arm (redundant): Radau d = 3 at 20 intervals gives Hermite-Simpson's T (40 / 50
    intervals) within 0.2 %, IPOPT converges, and the law holds between the nodes."""
    _, problem, rad, _ = paper_solution(law, 20, "radau")
    _, _, hs, _ = paper_solution(law, HS_REFERENCE_INTERVALS[law])
    check_radau_against_hs(f"paper {law}", problem, rad, hs)


@pytest.mark.parametrize("law", ["path", "accel_decel", "constant_acceleration"])
def test_radau_matches_hermite_simpson_non_redundant(law):
    """3-joint PUMA: the law rows take every joint degree of freedom (fully timed laws), so a
    wrong row count is infeasible here; Radau and Hermite-Simpson agree."""
    _, problem, rad = puma3_solution(law, 20, "radau")
    _, _, hs = puma3_solution(law, 40, "hermite_simpson")
    check_radau_against_hs(f"puma3 {law}", problem, rad, hs)


def test_radau_path_law_mesh_convergence():
    """Radau's own T on the paper path law barely moves from 20 to 40 intervals."""
    t20 = paper_solution("path", 20, "radau")[2]
    t40 = paper_solution("path", 40, "radau")[2]
    assert t20.success and t40.success, (t20.status, t40.status)
    change = abs(rel(t20.cycle_time, t40.cycle_time))
    assert change <= RADAU_MESH_REL, (t20.cycle_time, t40.cycle_time)


@pytest.mark.parametrize("degree", [2, 4])
def test_radau_other_degrees_non_redundant(degree):
    """Degrees 2 and 4 (1 and 3 velocity rows per interval besides the end position); degree 2
    is a lower-order interpolant (measured residual 3.3e-5 m, degree 3: 2.5e-7 m, 4: 3.6e-9 m)."""
    _, problem, rad = puma3_solution("accel_decel", 20, "radau", degree)
    _, _, hs = puma3_solution("accel_decel", 40, "hermite_simpson")
    check_radau_against_hs(f"puma3 accel_decel, degree {degree}", problem, rad, hs,
                           law_m=1e-4 if degree == 2 else RADAU_LAW_M)


# ------------------------------------------------------------------------------------------------
# 5. the cases file
# ------------------------------------------------------------------------------------------------
CASES_DATA = yaml.safe_load(CASES_FILE.read_text())
CASES = CASES_DATA["cases"]
CASE_KEYS = {"name", "remark", "robot", "start", "target", "law", "initial_velocity",
             "transcription", "expected", "xfail"}
EXPECTED_KEYS = {"cycle_time", "rel_tol", "status", "peak_velocity", "peak_velocity_rel",
                 "final_tool_speed", "final_tool_speed_rel", "phase_durations",
                 "phase_durations_rel"}


def case_robot(spec):
    if isinstance(spec, str):
        return robot_from_dict(copy.deepcopy(CASES_DATA["robots"][spec]), f"cases.yaml: {spec}")
    return one_joint_robot(**spec["one_joint"])


def case_params():
    out = []
    for case in CASES:
        marks = [pytest.mark.xfail(strict=True, reason=case["xfail"])] if "xfail" in case else []
        out.append(pytest.param(case, id=case["name"], marks=marks))
    return out


def test_cases_file_is_well_formed():
    names = [c["name"] for c in CASES]
    assert len(set(names)) == len(names), "duplicate case names"
    for case in CASES:
        assert set(case) <= CASE_KEYS, (case["name"], set(case) - CASE_KEYS)
        assert set(case["expected"]) <= EXPECTED_KEYS, (case["name"],
                                                        set(case["expected"]) - EXPECTED_KEYS)
        assert isinstance(case.get("remark"), str) and case["remark"].strip(), case["name"]
        assert "cycle_time" in case["expected"] and "rel_tol" in case["expected"], case["name"]


@pytest.mark.parametrize("case", case_params())
def test_case(case):
    robot = case_robot(case["robot"])
    tr = case["transcription"]
    _, res = solve_joint_move(robot, case["start"], case["target"], law=case["law"],
                                    intervals=tr["intervals"], scheme=tr["scheme"],
                                    degree=tr.get("degree", 3),
                                    initial_velocity=case.get("initial_velocity"))
    exp = dict(case["expected"])
    checked = set()
    msg = f"{case['name']} ({case['remark']}): status {res.status}, T = {res.cycle_time:.9f}"

    def take(key):
        checked.add(key)
        return exp[key]

    if "status" in exp:
        assert res.status == take("status"), msg
    assert abs(rel(res.cycle_time, take("cycle_time"))) <= take("rel_tol"), msg
    if "peak_velocity" in exp:
        peak = float(np.max(np.abs(res.qd)))
        assert abs(rel(peak, take("peak_velocity"))) <= take("peak_velocity_rel"), \
            f"{msg}, peak velocity {peak}"
    if "final_tool_speed" in exp:
        speed = float(np.linalg.norm(tool_velocity(robot, res.q[-1], res.qd[-1])))
        assert abs(rel(speed, take("final_tool_speed"))) <= take("final_tool_speed_rel"), \
            f"{msg}, final gripper speed {speed}"
    if "phase_durations" in exp:
        want = np.asarray(take("phase_durations"), float)
        assert res.durations.shape == want.shape, msg
        assert np.all(np.abs(res.durations - want) <= take("phase_durations_rel") * want), \
            f"{msg}, phases {res.durations}"
    assert checked == set(exp), f"{case['name']}: expected fields not asserted: {set(exp) - checked}"


# ------------------------------------------------------------------------------------------------
# 6. job validation (ocp.app.job)
# ------------------------------------------------------------------------------------------------
def paper_robot_mapping() -> dict:
    return yaml.safe_load((ROBOTS / "paper_6dof.yaml").read_text())


def base_job() -> dict:
    return {"name": "t", "robot": paper_robot_mapping(),
            "start": {"joints": PAPER_Q0.tolist()},
            "target": {"position": PAPER_TARGET.tolist()},
            "law": {"type": "free"}}


def test_base_job_is_valid():
    job = job_from_dict(base_job(), "job.yaml")
    assert job.law == "free" and job.scheme == "hermite_simpson" and job.intervals == 50


def _set(path, value):
    def apply(d):
        node = d
        for key in path[:-1]:
            node = node.setdefault(key, {})
        node[path[-1]] = value
    return apply


@pytest.mark.parametrize("mutate, match", [
    (_set(["targt"], {"position": [0, 0, 0]}),
     r"job\.yaml: targt = .*unknown key \(allowed: name, robot, start, target"),
    (_set(["law", "speed"], 1.0), r"law\.speed = 1\.0, unknown key \(allowed: type, "),
    (_set(["transcription", "N"], 10), r"transcription\.N = 10, unknown key"),
    (_set(["solver", "max_time"], 10), r"solver\.max_time = 10, unknown key"),
    (_set(["start", "joints"], [0.0, 3.14, 4.71, 0.0, 0.0]),
     r"start\.joints = \[.*\], expected 6 numbers, got 5"),
    (_set(["target"], {"joints": [0.0] * 7}), r"target\.joints = .*expected 6 numbers, got 7"),
    (_set(["start", "joints"], [0.0, 0.1, 4.71, 0.0, 0.0, 3.14]),
     r"start\.joints\[1\] = 0\.1, \(joint q2\) outside its position limits \[0\.5, 5\.8\]"),
    (_set(["target"], {"joints": [0.0, 3.14, 4.71, 0.0, 0.31, 3.14]}),
     r"target\.joints\[4\] = 0\.31, \(joint q5\) outside its position limits \[0\.0, 0\.3\]"),
    (_set(["transcription", "intervals"], 0), r"transcription\.intervals = 0, must be > 0"),
    (_set(["transcription", "intervals"], -5), r"transcription\.intervals = -5, must be > 0"),
    (_set(["transcription", "intervals"], 2.5),
     r"transcription\.intervals = 2\.5, expected an integer"),
    (_set(["postprocess", "cycle"], 0.0), r"postprocess\.cycle = 0\.0, must be > 0"),
    (_set(["postprocess", "cycle"], -0.004), r"postprocess\.cycle = -0\.004, must be > 0"),
    (_set(["limits", "torque_scale"], 0), r"limits\.torque_scale = 0, must be > 0"),
    (_set(["limits", "torque_scale"], -1.0), r"limits\.torque_scale = -1\.0, must be > 0"),
    (_set(["law", "type"], "linear"),
     r"law\.type = 'linear', expected one of constant_acceleration, accel_decel, free, path"),
    (_set(["law", "type"], 3), r"law\.type = 3, expected a non-empty string"),
    (_set(["transcription", "scheme"], "euler"),
     r"transcription\.scheme = 'euler', expected one of radau, hermite_simpson"),
    (_set(["transcription", "degree"], 12),
     r"transcription\.degree = 12, expected an integer in 1\.\.9"),
    (_set(["law", "initial_velocity"], [0.1, 0, 0]),
     r"law\.initial_velocity = .*only constant_acceleration takes an initial velocity"),
])
def test_job_validation_error(mutate, match):
    data = base_job()
    mutate(data)
    with pytest.raises(ConfigError, match=match):
        job_from_dict(data, "job.yaml")


def test_job_collects_every_problem_in_one_error():
    data = base_job()
    data["law"]["type"] = "linear"
    data["transcription"] = {"intervals": 0, "scheme": "euler"}
    data["limits"] = {"torque_scale": 0}
    with pytest.raises(ConfigError) as err:
        job_from_dict(data, "job.yaml")
    problems = err.value.problems
    assert len(problems) == 4, problems
    for key in ("law.type", "transcription.intervals", "transcription.scheme",
                "limits.torque_scale"):
        assert sum(p.startswith(f"job.yaml: {key} = ") for p in problems) == 1, (key, problems)


def write_job_files(tmp_path, job: dict, robot: dict | None = None) -> Path:
    if robot is not None:
        (tmp_path / "robots").mkdir(exist_ok=True)
        (tmp_path / "robots" / "arm.yaml").write_text(yaml.safe_dump(robot))
    path = tmp_path / "job.yaml"
    path.write_text(yaml.safe_dump(job))
    return path


def test_job_file_with_robot_file_next_to_it(tmp_path):
    job = {**base_job(), "robot": "robots/arm.yaml"}
    job = load_job(write_job_files(tmp_path, job, paper_robot_mapping()))
    assert job.robot.n_dof == 6 and job.robot.joint_names[4] == "q5"


def test_job_file_start_outside_limits(tmp_path):
    job = {**base_job(), "robot": "robots/arm.yaml",
           "start": {"joints": [0.0, 3.14, 6.3, 0.0, 0.0, 3.14]}}
    path = write_job_files(tmp_path, job, paper_robot_mapping())
    with pytest.raises(ConfigError, match=rf"{path}: start\.joints\[2\] = 6\.3, \(joint q3\) "
                                          r"outside its position limits \[1\.5, 6\.2\]"):
        load_job(path)


def test_job_file_missing_robot_file(tmp_path):
    job = {**base_job(), "robot": "robots/missing.yaml"}
    path = write_job_files(tmp_path, job)
    with pytest.raises(ConfigError) as err:
        load_job(path)
    msg = str(err.value)
    assert "\n" not in msg
    assert msg.startswith(f"{path}: robot: 'robots/missing.yaml': robot file "), msg
    assert msg.endswith("missing.yaml not found (the path is relative to the job file's folder)")


def test_job_file_bad_robot_file_names_the_robot_key(tmp_path):
    robot = paper_robot_mapping()
    robot["joints"][2]["limits"]["velocity"] = -2.5
    path = write_job_files(tmp_path, {**base_job(), "robot": "robots/arm.yaml"}, robot)
    with pytest.raises(ConfigError, match=r"robots/arm\.yaml: joints\[2\]\.limits\.velocity = "
                                          r"-2\.5, must be > 0"):
        load_job(path)


# ------------------------------------------------------------------------------------------------
# the convergence table (not a test)
# ------------------------------------------------------------------------------------------------
def _write_convergence_report(out: Path) -> None:
    import sys

    sys.path.insert(0, str(ROOT))
    from benchmarks._machine import markdown_header

    sections = []
    trapezoid = ("One prismatic joint, velocity-limited trapezoid (m = 1 kg, F = 5 N, v = 1 m/s, "
                 "d = 2 m; T* = d/v + v m/F = 2.2 s)")
    paper = ("Paper arm, free law, start [0, 3.14, 4.71, 0, 0, 3.14], target [0.35, -0.25, 0.75] "
             "m (T* = q1's trapezoid through atan2(0.35, 0.25) = "
             f"{paper_free_law_time(paper_robot()):.9f} s)")
    for label, fn in ((trapezoid, trapezoid_convergence), (paper, paper_free_convergence)):
        for scheme in SCHEMES:
            t0 = time.perf_counter()
            results, exact = fn(scheme)
            wall = time.perf_counter() - t0
            rows = convergence_rows({n: r.cycle_time for n, r in results.items()}, exact)
            status = ", ".join(f"{n}: {r.status}" for n, r in results.items())
            sections.append(f"### {label}: {scheme}\n\n{format_rows(rows)}\n\n"
                            f"IPOPT status: {status}. Wall time of the four solves: {wall:.1f} s "
                            f"(meshes above 20 intervals start from a 20-interval solve).\n")
    text = (markdown_header("Mesh convergence of the minimum-time OCP") + "\n"
            "Command: `python tests/problem/test_ocp.py` (the same problems as "
            "`tests/problem/test_ocp.py::test_mesh_convergence_*`). IPOPT tol 1e-10 (one joint) / "
            "1e-8 (paper arm); Radau degree 3. The observed order is log2(|T_2N - T_N| / "
            "|T_4N - T_2N|). Both problems have bang-bang / saturated controls whose switch times "
            "lie off the mesh, so the error depends on where the switches fall between nodes and "
            "the observed orders are noisy (no asymptotic order can be read off four meshes); "
            "what the tests assert is |T_80 - T_40| < |T_20 - T_10| and the error at 80 "
            "intervals (<= 1e-3 trapezoid, <= 1e-4 paper arm). A (T - T*) below zero means the "
            "discrete solution uses the limits between collocation points, where they are not "
            "imposed.\n\n" + "\n".join(sections))
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_suffix(".md.tmp")
    tmp.write_text(text)
    tmp.replace(out)
    print(text)


if __name__ == "__main__":
    _write_convergence_report(ROOT / "results" / "bench" / "convergence.md")


# ------------------------------------------------------------------------------------------------
# a straight-line law that leaves the workspace is reported before solving
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("law", ["path", "accel_decel", "constant_acceleration"])
def test_straight_law_off_the_workspace_is_reported(law):
    """One revolute joint with the tool at radius r: the tool lives on a circle, so the chord
    between two of its points leaves the workspace; farthest at the chord's middle, by the
    sagitta r (1 - cos(delta / 2)) (independent closed form)."""
    r, delta = 0.4, 1.2
    robot = one_joint_robot("revolute_z", 2.0, 10.0, tool=(r, 0.0, 0.0))
    problem = MinTimeProblem(robot, law, np.array([0.0]),
                             robot.tool_position(np.array([delta])), q_target=np.array([delta]),
                             source="job.yaml")
    with pytest.raises(ConfigError) as err:
        problem.check_feasible()
    msg = str(err.value)
    sagitta_mm = 1000 * r * (1 - math.cos(delta / 2))
    m = re.search(r"at (\d+) % of the way, .* is ([0-9.]+) mm from the nearest reachable", msg)
    assert m, msg
    assert msg.startswith(f"job.yaml: law.type = {law}: the straight line"), msg
    assert int(m.group(1)) == 50
    assert float(m.group(2)) == pytest.approx(sagitta_mm, abs=0.06), (msg, sagitta_mm)
    # the free law has no line to follow: accepted
    MinTimeProblem(robot, "free", np.array([0.0]), robot.tool_position(np.array([delta])),
                   q_target=np.array([delta])).check_feasible()


# ------------------------------------------------------------------------------------------------
# the NLP compiled to C and cached on disk (solver.codegen)
# ------------------------------------------------------------------------------------------------
def test_compiled_nlp_is_cached_on_disk_and_solves_the_same(tmp_path, monkeypatch):
    """A second transcription of the same structure loads the library (no compiler run, no
    symbolic set-up of the solver); a problem differing only in numbers (mass, effort, target)
    reuses it too, and both reach the bang-bang closed form 2 sqrt(d m / F)."""
    from models import codegen
    from ocp.problem.transcription import TranscribedProblem

    monkeypatch.setenv("CYCLEOPT_CACHE", str(tmp_path))
    solver = {**SOLVER_TIGHT, "codegen": True}  # on: compile now, in this process
    method = Collocation(10, "hermite_simpson", 3)
    results = []
    before = dict(codegen.STATS)
    for mass, effort, d in ((2.0, 10.0, 0.5), (3.0, 40.0, 0.3)):
        robot = one_joint_robot("prismatic_z", mass, effort)
        q0, q1 = np.array([0.0]), np.array([d])
        problem = MinTimeProblem(robot, "free", q0, robot.tool_position(q1), q_target=q1)
        tp = TranscribedProblem(problem, method, solver)  # a fresh build, not the process cache
        assert tp.compiled
        res = tp.solve(problem, initial_guess(problem, tp))
        assert res.success, res.status
        results.append((res.cycle_time, 2.0 * math.sqrt(d * mass / effort)))
    assert codegen.STATS["compilations"] - before["compilations"] == 1
    assert codegen.STATS["cache_hits"] - before["cache_hits"] == 1
    assert len(list(tmp_path.glob("nlp_*.so"))) == 1
    for t, exact in results:
        assert abs(rel(t, exact)) <= ANALYTIC_REL, (t, exact)


def _wait_for_background_compile(cache, timeout=300.0):
    deadline = time.monotonic() + timeout
    while list(cache.glob("nlp_*.lock")):
        assert time.monotonic() < deadline, "the background compilation did not finish"
        time.sleep(0.5)


def test_auto_codegen_compiles_in_background_and_later_builds_load_it(tmp_path, monkeypatch):
    """codegen auto (the default outside the tests): the first build of a structure is
    interpreted and starts a background compilation; once it is done, a build of a problem
    differing only in numbers loads the library (a cache hit: the set-up time it saves is
    measured in benchmarks/ocp.py), solves to the closed form, and ``transcribe`` swaps its cached interpreted NLP for the compiled one."""
    from models import codegen
    import ocp.problem.build as transcription
    from ocp.problem.build import transcribe
    from ocp.problem.transcription import TranscribedProblem

    monkeypatch.setenv("CYCLEOPT_CACHE", str(tmp_path))
    monkeypatch.delenv("CYCLEOPT_CODEGEN")
    solver = dict(SOLVER_TIGHT)  # no codegen key: the default, auto
    method = Collocation(12, "hermite_simpson", 3)

    def problem_of(mass, effort, d):
        robot = one_joint_robot("prismatic_z", mass, effort)
        q0, q1 = np.array([0.0]), np.array([d])
        return MinTimeProblem(robot, "free", q0, robot.tool_position(q1), q_target=q1)

    first = problem_of(2.0, 10.0, 0.5)
    monkeypatch.setattr(transcription, "_CACHE", {})
    tp = transcribe(first, method, solver)
    assert tp.codegen == "auto" and not tp.compiled
    assert len(list(tmp_path.glob("nlp_*.lock"))) == 1  # the compiler runs
    assert not tp.library_ready()
    _wait_for_background_compile(tmp_path)
    assert not list(tmp_path.glob("*.failed")), [f.read_text() for f in tmp_path.glob("*.failed")]
    assert len(list(tmp_path.glob("nlp_*.so"))) == 1
    assert tp.library_ready()
    swapped = transcribe(first, method, solver)
    assert swapped is not tp and swapped.compiled
    for mass, effort, d in ((2.0, 10.0, 0.5), (3.0, 40.0, 0.3)):
        problem = problem_of(mass, effort, d)
        hits = codegen.STATS["cache_hits"]
        tp2 = TranscribedProblem(problem, method, solver)
        assert tp2.compiled and codegen.STATS["cache_hits"] == hits + 1
        res = tp2.solve(problem, initial_guess(problem, tp2))
        assert res.success, res.status
        exact = 2.0 * math.sqrt(d * mass / effort)
        assert abs(rel(res.cycle_time, exact)) <= ANALYTIC_REL, (res.cycle_time, exact)
    assert not list(tmp_path.glob("nlp_*.lock"))  # nothing more was started


def test_auto_codegen_failure_is_recorded_and_not_retried(tmp_path, monkeypatch):
    """A compiler that fails leaves ``nlp_<key>.failed`` with the reason and no library; the
    next build runs interpreted without starting another compilation."""
    from ocp.problem.transcription import TranscribedProblem

    monkeypatch.setenv("CYCLEOPT_CACHE", str(tmp_path))
    monkeypatch.setenv("CC", "false")  # a 'compiler' that always fails
    solver = {**SOLVER_TIGHT, "codegen": "auto"}
    robot = one_joint_robot("prismatic_z", 2.0, 10.0)
    q0, q1 = np.array([0.0]), np.array([0.4])
    problem = MinTimeProblem(robot, "free", q0, robot.tool_position(q1), q_target=q1)
    method = Collocation(6, "hermite_simpson", 3)
    TranscribedProblem(problem, method, solver)
    _wait_for_background_compile(tmp_path)
    failed = list(tmp_path.glob("nlp_*.failed"))
    assert len(failed) == 1 and "compiling the NLP failed" in failed[0].read_text()
    assert not list(tmp_path.glob("nlp_*.so"))
    tp = TranscribedProblem(problem, method, solver)
    assert not tp.compiled and not list(tmp_path.glob("nlp_*.lock"))
    res = tp.solve(problem, initial_guess(problem, tp))
    assert res.success and abs(rel(res.cycle_time, 2 * math.sqrt(0.4 * 2.0 / 10.0))) <= ANALYTIC_REL


# ------------------------------------------------------------------------------------------------
# the stage-wise form (fatrop) is the same discretisation
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("solver_name", ["fatrop", "ipopt"])
def test_stagewise_form_matches_closed_form_and_collocation(solver_name):
    """The stage-wise (explicit quadratic-acceleration) HS form, solved by fatrop or IPOPT:
    the bang-bang closed form on one joint, and the collocation form's T on the paper arm."""
    from ocp.problem.stagewise import StagewiseProblem

    robot = one_joint_robot("prismatic_z", 2.0, 10.0)
    q0, q1 = np.array([0.0]), np.array([0.5])
    problem = MinTimeProblem(robot, "free", q0, robot.tool_position(q1), q_target=q1)
    sv = {**SOLVER_TIGHT, "name": solver_name, "stagewise": True}
    tp = StagewiseProblem(problem, Collocation(20, "hermite_simpson"), sv)
    res = tp.solve(problem, initial_guess(problem, tp))
    assert res.success, res.status
    assert abs(rel(res.cycle_time, 2.0 * math.sqrt(0.5 * 2.0 / 10.0))) <= ANALYTIC_REL
    # paper arm, path law: the same T as the collocation form (which TOPP-RA confirms above)
    _, problem, ref, _ = paper_solution("path", 20)
    tp = StagewiseProblem(problem, Collocation(20, "hermite_simpson"), {**SOLVER, **sv,
                                                                         "tol": 1e-8})
    res = tp.solve(problem, initial_guess(problem, tp, reachable_end(
        problem.robot, PAPER_Q0, PAPER_TARGET)))
    assert res.success, res.status
    assert abs(rel(res.cycle_time, ref.cycle_time)) <= 1e-4, (res.cycle_time, ref.cycle_time)


# ------------------------------------------------------------------------------------------------
# jerk limits in the OCP (free and path laws)
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("law", ["free", "path"])
def test_jerk_limited_ocp_matches_ruckig(law):
    """One prismatic joint, jerk-limited, the effort and acceleration limits far away: the
    minimum rest-to-rest time is Ruckig's time-optimal jerk-limited profile (a second algorithm)
    at the jerk the OCP keeps (OCP_JERK_MARGIN x J), and for this case also the closed form
    4 (d / (2 J))^(1/3). 20 intervals put the jerk switches (T/4, 3T/4) on nodes."""
    import ruckig

    from ocp.problem.transcription import OCP_JERK_MARGIN

    d, jerk = 0.5, 40.0
    data = {"name": "one-jerk", "gravity": [0.0, 0.0, 0.0], "joints": [{
        "name": "j1", "type": "prismatic_z",
        "limits": {"position": [-10.0, 10.0], "velocity": 100.0, "acceleration": 1000.0,
                   "jerk": jerk, "effort": 1e5}, "link": {"mass": 1.0}}]}
    robot = robot_from_dict(data, "<jerk robot>")
    q0, q1 = np.array([0.0]), np.array([d])
    problem = MinTimeProblem(robot, law, q0, robot.tool_position(q1), q_target=q1,
                             limit_jerk=True)
    assert problem.jerk_limited
    res = solve_problem(problem, Collocation(20, "hermite_simpson"), SOLVER_TIGHT)
    assert res.success, res.status
    j_eff = OCP_JERK_MARGIN * jerk
    otg, inp, traj = ruckig.Ruckig(1), ruckig.InputParameter(1), ruckig.Trajectory(1)
    inp.current_position, inp.target_position = [0.0], [d]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [100.0], [1000.0], [j_eff]
    assert otg.calculate(inp, traj) == ruckig.Result.Working
    closed = 4.0 * (d / (2.0 * j_eff)) ** (1.0 / 3.0)
    assert traj.duration == pytest.approx(closed, rel=1e-9)
    assert abs(rel(res.cycle_time, traj.duration)) <= 1e-4, (res.cycle_time, traj.duration)
    # the accelerations start and end at zero; jerk within the limit on a dense grid
    t = np.linspace(0.0, res.cycle_time, 4001)
    _, _, qdd = res.trajectory.sample(t)
    assert abs(qdd[0, 0]) < 1e-9 and abs(qdd[-1, 0]) < 1e-9
    # (IPOPT holds inequality rows to its constraint tolerance: 1e-5 relative here)
    assert np.max(np.abs(np.diff(qdd[:, 0]) / np.diff(t))) <= j_eff * (1 + 1e-5)


# ------------------------------------------------------------------------------------------------
# postprocess.timing: the accel_decel law's own timing, or the fastest verified table
# ------------------------------------------------------------------------------------------------
def test_postprocess_timing_is_validated():
    job = {**base_job(), "postprocess": {"timing": "slowest"}}
    with pytest.raises(ConfigError, match=r"job\.yaml: postprocess\.timing = 'slowest'"):
        job_from_dict(job, "job.yaml")
    assert job_from_dict(base_job(), "job.yaml").timing == "law"


def test_accel_decel_table_keeps_the_law_timing_unless_fastest():
    """timing: law -> the table is the OCP motion with its own timing (never shorter than the
    law's T; the gripper on the segment); timing: fastest -> never longer than that table."""
    from ocp.app.pipeline import run_job

    out = {}
    for timing in ("law", "fastest"):
        job = {**base_job(), "law": {"type": "accel_decel"}, "plots": False,
               "transcription": {"intervals": 30}, "postprocess": {"timing": timing}}
        out[timing] = run_job(job_from_dict(job, "job.yaml"), Path("."), write=False)
        assert out[timing]["status"] == "solved", out[timing].get("reason")
    law, fastest = out["law"], out["fastest"]
    assert law["profile_timing"] == "law (OCP)"
    assert law["cycle_time_s"] >= law["ocp_cycle_time_s"] - 1e-9
    assert law["verification"]["law_residual_m"] <= 5e-3
    assert fastest["cycle_time_s"] <= law["cycle_time_s"] + 1e-9


# ------------------------------------------------------------------------------------------------
# arms that move the tool in fewer directions than the law has
# ------------------------------------------------------------------------------------------------
def test_one_joint_arm_position_target_free_law_matches_closed_form(tmp_path):
    """A revolute arm's tool moves on a circle: at the target it has 1 direction, the law 2
    (its plane). The position target is then imposed as the IK joints (else 2 equations on 1
    joint at the last node: IPOPT declared it infeasible). T* = 2 sqrt(theta I / tau)."""
    from ocp.app.job import job_from_dict

    inertia, tau, theta = 0.5, 10.0, 1.0
    robot_doc = {"name": "one", "gravity": [0.0, 0.0, -9.81], "joints": [{
        "name": "j1", "type": "revolute_z",
        "limits": {"position": [-3.0, 3.0], "velocity": 100.0, "effort": tau},
        "link": {"mass": 3.0, "inertia": [0.2, 0.3, inertia, 0, 0, 0]}}],
        "tool": {"offset": [0.4, 0.0, 0.0]}}
    target = [0.4 * math.cos(theta), 0.4 * math.sin(theta), 0.0]
    job = job_from_dict({"name": "one", "robot": robot_doc, "start": {"joints": [0.0]},
                         "target": {"position": target}, "law": {"type": "free"},
                         "transcription": {"intervals": 20, "jerk": False},
                         "solver": {"tol": 1e-10}}, "job.yaml")
    from ocp.app.pipeline import build_problem

    problem, _ = build_problem(job)
    assert problem.q_target is not None and problem.q_target[0] == pytest.approx(theta, abs=1e-6)
    res = solve_problem(problem, Collocation(20, "hermite_simpson"), job.solver)
    assert res.success, res.status
    assert abs(rel(res.cycle_time, 2 * math.sqrt(theta * inertia / tau))) <= ANALYTIC_REL


def test_initial_velocity_the_arm_cannot_have_is_bad_input():
    """constant_acceleration with v0 off the tool's possible directions at the start pose
    (radial on a one-joint arm): exit 2 before solving, with how far off it is."""
    robot = one_joint_robot("revolute_z", 3.0, 10.0, inertia=[0.2, 0.3, 0.5, 0, 0, 0],
                            tool=(0.4, 0.0, 0.0))
    q1 = np.array([0.5])
    radial = np.array([0.1, 0.0, 0.0])  # the tool at q = 0 is at (0.4, 0, 0): radial is x
    problem = MinTimeProblem(robot, "constant_acceleration", np.array([0.0]),
                             robot.tool_position(q1), initial_velocity=radial)
    with pytest.raises(ConfigError, match=r"initial_velocity = \[0\.1, 0\.0, 0\.0\].*0\.1 m/s off"):
        problem.check_initial_velocity("job.yaml")
    tangential = MinTimeProblem(robot, "constant_acceleration", np.array([0.0]),
                                robot.tool_position(q1), initial_velocity=np.array([0, 0.1, 0]))
    tangential.check_initial_velocity("job.yaml")  # accepted


def test_clamp_to_limits_moves_only_rounding_level_overshoots():
    from ocp.profile.tables import clamp_to_limits
    from ocp.profile.trajectory import Trajectory

    robot = one_joint_robot("prismatic_z", 1.0, 100.0, velocity=1.0, acceleration=2.0,
                            position=(0.0, 1.0))
    t = np.arange(4) * 0.004
    q = np.array([[0.0], [1.0 + 1e-9], [-1e-3], [0.5]])
    qd = np.array([[0.0], [1.0 + 1e-8], [1.5], [0.0]])
    qdd = np.array([[0.0], [-2.0 - 1e-9], [0.0], [0.0]])
    out = clamp_to_limits(robot, Trajectory(t, q, qd, qdd, np.zeros((4, 1))))
    assert np.array_equal(out.position, q)  # positions: never moved (column consistency)
    assert out.velocity[1, 0] == 1.0 and out.velocity[2, 0] == 1.5  # far out: left alone
    assert out.acceleration[1, 0] == -2.0
    assert np.allclose(out.effort, robot.inverse_dynamics(out.position, out.velocity,
                                                          out.acceleration))


def test_auto_codegen_runs_one_background_compilation_at_a_time(tmp_path, monkeypatch):
    """A second structure built while one compilation runs does not start another (a study
    over many structures must not start them all at once); it is interpreted."""
    from models import codegen
    from ocp.problem.transcription import TranscribedProblem

    monkeypatch.setenv("CYCLEOPT_CACHE", str(tmp_path))
    # a compilation in progress: a lock of a live process (this one; "1" alone is no lock)
    (tmp_path / "nlp_other.lock").write_text(codegen.lock_text(token="other"))
    robot = one_joint_robot("prismatic_z", 2.0, 10.0)
    q0, q1 = np.array([0.0]), np.array([0.4])
    problem = MinTimeProblem(robot, "free", q0, robot.tool_position(q1), q_target=q1)
    tp = TranscribedProblem(problem, Collocation(7, "hermite_simpson"),
                            {**SOLVER_TIGHT, "codegen": "auto"})
    assert not tp.compiled
    assert [f.name for f in tmp_path.glob("nlp_*.lock")] == ["nlp_other.lock"]
    assert codegen.cache_summary(tmp_path)["compiling"] == 1
