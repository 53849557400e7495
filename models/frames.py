"""Joint frame origins along a motion, for drawing the arm as a stick figure.

``frame_origins(robot, q)`` -> (N, n + 2, 3) [m]: the base origin, the origin of every frame
A_01, A_02, ..., A_0n (``dynamics.chain_frames``, so whatever the chain's frames are, the figure
follows them), and the gripper point (the last frame times the tool offset), in the base frame.
A CasADi Function of the geometry is built once per geometry and mapped over the samples.
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from .dynamics import Geometry, chain_frames, tool_pose


@lru_cache(maxsize=16)
def _origins_function(geom: Geometry) -> ca.Function:
    q = ca.SX.sym("q", geom.n_dof)
    pts = [ca.DM.zeros(3)] + [f[0:3, 3] for f in chain_frames(geom, q)]
    pts.append(tool_pose(geom, q)[0:3, 3])
    return ca.Function("frame_origins", [q], [ca.horzcat(*pts)], ["q"], ["origins"])


def frame_origins(robot, q) -> np.ndarray:
    """Base origin, joint frame origins and gripper point for each row of ``q``.

    q : (N, n) or (n,) [rad or m]. Returns (N, n + 2, 3) (or (n + 2, 3)) [m], base frame.
    """
    qa = np.asarray(q, dtype=float)
    single = qa.ndim == 1
    qa = np.atleast_2d(qa)
    f = _origins_function(robot.geometry)
    n_pts = robot.n_dof + 2
    out = np.array(f.map(qa.shape[0])(qa.T)).reshape(3, qa.shape[0], n_pts)
    pts = out.transpose(1, 2, 0)  # (N, points, 3)
    return pts[0] if single else pts
