"""Row-by-row verification of a setpoint table (the last gate before anything is written).

A table is a ``Trajectory`` sampled at t_k = k * cycle, k = 0..K (rows), n joints. Every row and
every pair of neighbouring rows is checked; nothing is interpolated. Notation: c = cycle,
J_j = jerk limit of joint j (``jerk_limits``: the robot's, or for a joint without one the
default that ``smooth`` gives Ruckig, stated in its result).

Checks (``tol`` is the relative tolerance on every ratio, 1e-6 by default):

- time: t_k == k * c to within 2 ulp (``np.arange(K + 1) * cycle``);
- positions inside [lower, upper] (violation allowed: tol * range);
- |velocity| <= v_max, |acceleration| <= a_max, jerk |a_k+1 - a_k| / c <= J_max;
- efforts: tau = robot.inverse_dynamics(q, qd, qdd) recomputed on every row, and the table's own
  effort column, both <= effort * effort_scale, or the torque-speed line
  tau_max - (tau_max - tau_at_vmax) |qd| / v_max where ``effort_at_max_velocity`` is set (both
  ends scaled by effort_scale); the column must equal the recomputed efforts to tol * limit;
- first and last rows at rest (|velocity|, |acceleration| <= REST_TOL * limit);
- start and target reached: gripper within ENDPOINT_TOL_M, joints within JOINT_TOL;
- columns consistent. For any motion whose acceleration is continuous with slope <= J (a
  jerk-limited motion), the trapezoid rule bounds
      |(p_k+1 - p_k) / c - (v_k + v_k+1) / 2| <= J c^2 / 12     (v has a J-Lipschitz slope)
      |(v_k+1 - v_k) / c - (a_k + a_k+1) / 2| <= J c / 4        (a is J-Lipschitz)
  hold exactly; the table must satisfy them (plus a rounding allowance of 64 ulp of the
  operands). ``*_consistency_ratio`` is the largest error / bound.

Returns a dict of figures named as in DESIGN.md ("verification" of summary.json), ``ok`` and
``violations`` (one line per finding: quantity, joint, row, time, value, limit; at most
MAX_LINES_PER_CHECK lines per check plus a count of the rest).
"""

from __future__ import annotations

import dataclasses
from types import SimpleNamespace

import numpy as np

from models.errors import ConfigError
from models.robot import Robot

from ocp.profile.trajectory import Trajectory

#: The most rows a setpoint table may have: an hour at a 4 ms cycle (~150 MB of CSV). A longer
#: motion or dwell is refused before its rows are made (README: Input limits).
MAX_TABLE_ROWS = 1_000_000


def table_rows_problem(duration: float, cycle: float) -> str | None:
    """Why ``duration`` [s] at ``cycle`` [s] is too long a setpoint table (more than
    MAX_TABLE_ROWS rows), or None."""
    rows = duration / cycle
    if rows <= MAX_TABLE_ROWS:
        return None
    return (f"{duration:.6g} s at postprocess.cycle {cycle:g} s is {rows:.3g} rows of the "
            f"setpoint table, more than {MAX_TABLE_ROWS:,} (README: Input limits): raise "
            "postprocess.cycle or shorten it")


ENDPOINT_TOL_M = 1e-4       # start/target at the gripper [m] (0.1 mm)
JOINT_TOL = 1e-8            # start/target joint-wise [rad or m]
REST_TOL = 1e-9             # first/last row velocity and acceleration, relative to the limit
MAX_LINES_PER_CHECK = 5
DEFAULT_JERK_PER_ACCELERATION = 50.0   # [1/s]: jerk used where a joint has none (a / J = 20 ms)
DEFAULT_JERK_NO_ACCELERATION = 1e4     # [1/s^2] x velocity limit, if neither is set
_EPS = np.finfo(float).eps


