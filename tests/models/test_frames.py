"""Joint frame origins (models.frames) against the paper's transition matrices multiplied here
one by one (numpy, ``transition_matrix_np``), and the gripper point against the tool offset
carried through that product."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from models import load_robot
from models.frames import frame_origins
from models.transition import joint_parameters, transition_matrix_np

ROOT = Path(__file__).resolve().parents[2]
ABS_M = 1e-12  # m: the same products, in another order of evaluation


def reference_origins(robot, q) -> np.ndarray:
    acc = np.eye(4)
    pts = [np.zeros(3)]
    for j, kind in enumerate(robot.joint_types):
        acc = acc @ transition_matrix_np(*joint_parameters(
            kind, robot.alpha[j], robot.beta[j], robot.a[j], robot.b[j], q[j]))
        pts.append(acc[:3, 3].copy())
    pts.append((acc @ np.append(robot.tool_offset, 1.0))[:3])
    return np.array(pts)


@pytest.mark.parametrize("robot_file", ["paper_6dof.yaml", "puma560.yaml"])
def test_frame_origins_match_the_transition_matrices(robot_file):
    robot = load_robot(ROOT / "configs" / "robots" / robot_file)
    q = robot.random_configurations(7, np.random.default_rng(3))
    got = frame_origins(robot, q)
    assert got.shape == (7, robot.n_dof + 2, 3)
    for k in range(q.shape[0]):
        np.testing.assert_allclose(got[k], reference_origins(robot, q[k]), atol=ABS_M)
    np.testing.assert_allclose(frame_origins(robot, q[0]), got[0], atol=0.0)
