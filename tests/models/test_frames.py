"""Joint frame origins (models.frames) against the paper's transition matrices multiplied here
one by one (numpy, ``transition_matrix_np``; a URDF joint's fixed origin Trans(xyz) Rz(yaw)
Ry(pitch) Rx(roll) written out here before its A), and the gripper point against the tool
offset carried through that product."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from models import load_robot
from models.frames import frame_origins
from models.transition import joint_parameters, transition_matrix_np

ROOT = Path(__file__).resolve().parents[2]
ABS_M = 1e-12  # m: the same products, in another order of evaluation


def urdf_origin(xyz, rpy) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, np.cos(r), -np.sin(r)], [0, np.sin(r), np.cos(r)]])
    ry = np.array([[np.cos(p), 0, np.sin(p)], [0, 1, 0], [-np.sin(p), 0, np.cos(p)]])
    rz = np.array([[np.cos(y), -np.sin(y), 0], [np.sin(y), np.cos(y), 0], [0, 0, 1]])
    out = np.eye(4)
    out[:3, :3] = rz @ ry @ rx
    out[:3, 3] = xyz
    return out


def reference_origins(robot, q) -> np.ndarray:
    acc = np.eye(4)
    pts = [np.zeros(3)]
    for j, kind in enumerate(robot.joint_types):
        if robot.origin is not None:
            acc = acc @ urdf_origin(robot.origin[j][0:3], robot.origin[j][3:6])
        acc = acc @ transition_matrix_np(*joint_parameters(
            kind, robot.alpha[j], robot.beta[j], robot.a[j], robot.b[j], q[j]))
        pts.append(acc[:3, 3].copy())
    pts.append((acc @ np.append(robot.tool_offset, 1.0))[:3])
    return np.array(pts)


@pytest.mark.parametrize("robot_file", ["paper_6dof.yaml", "puma560.yaml", "ur5.yaml",
                                        "ur5_ceiling.yaml"])
def test_frame_origins_match_the_transition_matrices(robot_file):
    robot = load_robot(ROOT / "configs" / "robots" / robot_file)
    q = robot.random_configurations(7, np.random.default_rng(3))
    got = frame_origins(robot, q)
    assert got.shape == (7, robot.n_dof + 2, 3)
    for k in range(q.shape[0]):
        np.testing.assert_allclose(got[k], reference_origins(robot, q[k]), atol=ABS_M)
    np.testing.assert_allclose(frame_origins(robot, q[0]), got[0], atol=0.0)
