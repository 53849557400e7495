"""Symbolic kinematics and dynamics of a serial chain of the paper's transition matrices.

Two independent evaluations of the same equations of motion are built:

* the paper's **matrix Lagrange equations of the second kind** (the documented reference):
  kinetic energy ``T_i = 1/2 tr(dA_0i/dt H_i dA_0i/dt^T)`` with the 4x4 pseudo-inertia ``H_i``,
  potential energy ``P_i = -m_i G^T A_0i C_i``, and
  ``tau = d/dt(dT/dqd) - dT/dq + dP/dq``;
* a **recursive Newton-Euler** form in CasADi (the fast one, used in optimisation), tested equal
  to the Lagrange form in ``tests/models``.

Dimension symbols: ``n`` joints. The dynamic parameter vector ``theta`` (length ``11 n + 3``) is
ordered

    theta = [pi_1, ..., pi_n, armature_1..n, g_x, g_y, g_z]
    pi_i  = [m, h_x, h_y, h_z, I_xx, I_yy, I_zz, I_xy, I_xz, I_yz]   (link frame i)

with ``h = m c`` the first mass moment and ``I`` the inertia tensor about the *frame origin*
(tensor convention: ``I_xy = -sum m x y``). The equations of motion are linear in ``theta``'s
first ``11 n`` entries, so payload and inertia sweeps change numbers, not expressions.

A joint's fixed ``origin`` (``Geometry.origin``) sits between the parent link and the frame its A
starts from: link i-1 -> link i is ``Origin_i A_i(q)``. Both evaluations take it through the
local matrices; the joint's twist in the child frame does not change (the origin is fixed in the
parent), so the recursion's motion subspaces are those of A alone.

The joint's unit twist is constant in the child frame for all four joint types (revolute_z:
axis = parent z through the parent origin, ``omega = Rx(beta0)^T e_z``,
``v = omega x Rx(beta0)^T [b0, 0, a0]``; revolute_x: child x through the child origin;
prismatic_z: parent z; prismatic_x: child x), which the recursion relies on.
"""

from __future__ import annotations

import functools
import threading
from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from .transition import joint_matrix, motion_subspace

N_LINK_PARAMS = 10


@dataclass(frozen=True)
class Geometry:
    """What the symbolic model depends on: joint types, fixed A parameters, tool offset.

    ``origin`` is empty (no joint has an origin: the paper's arms, the expressions are exactly
    those without the key) or one ``(x, y, z, roll, pitch, yaw)`` per joint, the fixed URDF-style
    transform before the joint's A (link i-1 -> link i is ``Origin_i A_i(q)``). ``tool_rpy`` is
    the tool frame's orientation in the last frame. Both are part of the hash and the repr, so
    cached Functions and NLPs (``ocp`` keys its structures by this dataclass) tell them apart.
    """

    joint_types: tuple[str, ...]
    alpha: tuple[float, ...]
    beta: tuple[float, ...]
    a: tuple[float, ...]
    b: tuple[float, ...]
    tool_offset: tuple[float, float, float]
    origin: tuple[tuple[float, ...], ...] = ()
    tool_rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)

    @property
    def n_dof(self) -> int:
        return len(self.joint_types)


def theta_size(n: int) -> int:
    return N_LINK_PARAMS * n + n + 3


def link_params(mass: float, com, inertia_com) -> np.ndarray:
    """pi_i (10,) from mass, COM (3,) and the inertia [ixx, iyy, izz, ixy, ixz, iyz] about the COM."""
    c = np.asarray(com, dtype=float)
    ixx, iyy, izz, ixy, ixz, iyz = (float(v) for v in inertia_com)
    ic = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    io = ic + mass * (c @ c * np.eye(3) - np.outer(c, c))  # parallel axis theorem
    return np.array(
        [mass, *(mass * c), io[0, 0], io[1, 1], io[2, 2], io[0, 1], io[0, 2], io[1, 2]]
    )


def _unpack(theta, n):
    pis = [theta[N_LINK_PARAMS * i : N_LINK_PARAMS * (i + 1)] for i in range(n)]
    armature = theta[N_LINK_PARAMS * n : N_LINK_PARAMS * n + n]
    g = theta[N_LINK_PARAMS * n + n : N_LINK_PARAMS * n + n + 3]
    return pis, armature, g