def clamp_to_limits(robot: Robot, traj: Trajectory, tol: float = 1e-6) -> Trajectory:
    """The table with every |velocity| and |acceleration| that lies beyond its limit by at most
    the verification tolerance (``tol`` x limit) set onto the limit, and the efforts
    recomputed; values further out are left for ``verify_table`` to report. The changes are
    far inside the column-consistency bounds (J c^2 / 12, J c / 4). Positions are not clamped:
    moving one row by even 1e-6 rad breaks |(p[k+1] - p[k]) / c - mean(v)| <= J c^2 / 12 (a
    few 1e-5 rad/s at a 4 ms cycle), so a position may exceed its limit by up to ``tol`` x
    range, as ``verify_table`` allows."""
    lim = robot.limits
    cols = []
    for arr, limit in ((traj.velocity, lim.velocity), (traj.acceleration, lim.acceleration)):
        a = np.array(arr, dtype=float)
        lv = np.broadcast_to(np.asarray(limit, float)[None, :], a.shape)
        near = np.isfinite(lv) & (np.abs(a) > lv) & (np.abs(a) <= lv * (1 + tol))
        a[near] = np.sign(a[near]) * lv[near]
        cols.append(a)
    if np.array_equal(cols[0], traj.velocity) and np.array_equal(cols[1], traj.acceleration):
        return traj
    eff = np.reshape(robot.inverse_dynamics(traj.position, cols[0], cols[1]),
                     traj.position.shape)
    return dataclasses.replace(traj, velocity=cols[0], acceleration=cols[1], effort=eff)


class _Findings:
    def __init__(self, robot: Robot, time: np.ndarray):
        self.robot = robot
        self.time = time
        self.lines: list[str] = []

    def add(self, what: str, mask: np.ndarray, value: np.ndarray, limit, unit_of, rel="exceeds",
            row_offset: int = 0, score: np.ndarray | None = None) -> None:
        """One line per (row, joint) where ``mask`` (R, n) holds, worst first."""
        rows, cols = np.nonzero(mask)
        if rows.size == 0:
            return
        sc = score if score is not None else np.abs(value)
        order = np.argsort(-sc[rows, cols], kind="stable")
        lim = np.broadcast_to(np.asarray(limit, float), mask.shape)
        for idx in order[:MAX_LINES_PER_CHECK]:
            r, j = int(rows[idx]), int(cols[idx])
            row = r + row_offset
            self.lines.append(
                f"{what} of joint {self.robot.joint_names[j]} at row {row} "
                f"(t = {self.time[min(row, self.time.size - 1)]:.6f} s) = {value[r, j]:.9g} "
                f"{unit_of(j)} {rel} {lim[r, j]:.9g}")
        if rows.size > MAX_LINES_PER_CHECK:
            self.lines.append(f"{what}: {rows.size - MAX_LINES_PER_CHECK} more (row, joint) "
                              "pairs")


def _safe_ratio(num: np.ndarray, den) -> np.ndarray:
    den = np.broadcast_to(np.asarray(den, float), num.shape)
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(np.isinf(den), 0.0, np.abs(num) / den)
    r = np.where(den <= 0, np.where(np.abs(num) > 0, np.inf, 0.0), r)
    return r


def effort_limits(robot: Robot, velocity: np.ndarray, effort_scale: float = 1.0) -> np.ndarray:
    """Effort limit at each row (R, n): effort * scale, or the torque-speed line where set."""
    lim = robot.limits
    tmax = np.asarray(lim.effort, float) * effort_scale
    tv = np.asarray(lim.effort_at_max_velocity, float) * effort_scale
    k = np.where(np.isfinite(tv), (tmax - np.nan_to_num(tv)) / lim.velocity, 0.0)
    return tmax[None, :] - k[None, :] * np.abs(velocity)


