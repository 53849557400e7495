"""models.kinematics.follow_path: damped least squares along gripper points, against the
points themselves (the forward kinematics is checked against Pinocchio in test_pinocchio)."""

from __future__ import annotations

import numpy as np

from models.kinematics import follow_path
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