def _inertia_origin(pi):
    return ca.vertcat(
        ca.horzcat(pi[4], pi[7], pi[8]),
        ca.horzcat(pi[7], pi[5], pi[9]),
        ca.horzcat(pi[8], pi[9], pi[6]),
    )


def pseudo_inertia(pi):
    """The paper's 4x4 H_i = [[sum r r^T dm, m c], [m c^T, m]] from pi_i."""
    io = _inertia_origin(pi)
    sigma = 0.5 * ca.trace(io) * ca.DM.eye(3) - io
    h = pi[1:4]
    return ca.vertcat(ca.horzcat(sigma, h), ca.horzcat(h.T, pi[0]))


def rpy_matrix(rpy) -> np.ndarray:
    """URDF's fixed-axis roll-pitch-yaw: R = Rz(yaw) Ry(pitch) Rx(roll), (3, 3)."""
    r, p, y = (float(v) for v in rpy)
    cr, sr, cp, sp, cy, sy = np.cos(r), np.sin(r), np.cos(p), np.sin(p), np.cos(y), np.sin(y)
    return np.array([
        [cy * cp, cy * sp * sr - sy * cr, cy * sp * cr + sy * sr],
        [sy * cp, sy * sp * sr + cy * cr, sy * sp * cr - cy * sr],
        [-sp, cp * sr, cp * cr],
    ])


def pose_matrix(xyz, rpy) -> np.ndarray:
    """The homogeneous 4x4 transform Trans(xyz) . Rot(rpy) (URDF ``<origin>``)."""
    out = np.eye(4)
    out[0:3, 0:3] = rpy_matrix(rpy)
    out[0:3, 3] = np.asarray(xyz, dtype=float)
    return out


def origin_matrix(geom: Geometry, i: int) -> np.ndarray | None:
    """Joint i's fixed origin transform (4, 4), or None where it has none (identity)."""
    if not geom.origin or not any(geom.origin[i]):
        return None
    o = geom.origin[i]
    return pose_matrix(o[0:3], o[3:6])


def local_matrices(geom: Geometry, q):
    """[Origin_i A_i(q_i)]: link i-1 -> link i (no product where a joint has no origin)."""
    out = []
    for i, t in enumerate(geom.joint_types):
        a_i = joint_matrix(t, geom.alpha[i], geom.beta[i], geom.a[i], geom.b[i], q[i])
        o_i = origin_matrix(geom, i)
        out.append(a_i if o_i is None else ca.mtimes(ca.DM(o_i), a_i))
    return out


def chain_frames(geom: Geometry, q):
    """[A_01, A_02, ..., A_0n] as CasADi expressions."""
    frames, acc = [], None
    for a_local in local_matrices(geom, q):
        acc = a_local if acc is None else ca.mtimes(acc, a_local)
        frames.append(acc)
    return frames


def tool_pose(geom: Geometry, q):
    """A_0n . Trans(tool_offset) . Rot(tool_rpy): the tool frame in the base (world) frame."""
    tool = ca.DM(pose_matrix(geom.tool_offset, geom.tool_rpy))
    return ca.mtimes(chain_frames(geom, q)[-1], tool)


def energies(geom: Geometry, q, qd, theta):
    """(T, P): the paper's kinetic and potential energies."""
    n = geom.n_dof
    pis, armature, g = _unpack(theta, n)
    g4 = ca.vertcat(g, 0)
    kinetic, potential = 0, 0
    for i, a0i in enumerate(chain_frames(geom, q)):
        a_dot = ca.reshape(ca.jtimes(ca.vec(a0i), q, qd), 4, 4)
        kinetic += 0.5 * ca.trace(ca.mtimes([a_dot, pseudo_inertia(pis[i]), a_dot.T]))
        # P_i = -m_i G^T A_0i C_i = -G^T A_0i [h_i; m_i]
        potential += -ca.mtimes([g4.T, a0i, ca.vertcat(pis[i][1:4], pis[i][0])])
    kinetic += 0.5 * ca.dot(armature, qd * qd)
    return kinetic, potential


