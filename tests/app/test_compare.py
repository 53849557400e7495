"""ocp.app.compare (job key ``compare:``) against references it does not compute itself.

References:

* the rest-to-rest minimum time of one joint under velocity, acceleration and jerk limits, in
  closed form (``jerk_limited_time``: the 7-phase profile, with or without the acceleration and
  velocity plateaus). Ruckig's time synchronisation from rest makes every joint finish with the
  slowest, so a ptp move lasts max_j of that time at the scaled limits;
* the largest effort-feasible limit scaling in closed form where the dynamics are linear: a
  vertical prismatic joint (effort m (qdd + g), peak m (s a_max + g), so s* = (F / m - g) / a_max)
  and a Cartesian gantry without gravity (effort of the z axis M_zz qdd with M_zz the sum of the
  carried masses, s* = F_z / (M_zz a_z));
* tightness by an independent evaluation: Ruckig (called here) at 1.02 s and at s, sampled every
  0.1 ms, efforts by robot.inverse_dynamics;
* the strategies' ordering (the free-path optimum is not slower than the straight line beyond
  the smoothing tolerance), ratios recomputed from the cycle times.
"""

from __future__ import annotations

import copy
import json
import math
from pathlib import Path

import numpy as np
import pytest
import ruckig

from models import load_robot
from models.errors import ConfigError, SolveError
from models.loader import robot_from_dict
import ocp.app.compare as cmp
from ocp.app.job import job_from_dict, read_job_dict
from ocp.app.pipeline import build_problem, run_job

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "configs" / "robots"
COMPARE_JOB = ROOT / "configs" / "paper_6dof_compare.yaml"

SCALE_REL = 1e-3          # bisected s vs its closed form (bisection 1e-4, cycle rounding)
DURATION_REL = 1e-9       # Ruckig's continuous duration vs the closed-form profile time
TIGHT_FACTOR = 1.02       # s x this must break an effort limit (brief)
RATIO_TOL = 1e-9          # |tau| / limit at the accepted s (sampled densely here)
ORDER_TOL = 0.02          # free <= path (executable tables, each smoothed: brief "small")
G = 9.81


# ------------------------------------------------------------------------------------------------
# references
# ------------------------------------------------------------------------------------------------
def _accel_time(vp: float, a: float, j: float) -> float:
    """Time to go from rest to speed vp (and acceleration 0) at jerk j, |acc| <= a."""
    return vp / a + a / j if vp >= a * a / j else 2.0 * math.sqrt(vp / j)


def jerk_limited_time(d: float, v: float, a: float, j: float) -> float:
    """Minimum rest-to-rest time over |d| with |qd| <= v, |qdd| <= a, |qddd| <= j. The
    acceleration phase to a peak speed vp covers vp * t_acc(vp) / 2, the deceleration the same."""
    d = abs(d)
    if d == 0.0:
        return 0.0
    if d >= v * _accel_time(v, a, j):         # cruise at v
        return d / v + _accel_time(v, a, j)
    vp = 0.5 * a * (-a / j + math.sqrt((a / j) ** 2 + 4.0 * d / a))   # d = vp (vp/a + a/j)
    if vp >= a * a / j:
        return 2.0 * _accel_time(vp, a, j)
    return 4.0 * (d / (2.0 * j)) ** (1.0 / 3.0)                      # no plateau at all


def ruckig_sampled(q0, q1, vel, acc, jerk, cycle, step=1e-4):
    """An independent Ruckig call (Discrete duration at ``cycle``), sampled every ``step``."""
    n = len(q0)
    otg = ruckig.Ruckig(n, cycle)
    inp = ruckig.InputParameter(n)
    inp.current_position, inp.target_position = list(q0), list(q1)
    inp.current_velocity = inp.current_acceleration = [0.0] * n
    inp.target_velocity = inp.target_acceleration = [0.0] * n
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = list(vel), list(acc), list(jerk)
    inp.duration_discretization = ruckig.DurationDiscretization.Discrete
    tr = ruckig.Trajectory(n)
    otg.calculate(inp, tr)
    t = np.linspace(0.0, tr.duration, int(np.ceil(tr.duration / step)) + 1)
    states = [tr.at_time(float(x)) for x in t]
    return tr, t, *(np.array([s[i] for s in states]) for i in range(3))


