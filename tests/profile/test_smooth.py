"""ocp.profile.smooth: Ruckig tables at the controller cycle, every row verified.

Why the smoothed motion cannot be faster than TOPP-RA: TOPP-RA gives the minimum time along a
path under the torque, velocity and acceleration limits; any jerk-limited motion along the same
path that keeps the same limits is one more feasible timing of that path, so it takes at least
as long. The smoothed path is the TOPP-RA path up to the filter's corner cutting (a few mm), so
we allow one cycle of slack for the rounding of the end time to the cycle grid.
"""

from __future__ import annotations

import numpy as np
import pytest

from models import ConfigError, SolveError, load_robot
from ocp.profile.retime import retime
from ocp.profile.smooth import executable_profile, smooth
from ocp.profile.tables import verify_table
from ocp.profile.trajectory import Trajectory

from .test_retime import PAPER_Q0, ROBOTS, _single_joint, rest_to_rest, robot_file

CYCLE = 0.004
RATIO_TOL = 1e-6
TRACKING_ABS = 1e-4      # Ruckig vs the FIR reference at the same time [rad or m]

CASES = [("paper_6dof", 1.0, 1), ("paper_6dof", 0.45, 2), ("puma560", 1.0, 2),
         ("puma560", 0.35, 3)]


@pytest.mark.parametrize("name,effort_scale,seed", CASES)
def test_executable_profile_verifies_every_row(name, effort_scale, seed):
    robot = load_robot(ROBOTS / f"{name}.yaml")
    ref = rest_to_rest(robot, seed)
    prof = executable_profile(robot, ref, CYCLE, effort_scale=effort_scale)
    msg = f"{name} effort_scale {effort_scale} seed {seed}: {prof.attempts}"
    assert prof.ok, msg
    sm = prof.smoothed
    tab = sm.trajectory
    # an independent run of the checker on the returned table (not smooth's own report)
    rep = verify_table(robot, tab, CYCLE, start_q=ref.position[0], target_q=ref.position[-1],
                       effort_scale=effort_scale)
    assert rep["ok"], msg + str(rep["violations"])
    for key in ("max_torque_ratio", "max_velocity_ratio", "max_acceleration_ratio",
                "max_jerk_ratio"):
        assert rep[key] <= 1 + RATIO_TOL, msg
    assert np.array_equal(tab.time, np.arange(tab.time.size) * CYCLE), msg
    assert np.array_equal(tab.position[-1], ref.position[-1]), msg
    assert np.array_equal(tab.position[0], ref.position[0]), msg
    # no faster than TOPP-RA at the full limits along the same path (module docstring)
    fastest = retime(robot, ref, effort_scale=effort_scale).duration
    assert sm.duration >= fastest - CYCLE, msg
    assert sm.overhead_s == pytest.approx(sm.duration - prof.retimed.duration)
    assert sm.tracking_error <= TRACKING_ABS, msg
    assert np.isfinite(sm.max_gripper_deviation_mm) and sm.max_joint_deviation.shape == (6,)


def test_fir_reference_beats_raw_tracking():
    """Ruckig chasing the raw TOPP-RA output lags at every jump of acceleration; the FIR
    reference is jerk-feasible. Both keep Ruckig's kinematic limits."""
    robot = load_robot(ROBOTS / "paper_6dof.yaml")
    rr = retime(robot, rest_to_rest(robot, 1))
    fir = smooth(robot, rr.trajectory, CYCLE)
    raw = smooth(robot, rr.trajectory, CYCLE, prefilter="none")
    for res in (fir, raw):
        v = res.verification
        assert max(v["max_velocity_ratio"], v["max_acceleration_ratio"],
                   v["max_jerk_ratio"]) <= 1 + RATIO_TOL
    assert fir.overhead_s < raw.overhead_s
    assert fir.max_gripper_deviation_mm < raw.max_gripper_deviation_mm
    assert fir.window_s <= fir.overhead_s < fir.window_s + 2 * CYCLE


def test_single_joint_overhead_is_the_filter_window():
    """One joint, bang-bang TOPP-RA profile (+a, -a): the jump of 2a needs w = 2a / J
    (divided by JERK_MARGIN), and the table lasts T + w rounded up to the cycle."""
    from ocp.profile.smooth import JERK_MARGIN

    robot = load_robot(ROBOTS / "paper_6dof.yaml")
    rr = retime(robot, _single_joint(robot, PAPER_Q0, 0, 0.3), effort_scale=1e3)
    res = smooth(robot, rr.trajectory, CYCLE)
    a, j = robot.limits.acceleration[0], robot.limits.jerk[0]
    assert res.window_s == pytest.approx(2 * a / (JERK_MARGIN * j), rel=2e-3)
    assert rr.duration + res.window_s <= res.duration < rr.duration + res.window_s + 2 * CYCLE
    assert res.ok


def test_limit_scale_scales_ruckig_limits():
    robot = load_robot(ROBOTS / "puma560.yaml")
    rr = retime(robot, rest_to_rest(robot, 4))
    res = smooth(robot, rr.trajectory, CYCLE, limit_scale=0.8, prefilter="none")
    assert np.max(np.abs(res.trajectory.velocity) / robot.limits.velocity) <= 0.8 * (1 + 1e-9)
    assert np.max(np.abs(res.trajectory.acceleration) / robot.limits.acceleration) \
        <= 0.8 * (1 + 1e-9)


