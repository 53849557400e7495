"""Retiming: the time-optimal motion along the path of a trajectory, by TOPP-RA.

Stage "retime" of the pipeline (DESIGN.md): it takes any ``Trajectory`` (normally the OCP's, at
its collocation points, at rest at both ends), keeps its *geometric path* and finds the fastest
timing of that path under the robot's torque, velocity and acceleration limits.

Symbols
-------
n      number of joints (``robot.n_dof``)
M      number of samples of the input trajectory
s      path parameter in [0, 1]: the chord length of the samples in the velocity-weighted joint
       metric ``|dq|_W = sqrt(sum_j (dq_j / v_max_j)^2)``, normalised to 1 at the end
q(s)   the geometric path, a C2 cubic spline (``ocp.profile.spline.CubicSpline``, not-a-knot,
       scipy's pieces without importing scipy.interpolate) through every input sample: q(s_m) = traj.position[m] exactly
N      number of TOPP-RA intervals; grid s_0 = 0 < s_1 < ... < s_N = 1
x_i    squared path speed (ds/dt)^2 at s_i; u_i the constant path acceleration on [s_i, s_i+1]
       ("ParametrizeConstAccel": x is linear in s on an interval, s(t) quadratic in t)

The timing is exact between grid points: ``RetimedMotion`` evaluates q(s(t)), q' ds/dt and
q' u + q'' x at any t, and is the ``interpolant`` of the returned trajectory.

Constraints given to TOPP-RA (``toppra.algorithm.TOPPRA``, solver "seidel", the Interpolation
discretisation, which imposes each constraint at both ends of every interval with that interval's
u):

- joint torque, |tau_j| <= effort_j * effort_scale, with tau = robot.inverse_dynamics evaluated
  on batches (``BatchedTorqueConstraint``, a ``toppra.constraint.JointTorqueConstraint``);
- where a joint has ``effort_at_max_velocity`` (a linear torque-speed limit
  |tau_j| <= tau_max_j - k_j |qd_j|, k_j = (tau_max_j - tau_vmax_j) / v_max_j), a conservative
  linear form of it: since sqrt(x) <= (x + x_ref) / (2 sqrt(x_ref)) for every x_ref > 0, the
  constraint with |qd_j| = |q'_j| sqrt(x) replaced by that tangent bound is linear in (u, x) and
  implies the true one; x_ref is the previous solution (fixed-point iterations, each one
  feasible, converging to the true limit from the safe side);
- joint velocity (``JointVelocityConstraint``) and acceleration (``JointAccelerationConstraint``;
  a joint without an acceleration limit gets ``UNLIMITED_ACCELERATION``).

TOPP-RA holds the constraints at grid points only. ``retime`` therefore checks every limit on a
grid ``dense_factor`` times denser (every interval sampled at dense_factor + 1 points including
both ends, with that interval's u), and bisects the intervals that break a limit by more than
``DENSE_TOL`` (relative) and their neighbours, up to ``max_refinements`` times. If the check
still fails, the result says so (``status == "dense_check_failed"``); it is never hidden.
"""

from __future__ import annotations

import functools
import logging
import time as _time
from dataclasses import dataclass, field

import numpy as np

from models.errors import ConfigError, SolveError
from models.robot import Robot
from ocp.profile.spline import CubicSpline
from ocp.profile.trajectory import Trajectory

log = logging.getLogger(__name__)


