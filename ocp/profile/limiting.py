"""What limits the cycle: the limits that bind on each row of a setpoint table.

A limit *binds* on a row when its ratio is within ``within`` (1 % by default) of 1:
``ratio >= 1 - within``. Ratios, per joint j and row k (time t_k, cycle c = t_1 - t_0):

- effort: |tau_kj| / tau_max_j(qd_kj), the limit of the row verification
  (``tables.effort_limits``: effort x effort_scale, or the torque-speed line where
  ``effort_at_max_velocity`` is set);
- velocity, acceleration: |qd_kj| / v_max_j, |qdd_kj| / a_max_j (the robot given is the one with
  the job's ``limits.*_scale`` applied, ``tables.robot_with_scaled_limits``);
- jerk: the finite difference of the acceleration column |qdd_k+1,j - qdd_kj| / c / J_j (the
  same jerk ``verify_table`` checks; it belongs to the span [t_k, t_k+1] between two rows);
- position: distance from the middle of the range over half the range,
  |q_kj - (lo_j + hi_j) / 2| / ((hi_j - lo_j) / 2): 1 on either limit;
- path (joint "gripper"): the gripper's distance from the law's path over the job's
  ``postprocess.path_tolerance``, when the caller gives the per-row distances.

Time share: row k stands for the span [t_k - c/2, t_k + c/2] clipped to [0, T] (a jerk value for
[t_k, t_k+1]); an interval of consecutive binding rows runs from the start of its first span to
the end of its last, and a limit's share is the length of its binding spans over T (or over a
segment's length, for ``segments``). Pure numpy: the caller gives the table and the limits.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ocp.profile.tables import effort_limits

WITHIN = 0.01          # a limit binds when its ratio is >= 1 - WITHIN
PATH_JOINT = "gripper"  # the "joint" of the law's path tolerance
QUANTITIES = ("effort", "velocity", "acceleration", "jerk", "position", "path")
#: The most binding intervals ``limiting`` lists (the longest; ``limiting_omitted`` counts the
#: rest): a 9600 s table's jerk bound on alternating rows made 1.38 million, a 200 MB
#: summary.json. A 16 s example table has 21.
MAX_INTERVALS = 1000


@dataclass
class RatioSeries:
    """One limit's ratios: joint, quantity, ratio (M,) and the time span (M,) of each value."""

    joint: str
    quantity: str
    ratio: np.ndarray
    start: np.ndarray
    end: np.ndarray


def _ratio(value: np.ndarray, limit) -> np.ndarray:
    """|value| / limit, 0 where the limit is infinite (no such limit) or not positive."""
    lim = np.broadcast_to(np.asarray(limit, float), value.shape)
    ok = np.isfinite(lim) & (lim > 0)
    return np.where(ok, np.abs(value) / np.where(ok, lim, 1.0), 0.0)


