"""The ``Robot``: a validated robot description plus its CasADi Functions and numpy wrappers."""

from __future__ import annotations

import dataclasses
import functools
import logging
from dataclasses import dataclass, field
from functools import lru_cache

import casadi as ca
import numpy as np

from .dynamics import FunctionTable, Geometry, build_functions, link_params, pose_matrix, theta_size
from .transition import REVOLUTE

#: Where a position limit is infinite (a continuous joint), sampling (IK restarts, reach) and
#: seeding use this range instead: one turn either way (rad), or 1 m for a prismatic joint.
UNBOUNDED_SAMPLE_RANGE = {True: np.pi, False: 1.0}

log = logging.getLogger(__name__)


@dataclass
class JointLimits:
    """Per-joint limits, arrays of shape (n_dof,), SI. ``acceleration``/``jerk`` are inf if unset."""

    position_lower: np.ndarray
    position_upper: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    jerk: np.ndarray
    effort: np.ndarray
    effort_at_max_velocity: np.ndarray  # NaN where unset (no torque-speed limit)


@dataclass
class Link:
    mass: float
    com: np.ndarray
    inertia: np.ndarray  # [ixx, iyy, izz, ixy, ixz, iyz] about the COM, link-frame axes


def _tensor(i6) -> np.ndarray:
    ixx, iyy, izz, ixy, ixz, iyz = (float(v) for v in i6)
    return np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])


def _six(t) -> np.ndarray:
    return np.array([t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2]])


def combine_bodies(bodies) -> Link:
    """One rigid body from several ``(mass, com (3,), inertia (6,) about the com)`` given in the
    same frame: masses add, the COM is the mass-weighted mean, the inertias are moved to it
    (parallel axis). A massless part adds only its rotational inertia (as in Pinocchio: a URDF
    link of mass 0 may still have one); no mass at all is a link with its COM at 0."""
    bodies = [(float(m), np.asarray(c, float), np.asarray(i, float)) for m, c, i in bodies]
    mass = sum(m for m, _, _ in bodies)
    if mass <= 0.0:
        mass, com = 0.0, np.zeros(3)
    else:
        com = sum(m * c for m, c, _ in bodies) / mass
    tensor = np.zeros((3, 3))
    for m, c, i in bodies:
        d = c - com
        tensor += _tensor(i) + m * (d @ d * np.eye(3) - np.outer(d, d))
    return Link(mass, com, _six(tensor))


def transform_body(mass, com, inertia, pose: np.ndarray):
    """A body given in frame B as seen from frame A, ``pose`` = A_T_B (4, 4)."""
    rot = pose[0:3, 0:3]
    return (float(mass), rot @ np.asarray(com, float) + pose[0:3, 3],
            _six(rot @ _tensor(inertia) @ rot.T))


def _embed(geom: Geometry, key: str, theta: ca.DM) -> ca.Function:
    """The geometry's ``key`` Function with ``theta`` embedded (the same Function if it has
    no theta). The geometry's table is looked up when it is needed: a robot sent to another
    process uses that process's."""
    f = _functions_for(geom)[key]
    names = f.name_in()
    if not names or names[-1] != "theta":
        return f
    syms = [ca.SX.sym(nm, f.size_in(i)) for i, nm in enumerate(names[:-1])]
    return ca.Function(key, syms, f.call([*syms, theta]), names[:-1], f.name_out())


@lru_cache(maxsize=32)
def _functions_for(geom: Geometry) -> FunctionTable:
    log.debug("building symbolic model for %d joints", geom.n_dof)
    return build_functions(geom)


_REACH: dict[tuple, float] = {}  # Robot.reach by (geometry, joint range, samples, seed)


