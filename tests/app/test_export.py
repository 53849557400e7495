"""ocp.profile.tables (row-by-row verification) and ocp.app.export (files, atomic writes, re-export)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from models import ConfigError, load_robot
from models.loader import robot_from_dict
from ocp.app.export import (
    csv_header,
    read_setpoints_csv,
    read_setpoints_json,
    read_setpoints_npz,
    reexport,
    robot_to_dict,
    write_failure,
    write_outputs,
)
from ocp.profile.smooth import executable_profile
from ocp.profile.tables import verify_table
from ocp.profile.trajectory import Trajectory

from tests.profile.test_retime import ROBOTS, rest_to_rest

CYCLE = 0.004
SEED = 2


@pytest.fixture(scope="module")
def solved():
    """A verified table of the paper arm (seed SEED) and what made it."""
    robot = load_robot(ROBOTS / "paper_6dof.yaml")
    ref = rest_to_rest(robot, SEED)
    prof = executable_profile(robot, ref, CYCLE, effort_scale=0.45)
    assert prof.ok, f"seed {SEED}: {prof.attempts}"
    return robot, ref, prof


def _copy(tr: Trajectory, **changes) -> Trajectory:
    arrays = {k: np.array(getattr(tr, k), copy=True)
              for k in ("time", "position", "velocity", "acceleration", "effort")}
    arrays.update(changes)
    return Trajectory(**arrays)


def _verify(robot, ref, tab, **kw):
    return verify_table(robot, tab, CYCLE, start_q=ref.position[0], target_q=ref.position[-1],
                        effort_scale=0.45, **kw)


# ------------------------------------------------------------------------------------------------
# verify_table
# ------------------------------------------------------------------------------------------------
def test_good_table_passes_with_design_keys(solved):
    robot, ref, prof = solved
    rep = _verify(robot, ref, prof.smoothed.trajectory)
    assert rep["ok"] and rep["violations"] == []
    for key in ("max_torque_ratio", "max_velocity_ratio", "max_acceleration_ratio",
                "max_jerk_ratio", "max_position_violation", "start_error_m", "target_error_m",
                "velocity_consistency_ratio", "acceleration_consistency_ratio"):
        assert np.isfinite(rep[key]), key
    assert rep["start_error_m"] == 0.0 and rep["target_error_m"] == 0.0
    # the trapezoid bounds are nearly tight for a table that uses the full jerk
    assert 0.5 < rep["velocity_consistency_ratio"] <= 1.0


def test_scaled_effort_is_caught(solved):
    robot, ref, prof = solved
    tab = prof.smoothed.trajectory
    lim = robot.limits.effort * 0.45
    r, j = np.unravel_index(np.argmax(np.abs(tab.effort) / lim), tab.effort.shape)
    eff = tab.effort.copy()
    eff[r, j] *= 1.5
    rep = _verify(robot, ref, _copy(tab, effort=eff))
    name = robot.joint_names[j]
    assert not rep["ok"]
    assert any(v.startswith(f"|effort| column of joint {name} at row {r} ") and "exceeds" in v
               for v in rep["violations"]), rep["violations"]
    assert any(v.startswith(f"effort column of joint {name} at row {r} ")
               and "differs from inverse dynamics" in v for v in rep["violations"])
    assert rep["max_torque_ratio"] > 1.4


def test_time_off_by_a_nanosecond_is_caught(solved):
    robot, ref, prof = solved
    tab = prof.smoothed.trajectory
    t = tab.time.copy()
    t[17] += 1e-9
    rep = _verify(robot, ref, _copy(tab, time=t))
    assert not rep["ok"]
    assert any(v.startswith("time at row 17 ") and "expected k * cycle" in v
               for v in rep["violations"]), rep["violations"]
    assert rep["time_error_s"] == pytest.approx(1e-9, rel=1e-6)


def test_last_row_not_at_rest_is_caught(solved):
    robot, ref, prof = solved
    tab = prof.smoothed.trajectory
    v = tab.velocity.copy()
    v[-1, 2] = 1e-3
    rep = _verify(robot, ref, _copy(tab, velocity=v))
    last = tab.time.size - 1
    assert not rep["ok"]
    assert any(x.startswith(f"last row {last} ") and "not at rest: velocity of joint q3" in x
               for x in rep["violations"]), rep["violations"]


def test_acceleration_spike_breaks_jerk_and_consistency(solved):
    robot, ref, prof = solved
    tab = prof.smoothed.trajectory
    a = tab.acceleration.copy()
    a[100, 0] += 1.0          # 1 rad/s^2 in one cycle: 250 rad/s^3 > 100
    rep = _verify(robot, ref, _copy(tab, acceleration=a))
    text = "\n".join(rep["violations"])
    assert not rep["ok"]
    assert "|jerk| (finite difference of acceleration / cycle) of joint q1 at row 100" in text
    assert "acceleration column vs velocity differences" in text


def test_target_missed_is_caught(solved):
    robot, ref, prof = solved
    rep = verify_table(robot, prof.smoothed.trajectory, CYCLE, start_q=ref.position[0],
                       target_q=ref.position[-1] + 1e-3, effort_scale=0.45)
    assert not rep["ok"] and rep["target_error_m"] > 1e-4
    assert any(v.startswith("target not reached: gripper") for v in rep["violations"])


# ------------------------------------------------------------------------------------------------
# files
# ------------------------------------------------------------------------------------------------
def _write(tmp_path, solved):
    robot, _ref, prof = solved
    summary = {"status": "solved", "cycle_time_s": prof.smoothed.duration,
               "verification": prof.smoothed.verification, "nan_value": float("nan")}
    assert prof.settings["cycle"] == CYCLE and prof.settings["effort_scale"] == 0.45
    return write_outputs(tmp_path, robot, prof.smoothed.trajectory, summary,
                         retimed=prof.retimed, settings=prof.settings)


def test_csv_and_json_round_trip_exactly(tmp_path, solved):
    robot, _ref, prof = solved
    tab = prof.smoothed.trajectory
    _write(tmp_path, solved)
    header = (tmp_path / "setpoints.csv").read_text().splitlines()[0].split(",")
    assert header == csv_header(robot.joint_names)
    assert header[:5] == ["time", "q1_position", "q1_velocity", "q1_acceleration", "q1_effort"]
    assert header[-3:] == ["tool_x", "tool_y", "tool_z"]
    for reader, name in ((read_setpoints_csv, "setpoints.csv"),
                         (read_setpoints_json, "setpoints.json")):
        names, back = reader(tmp_path / name)
        assert names == robot.joint_names
        for key in ("time", "position", "velocity", "acceleration", "effort"):
            assert np.array_equal(getattr(back, key), getattr(tab, key)), (name, key)
    doc = json.loads((tmp_path / "setpoints.json").read_text())
    p = doc["points"][25]
    assert p["time_from_start"] == {"sec": 0, "nanosec": 100_000_000}
    assert p["time_from_start_s"] == 25 * CYCLE
    tool = np.loadtxt(tmp_path / "setpoints.csv", delimiter=",", skiprows=1)[:, -3:]
    assert np.array_equal(tool, robot.tool_position(tab.position))
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["status"] == "solved" and summary["nan_value"] is None
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_failed_job_leaves_no_setpoints(tmp_path, solved):
    _write(tmp_path, solved)
    reexport(tmp_path, cycle=0.002, fmt="json")
    assert (tmp_path / "setpoints.csv").exists()
    write_failure(tmp_path, {"status": "solved?", "reason": "IPOPT: infeasible"})
    left = sorted(p.name for p in tmp_path.iterdir())
    assert left == ["summary.json"], left
    assert json.loads((tmp_path / "summary.json").read_text())["status"] == "failed"
    with pytest.raises(ConfigError, match=r"status = 'failed', expected 'solved'"):
        reexport(tmp_path, cycle=0.002)


def test_write_outputs_refuses_a_failed_summary(tmp_path, solved):
    robot, _ref, prof = solved
    with pytest.raises(ValueError, match="write_failure"):
        write_outputs(tmp_path, robot, prof.smoothed.trajectory, {"status": "failed"})
    assert not (tmp_path / "setpoints.csv").exists()


@pytest.mark.parametrize("fmt", ["csv", "json", "npz"])
def test_reexport_at_another_cycle_verifies(tmp_path, solved, fmt):
    robot, ref, prof = solved
    _write(tmp_path, solved)
    path = reexport(tmp_path, cycle=0.002, fmt=fmt)
    assert path.name == f"setpoints_0.002.{fmt}"
    reader = {"csv": read_setpoints_csv, "json": read_setpoints_json,
              "npz": read_setpoints_npz}[fmt]
    names, tab = reader(path)
    assert names == robot.joint_names
    assert np.array_equal(tab.time, np.arange(tab.time.size) * 0.002)
    rep = verify_table(robot, tab, 0.002, start_q=ref.position[0], target_q=ref.position[-1],
                       effort_scale=0.45)
    assert rep["ok"], rep["violations"]
    assert abs(tab.time[-1] - prof.smoothed.duration) <= 0.008


def test_reexport_same_cycle_converts_the_table_exactly(tmp_path, solved):
    _robot, _ref, prof = solved
    _write(tmp_path, solved)
    _names, tab = read_setpoints_npz(reexport(tmp_path, fmt="npz"))
    assert np.array_equal(tab.position, prof.smoothed.trajectory.position)


def test_reexport_of_missing_or_unsolved_dirs(tmp_path):
    with pytest.raises(ConfigError, match="no such result directory"):
        reexport(tmp_path / "nope")
    with pytest.raises(ConfigError, match="summary.json: missing"):
        reexport(tmp_path)
    with pytest.raises(ConfigError, match="format"):
        reexport(tmp_path, fmt="xlsx")


def test_robot_mapping_round_trip():
    for name in ("paper_6dof", "puma560"):
        robot = load_robot(ROBOTS / f"{name}.yaml")
        back = robot_from_dict(json.loads(json.dumps(robot_to_dict(robot))), "<test>")
        assert np.array_equal(back.theta, robot.theta)
        assert back.geometry == robot.geometry
        for key in ("position_lower", "position_upper", "velocity", "acceleration", "jerk",
                    "effort"):
            assert np.array_equal(getattr(back.limits, key), getattr(robot.limits, key))
        assert back.joint_names == robot.joint_names


def test_reexport_retimes_again_when_the_stored_timing_fails(tmp_path, solved):
    """Stored timing made for effort_scale 0.45, job says 0.40: smoothing the stored motion
    breaks the torque limit, so reexport retimes the stored path with smaller margins."""
    robot, ref, prof = solved
    settings = {**prof.settings, "effort_scale": 0.40}
    write_outputs(tmp_path, robot, prof.smoothed.trajectory, {"status": "solved"},
                  retimed=prof.retimed, settings=settings)
    _names, tab = read_setpoints_csv(reexport(tmp_path, cycle=0.002))
    rep = verify_table(robot, tab, 0.002, start_q=ref.position[0], target_q=ref.position[-1],
                       effort_scale=0.40)
    assert rep["ok"], rep["violations"]
    assert tab.time[-1] > prof.smoothed.duration      # slower: less torque


def test_reexport_cycle_outside_the_jerk_limited_range_is_bad_input(tmp_path, solved):
    """--cycle must be at least MIN_CYCLE (a 1 ns cycle once ran to 13 GB) and at most the
    shortest acceleration ramp a_j / J_j, as for a job's postprocess.cycle."""
    _write(tmp_path, solved)
    with pytest.raises(ConfigError, match="expected at least 1e-05 s"):
        reexport(tmp_path, cycle=1e-9)
    with pytest.raises(ConfigError, match="expected at most"):
        reexport(tmp_path, cycle=0.5)
