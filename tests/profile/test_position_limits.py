"""``ocp.profile.position_limits.lift_off_limits``: a table that dips past a joint's position
limit by a discretisation error is lifted back inside smoothly. References: the limits
themselves, the table's own columns (finite differences of the lifted positions against the
lifted velocities), and the jobs whose tables failed the row check for micrometres."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from models import load_robot
from ocp.profile import position_limits as pl
from ocp.profile.tables import verify_table
from ocp.profile.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[2]
CYCLE = 0.004
Q5 = 4  # the paper arm's prismatic q5, range [0, 0.3] m, the paper's start on its lower limit


def paper():
    return load_robot(ROOT / "configs" / "robots" / "paper_6dof.yaml")


def dipping_table(robot, depth: float, centre: float = 0.25, width: float = 0.03,
                  duration: float = 0.5) -> Trajectory:
    """The paper's start pose held, with q5 dipping ``depth`` below 0 around ``centre``
    (a Gaussian: at rest at both ends to round-off)."""
    t = np.arange(int(round(duration / CYCLE)) + 1) * CYCLE
    q = np.tile([0.0, 3.14, 4.71, 0.0, 0.0, 3.14], (t.size, 1))
    x = (t - centre) / width
    g = np.exp(-x**2)
    q[:, Q5] = -depth * g
    qd, qdd = np.zeros_like(q), np.zeros_like(q)
    qd[:, Q5] = depth * g * 2 * x / width
    qdd[:, Q5] = depth * g * (2 - 4 * x**2) / width**2
    return Trajectory(t, q, qd, qdd, robot.inverse_dynamics(q, qd, qdd))


def test_a_dip_of_micrometres_is_lifted_inside_and_the_columns_stay_consistent():
    robot = paper()
    table = dipping_table(robot, 33e-6)
    out, lifted = pl.lift_off_limits(robot, table, CYCLE)
    deepest = -table.position[:, Q5].min()
    assert 30e-6 < deepest and set(lifted) == {"q5"}
    assert deepest <= lifted["q5"] <= deepest + 1e-9
    assert out.position[:, Q5].min() >= -pl.IGNORED * 0.3  # (the tails: round-off)
    # only q5 moved, by at most the lift, and not at the ends (start and end at rest)
    moved = out.position - table.position
    assert np.all(moved[:, np.arange(6) != Q5] == 0.0)
    assert 0.0 <= moved[:, Q5].min() and moved[:, Q5].max() <= lifted["q5"] * (1 + 1e-12)
    for col in (out.position, out.velocity, out.acceleration):
        ref = {id(out.position): table.position, id(out.velocity): table.velocity,
               id(out.acceleration): table.acceleration}[id(col)]
        # (the ends: at most round-off past the limit, set onto it)
        np.testing.assert_allclose(col[[0, -1]], ref[[0, -1]], rtol=0, atol=pl.ROUND_OFF * 0.3)
    # the velocity column is the derivative of the positions: trapezoid rule over each cycle
    # (the Gaussian's own rule error is the same before and after)
    def residual(tr):
        return np.abs(np.diff(tr.position[:, Q5]) / CYCLE
                      - 0.5 * (tr.velocity[1:, Q5] + tr.velocity[:-1, Q5])).max()
    assert residual(out) <= residual(table) + 1e-7
    # the efforts are those of the lifted rows
    np.testing.assert_allclose(out.effort, robot.inverse_dynamics(
        out.position, out.velocity, out.acceleration), atol=1e-9)
    before = verify_table(robot, table, CYCLE, start_q=table.position[0],
                          target_q=table.position[-1])
    after = verify_table(robot, out, CYCLE, start_q=table.position[0],
                         target_q=table.position[-1])
    assert not before["ok"] and any("q5" in v for v in before["violations"])
    assert after["ok"], after["violations"][:3]


@pytest.mark.parametrize("case", ["too deep", "at the end", "within the check"])
def test_what_is_not_lifted(case):
    robot = paper()
    table = {"too deep": lambda: dipping_table(robot, 2e-3 * 0.3),  # 2x MAX_LIFT x range
             "at the end": lambda: dipping_table(robot, 33e-6, centre=0.5, width=0.1),
             "within the check": lambda: dipping_table(robot, 0.5e-7 * 0.3)}[case]()
    out, lifted = pl.lift_off_limits(robot, table, CYCLE)
    assert lifted == {}
    _only_round_off_moved(robot, table, out)


def _only_round_off_moved(robot, table, out):
    """``out`` is ``table`` but for the positions past a limit by round-off (<= ROUND_OFF x
    the range), which are on the limit."""
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    span = np.where(np.isfinite(hi - lo), hi - lo, 0.0)
    q = table.position
    snap = ((q < lo) & (q >= lo - pl.ROUND_OFF * span)) | ((q > hi) & (q <= hi + pl.ROUND_OFF * span))
    np.testing.assert_array_equal(out.position[~snap], q[~snap])
    assert np.all((out.position[snap] == np.broadcast_to(lo, q.shape)[snap])
                  | (out.position[snap] == np.broadcast_to(hi, q.shape)[snap]))
    np.testing.assert_array_equal(out.velocity, table.velocity)
    np.testing.assert_array_equal(out.acceleration, table.acceleration)


def test_the_upper_limit_is_lifted_downward():
    robot = paper()
    table = dipping_table(robot, 20e-6)
    q = table.position.copy()
    q[:, Q5] = 0.3 - q[:, Q5]  # the same dip, above q5's upper limit 0.3
    up = Trajectory(table.time, q, -table.velocity, -table.acceleration, None)
    out, lifted = pl.lift_off_limits(robot, up, CYCLE)
    assert lifted["q5"] < 0 and out.position[:, Q5].max() <= 0.3


def test_ruckig_tracking_a_reference_past_the_limit_stays_inside(monkeypatch):
    """``smooth`` of a motion that dips 35 um past q5's limit (as an OCP riding it does
    between its nodes): Ruckig's targets past the limit are the limit at rest
    (``smooth._at_position_limits``), and the table verifies. With the targets only clipped
    into the range (as before), Ruckig, made to reach the limit moving inward, went 4.4 um
    past it (so this test can fail)."""
    from ocp.profile import smooth as sm_mod

    robot = paper()
    ref = dipping_table(robot, 35e-6)
    ok = sm_mod.smooth(robot, ref, CYCLE)
    assert ok.ok, ok.message
    assert ok.trajectory.position[:, Q5].min() >= -1e-6 * 0.3
    monkeypatch.setattr(sm_mod, "_at_position_limits",
                        lambda q, v, a, lo, hi: (np.clip(q, lo, hi), v, a))
    bad = sm_mod.smooth(robot, ref, CYCLE)
    assert not bad.ok and "q5" in bad.message


def test_a_via_section_riding_q5s_limit_verifies(tmp_path):
    """A cycle whose via section is the OCP sampled (a path move down to a via, then home, 12
    intervals): its table went 33 um below q5's limit and the job failed."""
    import csv

    from ocp.app.job import job_from_dict, read_job_dict
    from ocp.app.pipeline import run_job

    data = read_job_dict(ROOT / "configs" / "paper_6dof.yaml")
    for key in ("target", "law"):
        data.pop(key)
    data["moves"] = [{"name": "down", "target": {"position": [0.36, -0.211, 0.804]},
                      "via": True, "law": {"type": "path"}},
                     {"name": "home", "target": "start", "dwell": 0.2}]
    data["transcription"] = {"intervals": 12}
    data["plots"] = False
    s = run_job(job_from_dict(data, "cycle.yaml"), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    with open(tmp_path / "setpoints.csv") as fh:
        q5 = np.array([float(r["q5_position"]) for r in csv.DictReader(fh)])
    assert q5.min() >= -1e-6 * 0.3


def test_round_off_past_a_limit_is_set_onto_it_and_nothing_else_moves():
    """A re-exported cycle ended at rest with q5 = -5.4e-20 against its lower limit 0 (a
    strict check q >= lower refuses it): rows past a limit by round-off (<= 1e-12 of the range)
    are set onto the limit; a row past it by more (a dip the row check allows, below
    IGNORED) is left as it is, and so is every other value."""
    robot = paper()
    table = dipping_table(robot, 0.0)
    q = table.position.copy()
    q[-1, Q5] = -5.421010862427522e-20
    q[-2, Q5] = -0.3 * 1e-12 * 0.5
    q[60, Q5] = -0.3 * 1e-9  # past by more than round-off, less than IGNORED: left
    q[10, 0] = 0.0  # q1 inside: untouched
    tab = Trajectory(table.time, q, table.velocity, table.acceleration, table.effort)
    out, lifted = pl.lift_off_limits(robot, tab, CYCLE)
    assert lifted == {}
    assert out.position[-1, Q5] == 0.0 and out.position[-2, Q5] == 0.0
    assert out.position[60, Q5] == q[60, Q5]
    changed = out.position != q
    assert changed.sum() == 2 and changed[-1, Q5] and changed[-2, Q5]
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    assert np.all((out.position >= lo) | (out.position == q))


def test_a_deeper_lift_fades_slowly_enough_for_the_jerk_limit():
    """A dip of a few tenths of a MAX_LIFT x range on a joint with a low jerk limit: the 0.1 s
    fade added ~3x the jerk limit (a fuzzed UR10 elbow: 184 against 60 rad/s^3), a breach
    that slowing the table down never removed. The fade is now as long as the bump needs to
    add at most BUMP_SHARE of the limits. Reference: the finite-difference jerk of the lifted
    table's accelerations against the limit, and verify_table."""
    import dataclasses

    robot = paper()
    lim = robot.limits
    jerk = np.array(lim.jerk, float)
    jerk[Q5] = 2.0  # [m/s^3]: low, as the UR10 elbow's 60 rad/s^3 against its 3.5 mrad lift
    robot = dataclasses.replace(robot, limits=dataclasses.replace(lim, jerk=jerk))
    depth = 0.25 * pl.MAX_LIFT * 0.3
    table = dipping_table(robot, depth, centre=1.0, width=0.05, duration=2.0)
    out, lifted = pl.lift_off_limits(robot, table, CYCLE)
    assert set(lifted) == {"q5"}
    added = np.abs(np.diff(out.acceleration[:, Q5] - table.acceleration[:, Q5]) / CYCLE).max()
    assert added <= 1.05 * pl.BUMP_SHARE * 2.0, added
    # at the old 0.1 s fade the same lift adds more than the whole limit
    assert depth * pl._PEAKS[2] / pl.RAMP_S**3 > 2.0


def test_a_breach_that_slowing_down_does_not_remove_stops_at_the_slowdown_cap():
    """The sampled table is slowed by the factor its breach asks for, attempt after attempt:
    a breach that does not shrink with speed (here the arm's gravity torque, above 1 % of its
    effort limits) compounded the factors (a fuzzed UR10 section reached 7362x, millions of
    rows, 5.6 GB). Now at most MAX_TABLE_SLOWDOWN x the motion's duration; the table fails."""
    from ocp.profile import smooth

    robot = paper()
    table = dipping_table(robot, 0.0, duration=0.5)
    out = smooth.sampled_profile(robot, table, CYCLE, effort_scale=0.01)
    assert out.status == "verification_failed"
    assert out.trajectory.time[-1] <= smooth.MAX_TABLE_SLOWDOWN * 0.5 + CYCLE
