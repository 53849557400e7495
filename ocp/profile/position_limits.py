"""Keep a table's joints inside their position ranges where they ride a limit.

The OCP bounds the joint positions at its nodes only. Where a bound is active over a stretch
(the paper arm's q5 on its lower limit 0), the motion between the nodes dips past it by the
discretisation error: 33 um on 12 intervals, and the table that follows the OCP (sampled, or
Ruckig tracking it) dips with it, so it fails the row check (``tables.verify_table`` allows
1e-6 x the range). Slowing the motion down, the remedy for the other limits, leaves the path
and so the dip where it is.

``lift_off_limits`` moves such a joint back inside by a smooth bump: over each stretch where
it is past its limit the joint is shifted inward by the deepest dip, and the shift fades in
and out over up to ``RAMP_S`` on either side (where the joint is inside, so that a shift
inward keeps it there) with a smoothstep
whose first three derivatives vanish at its ends. The rows get the bump's position, velocity
and acceleration (so the columns stay consistent, and the jerk changes by the bump's third
derivative only), and the efforts are recomputed. Dips deeper than ``MAX_LIFT`` x the range
are left alone (they are no discretisation error: the row check reports them), and so is a
stretch that reaches the table's first or last row (its start and end are fixed).
"""

from __future__ import annotations

import numpy as np

from ocp.profile.trajectory import Trajectory

#: the deepest dip lifted, as a fraction of the joint's range
MAX_LIFT = 1e-3
#: the longest fade of a bump [s]; shorter where the table's ends or another bump are nearer
RAMP_S = 0.1
#: the shortest fade, in cycles (a shorter one would add too much jerk: the table is left)
MIN_RAMP_CYCLES = 4
#: the bump's height beyond the deepest dip, as a fraction of the range (rounding)
MARGIN = 1e-9
#: rows past a limit by less than this fraction of the range are not lifted (the row check
#: allows ten times as much, ``tables.verify_table``'s tol)
IGNORED = 1e-7
#: the most a bump may add to a joint's velocity, acceleration and jerk, as a fraction of its
#: limits (the OCP keeps 3 % from the jerk limit): the fade is made long enough. A 0.1 s fade
#: of a 3.5 mrad lift added 184 rad/s^3 to a UR10 elbow limited to 60, a breach no slowing
#: down removes (fuzzed: the via section's table was slowed 7362x before it gave up)
BUMP_SHARE = 0.02
#: max |S'|, |S''|, |S'''| of the smoothstep on [0, 1] (``_smoothstep``)
_PEAKS = (2.1875, 7.513188403792246, 52.5)


def _smoothstep(x: np.ndarray) -> tuple[np.ndarray, ...]:
    """S(x) = 35x^4 - 84x^5 + 70x^6 - 20x^7 on [0, 1] (0 -> 1, S', S'', S''' zero at both
    ends) and its first three derivatives."""
    x = np.clip(x, 0.0, 1.0)
    s = x**4 * (35 - 84 * x + 70 * x**2 - 20 * x**3)
    d1 = 140 * x**3 * (1 - x)**3
    d2 = 420 * x**2 * (1 - x)**2 * (1 - 2 * x)
    d3 = 840 * x * (1 - x) * (5 * x**2 - 5 * x + 1)
    return s, d1, d2, d3


def _stretches(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) row of every run of True."""
    edges = np.diff(np.concatenate([[0], mask.astype(int), [0]]))
    return list(zip(np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1))


def _shortest_fade(height: float, velocity: float, acceleration: float, jerk: float) -> float:
    """The shortest fade [s] over which a bump of ``height`` adds at most BUMP_SHARE of each
    finite limit to the joint's velocity, acceleration and jerk."""
    w = 0.0
    for order, (limit, peak) in enumerate(zip((velocity, acceleration, jerk), _PEAKS), 1):
        if np.isfinite(limit) and limit > 0:
            w = max(w, (height * peak / (BUMP_SHARE * limit)) ** (1.0 / order))
    return w


