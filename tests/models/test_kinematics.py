"""models.kinematics.follow_path: damped least squares along gripper points, against the
points themselves (the forward kinematics is checked against Pinocchio in test_pinocchio)."""

from __future__ import annotations

import numpy as np
import pytest

from models.kinematics import follow_path
from models.loader import load_robot
from ocp.app.job import load_job
from ocp.app.pipeline import build_problem

from ..conftest import ROOT


def test_follow_path_holds_joints_at_their_limits():
    """The paper job starts with q5 at a limit that the straight line to its target pushes
    against. Held there (its column dropped from the step), the other joints reach every
    point of the line within 1e-9 m in 8 steps, inside the limits; clipping alone does not
    (millimetres off after 20 steps), which is what sent the law-path check to the full IK."""
    problem, _ = build_problem(load_job(ROOT / "configs" / "paper_6dof.yaml"))
    robot = problem.robot
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    assert np.any(np.isclose(problem.q_start, lo) | np.isclose(problem.q_start, hi))
    pts = problem.p_start + np.outer(np.linspace(0, 1, 41), problem.p_target - problem.p_start)
    held = follow_path(robot, problem.q_start, pts, iterations=8, hold_at_limits=True)
    assert np.all(held >= lo) and np.all(held <= hi)
    assert np.max(np.linalg.norm(robot.tool_position(held) - pts, axis=1)) < 1e-9
    clipped = follow_path(robot, problem.q_start, pts, iterations=20, hold_at_limits=False)
    assert np.max(np.linalg.norm(robot.tool_position(clipped) - pts, axis=1)) > 1e-3


def _reference_walk(robot, q_start, points, iterations, hold_at_limits):
    """follow_path's steps written out in numpy, point by point (the implementation it
    replaced: a Python loop of CasADi calls, LAPACK for the 3x3 systems)."""
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    q, damping, qs = np.asarray(q_start, float).copy(), 1e-4 * np.eye(3), []
    for target in points:
        for _ in range(iterations):
            err = target - robot.tool_position(q)
            if np.linalg.norm(err) < 1e-10:
                break
            jac = robot.tool_jacobian(q)
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping, err)
            held = np.zeros(q.shape, bool)
            for _ in range(q.size if hold_at_limits else 0):
                out = ~held & (((q <= lo) & (step < 0)) | ((q >= hi) & (step > 0)))
                if not out.any():
                    break
                held |= out
                jac = np.where(held, 0.0, jac)
                step = jac.T @ np.linalg.solve(jac @ jac.T + damping, err)
            q = np.clip(q + step, lo, hi)
        qs.append(q)
    return np.array(qs)


@pytest.mark.parametrize("name", ["paper_6dof", "ur5", "panda"])
@pytest.mark.parametrize("hold", [False, True])
def test_follow_path_takes_the_steps_of_the_numpy_loop(name, hold):
    """follow_path takes the steps of the loop written out here: held (the CasADi walk, one
    mapaccum call) the same joints to rounding along straight lines between random
    configurations, clear of singularities (where rounding can tip a walk onto another
    branch), and from a start at a limit; not held (the guesses' walk, whose last bits IPOPT's
    path can turn on), the same bits."""
    robot = load_robot(ROOT / "configs" / "robots" / f"{name}.yaml")
    lo, hi = robot.sampling_bounds()
    rng = np.random.default_rng(3)
    for trial in range(3):
        qa, qb = (lo + (hi - lo) * (0.2 + 0.6 * rng.random(robot.n_dof)) for _ in range(2))
        if trial == 2:
            qa[1] = robot.limits.position_lower[1]  # a joint at its limit: held or clipped
        pa, pb = robot.tool_position(qa), robot.tool_position(qb)
        pts = pa + np.outer(np.linspace(0, 1, 31), pb - pa)
        got = follow_path(robot, qa, pts, iterations=8, hold_at_limits=hold)
        ref = _reference_walk(robot, qa, pts, 8, hold)
        assert got.shape == ref.shape == (31, robot.n_dof)
        if hold:
            np.testing.assert_allclose(got, ref, rtol=0, atol=1e-9)
        else:
            np.testing.assert_array_equal(got, ref)


