"""The point-to-point move a conventional controller runs: one Ruckig state-to-state move in joint
space, rest to rest, every joint time-synchronised, with the robot file's limits scaled by the
largest common factor s for which every effort holds (``ptp_move``).

The ptp move (``ptp_move``)
---------------------------
Limits: v_max, a_max, j_max of the (scaled) robot file. A joint without an acceleration limit
gets a_j = effort_j * torque_scale / max(M_jj(q_start), M_jj(q_target)) (the acceleration its
drive alone gives it at the end poses, gravity ignored): a common scaling of an "unlimited"
acceleration (``smooth`` gives Ruckig 1e6 there and lets the torque-limited reference set the
pace) would make s, and with it the velocity, vanish. A joint without a jerk limit gets the
default ``smooth`` uses (``tables.jerk_limits``: DEFAULT_JERK_PER_ACCELERATION x a_j). Both are
listed in the entry (``defaults``).

The target joints: ``{joints: ...}`` as given; for ``{position: ...}`` the IK solution the
pipeline seeds the OCP with (``pipeline.build_problem``, seeded at the start joints).

The move is computed with ``Ruckig(n, cycle)`` and ``DurationDiscretization.Discrete``, so its
duration is a whole number of cycles, as a controller running Ruckig at that cycle would
execute it. Effort check of a candidate s: the trajectory is sampled at every controller cycle,
on a CHECK_STEP grid and at every switching time of every joint's jerk profile (where the
acceleration, and so mostly the effort, peaks); a very slow move (small s) is sampled at
duration / MAX_CHECK_SAMPLES instead (its efforts change slowly, and are then mostly gravity).
tau = robot.inverse_dynamics (one batch) must satisfy |tau| <= effort * torque_scale, or the
torque-speed line where ``effort_at_max_velocity`` is set (``tables.effort_limits``, as ``verify_table`` checks it).

Effort is not monotone in s in general (gravity, and the profile shape of each joint changes
with s), so the search first scans s = 1, SCAN_FACTOR, SCAN_FACTOR^2, ... down to S_MIN for the
largest feasible value, then bisects between it and the next larger (infeasible) one to
BISECTION_REL_TOL. If even S_MIN is infeasible (the drives cannot carry the arm along the move,
typically gravity), the strategy fails with the worst joint named. The final s is checked again
on a DENSE_STEP grid; if that check fails the search is repeated with dense sampling. The
controller table (rows at k * cycle) is then built and must pass ``verify_table`` (jerk checked
against s * j_max).
"""

from __future__ import annotations

import logging
import time as _time
from dataclasses import dataclass, field

import numpy as np
import ruckig

from models.errors import ConfigError, CycleoptError
from models.robot import Robot

from ocp.profile.tables import effort_limits, jerk_limits, verify_table
from ocp.profile.trajectory import Trajectory

log = logging.getLogger(__name__)

S_MIN = 1e-3                 # smallest limit scaling tried for ptp
SCAN_FACTOR = 0.8            # coarse scan s = 1, 0.8, 0.64, ... before bisection
BISECTION_REL_TOL = 1e-4     # bisection stops when (s_hi - s_lo) <= tol * s_lo
CHECK_STEP = 1e-3            # [s] sampling of the effort check during the search
DENSE_STEP = 1e-4            # [s] sampling of the final check
MAX_CHECK_SAMPLES = 20000    # per check in the search (slow moves: duration / this)
MAX_DENSE_SAMPLES = 200000   # per final check


# ------------------------------------------------------------------------------------------------
# ptp: Ruckig in joint space, limits scaled until every effort holds
# ------------------------------------------------------------------------------------------------
@dataclass
class PtpResult:
    """What ``ptp_move`` returns.

    scale : s, the common factor of the velocity, acceleration and jerk limits (None if
        infeasible)
    duration : [s] the move at the controller cycle (a whole number of cycles); None if no
        feasible s was found (set, for the report, when only the table's verification failed)
    continuous_duration : [s] Ruckig's duration at the same limits without discretisation
    velocity_limit, acceleration_limit, jerk_limit : (n,) the unscaled limits s multiplies
    max_torque_ratio : max over the dense check of |tau| / effort limit at s
    limiting : "joint <name> at t = ... s" where that ratio is largest
    table : the controller table (rows at k * cycle), None if failed
    verification : ``verify_table`` of the table
    evaluations : number of Ruckig trajectories checked
    defaults : which limits were not in the robot file, and what was used
    status : "solved" or "failed"; reason : why it failed
    """

    status: str
    reason: str = ""
    scale: float | None = None
    duration: float | None = None
    continuous_duration: float | None = None
    velocity_limit: np.ndarray | None = None
    acceleration_limit: np.ndarray | None = None
    jerk_limit: np.ndarray | None = None
    max_torque_ratio: float | None = None
    limiting: str = ""
    table: Trajectory | None = field(default=None, repr=False)
    verification: dict = field(default_factory=dict, repr=False)
    evaluations: int = 0
    defaults: list[str] = field(default_factory=list)
    wall_time_s: float = 0.0

    @property
    def ok(self) -> bool:
        return self.status == "solved"


