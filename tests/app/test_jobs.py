"""Every example job solves (coarse mesh); bad input exits 2 with one line; a failed solve
exits 1 and leaves no setpoint table."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml

from models.errors import ConfigError
from ocp.app.job import job_from_dict, read_job_dict
from ocp.app.pipeline import run_job

ROOT = Path(__file__).resolve().parents[2]
JOBS = sorted(p for p in (ROOT / "configs").glob("*.yaml"))


def coarse(path: Path, **over) -> dict:
    data = read_job_dict(path)
    data["transcription"] = {**(data.get("transcription") or {}), "intervals": 12}
    data.update(over)
    return data


def csv_columns(path: Path, names):
    """(rows, q, qd, qdd) of a setpoints.csv read with the csv module (not the exporter's
    reader), arrays (rows, n) in joint order ``names``."""
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    cols = [np.array([[float(r[f"{j}_{what}"]) for j in names] for r in rows])
            for what in ("position", "velocity", "acceleration")]
    return (rows, *cols)


def distance_to_segment(job, q) -> float:
    """Largest distance [m] of the gripper at joints ``q`` (M, n) from the job's straight
    segment start -> target, computed here from the tool positions."""
    from ocp.app.pipeline import build_problem

    problem, _ = build_problem(job)
    p0, p1 = problem.p_start, problem.p_target
    pts = job.robot.tool_position(q)
    s = np.clip((pts - p0) @ (p1 - p0) / ((p1 - p0) @ (p1 - p0)), 0, 1)
    return float(np.linalg.norm(pts - (p0 + np.outer(s, p1 - p0)), axis=1).max())


# at 12 intervals the PUMA 560 path law stalls within 0.05 % of its optimum on some processors
# (AMD EPYC: rounding) and needs the restart attempt, ~45 s of the default run's ~10 minutes;
# the restart itself is tested in tests/problem/test_solve_attempts.py, the job at its own mesh
# below and in the golden file
COARSE_JOBS = [pytest.param(p, marks=pytest.mark.slow) if p.stem == "puma560_compare" else p
               for p in JOBS]


@pytest.mark.parametrize("path", COARSE_JOBS, ids=[p.stem for p in JOBS])
def test_example_job_solves(path, tmp_path):
    job = job_from_dict(coarse(path), str(path))
    summary = run_job(job, tmp_path, plots=False)
    assert summary["status"] == "solved", summary.get("reason")
    ver = summary["verification"]
    assert ver["ok"]
    assert ver["max_torque_ratio"] <= 1 + 1e-6
    assert ver["max_velocity_ratio"] <= 1 + 1e-6
    assert ver["max_jerk_ratio"] <= 1 + 1e-6
    # the table is read back and its efforts recomputed independently of the exporter
    names = job.robot.joint_names
    rows, q, qd, qdd = csv_columns(tmp_path / "setpoints.csv", names)
    tau = job.robot.inverse_dynamics(q, qd, qdd)
    assert np.all(np.abs(tau) <= job.robot.limits.effort * job.torque_scale * (1 + 1e-6))
    t = np.array([float(r["time"]) for r in rows])
    assert np.array_equal(t, np.arange(len(rows)) * job.cycle)
    assert summary["cycle_time_s"] == pytest.approx(t[-1])
    js = json.loads((tmp_path / "setpoints.json").read_text())
    assert js["joint_names"] == names and len(js["points"]) == len(rows)


@pytest.mark.parametrize("path", JOBS, ids=[p.stem for p in JOBS])
def test_example_job_solves_at_its_own_mesh(path, tmp_path):
    """The example jobs as shipped (their own intervals; the compare strategies left out, they
    are tested in test_compare.py): solved, and the table re-read from the CSV holds every
    effort, velocity and position limit."""
    data = read_job_dict(path)
    data.pop("compare", None)
    job = job_from_dict(data, str(path))
    summary = run_job(job, tmp_path, plots=False)
    assert summary["status"] == "solved", summary.get("reason")
    names = job.robot.joint_names
    rows, q, qd, qdd = csv_columns(tmp_path / "setpoints.csv", names)
    lim = job.robot.limits
    tau = job.robot.inverse_dynamics(q, qd, qdd)
    assert np.all(np.abs(tau) <= lim.effort * job.torque_scale * (1 + 1e-6))
    assert np.all(np.abs(qd) <= lim.velocity * job.velocity_scale * (1 + 1e-6))
    span = lim.position_upper - lim.position_lower
    assert np.all(q >= lim.position_lower - 1e-6 * span)
    assert np.all(q <= lim.position_upper + 1e-6 * span)


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "ocp.app.cli", *args], capture_output=True,
                          text=True, cwd=ROOT, timeout=600)


def write_job(tmp_path, data) -> Path:
    p = tmp_path / "job.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_unreachable_target_is_bad_input(tmp_path):
    data = coarse(ROOT / "configs/paper_6dof.yaml", target={"position": [3.0, 0.0, 0.5]})
    res = run_cli("solve", str(write_job(tmp_path, data)), "--out", str(tmp_path / "out"))
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "unreachable" in lines[0] and "target.position" in lines[0]
    assert "Traceback" not in res.stderr
    assert not (tmp_path / "out").exists()


def test_drive_too_weak_for_gravity_is_bad_input(tmp_path):
    data = coarse(ROOT / "configs/paper_6dof.yaml", limits={"torque_scale": 0.05})
    with pytest.raises(ConfigError, match=r"joint q\d needs .* to hold the pose"):
        run_job(job_from_dict(data, "job.yaml"), tmp_path)
    assert not any(tmp_path.iterdir())


def test_solver_failure_exits_1_without_table(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "setpoints.csv").write_text("stale")
    data = coarse(ROOT / "configs/paper_6dof.yaml", solver={"max_iter": 2})
    res = run_cli("solve", str(write_job(tmp_path, data)), "--out", str(out))
    assert res.returncode == 1, res.stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "Maximum_Iterations" in summary["reason"]
    assert not (out / "setpoints.csv").exists()


@pytest.mark.parametrize("over, key", [
    ({"transcription": {"intervals": 0}}, r"transcription\.intervals"),
    ({"postprocess": {"cycle": -1}}, r"postprocess\.cycle"),
    ({"limits": {"torque_scale": 0}}, r"limits\.torque_scale"),
    ({"law": {"type": "warp"}}, r"law\.type"),
    ({"start": {"joints": [0, 3.14, 4.71]}}, r"start\.joints"),
    ({"start": {"joints": [0, 9.0, 4.71, 0, 0, 3.14]}}, r"start\.joints\[1\]"),
    ({"bogus": 1}, r"bogus"),
    ({"solver": {"print_level": 99}}, r"solver\.print_level = 99, expected 0 to 12"),
    ({"postprocess": {"gridpoints": 10}}, r"postprocess\.gridpoints.*unknown key"),
    ({"postprocess": {"cycle": 1e-9}}, r"postprocess\.cycle = 1e-09, expected at least"),
    ({"postprocess": {"path_tolerance": 0}}, r"postprocess\.path_tolerance"),
    ({"limits": {"torque_scale": 10**400}}, r"limits\.torque_scale = 1000.*finite number"),
    # (fuzzing) falsy values of the wrong type were taken as "no comparison"
    ({"compare": 0}, r"job\.yaml: compare = 0, expected a list of strategies"),
    ({"compare": ""}, r"job\.yaml: compare = '', expected a list of strategies"),
    ({"compare": {}}, r"job\.yaml: compare = \{\}, expected a list of strategies"),
])
def test_job_validation(tmp_path, over, key):
    data = coarse(ROOT / "configs/paper_6dof.yaml", **over)
    with pytest.raises(ConfigError, match=key):
        job_from_dict(data, "job.yaml")


def test_ocp_sampled_table_reexports_with_the_ocp_timing(tmp_path):
    """A table that is the OCP's own jerk-limited motion sampled at the cycle is re-exported at
    another cycle by sampling that motion again (not by TOPP-RA + Ruckig): the new table
    verifies row by row, ends within one cycle of the original, and agrees with the original
    table at the times both have (every 4 ms), up to the tiny stretch that rounds the duration
    to whole cycles."""
    from ocp.app.export import read_setpoints_csv, reexport
    from ocp.profile.tables import verify_table

    path = ROOT / "configs" / "puma560_path.yaml"
    job = job_from_dict(coarse(path), str(path))
    summary = run_job(job, tmp_path, plots=False)
    assert summary["status"] == "solved", summary.get("reason")
    assert summary["profile_timing"] == "OCP (sampled)"
    _, orig = read_setpoints_csv(tmp_path / "setpoints.csv")
    _, tab = read_setpoints_csv(reexport(tmp_path, cycle=job.cycle / 2))
    robot = job.robot
    rep = verify_table(robot, tab, job.cycle / 2, start_q=orig.position[0],
                       target_q=orig.position[-1], effort_scale=job.torque_scale)
    assert rep["ok"], rep["violations"]
    assert abs(tab.time[-1] - orig.time[-1]) <= job.cycle + 1e-12
    # TOPP-RA + Ruckig would give another timing: its own duration is in the summary
    common = min(orig.time.size, (tab.time.size + 1) // 2)
    dq = np.abs(tab.position[: 2 * common - 1: 2] - orig.position[:common])
    span = np.ptp(orig.position, axis=0).max()
    assert dq.max() <= 0.01 * span, dq.max() / span  # measured 0.0037


def test_duplicate_yaml_key_is_bad_input(tmp_path):
    """YAML keys are unique; PyYAML would keep the last one silently."""
    text = (ROOT / "configs" / "paper_6dof.yaml").read_text()
    job = tmp_path / "job.yaml"
    job.write_text(text.replace("robot: robots/", "law: {type: free}\nrobot: "
                                + str(ROOT / "configs" / "robots") + "/", 1))
    res = run_cli("solve", str(job), "--out", str(tmp_path / "out"))
    assert res.returncode == 2, res.stderr
    line = res.stderr.strip()
    assert len(line.splitlines()) == 1 and "duplicate key 'law'" in line, line


def test_cli_usage_errors_are_one_line_exit_2(tmp_path):
    res = run_cli("export", str(tmp_path), "--cycle", "abc")
    assert res.returncode == 2 and len(res.stderr.strip().splitlines()) == 1, res.stderr
    assert "invalid float value: 'abc'" in res.stderr
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    res = run_cli("solve", str(ROOT / "configs" / "paper_6dof.yaml"), "--out", str(a_file))
    assert res.returncode == 2 and "is a file, expected a folder" in res.stderr, res.stderr
    assert len(res.stderr.strip().splitlines()) == 1


@pytest.mark.parametrize("command, job", [("solve", "paper_6dof.yaml"),
                                          ("study", "studies/payload.yaml")])
def test_out_below_a_file_is_one_line_exit_2_before_any_work(tmp_path, command, job):
    """--out whose parent is a file cannot be made: bad input (exit 2), found before the job
    runs, not a FileExistsError traceback once the solve is done."""
    a_file = tmp_path / "file.txt"
    a_file.write_text("x")
    res = run_cli(command, str(ROOT / "configs" / job), "--out", str(a_file / "sub" / "out"))
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert f"--out {a_file / 'sub' / 'out'}" in lines[0] and f"{a_file} is a file" in lines[0]
    assert a_file.read_text() == "x"


def test_bad_input_clears_an_earlier_runs_plots(tmp_path):
    out = tmp_path / "out"
    (out / "plots").mkdir(parents=True)
    (out / "plots" / "efforts.png").write_bytes(b"old")
    (out / "summary.json").write_text('{"status": "solved"}')
    data = coarse(ROOT / "configs/paper_6dof.yaml", target={"position": [3.0, 0.0, 0.5]})
    res = run_cli("solve", str(write_job(tmp_path, data)), "--out", str(out))
    assert res.returncode == 2
    assert not (out / "summary.json").exists() and not (out / "plots").exists()


def test_path_tolerance_is_enforced(tmp_path):
    """A law residual above postprocess.path_tolerance is a failed job (exit 1 semantics:
    status failed, no table), the residual and the tolerance named in the reason."""
    path = ROOT / "configs" / "puma560_path.yaml"
    data = coarse(path, postprocess={"path_tolerance": 1e-12})
    summary = run_job(job_from_dict(data, str(path)), tmp_path, plots=False)
    assert summary["status"] == "failed"
    assert "leaves the law's path by" in summary["reason"]
    assert "path_tolerance" in summary["reason"] and "intervals" in summary["hint"]
    assert not (tmp_path / "setpoints.csv").exists()
    # with the default tolerance the same job solves, its residuals within it
    summary = run_job(job_from_dict(coarse(path), str(path)), tmp_path, plots=False)
    assert summary["status"] == "solved"
    assert summary["ocp_verification"]["law_residual_m"] <= 0.005
    assert summary["verification"]["law_residual_m"] <= 0.005


def test_keep_orientation_target_that_cannot_keep_it_is_bad_input():
    """orientation: keep with a target the tool cannot reach in its start orientation: exit 2
    with the nearest pose (checked before solving). Target given in joints that turn the tool:
    the angle is named."""
    path = ROOT / "configs" / "paper_6dof_free.yaml"
    data = coarse(path, law={"type": "free", "orientation": "keep"})
    with pytest.raises(ConfigError, match="cannot be reached with the tool's start orientation"):
        from ocp.app.pipeline import build_problem

        build_problem(job_from_dict(data, str(path)))
    start = data["start"]["joints"]
    turned = list(start)
    turned[5] += 0.3  # the last joint turns the tool about its own axis
    data = coarse(path, law={"type": "free", "orientation": "keep"},
                  target={"joints": turned})
    with pytest.raises(ConfigError, match=r"turn the tool by 0\.3 rad"):
        build_problem(job_from_dict(data, str(path)))


def test_robot_without_acceleration_limits(tmp_path):
    """The acceleration limit is optional. The free law solves (its OCP-sampled table verifies
    row by row); accel_decel must not crash (it once took the square root of a missing ratio):
    without an acceleration limit its torque-limited acceleration steps are far beyond what the
    jerk limit can follow near the line, so it fails honestly, naming the path tolerance."""
    robot = yaml.safe_load((ROOT / "configs" / "robots" / "paper_6dof.yaml").read_text())
    for joint in robot["joints"]:
        joint["limits"].pop("acceleration", None)
    data = coarse(ROOT / "configs/paper_6dof.yaml", law={"type": "free"})
    data["robot"] = robot
    summary = run_job(job_from_dict(data, "job.yaml"), tmp_path, plots=False)
    assert summary["status"] == "solved", summary.get("reason")
    assert summary["ocp_verification"]["max_acceleration_ratio"] is None
    assert summary["verification"]["max_jerk_ratio"] <= 1 + 1e-6
    data = coarse(ROOT / "configs/paper_6dof.yaml")
    data["robot"] = robot
    summary = run_job(job_from_dict(data, "job.yaml"), tmp_path / "ad", plots=False)
    assert summary["status"] in ("solved", "failed")
    if summary["status"] == "failed":
        assert "path_tolerance" in summary["reason"], summary["reason"]


@pytest.mark.parametrize("scheme", ["hermite_simpson", "radau"])
def test_free_law_table_is_never_slower_than_the_point_to_point_move(tmp_path, scheme):
    """The free law fixes only the end points, so the effort-limited jerk-limited Ruckig move
    between the same joints (compare.ptp_move, verified row by row) is one admissible table:
    the job's table must not be slower. Radau has no jerk rows, so its OCP table is TOPP-RA +
    Ruckig smoothing and is the case where the point-to-point table wins. A re-export at
    another cycle keeps the chosen timing (within one cycle)."""
    from ocp.app.export import read_setpoints_csv, reexport

    path = ROOT / "configs" / "paper_6dof_free.yaml"
    data = coarse(path)
    data["transcription"]["scheme"] = scheme
    job = job_from_dict(data, str(path))
    summary = run_job(job, tmp_path, plots=False)
    assert summary["status"] == "solved", summary.get("reason")
    ref = summary["ptp_reference"]
    assert ref["status"] == "solved"
    assert summary["cycle_time_s"] <= ref["cycle_time_s"] + 1e-12, (summary["profile_timing"],
                                                                     summary["cycle_time_s"], ref)
    _, tab = read_setpoints_csv(reexport(tmp_path, cycle=job.cycle / 2))
    assert abs(tab.time[-1] - summary["cycle_time_s"]) <= job.cycle + 1e-12, \
        (summary["profile_timing"], tab.time[-1], summary["cycle_time_s"])


def test_table_that_strays_from_the_line_is_slowed_until_it_holds_the_tolerance(tmp_path):
    """Ruckig's jerk-limited tracking of the TOPP-RA motion cuts the corners of the joint path;
    on this accel_decel move (robustness sweep) the table left the line by ~9 mm. The pipeline
    slows the motion by the least factor (bisection) that keeps the table within
    postprocess.path_tolerance; the distance is recomputed here from the CSV's joints."""
    from ocp.app.export import read_setpoints_csv

    data = coarse(ROOT / "configs/paper_6dof.yaml",
                  target={"position": [0.24222583034260164, -0.35406051448940884,
                                       0.8942844249710551]})
    job = job_from_dict(data, "job.yaml")
    summary = run_job(job, tmp_path, plots=False)
    assert summary["status"] == "solved", summary.get("reason")
    repair = summary.get("path_repair")
    assert repair and repair["time_scale"] > 1.0, summary["profile_timing"]
    _, tab = read_setpoints_csv(tmp_path / "setpoints.csv")
    dist = distance_to_segment(job, tab.position)
    assert dist <= job.path_tolerance, dist
    # the least slow-down: the bisection's last failing scale strayed beyond the tolerance
    failing = [a for a in repair["attempts"] if a.get("path_ratio", 0) > 1.0]
    assert failing and max(a["scale"] for a in failing) < repair["time_scale"]