def max_effort_ratio(robot, q, qd, qdd, effort_scale=1.0):
    tau = robot.inverse_dynamics(q, qd, qdd)
    return float(np.max(np.abs(tau) / (robot.limits.effort * effort_scale)))


def robot_dict(joints, gravity=(0.0, 0.0, 0.0), name="test-robot"):
    return {"name": name, "gravity": list(gravity), "joints": joints}


def prismatic(name, type, mass, effort, velocity, acceleration, jerk, **extra):
    return {"name": name, "type": type, **extra,
            "limits": {"position": [-5.0, 5.0], "velocity": velocity,
                       "acceleration": acceleration, "jerk": jerk, "effort": effort},
            "link": {"mass": mass}}


# ------------------------------------------------------------------------------------------------
# the reference itself
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("d", [2.0, 0.3, 0.05, 0.004])
def test_reference_time_matches_ruckig_single_joint(d):
    """The closed form covers the cruise, no-cruise and no-plateau profiles (checked against
    Ruckig's own minimum duration, continuous)."""
    v, a, j = 4.0, 20.0, 200.0
    otg = ruckig.Ruckig(1)
    inp = ruckig.InputParameter(1)
    inp.current_position, inp.target_position = [0.0], [d]
    inp.max_velocity, inp.max_acceleration, inp.max_jerk = [v], [a], [j]
    tr = ruckig.Trajectory(1)
    otg.calculate(inp, tr)
    assert tr.duration == pytest.approx(jerk_limited_time(d, v, a, j), rel=DURATION_REL)


# ------------------------------------------------------------------------------------------------
# ptp: closed forms
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("d", [2.0, -2.0])
@pytest.mark.parametrize("cycle", [0.004, 1e-4])
def test_ptp_vertical_prismatic_closed_form(d, cycle):
    """Lifting (or lowering) m = 10 kg with F = 200 N: the peak effort is m (s a_max + g)
    (upwards acceleration: the start of a lift, the end of a descent), so
    s* = (F / m - g) / a_max = (20 - 9.81) / 20; T = d / (s v) + v / a + a / j (both plateaus
    reached at every s: v >= a^2 / j and the move is long)."""
    m, F, v, a, j = 10.0, 200.0, 4.0, 20.0, 200.0
    robot = robot_from_dict(robot_dict([prismatic("z", "prismatic_z", m, F, v, a, j)],
                                       gravity=(0.0, 0.0, -G)), "<lift>")
    res = cmp.ptp_move(robot, [0.0], [d], cycle)
    s_ref = (F / m - G) / a
    assert res.ok, res.reason
    assert res.scale == pytest.approx(s_ref, rel=SCALE_REL)
    t_ref = jerk_limited_time(d, res.scale * v, res.scale * a, res.scale * j)
    assert t_ref == pytest.approx(abs(d) / (res.scale * v) + v / a + a / j, rel=1e-12)
    assert res.continuous_duration == pytest.approx(t_ref, rel=DURATION_REL)
    assert res.duration == pytest.approx(cycle * math.ceil(res.continuous_duration / cycle - 1e-9),
                                         abs=1e-12)
    assert res.max_torque_ratio <= 1.0
    # the controller table: rows at k * cycle, verified
    assert np.array_equal(res.table.time, np.arange(res.table.time.size) * cycle)
    assert res.verification["ok"] and res.verification["max_torque_ratio"] <= 1 + 1e-6