def ptp_limits(robot: Robot, q_start, q_target, effort_scale: float = 1.0):
    """(v_max, a_max, j_max, defaults) for the ptp move (see the module docstring)."""
    lim = robot.limits
    n = robot.n_dof
    vel = np.asarray(lim.velocity, float).copy()
    acc = np.asarray(lim.acceleration, float).copy()
    defaults = []
    missing = ~np.isfinite(acc)
    if missing.any():
        def m_diag(q):
            return np.diagonal(np.reshape(robot.mass_matrix(np.asarray(q, float)), (n, n)))

        m = np.maximum(m_diag(q_start), m_diag(q_target))
        a_def = np.asarray(lim.effort, float) * effort_scale / m
        for j in np.flatnonzero(missing):
            acc[j] = a_def[j]
            defaults.append(f"acceleration of joint {robot.joint_names[j]}: {acc[j]:.6g} "
                            f"{robot.unit(j)}/s^2 (effort / M_jj at the end poses)")
    jerk = np.asarray(lim.jerk, float).copy()
    missing_j = ~np.isfinite(jerk)
    if missing_j.any():
        import dataclasses

        filled = dataclasses.replace(robot, limits=dataclasses.replace(lim, acceleration=acc))
        filled._wrapped = robot._wrapped
        jerk = jerk_limits(filled)[0]
        for j in np.flatnonzero(missing_j):
            defaults.append(f"jerk of joint {robot.joint_names[j]}: {jerk[j]:.6g} "
                            f"{robot.unit(j)}/s^3 (tables.jerk_limits default)")
    if vel.shape != (n,) or np.any(~(vel > 0)) or np.any(~(acc > 0)) or np.any(~(jerk > 0)):
        raise ConfigError(f"ptp: limits must be positive: velocity {vel.tolist()}, "
                          f"acceleration {acc.tolist()}, jerk {jerk.tolist()}")
    return vel, acc, jerk, defaults


def ruckig_move(q_start, q_target, vel, acc, jerk, cycle: float | None = None,
                position_limits=None) -> ruckig.Trajectory:
    """Ruckig's time-synchronised rest-to-rest move (offline ``calculate``). With ``cycle`` the
    duration is a whole number of cycles (``DurationDiscretization.Discrete``)."""
    n = len(q_start)
    otg = ruckig.Ruckig(n, cycle) if cycle else ruckig.Ruckig(n)
    inp = ruckig.InputParameter(n)
    inp.current_position = [float(x) for x in q_start]
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    inp.target_position = [float(x) for x in q_target]
    inp.target_velocity = [0.0] * n
    inp.target_acceleration = [0.0] * n
    inp.max_velocity = [float(x) for x in vel]
    inp.max_acceleration = [float(x) for x in acc]
    inp.max_jerk = [float(x) for x in jerk]
    if position_limits is not None:
        inp.min_position = [float(x) for x in position_limits[0]]
        inp.max_position = [float(x) for x in position_limits[1]]
    if cycle:
        inp.duration_discretization = ruckig.DurationDiscretization.Discrete
    traj = ruckig.Trajectory(n)
    try:
        res = otg.calculate(inp, traj)
    except ruckig.RuckigError as exc:
        raise CycleoptError(f"ptp: Ruckig failed: {str(exc).strip()}") from exc
    if res not in (ruckig.Result.Working, ruckig.Result.Finished):
        raise CycleoptError(f"ptp: Ruckig returned {res}")
    return traj