def _toppra():
    """The ``toppra`` package, imported on first use (not with this module: a job that never
    retimes, and every module importing this one, skips its import).

    toppra imports modules at its top that it uses only in code never called here:
    ``matplotlib.pyplot`` (debugging plots), ``scipy.interpolate`` (its own path classes; the
    path here is ``ocp.profile.spline.CubicSpline``) and ``scipy.sparse`` (the ECOS solver):
    0.9 of its 1 s import, on the critical path of every ``cycleopt solve`` (issue 13). While
    toppra is imported they are placeholder modules that import the real ones the first time
    toppra touches them (``_DeferredModule``, ``_DeferredNames``); afterwards they are taken
    out of ``sys.modules`` again, so every other import gets the real package.
    """
    import sys

    if "toppra.algorithm" in sys.modules:
        import toppra

        return toppra
    stubs = {}
    for name, kind in (("matplotlib", _DeferredModule), ("matplotlib.pyplot", _DeferredModule),
                       ("scipy.interpolate", _DeferredNames), ("scipy.sparse", _DeferredModule)):
        if name not in sys.modules:
            stubs[name] = sys.modules[name] = kind(name)
    if "matplotlib.pyplot" in stubs and "matplotlib" in stubs:
        # ``import matplotlib.pyplot as plt`` reads the attribute off the parent package
        setattr(stubs["matplotlib"], "pyplot", stubs["matplotlib.pyplot"])
    try:
        import toppra
        import toppra.algorithm
        import toppra.constraint
    finally:
        for name, stub in stubs.items():
            if sys.modules.get(name) is stub:
                del sys.modules[name]
    return toppra


def toppra_version() -> str:
    """toppra's version, without importing it (``ocp.profile.versions.dist_version``), or "?"."""
    from ocp.profile.versions import dist_version

    return dist_version("toppra")


class _DeferredModule(type(logging)):
    """A module object that imports the module of its name on its first attribute lookup."""

    __spec__ = None  # read by the import system; must not trigger the import

    def __getattr__(self, attr):
        import importlib
        import sys

        if sys.modules.get(self.__name__) is self:
            del sys.modules[self.__name__]
        return getattr(importlib.import_module(self.__name__), attr)


class _DeferredNames(type(logging)):
    """A module object for ``from module import name``: each name is a ``_DeferredName``."""

    __spec__ = None

    def __getattr__(self, attr):
        if attr.startswith("__"):
            raise AttributeError(attr)
        return _DeferredName(self.__name__, attr)


class _DeferredName:
    """A module's attribute, imported when it is first called or one of its attributes read."""

    def __init__(self, module: str, name: str):
        self._where = (module, name)

    def _real(self):
        import importlib

        module, name = self._where
        return getattr(importlib.import_module(module), name)

    def __call__(self, *args, **kwargs):
        return self._real()(*args, **kwargs)

    def __getattr__(self, attr):
        if attr == "_where":
            raise AttributeError(attr)
        return getattr(self._real(), attr)


DENSE_TOL = 1e-3                 # relative excess allowed by the dense check
UNLIMITED_ACCELERATION = 1e6     # [rad/s^2 or m/s^2] given to TOPP-RA for joints without a limit
MIN_INTERVALS = 100              # default uniform grid (joined with the sample knots)
TORQUE_SPEED_ITERATIONS = 8       # fixed-point iterations of the torque-speed tangent bound
_X_REF_FLOOR = 1e-4              # relative floor of x_ref in the tangent bound