def test_ptp_torque_speed_line_closed_form():
    """A drive with a torque-speed line: limit F - k |v|, k = (F - F_vmax) / v_max = 40 N s/m.
    The excess m |a| - (F - k |v|) is largest at the end of the acceleration plateau (and the
    start of the deceleration one), where a = s a_max and v = s (v_max - a_max^2 / (2 j_max))
    (its derivative along the ramp-down, s (k a_max - m j_max), is negative), so
    s* = F / (m a_max + k (v_max - a_max^2 / (2 j_max))) = 100 / (50 + 40 * 1.5) = 10 / 11."""
    m, F, Fv, v, a, j = 5.0, 100.0, 20.0, 2.0, 10.0, 100.0
    joint = prismatic("x", "prismatic_x", m, F, v, a, j)
    joint["limits"]["effort_at_max_velocity"] = Fv
    robot = robot_from_dict(robot_dict([joint]), "<torque-speed>")
    res = cmp.ptp_move(robot, [0.0], [3.0], 1e-4)
    k = (F - Fv) / v
    s_ref = F / (m * a + k * (v - a * a / (2 * j)))
    assert res.ok, res.reason
    assert res.scale == pytest.approx(s_ref, rel=SCALE_REL)
    # the line by hand (no model) on the table rows: held, and touched
    tab = res.table
    ratio = np.abs(m * tab.acceleration[:, 0]) / (F - k * np.abs(tab.velocity[:, 0]))
    assert ratio.max() <= 1 + 1e-6
    assert ratio.max() >= 1 - 5 * SCALE_REL


def test_ptp_gantry_closed_form_three_axes():
    """Cartesian gantry (z carries x and y, x carries y): M = diag(20, 10, 5) kg, no gravity.
    z moves farthest and sets the time; x and y are synchronised to it and stay below their
    limits even at full acceleration (F_x = 200 >= 10 * 10, F_y = 100 >= 5 * 10), so
    s* = F_z / (M_zz a_z) = 60 / (20 * 6) = 0.5 and T = max_j T_j(s*) = T_z(s*)."""
    joints = [prismatic("z", "prismatic_z", 10.0, 60.0, 2.0, 6.0, 60.0),
              prismatic("x", "prismatic_x", 5.0, 200.0, 2.0, 10.0, 100.0),
              prismatic("y", "prismatic_x", 5.0, 100.0, 2.0, 10.0, 100.0,
                        alpha=math.pi / 2)]
    robot = robot_from_dict(robot_dict(joints), "<gantry>")
    q0, q1 = np.zeros(3), np.array([1.5, -0.4, 0.25])
    res = cmp.ptp_move(robot, q0, q1, 1e-4)
    assert res.ok, res.reason
    assert res.scale == pytest.approx(0.5, rel=SCALE_REL)
    lim = robot.limits
    t_j = [jerk_limited_time(q1[i] - q0[i], res.scale * lim.velocity[i],
                             res.scale * lim.acceleration[i], res.scale * lim.jerk[i])
           for i in range(3)]
    assert int(np.argmax(t_j)) == 0
    assert res.continuous_duration == pytest.approx(max(t_j), rel=DURATION_REL)
    # effort of z at the table's rows by the closed form M_zz * qdd (not the model)
    tab = res.table
    assert np.max(np.abs(20.0 * tab.acceleration[:, 0])) <= 60.0 * (1 + 1e-6)
    assert np.max(np.abs(20.0 * tab.acceleration[:, 0])) >= 60.0 * (1 - SCALE_REL)


def test_ptp_unconstrained_by_effort_uses_full_limits():
    """Strong drives: s = 1, and the duration is the closed-form time of the slowest joint."""
    joints = [prismatic("z", "prismatic_z", 1.0, 1e4, 2.0, 6.0, 60.0),
              prismatic("x", "prismatic_x", 1.0, 1e4, 1.0, 10.0, 100.0)]
    robot = robot_from_dict(robot_dict(joints), "<strong gantry>")
    q1 = np.array([0.8, 1.2])
    res = cmp.ptp_move(robot, np.zeros(2), q1, 0.004)
    assert res.ok and res.scale == 1.0
    ref = max(jerk_limited_time(q1[i], robot.limits.velocity[i], robot.limits.acceleration[i],
                                robot.limits.jerk[i]) for i in range(2))
    assert res.continuous_duration == pytest.approx(ref, rel=DURATION_REL)
    assert res.duration == pytest.approx(0.004 * math.ceil(ref / 0.004 - 1e-9), abs=1e-12)