def lagrange_inverse_dynamics(geom: Geometry, q, qd, qdd, theta):
    """tau = d/dt(dT/dqd) - dT/dq + dP/dq (the paper's matrix Lagrange equations)."""
    kinetic, potential = energies(geom, q, qd, theta)
    dt_dqd = ca.gradient(kinetic, qd)
    ddt = ca.jtimes(dt_dqd, q, qd) + ca.jtimes(dt_dqd, qd, qdd)
    return ddt - ca.gradient(kinetic, q) + ca.gradient(potential, q)


def _cross_motion(v, m):
    w, vl = v[0:3], v[3:6]
    return ca.vertcat(ca.cross(w, m[0:3]), ca.cross(w, m[3:6]) + ca.cross(vl, m[0:3]))


def _cross_force(v, f):
    w, vl = v[0:3], v[3:6]
    return ca.vertcat(ca.cross(w, f[0:3]) + ca.cross(vl, f[3:6]), ca.cross(w, f[3:6]))


def _spatial_inertia_times(pi, v):
    w, vl = v[0:3], v[3:6]
    h = pi[1:4]
    return ca.vertcat(
        ca.mtimes(_inertia_origin(pi), w) + ca.cross(h, vl), pi[0] * vl - ca.cross(h, w)
    )


def rnea(geom: Geometry, q, qd, qdd, theta):
    """Recursive Newton-Euler inverse dynamics in link coordinates (spatial vectors (omega, v))."""
    n = geom.n_dof
    pis, armature, g = _unpack(theta, n)
    locs = local_matrices(geom, q)
    subspaces = [
        ca.DM(np.concatenate(motion_subspace(t, geom.alpha[i], geom.beta[i], geom.a[i], geom.b[i])))
        for i, t in enumerate(geom.joint_types)
    ]
    vel = ca.DM.zeros(6)
    acc = ca.vertcat(ca.DM.zeros(3), -g)  # base acceleration -g: gravity as a fictitious force
    rots, poss, forces = [], [], []
    for i in range(n):
        r, p = locs[i][0:3, 0:3], locs[i][0:3, 3]
        rots.append(r)
        poss.append(p)
        s = subspaces[i]

        def to_child(m, r=r, p=p):
            return ca.vertcat(
                ca.mtimes(r.T, m[0:3]), ca.mtimes(r.T, m[3:6] + ca.cross(m[0:3], p))
            )

        vj = s * qd[i]
        vel = to_child(vel) + vj
        acc = to_child(acc) + s * qdd[i] + _cross_motion(vel, vj)
        forces.append(
            _spatial_inertia_times(pis[i], acc)
            + _cross_force(vel, _spatial_inertia_times(pis[i], vel))
        )
    tau = [None] * n
    for i in reversed(range(n)):
        f = forces[i]
        tau[i] = ca.dot(subspaces[i], f) + armature[i] * qdd[i]
        if i > 0:
            r, p = rots[i], poss[i]
            lin = ca.mtimes(r, f[3:6])
            forces[i - 1] = forces[i - 1] + ca.vertcat(ca.mtimes(r, f[0:3]) + ca.cross(p, lin), lin)
    return ca.vertcat(*tau)


class FunctionTable(Mapping):
    """Name -> CasADi Function, where the costlier ones are made on first use: the energy and
    the paper's Lagrange form are only needed by checks and the paper's own tables, and
    making them is half of a geometry's set-up (25 of 45 ms for 6 joints, issue 13)."""

    def __init__(self, ready: dict, later: dict):
        self._ready, self._later = dict(ready), dict(later)  # later: name -> builder
        self._lock = threading.Lock()  # (one geometry's table is shared by every thread)

    def __getitem__(self, key: str) -> ca.Function:
        f = self._ready.get(key)
        if f is None:
            with self._lock:
                f = self._ready.get(key)
                if f is None:
                    if key not in self._later:
                        raise KeyError(key)
                    f = self._ready[key] = self._later[key]()
                    del self._later[key]
        return f

    def __contains__(self, key) -> bool:  # (without making it)
        with self._lock:
            return key in self._ready or key in self._later

    def __iter__(self):
        with self._lock:
            return iter([*self._ready, *self._later])

    def __len__(self) -> int:
        with self._lock:
            return len(self._ready) + len(self._later)

    def __getstate__(self) -> dict:
        with self._lock:
            return {"ready": dict(self._ready), "later": dict(self._later)}

    def __setstate__(self, state: dict) -> None:
        self.__init__(state["ready"], state["later"])