def test_law_timed_table_that_strays_keeps_the_law_slowed(tmp_path):
    """accel_decel with postprocess.timing law: Ruckig tracking the law's acceleration steps
    strays from the line; the table is the same law slowed by the least factor that keeps it
    within path_tolerance (profile_timing stays 'law (OCP)'), checked from the CSV."""
    from ocp.app.export import read_setpoints_csv
    from ocp.app.study import load_study

    study = load_study(ROOT / "configs" / "studies" / "workspace.yaml")
    job = job_from_dict(study.cases[0].job, study.source)
    summary = run_job(job, tmp_path, plots=False)
    assert summary["status"] == "solved", summary.get("reason")
    assert summary["profile_timing"] == "law (OCP)"
    repair = summary.get("law_path_repair")
    assert repair and repair["time_scale"] > 1.0
    assert summary["law_time_scale"] == repair["time_scale"]
    _, tab = read_setpoints_csv(tmp_path / "setpoints.csv")
    assert distance_to_segment(job, tab.position) <= job.path_tolerance
    assert tab.time[-1] >= summary["ocp_cycle_time_s"] * repair["time_scale"] - 1e-9


def test_a_dwell_longer_than_a_table_is_bad_input(tmp_path):
    """(fuzzing) a dwell of 1e9 s solved the whole cycle, then asked numpy for 1.8 TiB of rows
    at rest: now refused at load, naming the move, before anything is solved or written."""
    data = read_job_dict(ROOT / "configs/ur5_cycle.yaml")
    data["moves"][-1]["dwell"] = 1.0e9
    res = run_cli("solve", str(write_job(tmp_path, data)), "--out", str(tmp_path / "out"))
    assert res.returncode == 2, res.stderr
    lines = res.stderr.strip().splitlines()
    k = len(data["moves"]) - 1
    assert len(lines) == 1 and f"moves[{k}].dwell = 1000000000.0" in lines[0], lines
    rows = f"{1e9 / data['postprocess']['cycle']:.3g} rows"
    assert rows in lines[0] and "1,000,000" in lines[0], lines
    assert not (tmp_path / "out").exists()
    # the dwells add up: each within the cap, all together beyond it
    for mv in data["moves"]:
        if not mv.get("via"):
            mv["dwell"] = 3000.0
    with pytest.raises(ConfigError, match=r"moves = 'dwells of \d+ s in all'.*rows"):
        job_from_dict(data, "job.yaml")