def test_ptp_missing_acceleration_and_jerk_get_documented_defaults():
    """No acceleration/jerk in the robot file: a = F / M_jj (here 100 / 10), j = 50 a."""
    joint = prismatic("x", "prismatic_x", 10.0, 100.0, 2.0, 1.0, 1.0)
    del joint["limits"]["acceleration"], joint["limits"]["jerk"]
    robot = robot_from_dict(robot_dict([joint]), "<no acc>")
    res = cmp.ptp_move(robot, [0.0], [1.0], 0.004)
    assert res.acceleration_limit[0] == pytest.approx(10.0)
    assert res.jerk_limit[0] == pytest.approx(500.0)
    assert len(res.defaults) == 2
    assert res.ok
    # effort = m a = 10 * s * 10 <= 100 holds at s = 1
    assert res.scale == 1.0


def test_ptp_gravity_infeasible_move_is_reported():
    """A pendulum (1 m, 10 kg) whose drive (50 N m) holds the near-vertical end poses
    (|tau| = m g l |cos q| = 6.9 N m at q = +-1.5) but not the horizontal one passed in between
    (98.1 N m): infeasible at every scaling, reported with the joint."""
    joint = {"name": "p", "type": "revolute_x",
             "limits": {"position": [-3.0, 3.0], "velocity": 2.0, "acceleration": 5.0,
                        "jerk": 50.0, "effort": 50.0},
             "link": {"mass": 10.0, "com": [0.0, 1.0, 0.0]}}
    robot = robot_from_dict(robot_dict([joint], gravity=(0.0, 0.0, -G)), "<pendulum>")
    g_ends = np.abs(robot.inverse_dynamics(np.array([[1.5], [-1.5], [0.0]]), np.zeros((3, 1)),
                                           np.zeros((3, 1))))[:, 0]
    assert g_ends[0] < 50.0 and g_ends[1] < 50.0 and g_ends[2] > 50.0   # the premise
    res = cmp.ptp_move(robot, [1.5], [-1.5], 0.004)
    assert not res.ok and res.scale is None and res.duration is None
    assert "infeasible" in res.reason and "joint p" in res.reason


# ------------------------------------------------------------------------------------------------
# ptp on the robot files: tight, and the duration is the synchronised closed form
# ------------------------------------------------------------------------------------------------
PTP_CASES = [("puma560_path.yaml", 0.45), ("paper_6dof.yaml", 0.3)]


@pytest.mark.parametrize("job_file,torque_scale", PTP_CASES)
def test_ptp_scaling_is_tight(job_file, torque_scale):
    data = read_job_dict(ROOT / "configs" / job_file)
    data["limits"] = {"torque_scale": torque_scale}
    job = job_from_dict(data, job_file)
    problem, q_hint = build_problem(job)
    robot, q0 = problem.robot, problem.q_start
    q1 = problem.q_target if problem.q_target is not None else q_hint
    res = cmp.ptp_move(robot, q0, q1, job.cycle, effort_scale=torque_scale)
    assert res.ok, res.reason
    assert 0 < res.scale < 1, "the case must be effort-limited to test the bisection"
    lim = robot.limits
    args = (lim.velocity, lim.acceleration, lim.jerk)
    _, _, q, qd, qdd = ruckig_sampled(q0, q1, *(res.scale * x for x in args), job.cycle)
    assert max_effort_ratio(robot, q, qd, qdd, torque_scale) <= 1 + RATIO_TOL
    _, _, q, qd, qdd = ruckig_sampled(q0, q1, *(TIGHT_FACTOR * res.scale * x for x in args),
                                      job.cycle)
    assert max_effort_ratio(robot, q, qd, qdd, torque_scale) > 1.0
    # duration: every joint's closed-form time at the scaled limits; the slowest one sets it
    t_ref = max(jerk_limited_time(q1[i] - q0[i], res.scale * lim.velocity[i],
                                  res.scale * lim.acceleration[i], res.scale * lim.jerk[i])
                for i in range(robot.n_dof))
    assert res.continuous_duration == pytest.approx(t_ref, rel=1e-6)
    assert res.duration >= t_ref - 1e-12 and res.duration <= t_ref + job.cycle + 1e-12


# ------------------------------------------------------------------------------------------------
# the comparison on the paper job (coarse mesh), through run_job
# ------------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def paper_compare(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_compare")
    data = read_job_dict(COMPARE_JOB)
    data["transcription"] = {"intervals": 20}
    job = job_from_dict(data, str(COMPARE_JOB))
    summary = run_job(job, out)
    return job, summary, out