# ------------------------------------------------------------------------------------------------
# what cannot be done is reported
# ------------------------------------------------------------------------------------------------
def test_too_low_jerk_limit_is_reported():
    """A rest-to-rest move can always stop inside the position range (the filtered reference
    stays in the convex hull of the path), but a tiny jerk limit makes it absurdly long: the
    jerk-limited move of 0.3 rad with J = 1e-3 rad/s^3 needs minutes, beyond max_duration."""
    data = robot_file("paper_6dof")
    for jd in data["joints"]:
        jd["limits"]["jerk"] = 1e-3
    robot = load_robot(data)
    rr = retime(robot, _single_joint(robot, PAPER_Q0, 0, 0.3))
    with pytest.raises(SolveError, match=r"more than max_duration") as err:
        smooth(robot, rr.trajectory, CYCLE)
    assert err.value.status == "too_long"


def test_too_large_cycle_is_reported():
    robot = load_robot(ROBOTS / "paper_6dof.yaml")   # a / J = 0.1 s for every joint
    rr = retime(robot, rest_to_rest(robot, 1))
    with pytest.raises(ConfigError, match=r"cycle = 0.25 s is longer than .* joint q\d"):
        smooth(robot, rr.trajectory, 0.25)


def test_start_outside_the_position_range_is_reported():
    """A path that starts 0.01 rad below a joint's range: the table is made (Ruckig does not
    check the current position) but its status says why it must not be used."""
    robot = load_robot(ROBOTS / "paper_6dof.yaml")
    q0 = PAPER_Q0.copy()
    q0[1] = robot.limits.position_lower[1] - 0.01
    rr = retime(robot, _single_joint(robot, q0, 1, 0.3))
    res = smooth(robot, rr.trajectory, CYCLE)
    assert res.status == "verification_failed" and not res.ok
    assert "position of joint q2 at row 0" in res.message and "below lower limit" in res.message


def test_trajectory_not_at_rest_is_rejected():
    robot = load_robot(ROBOTS / "puma560.yaml")
    ref = rest_to_rest(robot, 2)
    moving = Trajectory(ref.time[:-10], ref.position[:-10], ref.velocity[:-10],
                        ref.acceleration[:-10])
    with pytest.raises(ConfigError, match=r"at rest at its last sample"):
        smooth(robot, moving, CYCLE)


def test_joints_without_jerk_limit_get_a_stated_default():
    data = robot_file("puma560")
    for jd in data["joints"][3:]:
        jd["limits"].pop("jerk")
    robot = load_robot(data)
    rr = retime(robot, rest_to_rest(robot, 2))
    res = smooth(robot, rr.trajectory, CYCLE)
    assert res.default_jerk_joints == ["j4", "j5", "j6"]
    assert "no jerk limit" in res.message
    assert np.all(np.isfinite(res.jerk_limit))


def test_motion_that_does_not_move():
    robot = load_robot(ROBOTS / "puma560.yaml")
    q = np.tile(np.full(6, 0.1), (4, 1))
    z = np.zeros_like(q)
    rr = retime(robot, Trajectory(np.arange(4.0), q, z, z))
    res = smooth(robot, rr.trajectory, CYCLE)
    assert res.ok and np.all(res.trajectory.position == q[0])


def test_scaled_limits_are_kept_by_every_stage():
    from ocp.profile.tables import robot_with_scaled_limits

    base = load_robot(ROBOTS / "puma560.yaml")
    robot = robot_with_scaled_limits(base, velocity=0.5, acceleration=0.7, jerk=0.5)
    ref = rest_to_rest(robot, 6)
    prof = executable_profile(robot, ref, CYCLE, effort_scale=0.5)
    assert prof.ok, prof.attempts
    tab = prof.smoothed.trajectory
    assert np.max(np.abs(tab.velocity) / base.limits.velocity) <= 0.5 * (1 + RATIO_TOL)
    assert np.max(np.abs(tab.acceleration) / base.limits.acceleration) <= 0.7 * (1 + RATIO_TOL)
    jerk = np.abs(np.diff(tab.acceleration, axis=0)) / CYCLE
    assert np.max(jerk / base.limits.jerk) <= 0.5 * (1 + RATIO_TOL)


def test_ruckig_error_becomes_solve_error(monkeypatch):
    """Whatever Ruckig refuses is raised as SolveError naming the cycle, never swallowed."""
    import ruckig

    import ocp.profile.smooth as sm

    class Refusing(ruckig.Ruckig):
        def update(self, inp, out):
            raise ruckig.RuckigError("[ruckig] target velocity 9 of DoF 0 exceeds its maximum")

    monkeypatch.setattr(sm.ruckig, "Ruckig", Refusing)
    robot = load_robot(ROBOTS / "paper_6dof.yaml")
    rr = retime(robot, _single_joint(robot, PAPER_Q0, 0, 0.3))
    with pytest.raises(SolveError, match=r"Ruckig failed at cycle 1 .*DoF 0 exceeds") as err:
        smooth(robot, rr.trajectory, CYCLE)
    assert err.value.status == "ruckig_error"