def _bump(t: np.ndarray, runs: list[tuple[int, int]], height: float, cycle: float,
          shortest: float = 0.0):
    """(b, b', b'') at the rows: ``height`` over each run, faded over the ramps (``RAMP_S``,
    or ``shortest`` where that is longer); None if a run reaches an end of the table or a ramp
    would be shorter than MIN_RAMP_CYCLES or ``shortest``."""
    b, db, ddb = (np.zeros_like(t) for _ in range(3))
    for k, (i0, i1) in enumerate(runs):
        left_room = t[i0] - (t[runs[k - 1][1]] if k else t[0])
        right_room = (t[runs[k + 1][0]] if k + 1 < len(runs) else t[-1]) - t[i1]
        w = min(max(RAMP_S, shortest), left_room / (2 if k else 1),
                right_room / (2 if k + 1 < len(runs) else 1))
        if i0 == 0 or i1 == t.size - 1 or w < max(MIN_RAMP_CYCLES * cycle, shortest):
            return None
        up, down = t < t[i0], t > t[i1]
        s, d1, d2, _ = _smoothstep((t - (t[i0] - w)) / w)
        r, e1, e2, _ = _smoothstep(((t[i1] + w) - t) / w)
        b += height * np.where(up, s, np.where(down, r, 1.0))
        db += height * np.where(up, d1 / w, np.where(down, -e1 / w, 0.0))
        ddb += height * np.where(up, d2 / w**2, np.where(down, e2 / w**2, 0.0))
    return b, db, ddb


#: rows past a limit by at most this fraction of the range are set onto it: round-off (a row
#: at rest on a limit at 0 came out as -5e-20), which a strict check q >= lower would refuse
ROUND_OFF = 1e-12


def _onto_limits(q: np.ndarray, lim) -> bool:
    """Set the positions past a limit by round-off (ROUND_OFF x the range) onto it, in place;
    whether any was."""
    lo = np.asarray(lim.position_lower, float)
    hi = np.asarray(lim.position_upper, float)
    span = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
    low = (q < lo) & (q >= lo - ROUND_OFF * span)
    high = (q > hi) & (q <= hi + ROUND_OFF * span)
    q[low] = np.broadcast_to(lo, q.shape)[low]
    q[high] = np.broadcast_to(hi, q.shape)[high]
    return bool(low.any() or high.any())


def lift_off_limits(robot, table: Trajectory, cycle: float) -> tuple[Trajectory, dict]:
    """The table with every joint that dips past a position limit by at most MAX_LIFT x its
    range lifted back inside (module docstring), and what was done: ``{joint name: lift}``
    ([rad] or [m]; empty if nothing was); rows past a limit by round-off are set onto it. The
    table itself if nothing was changed."""
    lim = robot.limits
    t = np.asarray(table.time, float)
    q = np.array(table.position, float)
    qd = np.array(table.velocity, float)
    qdd = np.array(table.acceleration, float)
    snapped = _onto_limits(q, lim)
    lifted = {}
    for j in range(q.shape[1]):
        lo, hi = float(lim.position_lower[j]), float(lim.position_upper[j])
        span = hi - lo
        if not (np.isfinite(span) and span > 0):
            continue
        for sign, bound in ((1.0, lo), (-1.0, hi)):
            inside = sign * (q[:, j] - bound)  # distance inside the range from this limit
            dip = -float(inside.min())
            if dip <= IGNORED * span or dip > MAX_LIFT * span:
                continue
            height = dip + MARGIN * span
            # outside these stretches the joint is inside, or past by less than a tenth of what
            # the row check allows (a joint that rides its limit from the start, at 0 or a
            # round-off past it): a lift >= 0 keeps it so
            shortest = _shortest_fade(height, float(lim.velocity[j]),
                                      float(lim.acceleration[j]), float(lim.jerk[j]))
            bump = _bump(t, _stretches(inside < -IGNORED * span), height, cycle, shortest)
            if bump is None:
                continue
            q[:, j] += sign * bump[0]
            qd[:, j] += sign * bump[1]
            qdd[:, j] += sign * bump[2]
            lifted[robot.joint_names[j]] = sign * height
    if not lifted:
        if snapped:  # (moved by at most 1e-12 of a range: the efforts stand)
            return Trajectory(t, q, qd, qdd, table.effort, label=table.label), {}
        return table, {}
    out = Trajectory(t, q, qd, qdd, robot.inverse_dynamics(q, qd, qdd), label=table.label)
    return out, lifted