def test_a_motion_longer_than_a_table_fails_before_its_rows(tmp_path, monkeypatch):
    """A motion whose table would pass MAX_TABLE_ROWS rows ends after the solve, before any
    row is made: status failed, a reason and hint that say so, only summary.json written. (The
    cap lowered to 100 rows for the paper job's 1.08 s at 4 ms, 271 rows: a motion of over an
    hour takes minutes to solve and to refuse.)"""
    import ocp.profile.tables as tables

    monkeypatch.setattr(tables, "MAX_TABLE_ROWS", 100)
    out = tmp_path / "out"
    summary = run_job(job_from_dict(coarse(ROOT / "configs/paper_6dof.yaml", plots=False),
                                    "job.yaml"), out)
    assert summary["status"] == "failed" and "rows of the setpoint table" in summary["reason"]
    assert f"{summary['ocp_cycle_time_s'] / 0.004:.3g} rows" in summary["reason"]
    assert "more than 100 " in summary["reason"] and "postprocess.cycle" in summary["hint"]
    assert sorted(p.name for p in out.iterdir()) == ["summary.json"]
    # at the cap itself the table is made
    monkeypatch.setattr(tables, "MAX_TABLE_ROWS", 1000)
    assert run_job(job_from_dict(coarse(ROOT / "configs/paper_6dof.yaml", plots=False),
                                 "job.yaml"), out)["status"] == "solved"


def test_export_refuses_a_table_of_too_many_rows():
    from ocp.app.export import check_table_rows

    check_table_rows({"cycle_time_s": 9.0}, 1e-5)  # 9e5 rows: within the cap
    with pytest.raises(ConfigError, match=r"export: --cycle = 1e-05, the table: 11 s .*1\.1e\+06"):
        check_table_rows({"cycle_time_s": 11.0}, 1e-5)