def robot_with_scaled_limits(robot: Robot, *, velocity: float = 1.0, acceleration: float = 1.0,
                             jerk: float = 1.0) -> Robot:
    """A copy of ``robot`` with velocity, acceleration and jerk limits multiplied (job keys
    limits.velocity_scale etc.), for retime, smooth and verify_table alike. The dynamics
    (CasADi Functions, cached) are shared: they do not depend on the limits. Effort limits are
    scaled by the ``effort_scale`` argument of each stage instead."""
    for name, v in (("velocity", velocity), ("acceleration", acceleration), ("jerk", jerk)):
        if not (np.isfinite(v) and v > 0):
            raise ConfigError(f"limits.{name}_scale = {v}, must be > 0")
    lim = robot.limits
    new = dataclasses.replace(lim, velocity=lim.velocity * velocity,
                              acceleration=lim.acceleration * acceleration,
                              jerk=lim.jerk * jerk)
    out = dataclasses.replace(robot, limits=new)
    out._wrapped = robot._wrapped
    return out


def jerk_limits(robot: Robot, default_jerk=None) -> tuple[np.ndarray, list[str]]:
    """Jerk limits for Ruckig and the names of joints that got a default."""
    lim = robot.limits
    jerk = np.asarray(lim.jerk, float).copy()
    missing = ~np.isfinite(jerk)
    if default_jerk is not None:
        dflt = np.broadcast_to(np.asarray(default_jerk, float), jerk.shape)
    else:
        dflt = np.where(np.isfinite(lim.acceleration),
                        DEFAULT_JERK_PER_ACCELERATION * lim.acceleration,
                        DEFAULT_JERK_NO_ACCELERATION * lim.velocity)
    jerk[missing] = dflt[missing]
    return jerk, [robot.joint_names[j] for j in np.flatnonzero(missing)]


def verify_table(robot: Robot, traj: Trajectory, cycle: float, *, start_q, target_q,
                 effort_scale: float = 1.0, tol: float = 1e-6, jerk_limit=None,
                 effort_robots=None) -> dict:
    """Check every row of a setpoint table; see the module docstring for the checks.

    Parameters
    ----------
    traj : the table; ``time`` (K+1,), position/velocity/acceleration (K+1, n), ``effort``
        (K+1, n) or None (then only the recomputed efforts are checked).
    cycle : controller cycle [s].
    start_q, target_q : (n,) joint positions the table must start and end at.
    jerk_limit : (n,) jerk limits to check against; default ``jerk_limits(robot)``: the robot's,
        and for joints without one the default that ``smooth`` uses (so max_jerk_ratio of such
        a joint is relative to that default).
    effort_robots : [(rows, robot), ...]: recompute the efforts of those rows with that robot
        (a work cycle: each move's payload); other rows use ``robot``.
    """
    lim = robot.limits
    n = robot.n_dof
    jerk_lim = jerk_limits(robot)[0] if jerk_limit is None else \
        np.broadcast_to(np.asarray(jerk_limit, float), (n,))
    t = np.asarray(traj.time, float)
    q = np.asarray(traj.position, float)
    qd = np.asarray(traj.velocity, float)
    qdd = np.asarray(traj.acceleration, float)
    rows = t.size
    unit = robot.unit
    vunit = lambda j: f"{unit(j)}/s"
    aunit = lambda j: f"{unit(j)}/s^2"
    junit = lambda j: f"{unit(j)}/s^3"
    f = _Findings(robot, t)
    out: dict = {"rows": int(rows), "cycle_s": float(cycle), "effort_scale": float(effort_scale),
                 "tolerance": float(tol)}

    if q.shape != (rows, n) or qd.shape != (rows, n) or qdd.shape != (rows, n):
        f.lines.append(f"table shape: positions {q.shape}, velocities {qd.shape}, "
                       f"accelerations {qdd.shape}, expected ({rows}, {n})")
        out.update(ok=False, violations=f.lines)
        return out
    if not (np.isfinite(cycle) and cycle > 0):
        f.lines.append(f"cycle = {cycle}, must be > 0")
    finite = np.isfinite(q) & np.isfinite(qd) & np.isfinite(qdd)
    if traj.effort is not None:
        finite &= np.isfinite(np.asarray(traj.effort, float))
    if not finite.all():
        r = int(np.argwhere(~finite.all(axis=1))[0, 0])
        f.lines.append(f"non-finite value in row {r} (t = {t[r]:.6f} s); "
                       f"{int((~finite).any(axis=1).sum())} rows affected")
        out.update(ok=False, violations=f.lines)
        return out

    s = SimpleNamespace(robot=robot, lim=lim, n=n, t=t, q=q, qd=qd, qdd=qdd, rows=rows,
                        cycle=cycle, tol=tol, f=f, out=out, unit=unit, vunit=vunit,
                        aunit=aunit, junit=junit, jerk_lim=jerk_lim, traj=traj,
                        effort_scale=effort_scale, effort_robots=effort_robots,
                        start_q=start_q, target_q=target_q, jerk=None)
    for check in (_check_time, _check_positions, _check_kinematics, _check_efforts,
                  _check_rest, _check_ends, _check_consistency):
        check(s)

    out["ok"] = not f.lines
    out["violations"] = f.lines
    return out