@dataclass
class Robot:
    """A serial manipulator of the paper's transition matrices.

    Numeric methods take ``q``, ``qd``, ``qdd``, ``tau`` of shape (n_dof,) and return (n_dof,) (or
    (3,), (4, 4), (n, n)); a batch of shape (N, n_dof) returns (N, ...). Units SI.
    """

    name: str
    joint_names: list[str]
    joint_types: list[str]
    alpha: np.ndarray
    beta: np.ndarray
    a: np.ndarray
    b: np.ndarray
    links: list[Link]
    armature: np.ndarray
    limits: JointLimits
    gravity: np.ndarray
    tool_offset: np.ndarray
    source: str = "<dict>"
    #: (n, 6) per joint origin [x, y, z, roll, pitch, yaw] (zeros: none), see Geometry
    origin: np.ndarray | None = None
    tool_rpy: np.ndarray = field(default_factory=lambda: np.zeros(3))
    #: the payload folded into the last link by ``with_payload`` (mass, com, inertia), or None
    payload: dict | None = None
    #: the last link without that payload (so that another payload replaces it), or None
    unloaded_link: Link | None = field(default=None, repr=False)
    #: gaps of the description (massless links, no effort or acceleration limit), one line each
    notes: list = field(default_factory=list)
    _wrapped: dict = field(default_factory=dict, repr=False)

    # ----- structure -------------------------------------------------------------------------
    @property
    def n_dof(self) -> int:
        return len(self.joint_names)

    @property
    def is_revolute(self) -> np.ndarray:
        return np.array([t in REVOLUTE for t in self.joint_types])

    @property
    def geometry(self) -> Geometry:
        origin = ()
        if self.origin is not None and np.any(self.origin != 0.0):
            origin = tuple(tuple(float(v) for v in row) for row in self.origin)
        return Geometry(
            tuple(self.joint_types),
            tuple(float(v) for v in self.alpha),
            tuple(float(v) for v in self.beta),
            tuple(float(v) for v in self.a),
            tuple(float(v) for v in self.b),
            tuple(float(v) for v in self.tool_offset),
            origin,
            tuple(float(v) for v in self.tool_rpy),
        )

    def with_payload(self, mass: float, com=(0.0, 0.0, 0.0), inertia=(0.0,) * 6) -> Robot:
        """A copy carrying a payload rigidly in the tool frame: ``com`` (3,) [m] in the tool
        frame, ``inertia`` [ixx, iyy, izz, ixy, ixz, iyz] about that COM in tool-frame axes.

        It is folded into the last link (tool frame -> last frame, parallel axis), so only
        ``theta`` changes: the geometry, hence every symbolic Function and NLP, is the same.
        It replaces a payload the robot already holds (a move's payload replaces the job's).
        """
        tool = pose_matrix(self.tool_offset, self.tool_rpy)
        last = self.unloaded_link if self.unloaded_link is not None else self.links[-1]
        body = transform_body(mass, com, inertia, tool)
        links = [*self.links[:-1], combine_bodies([(last.mass, last.com, last.inertia), body])]
        info = {"mass": float(mass), "com": [float(v) for v in com],
                "inertia": [float(v) for v in inertia]}
        return dataclasses.replace(self, links=links, payload=info, unloaded_link=last,
                                   _wrapped={})

    @property
    def theta(self) -> np.ndarray:
        """The dynamic parameter vector (see ``models.dynamics``), length 11 n + 3."""
        pis = [link_params(lk.mass, lk.com, lk.inertia) for lk in self.links]
        out = np.concatenate([*pis, self.armature, self.gravity])
        assert out.size == theta_size(self.n_dof)
        return out

    @property
    def parametric_functions(self) -> FunctionTable:
        """Functions of the geometry with ``theta`` as an input (shared by robots of one geometry)."""
        return _functions_for(self.geometry)

    @property
    def functions(self) -> FunctionTable:
        """Functions with this robot's numbers embedded: inputs (q[, qd[, qdd|tau]]), each
        made on first use."""
        table = self._wrapped.get("functions")
        if table is None:
            theta, geom = ca.DM(self.theta), self.geometry
            table = FunctionTable(
                {}, {key: functools.partial(_embed, geom, key, theta)
                     for key in self.parametric_functions})
            table = self._wrapped.setdefault("functions", table)  # (another thread's, if first)
        return table

    # ----- numeric wrappers ------------------------------------------------------------------
    def _eval(self, key: str, *args):
        f = self.functions[key]
        arrs = [np.asarray(x, dtype=float) for x in args]
        if arrs[0].ndim == 1:
            out = f(*arrs)
            if isinstance(out, (tuple, list)):
                return [np.array(o) for o in out]
            res = np.array(out)
            return res.ravel() if res.shape[1] == 1 else res
        n_batch = arrs[0].shape[0]
        fm = self._wrapped.get(("map", key, n_batch))
        if fm is None:
            fm = f.map(n_batch)
            self._wrapped[("map", key, n_batch)] = fm
        out = np.array(fm(*[x.T for x in arrs]))
        rows = f.size1_out(0)
        cols = f.size2_out(0)
        if cols == 1:
            return out.T  # (N, rows)
        return out.reshape(rows, n_batch, cols).transpose(1, 0, 2)

    def forward_kinematics(self, q) -> np.ndarray:
        """4x4 tool pose in the base frame."""
        return self._eval("forward_kinematics", q)

    def tool_position(self, q) -> np.ndarray:
        """Gripper point (3,) [m] in the base frame."""
        return self._eval("tool_position", q)

    def tool_jacobian(self, q) -> np.ndarray:
        """d tool_position / dq, (3, n_dof)."""
        return self._eval("tool_jacobian", q)

    def tool_jacobian_batch(self, q, qd) -> np.ndarray:
        """Gripper velocity J(q) qd for batches (N, n) -> (N, 3)."""
        return self._eval("tool_velocity", q, qd)

    def mass_matrix(self, q) -> np.ndarray:
        return self._eval("mass_matrix", q)

    def inverse_dynamics(self, q, qd, qdd) -> np.ndarray:
        """tau = M(q) qdd + h(q, qd) [N m or N]."""
        return self._eval("inverse_dynamics", q, qd, qdd)

    def gravity_torque(self, q) -> np.ndarray:
        return self._eval("gravity", q)

    def forward_dynamics(self, q, qd, tau) -> np.ndarray:
        """qdd from M qdd = tau - h (linear solve)."""
        return self._eval("forward_dynamics", q, qd, tau)

    def energy(self, q, qd) -> tuple[float, float]:
        t, p = self.functions["energy"](np.asarray(q, float), np.asarray(qd, float))
        return float(t), float(p)

    # ----- helpers ---------------------------------------------------------------------------
    def sampling_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """The position limits with an infinite one (continuous joint) replaced by
        ``UNBOUNDED_SAMPLE_RANGE``: where samples, seeds and mid-range poses come from."""
        span = np.array([UNBOUNDED_SAMPLE_RANGE[bool(r)] for r in self.is_revolute])
        lo, hi = self.limits.position_lower, self.limits.position_upper
        flo, fhi = np.isfinite(lo), np.isfinite(hi)
        # a half-open range [lo, inf) samples [lo, lo + 2 span]
        lo_s = np.where(flo, lo, np.where(fhi, hi - 2 * span, -span))
        hi_s = np.where(fhi, hi, np.where(flo, lo + 2 * span, span))
        return lo_s, hi_s

    def random_configurations(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform samples inside the position limits (``sampling_bounds``), (count, n_dof)."""
        lo, hi = self.sampling_bounds()
        return lo + (hi - lo) * rng.random((count, self.n_dof))

    def reach(self, samples: int = 20000, seed: int = 0) -> float:
        """Largest distance of the gripper from the base origin over the joint range (sampled).
        Remembered per geometry and joint range (a job asks 3-4 times, ~20 ms each)."""
        lo, hi = self.sampling_bounds()
        key = (self.geometry, lo.tobytes(), hi.tobytes(), int(samples), int(seed))
        if key not in _REACH:
            if len(_REACH) > 64:  # a long-lived process (a study worker) of many robots
                _REACH.clear()
            q = self.random_configurations(samples, np.random.default_rng(seed))
            _REACH[key] = float(np.max(np.linalg.norm(self.tool_position(q), axis=1)))
        return _REACH[key]

    def reach_bound(self) -> float:
        """An upper bound of ``reach()``: the lengths of every translation along the chain
        summed (each origin's, each A's a and b, a prismatic joint's over its sampling range,
        the tool offset), which no rotation can lengthen. Free to compute: a tolerance scaled
        by the reach asks for the sampled one only where this bound leaves it open."""
        g = self.geometry
        lo, hi = self.sampling_bounds()
        total = float(np.linalg.norm(g.tool_offset))
        for i, kind in enumerate(g.joint_types):
            a, b = abs(g.a[i]), abs(g.b[i])
            if kind == "prismatic_z":
                a = max(abs(g.a[i] + lo[i]), abs(g.a[i] + hi[i]))
            elif kind == "prismatic_x":
                b = max(abs(g.b[i] + lo[i]), abs(g.b[i] + hi[i]))
            total += a + b + (float(np.linalg.norm(g.origin[i][:3])) if g.origin else 0.0)
        return total

    @property
    def total_mass(self) -> float:
        return float(sum(lk.mass for lk in self.links))

    def unit(self, i: int) -> str:
        """'rad' or 'm' for joint i's position."""
        return "rad" if self.is_revolute[i] else "m"

    def effort_unit(self, i: int) -> str:
        return "N m" if self.is_revolute[i] else "N"