def build_functions(geom: Geometry) -> FunctionTable:
    """The parametric CasADi Functions of one geometry (theta is the last input where used)."""
    n = geom.n_dof
    q, qd, qdd, tau = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd", "tau"))
    theta = ca.SX.sym("theta", theta_size(n))
    pose = tool_pose(geom, q)
    pos = pose[0:3, 3]
    jac = ca.jacobian(pos, q)
    tau_rnea = rnea(geom, q, qd, qdd, theta)
    mass = ca.jacobian(tau_rnea, qdd)
    mass = ca.substitute(mass, qdd, ca.DM.zeros(n))  # exact: tau is affine in qdd
    bias = ca.substitute(tau_rnea, qdd, ca.DM.zeros(n))
    grav = ca.substitute(bias, qd, ca.DM.zeros(n))
    qdd_fd = ca.solve(mass, tau - bias)  # linear solve, no explicit inverse
    frames = chain_frames(geom, q)
    fns = {
        "forward_kinematics": ca.Function("forward_kinematics", [q], [pose], ["q"], ["pose"]),
        "tool_position": ca.Function("tool_position", [q], [pos], ["q"], ["p"]),
        "tool_jacobian": ca.Function("tool_jacobian", [q], [jac], ["q"], ["J"]),
        "tool_velocity": ca.Function(
            "tool_velocity", [q, qd], [ca.mtimes(jac, qd)], ["q", "qd"], ["v"]
        ),
        "tool_acceleration": ca.Function(
            "tool_acceleration",
            [q, qd, qdd],
            [ca.mtimes(jac, qdd) + ca.jtimes(ca.mtimes(jac, qd), q, qd)],
            ["q", "qd", "qdd"],
            ["a"],
        ),
        "frames": ca.Function("frames", [q], frames),
        "inverse_dynamics": ca.Function(
            "inverse_dynamics", [q, qd, qdd, theta], [tau_rnea], ["q", "qd", "qdd", "theta"], ["tau"]
        ),
        "mass_matrix": ca.Function("mass_matrix", [q, theta], [mass], ["q", "theta"], ["M"]),
        "bias": ca.Function("bias", [q, qd, theta], [bias], ["q", "qd", "theta"], ["h"]),
        "gravity": ca.Function("gravity", [q, theta], [grav], ["q", "theta"], ["g"]),
        "forward_dynamics": ca.Function(
            "forward_dynamics", [q, qd, tau, theta], [qdd_fd], ["q", "qd", "tau", "theta"], ["qdd"]
        ),
    }
    later = {"inverse_dynamics_lagrange": functools.partial(_lagrange_function, geom),
             "energy": functools.partial(_energy_function, geom)}
    return FunctionTable(fns, later)


def _energy_function(geom: Geometry) -> ca.Function:
    n = geom.n_dof
    q, qd = ca.SX.sym("q", n), ca.SX.sym("qd", n)
    theta = ca.SX.sym("theta", theta_size(n))
    return ca.Function("energy", [q, qd, theta], list(energies(geom, q, qd, theta)),
                       ["q", "qd", "theta"], ["T", "P"])


def _lagrange_function(geom: Geometry) -> ca.Function:
    n = geom.n_dof
    q, qd, qdd = (ca.SX.sym(s, n) for s in ("q", "qd", "qdd"))
    theta = ca.SX.sym("theta", theta_size(n))
    return ca.Function("inverse_dynamics_lagrange", [q, qd, qdd, theta],
                       [lagrange_inverse_dynamics(geom, q, qd, qdd, theta)],
                       ["q", "qd", "qdd", "theta"], ["tau"])