def _check_time(s) -> None:
    """Rows at exactly k * cycle."""
    t, rows, cycle, f, out = s.t, s.rows, s.cycle, s.f, s.out
    k_cycle = np.arange(rows) * float(cycle)
    dt_err = np.abs(t - k_cycle)
    out["time_error_s"] = float(dt_err.max()) if rows else 0.0
    bad_t = dt_err > 2.0 * np.spacing(np.maximum(np.abs(k_cycle), cycle))
    if bad_t.any():
        for r in np.flatnonzero(bad_t)[:MAX_LINES_PER_CHECK]:
            f.lines.append(f"time at row {r} = {t[r]!r} s, expected k * cycle = {k_cycle[r]!r} s "
                           f"(off by {t[r] - k_cycle[r]:.3g} s)")
        if bad_t.sum() > MAX_LINES_PER_CHECK:
            f.lines.append(f"time: {int(bad_t.sum()) - MAX_LINES_PER_CHECK} more rows off")


def _check_positions(s) -> None:
    """Positions within their limits (tol x range)."""
    lim, q, tol, f, out, unit = s.lim, s.q, s.tol, s.f, s.out, s.unit
    lo, hi = lim.position_lower, lim.position_upper
    over = np.maximum(q - hi[None, :], 0.0)
    under = np.maximum(lo[None, :] - q, 0.0)
    viol = np.maximum(over, under)
    out["max_position_violation"] = float(viol.max())
    allowed = tol * (hi - lo)[None, :]
    f.add("position", over > allowed, q, np.broadcast_to(hi, q.shape), unit, "above upper limit",
          score=over)
    f.add("position", under > allowed, q, np.broadcast_to(lo, q.shape), unit,
          "below lower limit", score=under)


def _check_kinematics(s) -> None:
    """Velocity, acceleration and jerk (finite difference / cycle) within their limits."""
    lim, n, qd, qdd, rows, cycle = s.lim, s.n, s.qd, s.qdd, s.rows, s.cycle
    tol, f, out, vunit, aunit, junit = s.tol, s.f, s.out, s.vunit, s.aunit, s.junit
    jerk_lim = s.jerk_lim
    r_vel = _safe_ratio(qd, lim.velocity[None, :])
    out["max_velocity_ratio"] = float(r_vel.max())
    f.add("|velocity|", r_vel > 1 + tol, qd, lim.velocity[None, :], vunit, score=r_vel)
    r_acc = _safe_ratio(qdd, lim.acceleration[None, :])
    out["max_acceleration_ratio"] = float(r_acc.max())
    f.add("|acceleration|", r_acc > 1 + tol, qdd, lim.acceleration[None, :], aunit, score=r_acc)
    jerk = np.diff(qdd, axis=0) / cycle if rows > 1 else np.zeros((0, n))
    r_jerk = _safe_ratio(jerk, jerk_lim[None, :])
    out["max_jerk_ratio"] = float(r_jerk.max()) if rows > 1 else 0.0
    out["max_jerk"] = (np.abs(jerk).max(axis=0) if rows > 1 else np.zeros(n)).tolist()
    f.add("|jerk| (finite difference of acceleration / cycle)", r_jerk > 1 + tol, jerk,
          jerk_lim[None, :], junit, row_offset=1, score=r_jerk)
    s.jerk = jerk


