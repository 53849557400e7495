"""What limits the cycle (ocp.profile.limiting) on a move whose binding limits are known in
closed form.

One prismatic joint along x without gravity carries m = 10 kg with an effort limit F = 100 N
and a velocity limit v = 1 m/s: the fastest rest-to-rest move over d = 1 m accelerates at the
torque limit, a = F / m = 10 m/s^2, for t_a = v / a = 0.1 s, cruises at v for
t_c = d / v - t_a = 0.9 s, and decelerates at the torque limit (T = 1.1 s). The table is built
here analytically (positions, velocities, accelerations and efforts m qdd in closed form), not
by the pipeline. Expected shares (ratio >= 0.99 binds):

- effort: |tau| = F on both ramps: 2 t_a / T;
- velocity: |qd| = a t >= 0.99 v from 0.99 t_a on, until the same before the end of the
  cruise: (t_c + 2 * 0.01 t_a) / T;
- position (range [-0.2, 1.0], centre 0.4, half-range 0.6): |q - 0.4| >= 0.99 * 0.6, i.e.
  q >= 0.994, in the last sqrt(2 * 0.006 / a) s of the deceleration.
Each share is exact up to the row spans (one cycle c at each edge: tolerance 2 c / T).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest

from models.loader import robot_from_dict
from ocp.profile.limiting import binding_limits, describe, limiting, ratio_series
from ocp.profile.trajectory import Trajectory

M, F, V, D = 10.0, 100.0, 1.0, 1.0
A = F / M
TA = V / A
TC = D / V - TA
T = 2 * TA + TC
CYCLE = 1e-3
LO, HI = -0.2, 1.0


def slide_robot(acceleration=100.0, jerk=1e6):
    joint = {"name": "x", "type": "prismatic_x",
             "limits": {"position": [LO, HI], "velocity": V, "acceleration": acceleration,
                        "jerk": jerk, "effort": F},
             "link": {"mass": M}}
    return robot_from_dict({"name": "slide", "gravity": [0.0, 0.0, 0.0], "joints": [joint]},
                           "<slide>")


def trapezoid_table() -> Trajectory:
    """The torque-limited ramps and the velocity-limited cruise, sampled at CYCLE."""
    k = np.arange(round(T / CYCLE) + 1)
    t = k * CYCLE
    t1, t2 = TA, TA + TC
    ramp_up, cruise = t < t1 - 1e-12, (t >= t1 - 1e-12) & (t < t2 - 1e-12)
    td = np.clip(T - t, 0.0, None)
    q = np.where(ramp_up, 0.5 * A * t**2,
                 np.where(cruise, 0.5 * A * t1**2 + V * (t - t1), D - 0.5 * A * td**2))
    qd = np.where(ramp_up, A * t, np.where(cruise, V, A * td))
    qdd = np.where(ramp_up, A, np.where(cruise, 0.0, -A))
    qdd[-1] = 0.0  # at rest on the last row
    return Trajectory(t, q[:, None], qd[:, None], qdd[:, None], (M * qdd)[:, None])


def test_trapezoid_binding_limits_closed_form():
    robot = slide_robot()
    res = limiting(robot, trapezoid_table(), segments=[(0.0, T / 2), (T / 2, T)])
    share = res["limiting_share"]["x"]
    tol = 2 * CYCLE / T
    t_pos = math.sqrt(2 * (HI - (0.4 + 0.99 * 0.6)) / A)
    assert share["effort"] == pytest.approx(2 * TA / T, abs=tol)
    assert share["velocity"] == pytest.approx((TC + 2 * 0.01 * TA) / T, abs=tol)
    assert share["position"] == pytest.approx(t_pos / T, abs=tol)
    assert set(share) == {"effort", "velocity", "position"}  # acceleration, jerk far off
    by_q = {}
    for iv in res["limiting"]:
        by_q.setdefault(iv["quantity"], []).append(iv)
    eff = by_q["effort"]
    assert len(eff) == 2
    assert eff[0]["from_s"] == pytest.approx(0.0, abs=CYCLE)
    assert eff[0]["to_s"] == pytest.approx(TA, abs=CYCLE)
    assert eff[1]["from_s"] == pytest.approx(TA + TC, abs=CYCLE)
    assert eff[1]["to_s"] == pytest.approx(T, abs=CYCLE)
    assert all(iv["ratio"] == pytest.approx(1.0, rel=1e-12) for iv in eff)
    (vel,) = by_q["velocity"]
    assert vel["from_s"] == pytest.approx(0.99 * TA, abs=CYCLE)
    assert vel["to_s"] == pytest.approx(TA + TC + 0.01 * TA, abs=CYCLE)
    (pos,) = by_q["position"]
    assert pos["to_s"] == pytest.approx(T) and pos["from_s"] == pytest.approx(T - t_pos,
                                                                             abs=CYCLE)
    # per segment: the first half holds the first ramp and 0.45 s of cruise
    first, second = (s["share"]["x"] for s in res["segment_share"])
    half = T / 2
    assert first["effort"] == pytest.approx(TA / half, abs=2 * CYCLE / half)
    assert first["velocity"] == pytest.approx((half - 0.99 * TA) / half, abs=2 * CYCLE / half)
    assert "position" not in first
    assert second["position"] == pytest.approx(t_pos / half, abs=2 * CYCLE / half)
    assert describe(res["limiting_share"]).startswith(
        f"limited by x velocity {100 * (TC + 0.02 * TA) / T:.0f} %, x effort")


def test_acceleration_and_jerk_bind_when_their_limits_are_the_ramps():
    """With a_max = F / m the ramps bind in acceleration too; a jerk limit at the step
    (A / c, the finite difference at the ramp edges) binds on the 4 spans with a step."""
    robot = slide_robot(acceleration=A, jerk=A / CYCLE)
    series = ratio_series(robot, *(getattr(trapezoid_table(), k) for k in
                                   ("time", "position", "velocity", "acceleration", "effort")))
    res = binding_limits(series)
    share = res["limiting_share"]["x"]
    assert share["acceleration"] == pytest.approx(share["effort"], abs=1e-12)
    jerk = [iv for iv in res["limiting"] if iv["quantity"] == "jerk"]
    assert len(jerk) == 3  # up->cruise, cruise->down, down->rest (the first row starts at A)
    assert share["jerk"] == pytest.approx(3 * CYCLE / T, rel=1e-9)


def test_path_tolerance_and_no_limit():
    robot = slide_robot(acceleration=1e3)
    tab = trapezoid_table()
    res = limiting(robot, tab, path_residual=np.full(tab.time.size, 0.0005),
                   path_tolerance=0.0005)
    assert res["limiting_share"]["gripper"]["path"] == pytest.approx(1.0)
    calm = Trajectory(tab.time, 0.3 * np.ones_like(tab.position), 0 * tab.velocity,
                      0 * tab.acceleration, 0 * tab.effort)
    res = limiting(robot, calm)
    assert res["limiting"] == [] and res["limiting_share"] == {}
    # at rest at 0.3 in [-0.2, 1.0]: only the position ratio is not 0, |0.3 - 0.4| / 0.6
    (closest,) = res["limiting_closest"]
    assert (closest["joint"], closest["quantity"]) == ("x", "position")
    assert closest["ratio"] == pytest.approx(1 / 6, rel=1e-12)
    assert describe(res["limiting_share"]) == "no limit binds within 1 %"


def test_unbounded_joint_has_no_position_ratio_and_no_warning():
    """A continuous joint (position [-inf, inf]) has no position ratio, and no NaN arithmetic
    (a RuntimeWarning on the user's terminal) on the way; the bounded joint's ratio is
    |q - centre| / half-range."""
    bounded = {"name": "x", "type": "prismatic_x",
               "limits": {"position": [LO, HI], "velocity": V, "effort": F}, "link": {"mass": M}}
    free = {"name": "r", "type": "revolute_z",
            "limits": {"position": [-math.inf, math.inf], "velocity": V, "effort": F},
            "link": {"mass": M}}
    robot = robot_from_dict({"name": "two", "gravity": [0.0, 0.0, 0.0],
                             "joints": [bounded, free]}, "<two>")
    t = np.array([0.0, 0.1, 0.2])
    q = np.array([[0.0, 5.0], [0.5, 7.0], [1.0, 9.0]])
    zero = np.zeros_like(q)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        series = ratio_series(robot, t, q, zero, zero, zero)
    pos = {s.joint: s.ratio for s in series if s.quantity == "position"}
    np.testing.assert_allclose(pos["x"], np.abs(q[:, 0] - 0.4) / 0.6)
    np.testing.assert_array_equal(pos["r"], 0.0)


def relaxed_slide():
    """The slide with 5 % more speed, twice the effort and acceleration and a wide range: the
    trapezoid binds nothing within 1 %."""
    joint = {"name": "x", "type": "prismatic_x",
             "limits": {"position": [-10.0, 10.0], "velocity": V / 0.95, "acceleration": 2 * A,
                        "jerk": 1e9, "effort": 2 * F},
             "link": {"mass": M}}
    return robot_from_dict({"name": "slide", "gravity": [0.0, 0.0, 0.0], "joints": [joint]},
                           "<slide>")


def test_a_segment_where_nothing_binds_lists_what_comes_closest():
    """The trapezoid on a slide with 5 % more speed, twice the effort and acceleration and a
    wide range: nothing binds within 1 %; the segment's closest limits are the cruise at
    V / (V / 0.95) = 95 %, then the ramps at F / 2F = A / 2A = 50 % (closed form)."""
    robot = relaxed_slide()
    res = limiting(robot, trapezoid_table(), segments=[(0.0, T)])
    (seg,) = res["segment_share"]
    assert seg["share"] == {} and res["limiting_share"] == {}
    got = [(c["quantity"], c["ratio"]) for c in seg["closest"]]
    assert got[0][0] == "velocity" and got[0][1] == pytest.approx(0.95, rel=1e-12)
    assert {q for q, _ in got[1:]} == {"acceleration", "effort"}
    assert all(r == pytest.approx(0.5, rel=1e-12) for _, r in got[1:])
    assert describe(seg["share"], closest=seg["closest"]) == (
        "no limit binds within 1 %; closest: x velocity at 95.0 %, x acceleration at 50.0 %, "
        "x effort at 50.0 %")


def test_a_brief_binding_is_less_than_one_percent_not_zero():
    share = {"q1": {"acceleration": 0.004}, "q2": {"velocity": 0.61}}
    assert describe(share) == "limited by q2 velocity 61 %, q1 acceleration <1 %"


def test_the_whole_table_lists_its_closest_limits_too():
    """The same relaxed slide: the table's ``limiting_closest`` is the cruise at 95 % first,
    and the CLI/report sentence says so where nothing binds."""
    robot = relaxed_slide()
    res = limiting(robot, trapezoid_table())
    first = res["limiting_closest"][0]
    assert (first["joint"], first["quantity"]) == ("x", "velocity")
    assert first["ratio"] == pytest.approx(0.95, rel=1e-12)
    assert describe(res["limiting_share"], closest=res["limiting_closest"]).startswith(
        "no limit binds within 1 %; closest: x velocity at 95.0 %")


def test_a_flood_of_binding_intervals_lists_the_longest():
    """(A 9600 s table made 1.38 million intervals, a 200 MB summary.) Beyond MAX_INTERVALS
    ``limiting`` lists only the longest, in time order, ``limiting_omitted`` counts the rest,
    and the shares count every row: here 3000 single-row intervals (every other row binds,
    1 % of the table) plus 1000 three-row ones, on a table of 12 000 rows of 1 ms."""
    from ocp.profile.limiting import MAX_INTERVALS, RatioSeries

    n = 12000
    t = np.arange(n) * 1e-3
    ratio = np.zeros(n)
    ratio[0:6000:2] = 1.0                              # 3000 intervals of one row
    for k in range(1000):                              # 1000 of three rows, from row 6000 on
        ratio[6000 + 6 * k:6000 + 6 * k + 3] = 1.0
    start, end = t - 0.5e-3, t + 0.5e-3
    start[0], end[-1] = t[0], t[-1]
    res = binding_limits([RatioSeries("q1", "jerk", ratio, start, end)])
    assert MAX_INTERVALS == 1000
    assert res["limiting_omitted"] == 3000
    kept = res["limiting"]
    assert len(kept) == 1000 and all(r["to_s"] - r["from_s"] > 2.5e-3 for r in kept)
    assert [r["from_s"] for r in kept] == sorted(r["from_s"] for r in kept)
    binding_time = 1.0e-3 * (3000 - 0.5) + 3.0e-3 * 1000  # (row 0 spans half a cycle)
    assert res["limiting_share"]["q1"]["jerk"] == pytest.approx(binding_time / t[-1], rel=1e-9)
    # under the cap: every interval, no count
    few = binding_limits([RatioSeries("q1", "jerk", ratio[:200], start[:200], end[:200])])
    assert len(few["limiting"]) == 100 and "limiting_omitted" not in few