def test_paper_compare_table(paper_compare):
    job, summary, out = paper_compare
    assert summary["status"] == "solved", summary.get("reason")
    entries = summary["compare"]
    assert [e["strategy"] for e in entries] == ["job", "ptp", "path", "law", "free"]
    by = {e["strategy"]: e for e in entries}
    for e in entries:
        assert e["status"] == "solved", (e["strategy"], e["reason"])
        assert e["cycle_time_s"] > 0
    assert by["job"]["law"] == "accel_decel"
    assert by["job"]["cycle_time_s"] == summary["cycle_time_s"]
    assert by["law"]["law"] == "constant_acceleration"
    # ratios recomputed from the cycle times; the best is exactly 1
    best = min(e["cycle_time_s"] for e in entries)
    for e in entries:
        assert e["ratio_to_best"] == pytest.approx(e["cycle_time_s"] / best, rel=1e-12)
        assert e["ratio_to_best"] >= 1.0
    assert min(e["ratio_to_best"] for e in entries) == 1.0
    assert by[summary["compare_best"]]["ratio_to_best"] == 1.0
    # what optimal control buys: the free path is not slower than the straight line, in the
    # OCP (exactly, up to the solver) and in the executable tables (up to smoothing)
    assert by["free"]["ocp_cycle_time_s"] <= by["path"]["ocp_cycle_time_s"] * (1 + 1e-3)
    assert by["free"]["cycle_time_s"] <= by["path"]["cycle_time_s"] * (1 + ORDER_TOL)
    # the tables are whole numbers of controller cycles
    for e in entries:
        k = e["cycle_time_s"] / job.cycle
        assert abs(k - round(k)) < 1e-6
    # the ptp entry against the closed form: q1 turns atan2 and sets the time (paper robot)
    ptp = by["ptp"]
    q0, q1 = np.array(summary["start_joints"]), np.array(ptp["target_joints"])
    robot = load_robot(ROBOTS / "paper_6dof.yaml")
    lim = robot.limits
    s = ptp["limit_scale"]
    t_ref = max(jerk_limited_time(q1[i] - q0[i], s * lim.velocity[i], s * lim.acceleration[i],
                                  s * lim.jerk[i]) for i in range(6))
    assert ptp["continuous_duration_s"] == pytest.approx(t_ref, rel=1e-6)
    assert np.linalg.norm(robot.tool_position(q1) - np.array(summary["target_position"])) < 1e-6
    # written: summary.json carries the table, the bar chart exists
    disk = json.loads((out / "summary.json").read_text())
    assert [e["strategy"] for e in disk["compare"]] == [e["strategy"] for e in entries]
    png = out / "plots" / "compare.png"
    assert png.exists() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------------------------------------
# failures are recorded, not fatal
# ------------------------------------------------------------------------------------------------
def _gantry_job(**over) -> dict:
    joints = [prismatic("x", "prismatic_x", 5.0, 100.0, 1.0, 10.0, 100.0)]
    data = {"name": "gantry-compare", "robot": robot_dict(joints),
            "start": {"joints": [0.0]}, "target": {"joints": [0.5]},
            "law": {"type": "free"}, "transcription": {"intervals": 20},
            "postprocess": {"cycle": 0.004}, "plots": False}
    data.update(over)
    return data


def test_failing_strategy_is_recorded_not_fatal():
    job = job_from_dict(_gantry_job(compare=["ptp", "path", "law"]), "gantry.yaml")
    calls = []

    def fake_run(sub, out, write=True, plots=None):
        calls.append(sub.law)
        assert not sub.compare and not write
        if sub.law == "path":
            raise SolveError("boom", status="test")
        return {"status": "failed", "reason": "solver status Infeasible_Problem_Detected",
                "cycle_time_s": None}

    base = {"status": "solved", "cycle_time_s": 0.9, "ocp_cycle_time_s": 0.8}
    res = cmp.compare_strategies(job, base_summary=base, run=fake_run)
    assert calls == ["path", "constant_acceleration"]
    by = {e["strategy"]: e for e in res["entries"]}
    assert by["path"]["status"] == "failed" and "boom" in by["path"]["reason"]
    assert by["path"]["ratio_to_best"] is None
    assert by["law"]["status"] == "failed" and "Infeasible" in by["law"]["reason"]
    assert by["ptp"]["status"] == "solved"
    best = min(by["job"]["cycle_time_s"], by["ptp"]["cycle_time_s"])
    assert by["job"]["ratio_to_best"] == pytest.approx(0.9 / best)
    assert res["best"] == ("ptp" if by["ptp"]["cycle_time_s"] < 0.9 else "job")