def _check_efforts(s) -> None:
    """Efforts by inverse dynamics (each row with its robot) and the effort column within the
    limits; the column equals inverse dynamics."""
    robot, lim, n, q, qd = s.robot, s.lim, s.n, s.q, s.qd
    qdd, rows, tol, f, out = s.qdd, s.rows, s.tol, s.f, s.out
    traj, effort_scale, effort_robots = s.traj, s.effort_scale, s.effort_robots
    tau = np.reshape(robot.inverse_dynamics(q, qd, qdd), (rows, n))
    for idx, other in effort_robots or ():
        if len(idx):
            tau[idx] = np.reshape(other.inverse_dynamics(q[idx], qd[idx], qdd[idx]),
                                  (len(idx), n))
    tlim = effort_limits(robot, qd, effort_scale)
    r_tau = _safe_ratio(tau, tlim)
    out["max_torque_ratio_recomputed"] = float(r_tau.max())
    f.add("|effort| by inverse dynamics", r_tau > 1 + tol, tau, tlim, robot.effort_unit,
          score=r_tau)
    max_ratio = r_tau.max()
    if traj.effort is not None:
        eff = np.asarray(traj.effort, float)
        r_col = _safe_ratio(eff, tlim)
        max_ratio = max(max_ratio, r_col.max())
        f.add("|effort| column", r_col > 1 + tol, eff, tlim, robot.effort_unit, score=r_col)
        scale = np.asarray(lim.effort, float)[None, :] * effort_scale
        col_err = np.abs(eff - tau) / scale
        out["max_effort_column_error"] = float(col_err.max())
        f.add("effort column", col_err > tol, eff, tau, robot.effort_unit,
              "differs from inverse dynamics", score=col_err)
    out["max_torque_ratio"] = float(max_ratio)


def _check_rest(s) -> None:
    """At rest (velocity and acceleration zero) in the first and last rows."""
    robot, lim, n, t, qd = s.robot, s.lim, s.n, s.t, s.qd
    qdd, rows, f, out, vunit, aunit = s.qdd, s.rows, s.f, s.out, s.vunit, s.aunit
    acc_scale = np.where(np.isfinite(lim.acceleration), lim.acceleration, 1.0)
    for label, r in (("first", 0), ("last", rows - 1)):
        v_err = np.abs(qd[r]) / lim.velocity
        a_err = np.abs(qdd[r]) / acc_scale
        out[f"{'start' if r == 0 else 'end'}_rest_error"] = float(max(v_err.max(), a_err.max()))
        for j in range(n):
            if v_err[j] > REST_TOL:
                f.lines.append(f"{label} row {r} (t = {t[r]:.6f} s) not at rest: velocity of joint "
                               f"{robot.joint_names[j]} = {qd[r, j]:.9g} {vunit(j)}, must be 0")
            if a_err[j] > REST_TOL:
                f.lines.append(f"{label} row {r} (t = {t[r]:.6f} s) not at rest: acceleration of "
                               f"joint {robot.joint_names[j]} = {qdd[r, j]:.9g} {aunit(j)}, "
                               "must be 0")


