"""The paper's 4-parameter transition matrix and the four joint types.

    A(alpha, beta, a, b) = Tz(a) . Rz(alpha) . Tx(b) . Rx(beta)

(rotation alpha about z, shifts a along z and b along x, rotation beta about x), exactly as printed
in the paper. A joint drives one of the four parameters: ``revolute_z`` (alpha = alpha0 + q),
``revolute_x`` (beta = beta0 + q), ``prismatic_z`` (a = a0 + q), ``prismatic_x`` (b = b0 + q).
The functions work on floats, numpy arrays and CasADi SX/MX alike.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

JOINT_TYPES = ("revolute_z", "revolute_x", "prismatic_z", "prismatic_x")
REVOLUTE = ("revolute_z", "revolute_x")


def transition_matrix(alpha, beta, a, b):
    """The paper's A(alpha, beta, a, b), a 4x4 ``casadi`` matrix (SX/MX/DM by argument type)."""
    ca_, sa = ca.cos(alpha), ca.sin(alpha)
    cb, sb = ca.cos(beta), ca.sin(beta)
    return ca.vertcat(
        ca.horzcat(ca_, -cb * sa, sa * sb, b * ca_),
        ca.horzcat(sa, ca_ * cb, -ca_ * sb, b * sa),
        ca.horzcat(0, sb, cb, a),
        ca.horzcat(0, 0, 0, 1),
    )


def transition_matrix_np(alpha, beta, a, b) -> np.ndarray:
    """Numeric A(alpha, beta, a, b) as a numpy array (for tests and references)."""
    ca_, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    return np.array(
        [
            [ca_, -cb * sa, sa * sb, b * ca_],
            [sa, ca_ * cb, -ca_ * sb, b * sa],
            [0.0, sb, cb, a],
            [0.0, 0.0, 0.0, 1.0],
        ]
    )


def joint_parameters(joint_type: str, alpha0, beta0, a0, b0, q):
    """(alpha, beta, a, b) of a joint of ``joint_type`` at joint value ``q``."""
    if joint_type == "revolute_z":
        return alpha0 + q, beta0, a0, b0
    if joint_type == "revolute_x":
        return alpha0, beta0 + q, a0, b0
    if joint_type == "prismatic_z":
        return alpha0, beta0, a0 + q, b0
    if joint_type == "prismatic_x":
        return alpha0, beta0, a0, b0 + q
    raise ValueError(f"unknown joint type {joint_type!r}, expected one of {JOINT_TYPES}")


def joint_matrix(joint_type: str, alpha0, beta0, a0, b0, q):
    """The transition matrix of one joint at joint value ``q``."""
    return transition_matrix(*joint_parameters(joint_type, alpha0, beta0, a0, b0, q))


def motion_subspace(joint_type: str, alpha0: float, beta0: float, a0: float, b0: float):
    """The joint's unit twist (omega, v) in the child frame, v at the child origin.

    It does not depend on q for any of the four types (see the module docstring of
    ``models.dynamics``), so the Newton-Euler recursion may treat it as constant.
    """
    rx = np.array([[1, 0, 0], [0, np.cos(beta0), -np.sin(beta0)], [0, np.sin(beta0), np.cos(beta0)]])
    if joint_type == "revolute_z":
        # axis: parent z through the parent origin; in child coordinates
        omega = rx.T @ np.array([0.0, 0.0, 1.0])
        p_child = rx.T @ np.array([b0, 0.0, a0])  # R^T p, independent of alpha
        return omega, np.cross(omega, p_child)
    if joint_type == "revolute_x":
        return np.array([1.0, 0.0, 0.0]), np.zeros(3)
    if joint_type == "prismatic_z":
        return np.zeros(3), rx.T @ np.array([0.0, 0.0, 1.0])
    if joint_type == "prismatic_x":
        return np.zeros(3), np.array([1.0, 0.0, 0.0])
    raise ValueError(f"unknown joint type {joint_type!r}, expected one of {JOINT_TYPES}")