def test_compare_crash_does_not_fail_the_job(tmp_path, monkeypatch):
    def crash(*args, **kwargs):
        raise RuntimeError("compare exploded")

    monkeypatch.setattr(cmp, "compare_strategies", crash)
    job = job_from_dict(_gantry_job(compare=["ptp"]), "gantry.yaml")
    summary = run_job(job, tmp_path)
    assert summary["status"] == "solved"
    assert "compare exploded" in summary["compare_error"]
    assert (tmp_path / "setpoints.csv").exists()
    assert "compare_error" in json.loads((tmp_path / "summary.json").read_text())


def test_gantry_compare_end_to_end(tmp_path):
    """One prismatic axis (m = 5 kg, F = 100 N, so F / m = 20 > a_max = 10: the kinematic limits
    bind). Every strategy moves the same axis over 0.5 m; the free OCP (jerk-limited) and the
    ptp move are the jerk-limited closed form."""
    job = job_from_dict(_gantry_job(compare=["ptp", "path", "law", "free"]), "gantry.yaml")
    summary = run_job(job, tmp_path)
    assert summary["status"] == "solved", summary.get("reason")
    by = {e["strategy"]: e for e in summary["compare"]}
    assert by["free"]["reason"] == "the job itself (same law)"
    assert by["free"]["cycle_time_s"] == summary["cycle_time_s"]
    ptp = by["ptp"]
    assert ptp["limit_scale"] == 1.0
    assert ptp["continuous_duration_s"] == pytest.approx(jerk_limited_time(0.5, 1.0, 10.0, 100.0),
                                                         rel=DURATION_REL)
    # the job's OCP keeps the jerk limit (transcription.jerk, at OCP_JERK_MARGIN x J): its T is
    # the jerk-limited closed form at that jerk, to the mesh error (switches off the nodes)
    from ocp.problem.transcription import OCP_JERK_MARGIN

    assert by["free"]["ocp_cycle_time_s"] == pytest.approx(
        jerk_limited_time(0.5, 1.0, 10.0, OCP_JERK_MARGIN * 100.0), rel=2e-3)
    # every OCP strategy's executable table is at least the jerk-limited optimum (ptp's time up
    # to the cycle rounding): nothing can beat the 1-D time-optimal jerk-limited profile
    for name in ("job", "path", "free"):
        assert by[name]["cycle_time_s"] >= ptp["continuous_duration_s"] - 1e-9, name
    assert (tmp_path / "plots").exists() is False   # plots: false in the job


# ------------------------------------------------------------------------------------------------
# validation
# ------------------------------------------------------------------------------------------------
def test_compare_key_accepted():
    job = job_from_dict(_gantry_job(compare=["ptp", "free"]), "gantry.yaml")
    assert job.compare == ["ptp", "free"]
    assert job_from_dict(_gantry_job(), "gantry.yaml").compare == []


@pytest.mark.parametrize("value, key", [
    (["ptp", "warp"], r"compare\[1\]"),
    ("ptp", r"compare"),
    (["free", "free"], r"compare.*twice"),
])
def test_compare_key_rejected(value, key):
    with pytest.raises(ConfigError, match=key):
        job_from_dict(_gantry_job(compare=value), "gantry.yaml")


def test_strategy_job_dict_changes_only_the_law():
    data = read_job_dict(COMPARE_JOB)
    job = job_from_dict(data, str(COMPARE_JOB))
    sub = cmp.strategy_job_dict(job, "path")
    assert "compare" not in sub and sub["law"]["type"] == "path"
    rest = copy.deepcopy(job.raw)
    for d in (rest, sub):
        d.pop("compare", None), d.pop("law"), d.pop("plots", None)
    assert rest == sub