def test_follow_path_of_no_points():
    robot = load_robot(ROOT / "configs" / "robots" / "ur5.yaml")
    assert follow_path(robot, np.zeros(6), np.zeros((0, 3))).shape == (0, 6)


@pytest.mark.parametrize("seed", range(8))
def test_reach_bound_bounds_the_gripper_distance(seed):
    """``reach_bound`` (summed translations) is never below the gripper's distance from the
    base origin, on random robots of every joint type with origins (the sampled ``reach`` and
    a further independent sample of configurations)."""
    from models import robot_from_dict
    from tests.models.test_pinocchio import random_robot_dict

    robot = robot_from_dict(random_robot_dict(seed, origins=bool(seed % 2)), "random")
    bound = robot.reach_bound()
    q = robot.random_configurations(4000, np.random.default_rng(seed + 100))
    assert np.max(np.linalg.norm(robot.tool_position(q), axis=1)) <= bound + 1e-12
    assert robot.reach() <= bound + 1e-12


def test_reach_bound_of_a_straight_arm():
    """The bound of an arm whose translations line up but for one sideways: their sum, and
    the sampled reach the straight arm's length."""
    from models import robot_from_dict

    link = {"mass": 1.0, "inertia": [0.01, 0.01, 0.01, 0, 0, 0]}
    joint = {"type": "revolute_z", "a": 0.3, "link": link,
             "limits": {"position": [-1, 1], "velocity": 1, "effort": 10}}
    slide = {"type": "prismatic_z", "b": 0.2, "link": link,
             "limits": {"position": [0, 0.5], "velocity": 1, "effort": 10}}
    robot = robot_from_dict({"name": "straight", "joints": [dict(joint, name="j1"),
                                                            dict(slide, name="j2")],
                             "tool": {"offset": [0.0, 0.0, 0.1]}}, "straight")
    # along z: 0.3 + (0 .. 0.5) + 0.1, plus b = 0.2 sideways: the bound sums 0.3 + 0.5 + 0.2 + 0.1
    assert robot.reach_bound() == pytest.approx(1.1)
    assert robot.reach() == pytest.approx(np.hypot(0.9, 0.2), rel=1e-3)


@pytest.mark.parametrize("distance", [0.0, 5e-7, 1e-6, 1.5e-6, 1.7e-6, 1.8e-6, 2.5e-6, 1.0])
def test_beyond_is_the_reach_scaled_comparison(distance):
    """``beyond`` (which samples the reach only where its bound leaves the answer open) says
    what ``distance > tol * max(1, reach)`` says, on the paper arm (reach 1.745 m)."""
    from ocp.problem.min_time import beyond

    robot = load_robot(ROOT / "configs" / "robots" / "paper_6dof.yaml")
    assert beyond(distance, 1e-6, robot) == (distance > 1e-6 * max(1.0, robot.reach()))


@pytest.mark.parametrize("seed", range(4))
def test_follow_path_on_random_robots(seed):
    """Both walks on random robots of every joint type, with origins and continuous ranges
    where the generator gives them: the numpy loop's joints (held: to rounding)."""
    from models import robot_from_dict
    from tests.models.test_pinocchio import random_robot_dict

    robot = robot_from_dict(random_robot_dict(seed + 20, origins=bool(seed % 2)), "random")
    lo, hi = robot.sampling_bounds()
    rng = np.random.default_rng(seed)
    qa, qb = (lo + (hi - lo) * (0.3 + 0.4 * rng.random(robot.n_dof)) for _ in range(2))
    pa, pb = robot.tool_position(qa), robot.tool_position(qb)
    pts = pa + np.outer(np.linspace(0, 1, 21), pb - pa)
    for hold in (False, True):
        got = follow_path(robot, qa, pts, iterations=8, hold_at_limits=hold)
        ref = _reference_walk(robot, qa, pts, 8, hold)
        np.testing.assert_allclose(got, ref, rtol=0, atol=0 if not hold else 1e-9)