def row_spans(time: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(start, end) of the span each row stands for: half-way to its neighbours."""
    t = np.asarray(time, float)
    mid = 0.5 * (t[1:] + t[:-1])
    return np.concatenate([t[:1], mid]), np.concatenate([mid, t[-1:]])


def ratio_series(robot, time, position, velocity, acceleration, effort, *,
                 effort_scale: float = 1.0, jerk_limit=None, path_residual=None,
                 path_tolerance: float | None = None) -> list[RatioSeries]:
    """Every limit's ratio on every row (see the module docstring).

    robot : the Robot with the job's scaled limits (only ``limits`` and ``joint_names`` are
        read). time (K+1,) [s]; position, velocity, acceleration, effort (K+1, n), SI.
    jerk_limit : (n,) jerk limits, as verified (``SmoothResult.jerk_limit``); default the
        robot's (a joint without one has no jerk ratio).
    path_residual : (K+1,) [m] the gripper's distance from the law's path per row, with
        ``path_tolerance`` [m]; None for the free law.
    """
    t = np.asarray(time, float)
    qd = np.asarray(velocity, float)
    qdd = np.asarray(acceleration, float)
    lim = robot.limits
    start, end = row_spans(t)
    out = []

    def add(quantity, ratios, s, e):
        for j, name in enumerate(robot.joint_names):
            out.append(RatioSeries(name, quantity, ratios[:, j], s, e))

    add("effort", _ratio(np.asarray(effort, float), effort_limits(robot, qd, effort_scale)),
        start, end)
    add("velocity", _ratio(qd, lim.velocity[None, :]), start, end)
    add("acceleration", _ratio(qdd, lim.acceleration[None, :]), start, end)
    if t.size > 1:
        jl = lim.jerk if jerk_limit is None else np.asarray(jerk_limit, float)
        jerk = np.diff(qdd, axis=0) / np.diff(t)[:, None]
        add("jerk", _ratio(jerk, np.broadcast_to(jl, (robot.n_dof,))[None, :]), t[:-1], t[1:])
    lo, hi = np.asarray(lim.position_lower, float), np.asarray(lim.position_upper, float)
    half = 0.5 * (hi - lo)  # inf for a joint without a position limit: no ratio
    bounded = np.isfinite(half)
    centre = 0.5 * (np.where(bounded, lo, 0.0) + np.where(bounded, hi, 0.0))  # (no inf - inf)
    add("position", _ratio(np.asarray(position, float) - centre, half[None, :]),
        start, end)
    if path_residual is not None and path_tolerance:
        r = np.asarray(path_residual, float) / float(path_tolerance)
        out.append(RatioSeries(PATH_JOINT, "path", r, start, end))
    return out


def _runs(mask: np.ndarray) -> list[tuple[int, int]]:
    """(first, last) index of every run of True."""
    d = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    return list(zip(np.flatnonzero(d == 1), np.flatnonzero(d == -1) - 1))


def _covered(s: RatioSeries, mask: np.ndarray, t0: float, t1: float) -> float:
    """Length of the binding spans inside [t0, t1]."""
    lo = np.maximum(s.start[mask], t0)
    hi = np.minimum(s.end[mask], t1)
    return float(np.sum(np.maximum(hi - lo, 0.0)))


def binding_limits(series: list[RatioSeries], *, within: float = WITHIN,
                   segments=None) -> dict:
    """The binding intervals and shares of ``ratio_series``.

    Returns ``{"limiting": [{from_s, to_s, joint, quantity, ratio}], "limiting_share":
    {joint: {quantity: share}}, "limiting_closest": [{joint, quantity, ratio}]}`` (only limits
    that bind somewhere; share of the whole table, 0..1; ``ratio`` is the largest in the
    interval; ``limiting_closest`` the ``CLOSEST`` largest ratios of the table), and with
    ``segments`` (a list of (start_s, end_s)) also ``"segment_share"``: per segment ``{"start_s", "end_s", "share":
    {joint: {quantity: share of that segment}}, "closest": [{joint, quantity, ratio}]}``, the
    ``CLOSEST`` largest ratios reached in the segment (what comes nearest to binding where
    nothing binds within ``within``: a jerk-limited OCP keeps 3 % from the jerk limit).
    Intervals are sorted by start time; beyond MAX_INTERVALS only the longest are listed and
    ``"limiting_omitted"`` counts the others (the shares count every one).
    """
    if not series:
        return {"limiting": [], "limiting_share": {}, "limiting_closest": []}
    t0 = min(float(s.start[0]) for s in series if s.start.size)
    t1 = max(float(s.end[-1]) for s in series if s.end.size)
    total = t1 - t0
    intervals, share = [], {}
    segs = [(float(a), float(b)) for a, b in segments] if segments is not None else None
    seg_share = [{} for _ in segs] if segs is not None else None
    seg_peaks = [[] for _ in segs] if segs is not None else None
    table_peaks = []
    for s in series:
        if s.ratio.size:
            table_peaks.append((float(s.ratio.max()), s.joint, s.quantity))
        for i, (a, b) in enumerate(segs or []):
            inside = (s.end > a) & (s.start < b)
            if inside.any():
                seg_peaks[i].append((float(s.ratio[inside].max()), s.joint, s.quantity))
        mask = s.ratio >= 1.0 - within
        if not mask.any():
            continue
        for a, b in _runs(mask):
            intervals.append({"from_s": float(s.start[a]), "to_s": float(s.end[b]),
                              "joint": s.joint, "quantity": s.quantity,
                              "ratio": float(s.ratio[a:b + 1].max())})
        if total > 0:
            share.setdefault(s.joint, {})[s.quantity] = _covered(s, mask, t0, t1) / total
        for i, (a, b) in enumerate(segs or []):
            if b > a:
                v = _covered(s, mask, a, b) / (b - a)
                if v > 0:
                    seg_share[i].setdefault(s.joint, {})[s.quantity] = v
    omitted = max(0, len(intervals) - MAX_INTERVALS)
    if omitted:  # the longest, in time order; the shares stay those of every interval
        intervals = sorted(intervals, key=lambda r: r["from_s"] - r["to_s"])[:MAX_INTERVALS]
    intervals.sort(key=lambda r: (r["from_s"], r["joint"], r["quantity"]))
    out = {"limiting": intervals, "limiting_share": share,
           "limiting_closest": _closest(table_peaks)}
    if omitted:
        out["limiting_omitted"] = omitted
    if segs is not None:
        out["segment_share"] = [{"start_s": a, "end_s": b, "share": sh,
                                 "closest": _closest(peaks)}
                                for (a, b), sh, peaks in zip(segs, seg_share, seg_peaks)]
    return out


CLOSEST = 3  # the largest ratios a segment lists ("closest")


def _closest(peaks: list) -> list[dict]:
    peaks = sorted((p for p in peaks if p[0] > 0), key=lambda p: (-p[0], p[1], p[2]))
    return [{"joint": j, "quantity": q, "ratio": r} for r, j, q in peaks[:CLOSEST]]


def limiting(robot, traj, *, effort_scale: float = 1.0, jerk_limit=None, path_residual=None,
             path_tolerance: float | None = None, segments=None, within: float = WITHIN) -> dict:
    """``binding_limits(ratio_series(...))`` of a table (a ``Trajectory`` with efforts)."""
    if traj.effort is None:
        raise ValueError("limiting needs the table's effort column")
    series = ratio_series(robot, traj.time, traj.position, traj.velocity, traj.acceleration,
                          traj.effort, effort_scale=effort_scale, jerk_limit=jerk_limit,
                          path_residual=path_residual, path_tolerance=path_tolerance)
    return binding_limits(series, within=within, segments=segments)


def top_limits(share: dict, count: int = 3) -> list[tuple[str, str, float]]:
    """The ``count`` largest (joint, quantity, share), largest first."""
    flat = [(j, q, float(v)) for j, d in share.items() for q, v in d.items() if v > 0]
    flat.sort(key=lambda x: (-x[2], x[0], x[1]))
    return flat[:count]


def describe(share: dict, count: int = 3, closest=None) -> str:
    """'limited by q1 velocity 61 %, q3 effort 22 %' (or 'no limit binds within 1 %', with
    ``closest`` (``binding_limits``' list): '...; closest: q1 acceleration at 98.9 %')."""
    top = top_limits(share, count)
    if not top:
        near = "; closest: " + ", ".join(
            f"{c['joint']} {c['quantity']} at {100 * c['ratio']:.1f} %" for c in closest) \
            if closest else ""
        return f"no limit binds within {100 * WITHIN:g} %{near}"
    return "limited by " + ", ".join(f"{j} {q} {_percent(v)}" for j, q, v in top)


def _percent(share: float) -> str:
    """'61 %'; a share that rounds to 0 is '<1 %' (it binds, briefly)."""
    return f"{100 * share:.0f} %" if 100 * share >= 0.5 else "<1 %"


def distance_to_polyline(points, curve) -> np.ndarray:
    """Distance [m] of each point (M, 3) from the polyline through ``curve`` (P, 3), P >= 1."""
    p = np.asarray(points, float)
    c = np.asarray(curve, float)
    if c.shape[0] == 1:
        return np.linalg.norm(p - c[0], axis=1)
    best = np.full(p.shape[0], np.inf)
    for a, b in zip(c[:-1], c[1:]):
        d = b - a
        ll = float(d @ d)
        s = np.clip(((p - a) @ d) / ll, 0.0, 1.0) if ll > 0 else np.zeros(p.shape[0])
        best = np.minimum(best, np.linalg.norm(p - (a + np.outer(s, d)), axis=1))
    return best
