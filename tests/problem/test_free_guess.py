"""The free law's initial guess where the straight line's IK runs into a joint limit.

Found by fuzzing work cycles: a UR5 move to a gripper point whose straight line from the start
would turn the shoulder pan past its +2 pi limit. The guess (IK along the line, clipped at the
limits) stopped 5 cm short of the target, IPOPT ended in "local infeasibility" from it and from
the coarse mesh, and the job failed (exit 1), though the target's IK solution is inside the
limits and any rest-to-rest motion there is feasible. The references here are the robot's
forward kinematics and the joint limits, nothing the OCP computes.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np
import yaml

from models import load_robot
from models.kinematics import inverse_kinematics
from ocp.app.job import load_job
from ocp.app.pipeline import run_job
from ocp.problem.build import transcribe
from ocp.problem.guess import initial_guess
from ocp.problem.min_time import MinTimeProblem
from ocp.problem.transcription import Collocation

ROOT = Path(__file__).resolve().parents[2]
UR5 = ROOT / "configs" / "robots" / "ur5.yaml"
Q_START = [4.8986, -1.8225, 1.4504, 3.7186, -1.0949, -0.6245]
TARGET = [0.4467, 0.2373, -0.0058]   # the tool at random joints, so reachable
SOLVER = {"name": "ipopt", "max_iter": 3000, "tol": 1e-8, "print_level": 0,
          "max_cpu_time": 60.0, "codegen": False}


def test_free_guess_reaches_the_target_inside_the_limits():
    robot = load_robot(UR5)
    q0 = np.array(Q_START)
    q_t, dist = inverse_kinematics(robot, TARGET, seed=q0)
    assert dist < 1e-9
    problem = MinTimeProblem(robot=robot, law="free", q_start=q0, p_target=np.array(TARGET))
    tp = transcribe(problem, Collocation(16), SOLVER)
    q = initial_guess(problem, tp, q_t)["q"]
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    assert np.all(q >= lo - 1e-12) and np.all(q <= hi + 1e-12)
    assert np.allclose(q[0], q0)
    assert np.linalg.norm(np.ravel(robot.tool_position(q[-1])) - TARGET) < 1e-6


def test_free_move_whose_line_leaves_the_joint_range_solves(tmp_path):
    data = {"name": "ur5-free", "robot": str(UR5), "start": {"joints": Q_START},
            "target": {"position": TARGET}, "law": {"type": "free"},
            "transcription": {"intervals": 16}, "solver": SOLVER,
            "postprocess": {"cycle": 0.008}, "plots": False}
    (tmp_path / "job.yaml").write_text(yaml.safe_dump(data))
    s = run_job(load_job(tmp_path / "job.yaml"), tmp_path / "out")
    assert s["status"] == "solved", s.get("reason")
    with open(tmp_path / "out" / "setpoints.csv") as fh:
        rows = list(csv.DictReader(fh))
    robot = load_robot(UR5)
    names = robot.joint_names
    first = np.array([float(rows[0][f"{j}_position"]) for j in names])
    last = np.array([float(rows[-1][f"{j}_position"]) for j in names])
    assert np.max(np.abs(first - Q_START)) < 1e-9
    assert np.linalg.norm(np.ravel(robot.tool_position(last)) - TARGET) < 1e-4
    assert np.all(last >= robot.limits.position_lower) and np.all(last <= robot.limits.position_upper)


def test_position_target_takes_the_nearest_turn_of_each_revolute_joint():
    """The same UR5 target: IK returned the shoulder pan at -2.27 rad, 7.17 rad from the start's
    4.90, where -2.27 + 2 pi = 4.01 (0.89 rad away, inside +-2 pi) is the same pose. Reference:
    the forward kinematics and a brute-force search over whole turns of every joint."""
    from ocp.app.job import Endpoint
    from ocp.problem.min_time import resolve_endpoint

    robot = load_robot(UR5)
    q0 = np.array(Q_START)
    q, _ = resolve_endpoint(robot, Endpoint(position=np.array(TARGET)), "target", "t", seed=q0)
    assert np.linalg.norm(np.ravel(robot.tool_position(q)) - TARGET) < 1e-6
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    for j in range(robot.n_dof):
        turns = [q[j] + 2 * np.pi * k for k in range(-3, 4)]
        inside = [c for c in turns if lo[j] <= c <= hi[j]]
        assert abs(q[j] - q0[j]) <= min(abs(c - q0[j]) for c in inside) + 1e-12, j
    assert abs(q[0] - q0[0]) < 1.0