def _check_ends(s) -> None:
    """The first and last rows at the start and target joints (and gripper points)."""
    robot, q, rows, f, out, unit = s.robot, s.q, s.rows, s.f, s.out, s.unit
    start_q, target_q = s.start_q, s.target_q
    start_q = np.asarray(start_q, float)
    target_q = np.asarray(target_q, float)
    ends = robot.tool_position(np.vstack([q[0], q[-1], start_q, target_q]))
    out["start_error_m"] = float(np.linalg.norm(ends[0] - ends[2]))
    out["target_error_m"] = float(np.linalg.norm(ends[1] - ends[3]))
    out["start_joint_error"] = float(np.max(np.abs(q[0] - start_q)))
    out["target_joint_error"] = float(np.max(np.abs(q[-1] - target_q)))
    for label, key in (("start", "start"), ("target", "target")):
        if out[f"{key}_error_m"] > ENDPOINT_TOL_M:
            f.lines.append(f"{label} not reached: gripper {out[f'{key}_error_m'] * 1e3:.6g} mm "
                           f"from the {label} position, limit {ENDPOINT_TOL_M * 1e3:g} mm")
        ref = start_q if key == "start" else target_q
        row = q[0] if key == "start" else q[-1]
        for j in np.flatnonzero(np.abs(row - ref) > JOINT_TOL):
            f.lines.append(f"{label} not reached: joint {robot.joint_names[j]} at row "
                           f"{0 if key == 'start' else rows - 1} = {row[j]!r} {unit(j)}, "
                           f"expected {ref[j]!r} (tolerance {JOINT_TOL:g})")


def _check_consistency(s) -> None:
    """The velocity and acceleration columns consistent with the position and velocity
    differences (within the jerk bounds)."""
    q, qd, qdd, rows, cycle = s.q, s.qd, s.qdd, s.rows, s.cycle
    tol, f, out, vunit, aunit = s.tol, s.f, s.out, s.vunit, s.aunit
    jerk, jerk_lim = s.jerk, s.jerk_lim
    if rows > 1:
        j_obs = np.abs(jerk).max(axis=0)
        j_eff = np.where(np.isfinite(jerk_lim), jerk_lim, j_obs)
        c = float(cycle)
        ev = (q[1:] - q[:-1]) / c - 0.5 * (qd[1:] + qd[:-1])
        round_v = 64 * _EPS * (np.maximum(np.abs(q[1:]), np.abs(q[:-1])) / c
                               + np.maximum(np.abs(qd[1:]), np.abs(qd[:-1])))
        bound_v = j_eff[None, :] * c**2 / 12.0 + round_v
        ea = (qd[1:] - qd[:-1]) / c - 0.5 * (qdd[1:] + qdd[:-1])
        round_a = 64 * _EPS * (np.maximum(np.abs(qd[1:]), np.abs(qd[:-1])) / c
                               + np.maximum(np.abs(qdd[1:]), np.abs(qdd[:-1])))
        bound_a = j_eff[None, :] * c / 4.0 + round_a
        rv = np.abs(ev) / bound_v
        ra = np.abs(ea) / bound_a
        out["velocity_consistency_error"] = float(np.abs(ev).max())
        out["velocity_consistency_ratio"] = float(rv.max())
        out["acceleration_consistency_error"] = float(np.abs(ea).max())
        out["acceleration_consistency_ratio"] = float(ra.max())
        f.add("velocity column vs position differences: (p[k+1]-p[k])/cycle - mean(v)",
              rv > 1 + tol, ev, bound_v, vunit, "exceeds the jerk bound J cycle^2/12 =",
              row_offset=1, score=rv)
        f.add("acceleration column vs velocity differences: (v[k+1]-v[k])/cycle - mean(a)",
              ra > 1 + tol, ea, bound_a, aunit, "exceeds the jerk bound J cycle/4 =",
              row_offset=1, score=ra)
    else:
        out.update(velocity_consistency_error=0.0, velocity_consistency_ratio=0.0,
                   acceleration_consistency_error=0.0, acceleration_consistency_ratio=0.0)