def sample_move(traj: ruckig.Trajectory, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(q, qd, qdd) of a Ruckig trajectory at ``times`` (M,), each (M, n)."""
    out = [traj.at_time(float(t)) for t in times]
    q = np.array([o[0] for o in out], float)
    qd = np.array([o[1] for o in out], float)
    qdd = np.array([o[2] for o in out], float)
    return q, qd, qdd


def switching_times(traj: ruckig.Trajectory) -> np.ndarray:
    """Every joint's jerk-switching times (the 7 phases of each profile; from rest there is no
    brake pre-trajectory)."""
    ts = [np.concatenate([[0.0], np.cumsum(p.t)]) for p in traj.profiles[0]]
    return np.unique(np.concatenate(ts)).clip(0.0, traj.duration)


def check_times(traj: ruckig.Trajectory, cycle: float | None, step: float,
                max_samples: int = MAX_CHECK_SAMPLES) -> np.ndarray:
    """Times of the effort check: a ``step`` grid (at most ``max_samples`` points: a very slow
    move is sampled at duration / max_samples), the controller cycles (if not more than
    max_samples) and every switching time."""
    T = float(traj.duration)
    count = min(max(int(np.ceil(T / step)), 1), max_samples)
    parts = [np.linspace(0.0, T, count + 1), switching_times(traj)]
    if cycle and T / cycle <= max_samples:
        parts.append(np.arange(int(np.floor(T / cycle + 1e-9)) + 1) * cycle)
    return np.unique(np.concatenate(parts).clip(0.0, T))


def effort_ratio(robot: Robot, q, qd, qdd, effort_scale: float = 1.0):
    """(R, n) |tau| / effort limit (torque-speed line where set; inf where the limit <= 0)."""
    tau = robot.inverse_dynamics(q, qd, qdd)
    lim = effort_limits(robot, qd, effort_scale)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.abs(tau) / lim
    return np.where(lim > 0, r, np.inf)


def ptp_move(robot: Robot, q_start, q_target, cycle: float = 0.004, *,
             effort_scale: float = 1.0) -> PtpResult:
    """The effort-limited Ruckig point-to-point move (see the module docstring)."""
    t0 = _time.perf_counter()
    q_start = np.asarray(q_start, float)
    q_target = np.asarray(q_target, float)
    vel, acc, jerk, defaults = ptp_limits(robot, q_start, q_target, effort_scale)
    pos = (robot.limits.position_lower, robot.limits.position_upper)
    evaluations = 0
    base = {"velocity_limit": vel, "acceleration_limit": acc, "jerk_limit": jerk,
            "defaults": defaults}

    def check(s: float, step: float):
        nonlocal evaluations
        evaluations += 1
        traj = ruckig_move(q_start, q_target, s * vel, s * acc, s * jerk, cycle, pos)
        t = check_times(traj, cycle, step,
                        MAX_DENSE_SAMPLES if step < CHECK_STEP else MAX_CHECK_SAMPLES)
        r = effort_ratio(robot, *sample_move(traj, t), effort_scale)
        k, j = np.unravel_index(int(np.argmax(r)), r.shape)
        return float(r[k, j]), f"joint {robot.joint_names[j]} at t = {t[k]:.4f} s", traj

    def largest(step: float):
        """(s, ratio, where) of the largest feasible s, or (None, ratio, where) at S_MIN."""
        s_hi, s = None, 1.0
        while True:
            ratio, where, _ = check(s, step)
            if ratio <= 1.0:
                break
            s_hi = s
            if s <= S_MIN:
                return None, ratio, where
            s = max(s * SCAN_FACTOR, S_MIN)
        if s_hi is None:
            return s, ratio, where
        s_lo = s
        while s_hi - s_lo > BISECTION_REL_TOL * s_lo:
            mid = 0.5 * (s_lo + s_hi)
            r_mid, w_mid, _ = check(mid, step)
            if r_mid <= 1.0:
                s_lo, ratio, where = mid, r_mid, w_mid
            else:
                s_hi = mid
        return s_lo, ratio, where

    try:
        if np.array_equal(q_start, q_target):
            return PtpResult("failed", "start and target joints are equal: nothing to move",
                             evaluations=0, wall_time_s=_time.perf_counter() - t0, **base)
        s, ratio, where = largest(CHECK_STEP)
        if s is not None:
            ratio, where, _ = check(s, DENSE_STEP)
            if ratio > 1.0:
                log.info("ptp: s = %.6g fails the dense check (%.6g); searching densely", s,
                         ratio)
                s, ratio, where = largest(DENSE_STEP)
        if s is None:
            return PtpResult(
                "failed", f"infeasible: even at {S_MIN:g} x the kinematic limits an effort "
                f"exceeds its limit (ratio {ratio:.4g}, {where}): the drives cannot carry the "
                "arm along this joint-space move", max_torque_ratio=ratio, limiting=where,
                evaluations=evaluations, wall_time_s=_time.perf_counter() - t0, **base)
        traj = ruckig_move(q_start, q_target, s * vel, s * acc, s * jerk, cycle, pos)
        cont = ruckig_move(q_start, q_target, s * vel, s * acc, s * jerk, None, pos)
    except CycleoptError as exc:
        return PtpResult("failed", str(exc), evaluations=evaluations,
                         wall_time_s=_time.perf_counter() - t0, **base)
    K = round(traj.duration / cycle)
    times = np.arange(K + 1) * cycle
    q, qd, qdd = sample_move(traj, times)
    q[-1], qd[-1], qdd[-1] = q_target, 0.0, 0.0
    q[0], qd[0], qdd[0] = q_start, 0.0, 0.0
    table = Trajectory(times, q, qd, qdd, robot.inverse_dynamics(q, qd, qdd), label="ptp")
    ver = verify_table(robot, table, cycle, start_q=q_start, target_q=q_target,
                       effort_scale=effort_scale, jerk_limit=s * jerk)
    status = "solved" if ver["ok"] else "failed"
    reason = "" if ver["ok"] else ("the ptp table failed row-by-row verification: "
                                   + "; ".join(ver["violations"][:3]))
    return PtpResult(status, reason, float(s), float(times[-1]), float(cont.duration),
                     max_torque_ratio=float(ratio), limiting=where, table=table,
                     verification={k: v for k, v in ver.items() if k != "violations"},
                     evaluations=evaluations, wall_time_s=_time.perf_counter() - t0, **base)