# ------------------------------------------------------------------------------------------------
# geometric path
# ------------------------------------------------------------------------------------------------
def path_parameter(robot: Robot, position: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Normalised velocity-weighted chord length of the samples.

    Returns ``(s, keep)``: ``s`` (M',) in [0, 1], strictly increasing, for the samples
    ``position[keep]`` (samples that do not move from their predecessor are dropped). ``s`` is
    empty if the samples do not move at all.
    """
    w = 1.0 / np.asarray(robot.limits.velocity, dtype=float)
    step = np.linalg.norm(np.diff(position, axis=0) * w, axis=1)
    total = float(step.sum())
    if not np.isfinite(total):
        raise ConfigError("retime: trajectory positions are not finite")
    if total <= 1e-12 * max(1.0, float(np.max(np.abs(position * w)))):
        return np.zeros(0), np.zeros(0, dtype=int)
    eps = 1e-12 * total
    kept = [0]
    for i in range(1, position.shape[0]):
        if np.linalg.norm((position[i] - position[kept[-1]]) * w) > eps:
            kept.append(i)
    last = position.shape[0] - 1
    if kept[-1] != last:        # keep the exact last sample (the target), drop its twin
        kept[-1] = last if len(kept) > 1 else kept[-1]
        if kept[-1] != last:
            kept.append(last)
    idx = np.asarray(kept)
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(position[idx], axis=0) * w,
                                                        axis=1))])
    s /= s[-1]
    s[-1] = 1.0
    return s, idx


def geometric_path(s_knots: np.ndarray, q_knots: np.ndarray) -> CubicSpline:
    """The C2 cubic spline q(s) through (s_knots, q_knots) (not-a-knot ends); TOPP-RA takes it
    as its geometric path (``path(s, order)``, ``dof``, ``path_interval``)."""
    return CubicSpline(s_knots, q_knots)


# ------------------------------------------------------------------------------------------------
# the exact timed motion
# ------------------------------------------------------------------------------------------------
@dataclass(eq=False)
class RetimedMotion:
    """A path q(s) timed by piecewise-constant path acceleration (exact between grid points).

    ``s_knots`` (M,), ``q_knots`` (M, n): the spline; ``grid`` (N+1,) the TOPP-RA grid s_i;
    ``x`` (N+1,) the squared path speeds. Calling it with times t (T,) returns (q, qd, qdd),
    each (T, n); times are clamped to [0, duration].
    """

    s_knots: np.ndarray
    q_knots: np.ndarray
    grid: np.ndarray
    x: np.ndarray
    path: CubicSpline = field(init=False, repr=False)
    t_grid: np.ndarray = field(init=False, repr=False)     # (N+1,) time at each grid point
    u: np.ndarray = field(init=False, repr=False)          # (N,) path acceleration per interval

    def __post_init__(self):
        self.s_knots = np.asarray(self.s_knots, float)
        self.q_knots = np.atleast_2d(np.asarray(self.q_knots, float))
        self.grid = np.asarray(self.grid, float)
        self.x = np.maximum(np.asarray(self.x, float), 0.0)
        self.path = geometric_path(self.s_knots, self.q_knots)
        ds = np.diff(self.grid)
        sd = np.sqrt(self.x)
        self.u = (self.x[1:] - self.x[:-1]) / (2.0 * ds)
        dt = 2.0 * ds / (sd[:-1] + sd[1:])
        if not np.all(np.isfinite(dt)):
            raise SolveError("retime: the path speed is zero at two neighbouring grid points",
                             status="zero_speed")
        self.t_grid = np.concatenate([[0.0], np.cumsum(dt)])

    # -- evaluation -------------------------------------------------------------------------
    @property
    def duration(self) -> float:
        return float(self.t_grid[-1])

    @property
    def n_dof(self) -> int:
        return self.q_knots.shape[1]

    def path_state(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(s, ds/dt, d2s/dt2) at times t (T,)."""
        t = np.clip(np.asarray(t, float), 0.0, self.duration)
        idx = np.clip(np.searchsorted(self.t_grid, t, side="right") - 1, 0, self.u.size - 1)
        tau = t - self.t_grid[idx]
        sd0 = np.sqrt(self.x[idx])
        u = self.u[idx]
        s = np.clip(self.grid[idx] + sd0 * tau + 0.5 * u * tau**2, self.grid[idx],
                    self.grid[idx + 1])
        sd = np.maximum(sd0 + u * tau, 0.0)
        return s, sd, u

    def __call__(self, t) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        s, sd, u = self.path_state(t)
        p1 = self.path(s, 1)
        q = self.path(s)
        qd = p1 * sd[:, None]
        qdd = p1 * u[:, None] + self.path(s, 2) * (sd**2)[:, None]
        return q, qd, qdd

    def acceleration(self, t) -> np.ndarray:
        """The acceleration part of ``self(t)`` (the same numbers)."""
        s, sd, u = self.path_state(t)
        return self.path(s, 1) * u[:, None] + self.path(s, 2) * (sd**2)[:, None]

    # -- storage ----------------------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        """Arrays that rebuild this motion exactly with ``RetimedMotion.from_arrays``."""
        return {"s_knots": self.s_knots, "q_knots": self.q_knots, "grid": self.grid, "x": self.x}

    @classmethod
    def from_arrays(cls, arrays) -> RetimedMotion:
        return cls(np.asarray(arrays["s_knots"]), np.asarray(arrays["q_knots"]),
                   np.asarray(arrays["grid"]), np.asarray(arrays["x"]))

    def __getstate__(self):
        return self.to_arrays()

    def __setstate__(self, state):
        self.__init__(state["s_knots"], state["q_knots"], state["grid"], state["x"])


# ------------------------------------------------------------------------------------------------
# constraints
# ------------------------------------------------------------------------------------------------
def _batched_torque_constraint_class():
    """BatchedTorqueConstraint, defined on first use (it subclasses a toppra class)."""
    toppra = _toppra()
    DiscretizationType = toppra.constraint.DiscretizationType

    class BatchedTorqueConstraint(toppra.constraint.JointTorqueConstraint):
        """``JointTorqueConstraint`` evaluating inverse dynamics on whole batches of grid points.

        ``inv_dyn(q, qd, qdd)`` takes (K, n) arrays and returns (K, n). With ``torque_speed`` =
        (k, x_ref) it also imposes the tangent-bound form of |tau_j| <= tau_max_j - k_j |qd_j|
        (see the module docstring): k (n,) with 0 where a joint has no torque-speed limit, x_ref a
        callable s (K,) -> reference squared path speed (K,).
        """

        def __init__(self, inv_dyn, tau_lim, torque_speed=None,
                     discretization_scheme=DiscretizationType.Interpolation):
            tau_lim = np.asarray(tau_lim, float)
            super().__init__(inv_dyn, tau_lim, np.zeros(tau_lim.shape[0]), discretization_scheme)
            self.torque_speed = torque_speed
            self.identical = True

        def compute_constraint_params(self, path, gridpoints):
            if path.dof != self.get_dof():
                raise ValueError(f"constraint has {self.get_dof()} joints, path {path.dof}")
            n = path.dof
            p, ps, pss = path(gridpoints), path(gridpoints, 1), path(gridpoints, 2)
            zero = np.zeros_like(p)
            c = self.inv_dyn(p, zero, zero)
            a = self.inv_dyn(p, zero, ps) - c
            b = self.inv_dyn(p, ps, pss) - c
            # rows: +tau_j <= hi_j and -tau_j <= -lo_j, each with the torque-speed term added
            beta = np.zeros_like(p)
            gamma = np.zeros_like(p)
            if self.torque_speed is not None:
                k, x_ref_of = self.torque_speed
                x_ref = np.asarray(x_ref_of(gridpoints), float)
                x_ref = np.maximum(x_ref, _X_REF_FLOOR * max(float(np.max(x_ref)), 1e-12))
                sd_ref = np.sqrt(x_ref)[:, None]
                kq = np.asarray(k)[None, :] * np.abs(ps)
                beta = kq / (2.0 * sd_ref)
                gamma = kq * sd_ref / 2.0
            a2 = np.hstack([a, -a])
            b2 = np.hstack([b + beta, -b + beta])
            c2 = np.hstack([c + gamma, -c + gamma])
            F = np.eye(2 * n)
            g = np.concatenate([self.tau_lim[:, 1], -self.tau_lim[:, 0]])
            if self.discretization_type == DiscretizationType.Collocation:
                return a2, b2, c2, F, g, None, None
            return toppra.constraint.linear_constraint.canlinear_colloc_to_interpolate(
                a2, b2, c2, F, g, None, None, gridpoints, identical=True)

    return BatchedTorqueConstraint


_CLASSES: dict = {}


def __getattr__(name):
    # ``from ocp.profile.retime import BatchedTorqueConstraint`` (PEP 562): toppra on demand
    if name == "BatchedTorqueConstraint":
        if name not in _CLASSES:
            _CLASSES[name] = _batched_torque_constraint_class()
        return _CLASSES[name]
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


# ------------------------------------------------------------------------------------------------
# result
# ------------------------------------------------------------------------------------------------
@dataclass
class DenseCheck:
    """Limit ratios on a dense grid (|value| / limit, max over joints and points)."""

    max_torque_ratio: float
    max_velocity_ratio: float
    max_acceleration_ratio: float
    points: int
    interval_ratio: np.ndarray = field(repr=False)  # (N,) worst ratio per TOPP-RA interval
    worst: str = ""                                   # where the worst ratio is

    @property
    def max_ratio(self) -> float:
        return max(self.max_torque_ratio, self.max_velocity_ratio, self.max_acceleration_ratio)


@dataclass
class RetimeResult:
    """What ``retime`` returns.

    trajectory : samples at the TOPP-RA grid times with effort = robot.inverse_dynamics and the
                 exact ``interpolant`` (a ``RetimedMotion``; acceleration at a grid time is the
                 value of the interval that starts there)
    duration   : [s]
    gridpoints : number of grid points of the last TOPP-RA solve
    refinements: grid refinement rounds done
    max_*_ratio: the dense check of the last solve (|value| / limit, max over joints and points;
                 torque against effort * effort_scale, and the torque-speed line where set)
    dense_points: number of points of that check
    status     : "ok" (every ratio <= 1 + DENSE_TOL), "dense_check_failed", or "trivial" (the
                 input does not move; a single-sample trajectory)
    """

    trajectory: Trajectory
    duration: float
    gridpoints: int
    refinements: int
    max_torque_ratio: float
    max_velocity_ratio: float
    max_acceleration_ratio: float
    dense_points: int
    status: str
    message: str = ""
    motion: RetimedMotion | None = field(default=None, repr=False)
    effort_limit: np.ndarray | None = field(default=None, repr=False)
    velocity_limit: np.ndarray | None = field(default=None, repr=False)
    acceleration_limit: np.ndarray | None = field(default=None, repr=False)
    solve_time_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status in ("ok", "trivial")

    def figures(self) -> dict:
        """JSON-ready summary figures."""
        return {"status": self.status, "duration_s": self.duration, "gridpoints": self.gridpoints,
                "refinements": self.refinements, "max_torque_ratio": self.max_torque_ratio,
                "max_velocity_ratio": self.max_velocity_ratio,
                "max_acceleration_ratio": self.max_acceleration_ratio,
                "dense_points": self.dense_points, "solve_time_s": self.solve_time_s,
                "message": self.message}


# ------------------------------------------------------------------------------------------------
# helpers
# ------------------------------------------------------------------------------------------------
def _per_joint(value, default: np.ndarray, name: str) -> np.ndarray:
    if value is None:
        return np.asarray(default, float).copy()
    arr = np.broadcast_to(np.asarray(value, float), default.shape).copy()
    if np.any(~(arr > 0)):
        raise ConfigError(f"retime: {name} = {arr.tolist()}, every entry must be > 0")
    return arr


def torque_speed_slope(robot: Robot, effort_scale: float = 1.0) -> np.ndarray:
    """k_j = (tau_max_j - tau_at_vmax_j) / v_max_j (scaled), 0 where no torque-speed limit."""
    lim = robot.limits
    tv = np.asarray(lim.effort_at_max_velocity, float)
    k = np.where(np.isfinite(tv), (lim.effort - np.nan_to_num(tv)) / lim.velocity, 0.0)
    return k * effort_scale


def effort_limit_at(robot: Robot, qd: np.ndarray, effort_scale: float = 1.0) -> np.ndarray:
    """Effort limit (K, n) at joint velocities qd (K, n): flat, or the torque-speed line."""
    base = np.asarray(robot.limits.effort, float) * effort_scale
    k = torque_speed_slope(robot, effort_scale)
    return base[None, :] - k[None, :] * np.abs(qd)


def dense_check(robot: Robot, motion: RetimedMotion, effort_scale: float, vel: np.ndarray,
                acc: np.ndarray, dense_factor: int) -> DenseCheck:
    """Limit ratios at dense_factor + 1 points of every interval (both ends included)."""
    N = motion.grid.size - 1
    theta = np.linspace(0.0, 1.0, dense_factor + 1)
    ds = np.diff(motion.grid)
    s = (motion.grid[:-1, None] + theta[None, :] * ds[:, None]).ravel()
    x = (motion.x[:-1, None] + 2.0 * motion.u[:, None] * theta[None, :] * ds[:, None]).ravel()
    x = np.maximum(x, 0.0)
    u = np.repeat(motion.u, dense_factor + 1)
    p, p1, p2 = motion.path(s), motion.path(s, 1), motion.path(s, 2)
    qd = p1 * np.sqrt(x)[:, None]
    qdd = p1 * u[:, None] + p2 * x[:, None]
    tau = robot.inverse_dynamics(p, qd, qdd)
    tau_lim = effort_limit_at(robot, qd, effort_scale)
    r_tau = np.abs(tau) / np.maximum(tau_lim, 1e-300)
    r_tau[tau_lim <= 0] = np.inf
    r_vel = np.abs(qd) / vel[None, :]
    r_acc = np.abs(qdd) / acc[None, :]
    per_point = np.maximum(np.maximum(r_tau.max(1), r_vel.max(1)), r_acc.max(1))
    interval = per_point.reshape(N, dense_factor + 1).max(1)
    worst = ""
    k = int(np.argmax(per_point))
    for label, r in (("torque", r_tau), ("velocity", r_vel), ("acceleration", r_acc)):
        if r[k].max() == per_point[k]:
            j = int(np.argmax(r[k]))
            worst = f"{label} of joint {robot.joint_names[j]} at s={s[k]:.6f} (ratio {r[k, j]:.6g})"
            break
    return DenseCheck(float(r_tau.max()), float(r_vel.max()), float(r_acc.max()), s.size,
                      interval, worst)


def _diagnose_static(robot: Robot, path, grid, tau_hi) -> str:
    """Why a path may be uncontrollable: gravity torque above the limit somewhere."""
    p = path(grid)
    g = robot.inverse_dynamics(p, np.zeros_like(p), np.zeros_like(p))
    ratio = np.abs(g) / tau_hi[None, :]
    if ratio.max() > 1.0:
        i, j = np.unravel_index(int(np.argmax(ratio)), ratio.shape)
        return (f"; holding the arm at s={grid[i]:.4f} needs {g[i, j]:.6g} "
                f"{robot.effort_unit(j)} at joint {robot.joint_names[j]}, limit {tau_hi[j]:.6g}")
    return ""


def _join_grid(knots: np.ndarray, uniform: np.ndarray) -> np.ndarray:
    """Knots plus the uniform points not within 1e-3 uniform spacings of a knot (a near
    duplicate would make an interval of ~1e-16 and a meaningless path acceleration there)."""
    gap = 1e-3 / max(uniform.size - 1, 1)
    idx = np.clip(np.searchsorted(knots, uniform), 1, knots.size - 1)
    near = np.minimum(np.abs(uniform - knots[idx - 1]), np.abs(knots[idx] - uniform))
    return np.union1d(knots, uniform[near > gap])


def _refine(grid: np.ndarray, bad: np.ndarray) -> np.ndarray:
    """Bisect the intervals flagged in ``bad`` (N,) and their neighbours."""
    mark = bad.copy()
    mark[1:] |= bad[:-1]
    mark[:-1] |= bad[1:]
    if mark.mean() > 0.5:
        mark[:] = True
    mids = 0.5 * (grid[:-1] + grid[1:])[mark]
    return np.union1d(grid, mids)


# ------------------------------------------------------------------------------------------------
# the stage
# ------------------------------------------------------------------------------------------------
def retime(robot: Robot, traj: Trajectory, *, effort_scale: float = 1.0, velocity_limit=None,
           acceleration_limit=None, gridpoints=None, dense_factor: int = 10,
           max_refinements: int = 4) -> RetimeResult:
    """Time-optimal timing of ``traj``'s path under torque, velocity and acceleration limits.

    Parameters
    ----------
    robot : the model; its limits are used unless overridden.
    traj : the path to retime; only ``traj.position`` (M, n) is used. It should start and end
        at rest (the retimed motion always does).
    effort_scale : multiplies every effort limit (and effort_at_max_velocity).
    velocity_limit, acceleration_limit : scalar or (n,), override the robot's limits [rad/s or
        m/s; rad/s^2 or m/s^2].
    gridpoints : None (uniform grid of max(MIN_INTERVALS, 2 (M - 1)) intervals joined with the
        sample knots), an int (that many uniform intervals, joined with the knots) or an array
        of s values in [0, 1] starting at 0 and ending at 1.
    dense_factor : the dense check samples every interval at dense_factor + 1 points.
    max_refinements : rounds of bisecting the intervals that fail the dense check.

    Raises
    ------
    SolveError if TOPP-RA finds no parametrisation (for example a torque limit below what holding
    the arm against gravity needs); ConfigError on bad arguments.
    """
    t_start = _time.perf_counter()
    n = robot.n_dof
    if traj.n_dof != n:
        raise ConfigError(f"retime: trajectory has {traj.n_dof} joints, robot {robot.name} {n}")
    if not effort_scale > 0:
        raise ConfigError(f"retime: effort_scale = {effort_scale}, must be > 0")
    if int(dense_factor) < 1:
        raise ConfigError(f"retime: dense_factor = {dense_factor}, must be >= 1")
    lim = robot.limits
    vel = _per_joint(velocity_limit, lim.velocity, "velocity_limit")
    acc_given = _per_joint(acceleration_limit, lim.acceleration, "acceleration_limit")
    acc = np.where(np.isfinite(acc_given), acc_given, UNLIMITED_ACCELERATION)
    tau_hi = np.asarray(lim.effort, float) * effort_scale
    k_ts = torque_speed_slope(robot, effort_scale)
    has_ts = bool(np.any(k_ts > 0))

    position = np.asarray(traj.position, float)
    s_knots, keep = path_parameter(robot, position)
    if s_knots.size == 0:
        q0 = position[:1]
        zero = np.zeros_like(q0)
        eff = robot.inverse_dynamics(q0, zero, zero)
        tr = Trajectory(np.zeros(1), q0, zero, zero, eff, label="retimed")
        return RetimeResult(tr, 0.0, 0, 0, float(np.max(np.abs(eff) / tau_hi)), 0.0, 0.0, 1,
                            "trivial", "the trajectory does not move", None, tau_hi, vel, acc,
                            _time.perf_counter() - t_start)
    q_knots = position[keep]
    path = geometric_path(s_knots, q_knots)

    grid = _initial_grid(s_knots, gridpoints)
    solve = _topp_solver(robot, path, s_knots, q_knots, vel, acc, tau_hi, k_ts, effort_scale)

    refinements = 0
    while True:
        motion = solve(grid)
        if has_ts:
            for _ in range(TORQUE_SPEED_ITERATIONS):
                prev = motion
                motion = solve(grid, lambda s, m=prev: np.interp(s, m.grid, m.x))
                if abs(motion.duration - prev.duration) <= 1e-4 * prev.duration:
                    break
        check = dense_check(robot, motion, effort_scale, vel, acc, int(dense_factor))
        bad = check.interval_ratio > 1.0 + DENSE_TOL
        log.debug("retime: %d grid points, duration %.6f s, dense max ratio %.6g",
                  grid.size, motion.duration, check.max_ratio)
        if not bad.any() or refinements >= max_refinements:
            break
        grid = _refine(grid, bad)
        refinements += 1

    status = "ok" if not bad.any() else "dense_check_failed"
    message = "" if status == "ok" else (
        f"after {refinements} refinements ({grid.size} grid points) the dense check still "
        f"exceeds a limit by more than {DENSE_TOL:g} relative: worst {check.worst}")
    if message:
        log.warning("retime: %s", message)

    tr = retimed_trajectory(robot, motion)
    return RetimeResult(tr, motion.duration, int(grid.size), refinements,
                        check.max_torque_ratio, check.max_velocity_ratio,
                        check.max_acceleration_ratio, check.points, status, message, motion,
                        tau_hi, vel, acc, _time.perf_counter() - t_start)


def _initial_grid(s_knots: np.ndarray, gridpoints) -> np.ndarray:
    """The TOPP-RA grid: uniform (``gridpoints`` intervals, default max(MIN_INTERVALS,
    2 (M - 1))) joined with the sample knots, or the given increasing s values in [0, 1]."""
    if gridpoints is None or np.isscalar(gridpoints):
        n_int = max(MIN_INTERVALS, 2 * (s_knots.size - 1)) if gridpoints is None \
            else int(gridpoints)
        if n_int < 1:
            raise ConfigError(f"retime: gridpoints = {gridpoints}, must be >= 1")
        return _join_grid(s_knots, np.linspace(0.0, 1.0, n_int + 1))
    grid = np.asarray(gridpoints, float)
    if grid.ndim != 1 or grid.size < 2 or grid[0] != 0.0 or grid[-1] != 1.0 \
            or np.any(np.diff(grid) <= 0):
        raise ConfigError("retime: gridpoints must be increasing from 0 to 1")
    return grid


def _topp_solver(robot: Robot, path, s_knots, q_knots, vel, acc, tau_hi, k_ts,
                 effort_scale: float):
    """solve(grid, x_ref_of=None) -> RetimedMotion: TOPP-RA with the velocity, acceleration
    and torque constraints (torque-speed lines linearised about ``x_ref_of``, s -> sd^2)."""
    def inv_dyn(q, qd, qdd):
        return robot.inverse_dynamics(np.atleast_2d(q), np.atleast_2d(qd), np.atleast_2d(qdd))

    toppra = _toppra()  # imported on the first retime (issue 13: not at start-up)
    DiscretizationType = toppra.constraint.DiscretizationType
    BatchedTorqueConstraint = __getattr__("BatchedTorqueConstraint")
    pc_vel = toppra.constraint.JointVelocityConstraint(np.c_[-vel, vel])
    pc_acc = toppra.constraint.JointAccelerationConstraint(
        np.c_[-acc, acc], discretization_scheme=DiscretizationType.Interpolation)

    def solve(grid, x_ref_of=None) -> RetimedMotion:
        ts = (k_ts, x_ref_of) if x_ref_of is not None else None
        pc_tau = BatchedTorqueConstraint(inv_dyn, np.c_[-tau_hi, tau_hi], torque_speed=ts)
        inst = toppra.algorithm.TOPPRA([pc_vel, pc_acc, pc_tau], path, gridpoints=grid,
                                       solver_wrapper="seidel",
                                       parametrizer="ParametrizeConstAccel")
        inst.compute_parameterization(0.0, 0.0)
        data = inst.problem_data
        if data.return_code != toppra.algorithm.ParameterizationReturnCode.Ok \
                or data.sd_vec is None or np.any(~np.isfinite(data.sd_vec)):
            raise SolveError(
                f"retime: TOPP-RA found no parametrisation ({data.return_code.value}) of the "
                f"path of robot {robot.name} with {grid.size} grid points, effort_scale "
                f"{effort_scale}" + _diagnose_static(robot, path, grid, tau_hi),
                status=str(data.return_code.name))
        return RetimedMotion(s_knots, q_knots, grid, np.asarray(data.sd_vec, float) ** 2)

    return solve


def retimed_trajectory(robot: Robot, motion: RetimedMotion) -> Trajectory:
    """The Trajectory of a motion: samples at the grid times, effort by inverse dynamics,
    ``interpolant`` = the motion (exact between the samples)."""
    q, qd, qdd = grid_states(motion)
    eff = robot.inverse_dynamics(q, qd, qdd)
    return Trajectory(motion.t_grid.copy(), q, qd, qdd, eff, label="retimed", interpolant=motion)


def grid_states(motion: RetimedMotion):
    """(q, qd, qdd) at the grid points; qdd with the u of the interval starting there."""
    s = motion.grid
    sd = np.sqrt(motion.x)
    u = np.concatenate([motion.u, motion.u[-1:]])
    p1 = motion.path(s, 1)
    q = motion.path(s)
    q[0], q[-1] = motion.q_knots[0], motion.q_knots[-1]
    qd = p1 * sd[:, None]
    qdd = p1 * u[:, None] + motion.path(s, 2) * motion.x[:, None]
    return q, qd, qdd
