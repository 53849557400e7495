"""Studies: validation, case expansion, local workers vs a Dask LocalCluster, resuming, line sizing.

The 6-case study is the paper arm with the ``free`` law on a 12-interval mesh: 2 payloads x 3
targets, the third target out of reach on purpose (2 infeasible cases).
"""

from __future__ import annotations

import csv
import json
import math
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import yaml

from models.errors import ConfigError
from ocp.app.job import job_from_dict, read_job_dict
from ocp.app.study import line_sizing, load_study, run_case, run_study

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "configs" / "paper_6dof.yaml"
TARGETS = [[0.35, -0.25, 0.75], [0.25, -0.35, 0.65], [2.0, 2.0, 2.0]]  # the last: out of reach
MASSES = [5.0, 15.0]
FAST = {"law.type": "free", "transcription.intervals": 12}
TIMING = ("solve_time_s", "setup_time_s", "case_wall_s", "finished_at")
CYCLE_TOL = 1e-9  # the same deterministic solver runs on both executors


def write_study(directory: Path, **over) -> Path:
    data = {"name": "six", "base": str(BASE), "mode": "grid", "set": dict(FAST), "plots": False,
            "axes": [{"key": "robot.joints[5].link.mass", "values": MASSES},
                     {"key": "target.position", "values": TARGETS}]}
    data.update(over)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "study.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def read_csv(path: Path) -> list[dict]:
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def comparable(rows: list[dict]) -> list[dict]:
    return [{k: v for k, v in r.items() if k not in TIMING} for r in rows]


@pytest.fixture(scope="module")
def six(tmp_path_factory):
    """The 6-case study run once with 2 local workers: (study file, out dir, summary, rows)."""
    d = tmp_path_factory.mktemp("six")
    path = write_study(d)
    out = d / "local"
    summary = run_study(load_study(path), out, workers=2)
    return path, out, summary, read_csv(out / "study.csv")


# ------------------------------------------------------------------------------------------------
# validation: one line naming the file, the key path, the value and what was expected
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("over, pattern", [
    ({"axes": [{"key": "robot.joints[9].link.mass", "values": [1.0]}]},
     r"axes\[0\]\.key = 'robot\.joints\[9\]\.link\.mass', names nothing in the base job .*"
     r"robot\.joints has 6 entries"),
    ({"axes": [{"key": "robot.joints[5].lnk.mass", "values": [1.0]}]},
     r"axes\[0\]\.key .*robot\.joints\[5\] has no key 'lnk'"),
    ({"axes": [{"key": "limits.torqe_scale", "values": [0.5]}]},
     r"limits\.torqe_scale = 0\.5, unknown key .*\(case 0\)"),
    ({"axes": [{"key": "robot..mass", "values": [1.0]}]}, r"axes\[0\]\.key = 'robot\.\.mass'"),
    ({"axes": [{"key": "name.first", "values": [1.0]}]}, r"name = 'paper-move' is not a mapping"),
    ({"axes": [{"key": "law.type", "values": ["bang_bang"]}]},
     r"law\.type = 'bang_bang', expected one of"),
    ({"mode": "cross"}, r"mode = 'cross', expected one of grid, zip"),
    ({"mode": "zip"}, r"axes\[1\] = 'target\.position', has 3 values but axes\[0\] "
                      r"\(robot\.joints\[5\]\.link\.mass\) has 2"),
    ({"axes": []}, r"axes = \[\], expected at least one axis"),
    ({"axes": [{"key": "limits.torque_scale", "values": []}]}, r"axes\[0\]\.values = \[\]"),
    ({"axes": [{"key": "limits.torque_scale", "values": [1], "workspace": {}}]},
     r"axes\[0\] = .*expected exactly one of values"),
    ({"axes": [{"key": "limits.torque_scale", "values": [1]},
               {"key": "limits.torque_scale", "values": [2]}]},
     r"axes\[1\]\.key = 'limits\.torque_scale', is swept by an earlier axis"),
    ({"set": {"transcription.intervalls": 20}}, r"transcription\.intervalls = 20, unknown key"),
    ({"set": {"transcription.intervals.x": 1}},
     r"set\.transcription\.intervals\.x = 1, names nothing .*transcription\.intervals = 50 is "
     r"not a mapping"),
    ({"set": {"solver.tol": 1e-6}, "axes": [{"key": "solver.tol.x", "values": [1]}]},
     r"axes\[0\]\.key = 'solver\.tol\.x', names nothing .*solver\.tol = 1e-06 is not a "
     r"mapping"),
    ({"base": "missing.yaml"}, r"base = 'missing\.yaml', cannot be read: .*not found"),
    ({"colour": "red"}, r"colour = 'red', unknown key"),
    # (fuzzing) the job's keys in full, without the loader's own _robot_source
    ({"set": {"nope.x": 1}}, r"set\.nope\.x = 1, names nothing .*the job has no key 'nope' "
                             r"\(its keys: name, robot, start, target, law, limits, "
                             r"transcription, postprocess\)$"),
    # (fuzzing) a robot file value that cannot be read is that value's problem (it was
    # "names nothing in the base job", or only the robot path without the study file)
    ({"set": {"robot": "nope.yaml"}}, r"study\.yaml: set\.robot = 'nope\.yaml', cannot be read: "
                                      r".*nope\.yaml: robot file not found$"),
    ({"axes": [{"key": "robot", "values": [str(BASE.parent / "robots" / "paper_6dof.yaml"),
                                           "nope.yaml"]}]},
     r"study\.yaml: axes\[0\]\.values\[1\] = 'nope\.yaml', expected a robot file \(relative "
     r"to the study file\): .*nope\.yaml: robot file not found \(case 1\)"),
    ({"axes": [{"key": "robot", "values": ["."]}]},
     r"study\.yaml: axes\[0\]\.values\[0\] = '\.', expected a robot file .*is a directory"),
])
def test_bad_study_is_one_config_error(tmp_path, over, pattern):
    path = write_study(tmp_path, **over)
    with pytest.raises(ConfigError, match=pattern) as err:
        load_study(path)
    assert str(path) in str(err.value)
    assert "\n" not in str(err.value)


def test_a_bad_value_in_the_base_job_names_the_base_job(tmp_path):
    """A case's job is the base job with the study's values: an error in it names the base
    job file too (it named only the study file, where the key is not)."""
    base = tmp_path / "base.yaml"
    base.write_text(BASE.read_text().replace("cycle: 0.004", "cycle: -0.004").replace(
        "robots/paper_6dof.yaml", str(BASE.parent / "robots" / "paper_6dof.yaml")))
    path = write_study(tmp_path, base="base.yaml",
                       axes=[{"key": "limits.torque_scale", "values": [0.9, 1.0]}])
    with pytest.raises(ConfigError, match=r"base job base\.yaml .*postprocess\.cycle = "
                                          r"-0\.004, .*\(cases 0, 1\)") as err:
        load_study(path)
    assert "\n" not in str(err.value)


WS = "target.position"


@pytest.mark.parametrize("ws, pattern", [
    ({"box": {"min": [0.3, -0.3, 0.7], "max": [0.4, -0.2, 0.7]}}, r"workspace\.spacing is "
                                                                  r"missing"),
    ({"box": {"min": [0.3, -0.3, 0.7], "max": [0.2, -0.2, 0.7]}, "spacing": 0.05},
     r"workspace\.box\.max = \[0\.2, -0\.2, 0\.7\], must be >= box\.min"),
    ({"box": {"min": [0.3, -0.3], "max": [0.4, -0.2, 0.7]}, "spacing": 0.05},
     r"workspace\.box\.min = \[0\.3, -0\.3\], expected 3 numbers"),
    ({"box": {"min": [0, 0, 0], "max": [1, 1, 1]}, "spacing": 0.0},
     r"workspace\.spacing = 0\.0, must be > 0"),
    ({"box": {"min": [0, 0, 0], "max": [1, 1, 1]}, "spacing": 0.001},
     r"workspace\.spacing = 0\.001, gives 1003003001 points"),
    ({"plane": {"origin": [0, 0, 0], "u": [1, 0, 0], "v": [2, 0, 0]}, "spacing": 0.1},
     r"workspace\.plane\.v = \[2\.0, 0\.0, 0\.0\], is parallel to plane\.u"),
    ({"plane": {"origin": [0, 0, 0], "u": [1, 0, 0]}, "spacing": 0.1},
     r"workspace\.plane\.v is missing"),
    ({"box": {"min": [0, 0, 0], "max": [1, 1, 1]}, "plane": {}, "spacing": 0.1},
     r"expected exactly one of box"),
    ({"sphere": {}, "spacing": 0.1}, r"workspace\.sphere = \{\}, unknown key"),
])
def test_bad_workspace_is_one_config_error(tmp_path, ws, pattern):
    path = write_study(tmp_path, axes=[{"key": WS, "workspace": ws}])
    with pytest.raises(ConfigError, match=pattern):
        load_study(path)


def test_workspace_axis_needs_a_gripper_point(tmp_path):
    path = write_study(tmp_path, axes=[{"key": "limits.torque_scale", "workspace": {
        "box": {"min": [0, 0, 0], "max": [1, 1, 1]}, "spacing": 0.5}}])
    with pytest.raises(ConfigError, match=r"axes\[0\]\.key = 'limits\.torque_scale', a "
                                          r"workspace axis sets a gripper point"):
        load_study(path)


# ------------------------------------------------------------------------------------------------
# case expansion
# ------------------------------------------------------------------------------------------------
def test_grid_cases_are_the_product_and_hash_their_resolved_jobs(tmp_path):
    study = load_study(write_study(tmp_path))
    assert len(study.cases) == 6
    expected = [(m, t) for m in MASSES for t in TARGETS]  # first axis slowest
    for case, (m, t) in zip(study.cases, expected):
        assert case.values == {"robot.joints[5].link.mass": m, "target.position": t}
        # the same job built by hand from the base file: same digest
        d = read_job_dict(BASE)
        d["law"]["type"] = "free"
        d["transcription"]["intervals"] = 12
        d["robot"]["joints"][5]["link"]["mass"] = m
        d["target"] = {"position": t}
        d.pop("_robot_source")
        assert case.digest == job_from_dict(d, "by hand").digest
    assert len({c.digest for c in study.cases}) == 6
    assert len({c.group for c in study.cases}) == 1  # one NLP structure serves all


def test_zip_cases_pair_values(tmp_path):
    path = write_study(tmp_path, mode="zip", axes=[
        {"key": "limits.torque_scale", "values": [0.8, 0.9, 1.0]},
        {"key": "target.position", "values": TARGETS}])
    study = load_study(path)
    assert [(c.values["limits.torque_scale"], c.values["target.position"])
            for c in study.cases] == list(zip([0.8, 0.9, 1.0], TARGETS))


def test_endpoint_override_replaces_the_endpoint(tmp_path):
    q = [0.0, 3.0, 4.5, 0.0, 0.1, 3.0]
    study = load_study(write_study(tmp_path, axes=[{"key": "target.joints", "values": [q]}]))
    assert study.cases[0].job["target"] == {"joints": q}


def test_box_workspace_points(tmp_path):
    lo, hi, s = [0.30, -0.30, 0.70], [0.40, -0.20, 0.80], 0.05
    study = load_study(write_study(tmp_path, axes=[
        {"key": WS, "workspace": {"box": {"min": lo, "max": hi}, "spacing": s}}]))
    got = np.array([c.values[WS] for c in study.cases])
    ref = np.array([[x, y, z] for z in (0.70, 0.75, 0.80) for y in (-0.30, -0.25, -0.20)
                    for x in (0.30, 0.35, 0.40)])
    assert got.shape == (27, 3)
    np.testing.assert_allclose(got, ref, atol=1e-9)
    assert [c.extra["target_x"] for c in study.cases] == [c.values[WS][0] for c in study.cases]
    assert study.heatmap == ("target_x", "target_y")
    assert study.plot_axes == ["target_x", "target_y", "target_z"]


def test_plane_workspace_points(tmp_path):
    o, u, v = np.array([0.2, -0.4, 0.6]), np.array([0.0, 0.3, 0.0]), np.array([0.1, 0.0, 0.1])
    study = load_study(write_study(tmp_path, axes=[
        {"key": WS, "workspace": {"plane": {"origin": o.tolist(), "u": u.tolist(),
                                            "v": v.tolist()}, "spacing": 0.1}}]))
    pts = np.array([c.values[WS] for c in study.cases])
    # |u| = 0.3 -> 4 points along u; |v| = 0.1414 -> 2 points along v
    assert pts.shape == (8, 3)
    uh, vh = u / np.linalg.norm(u), v / np.linalg.norm(v)
    ref = np.array([o + i * 0.1 * uh + j * 0.1 * vh for j in range(2) for i in range(4)])
    np.testing.assert_allclose(pts, ref, atol=1e-9)
    normal = np.cross(u, v)
    np.testing.assert_allclose((pts - o) @ normal, 0.0, atol=1e-9)
    assert [c.extra["target_u"] for c in study.cases[:4]] == pytest.approx([0, 0.1, 0.2, 0.3])
    assert study.heatmap == ("target_u", "target_v")
    assert study.plot_axes == ["target_u", "target_v"]


def test_dry_run_lists_the_cases(tmp_path):
    path = write_study(tmp_path)
    res = subprocess.run([sys.executable, "-m", "ocp.app.cli", "study", str(path), "--dry-run",
                          "--out", str(tmp_path / "out")], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 0, res.stderr
    lines = res.stdout.strip().splitlines()
    assert len(lines) == 7
    for k, (m, t) in enumerate((m, t) for m in MASSES for t in TARGETS):
        assert lines[k].split()[0] == str(k)
        assert f"robot.joints[5].link.mass={m}" in lines[k]
        assert f"target.position={json.dumps(t)}" in lines[k]
    assert lines[-1].startswith("6 cases (grid of 2 x 3); 0 finished")
    assert not (tmp_path / "out").exists()  # nothing ran, nothing written


def test_bad_study_exits_2_with_one_line(tmp_path):
    path = write_study(tmp_path, axes=[{"key": "robot.joints[9].link.mass", "values": [1.0]}])
    res = subprocess.run([sys.executable, "-m", "ocp.app.cli", "study", str(path)],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2
    err = res.stderr.strip().splitlines()
    assert len(err) == 1 and "robot.joints[9].link.mass" in err[0] and str(path) in err[0]


@pytest.mark.parametrize("args, pattern", [
    (["--workers", "0"], "--workers = 0, must be >= 1"),
    (["--workers", "2", "--scheduler", "tcp://127.0.0.1:8786"], "drop --workers"),
])
def test_bad_study_options_exit_2(tmp_path, args, pattern):
    path = write_study(tmp_path)
    res = subprocess.run([sys.executable, "-m", "ocp.app.cli", "study", str(path),
                          "--out", str(tmp_path / "out"), *args],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and pattern in res.stderr
    assert not (tmp_path / "out").exists()


# ------------------------------------------------------------------------------------------------
# running: outcomes, local vs Dask, resuming
# ------------------------------------------------------------------------------------------------
def test_six_case_study_outcomes(six):
    path, out, summary, rows = six
    assert [r["status"] for r in rows] == ["solved", "solved", "infeasible"] * 2
    assert summary["solved"] == 4 and summary["infeasible"] == 2 and summary["ran"] == 6
    assert summary["skipped"] == 0 and summary["complete"]
    for r in rows:
        if r["status"] == "infeasible":
            assert "target.position = [2.0, 2.0, 2.0] is unreachable" in r["reason"]
            assert r["cycle_time_s"] == ""
            continue
        assert float(r["cycle_time_s"]) > 0 and int(r["iterations"]) > 0
        for k in ("max_torque_ratio", "max_velocity_ratio", "max_jerk_ratio"):
            assert float(r[k]) <= 1 + 1e-6
    # the NLP is built once per worker process, not per case
    assert 1 <= summary["nlp_builds"] <= 2
    assert sum(float(r["setup_time_s"]) > 0 for r in rows) <= 2
    # every case file is the record of its row
    for r in rows:
        rec = json.loads((out / "cases" / f"{r['digest']}.json").read_text())
        assert rec["status"] == r["status"] and rec["digest"] == r["digest"]
    js = json.loads((out / "study.json").read_text())
    assert js["cases"] == 6 and js["versions"]["casadi"] and js["machine"]["logical_cpus"]
    assert js["wall_time_s"] > 0


def test_study_case_matches_a_job_run_directly(six):
    """Case 4 (15 kg, second target) against run_job on the same job built by hand."""
    from ocp.app.pipeline import run_job

    _, _, _, rows = six
    d = read_job_dict(BASE)
    d["law"]["type"] = "free"
    d["transcription"]["intervals"] = 12
    d["robot"]["joints"][5]["link"]["mass"] = 15.0
    d["target"] = {"position": TARGETS[1]}
    s = run_job(job_from_dict(d, str(BASE)), Path("."), write=False)
    assert rows[4]["status"] == "solved"
    assert float(rows[4]["ocp_cycle_time_s"]) == pytest.approx(s["ocp_cycle_time_s"], abs=1e-7)
    assert float(rows[4]["cycle_time_s"]) == pytest.approx(s["cycle_time_s"], abs=1e-7)


def test_dask_local_cluster_gives_the_same_table(six, tmp_path):
    distributed = pytest.importorskip("distributed")
    path, _, _, local_rows = six
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster:
        summary = run_study(load_study(path), tmp_path / "dask",
                            scheduler=cluster.scheduler_address)
    dask_rows = read_csv(tmp_path / "dask" / "study.csv")
    assert summary["ran"] == 6 and summary["lost"] == 0
    assert len(dask_rows) == len(local_rows) == 6
    for a, b in zip(comparable(local_rows), comparable(dask_rows)):
        for k in a:
            if k in ("cycle_time_s", "ocp_cycle_time_s") and a[k]:
                assert float(a[k]) == pytest.approx(float(b[k]), abs=CYCLE_TOL), k
            elif k in ("max_torque_ratio", "max_velocity_ratio", "max_acceleration_ratio",
                       "max_jerk_ratio", "law_residual_m") and a[k]:
                assert float(a[k]) == pytest.approx(float(b[k]), abs=1e-7), k
            else:
                assert a[k] == b[k], k
    js = json.loads((tmp_path / "dask" / "study.json").read_text())
    assert js["execution"]["scheduler"] == summary["execution"]["scheduler"]


def test_rerun_skips_every_case(six, tmp_path):
    path, out, _, rows = six
    copy = tmp_path / "again"
    shutil.copytree(out, copy)
    seen = []
    summary = run_study(load_study(path), copy, workers=2, on_progress=seen.append)
    assert summary["skipped"] == 6 and summary["ran"] == 0
    assert seen[0]["phase"] == "start" and seen[0]["total"] == 0 and seen[0]["skipped"] == 6
    assert read_csv(copy / "study.csv") == rows  # the same table, timings and all


def test_changing_one_axis_value_reruns_only_its_cases(six, tmp_path):
    path, out, _, rows = six
    copy = tmp_path / "changed"
    shutil.copytree(out, copy)
    new_target = [0.30, -0.30, 0.70]
    changed = write_study(tmp_path / "edit", axes=[
        {"key": "robot.joints[5].link.mass", "values": MASSES},
        {"key": "target.position", "values": [TARGETS[0], new_target, TARGETS[2]]}])
    summary = run_study(load_study(changed), copy, workers=2)
    assert summary["ran"] == 2 and summary["skipped"] == 4
    new = read_csv(copy / "study.csv")
    for k, (a, b) in enumerate(zip(rows, new)):
        if k in (1, 4):  # the cases with the changed target
            assert a["digest"] != b["digest"] and a["finished_at"] != b["finished_at"]
            assert b["target.position"] == json.dumps(new_target)
            assert b["status"] == "solved"
        else:
            assert a == b


def test_case_error_is_recorded_not_raised(monkeypatch):
    import ocp.app.pipeline

    def boom(*args, **kwargs):
        raise RuntimeError("exploded on purpose")

    monkeypatch.setattr(ocp.app.pipeline, "run_job", boom)
    d = read_job_dict(BASE)
    d.pop("_robot_source")
    rec = run_case(d, "test")
    assert rec["status"] == "error" and rec["reason"] == "RuntimeError: exploded on purpose"
    assert rec["cycle_time_s"] is None
    json.dumps(rec)  # plain JSON data


# ------------------------------------------------------------------------------------------------
# line sizing
# ------------------------------------------------------------------------------------------------
def test_line_sizing_counts_robots_by_hand():
    from ocp.app.study import Line, Operation, Study

    study = Study(name="l", source="s", base="b", mode="grid", axes=[], plots=False,
                  line=Line(0.6, [Operation("a", [], 1), Operation("b", [], 2)]),
                  variants=[{"v": 0}, {"v": 1}, {"v": 2}])
    rows = [
        {"_variant": 0, "operation": "a", "status": "solved", "cycle_time_s": 0.2},
        {"_variant": 0, "operation": "b", "status": "solved", "cycle_time_s": 0.5},  # 1.2 s
        {"_variant": 1, "operation": "a", "status": "solved", "cycle_time_s": 0.25},
        {"_variant": 1, "operation": "b", "status": "solved", "cycle_time_s": 0.5},  # 1.25 s
        {"_variant": 2, "operation": "a", "status": "solved", "cycle_time_s": 0.2},
        {"_variant": 2, "operation": "b", "status": "infeasible", "cycle_time_s": None,
         "reason": "unreachable"},
    ]
    res = line_sizing(study, rows)["variants"]
    # 0.2 + 2 x 0.5 = 1.2 s = 2 takts exactly (1.2 / 0.6 is 2.0000000000000004 in floats)
    assert res[0]["cycle_per_part_s"] == pytest.approx(1.2) and res[0]["robots"] == 2
    assert res[1]["robots"] == 3 and res[1]["utilisation"] == pytest.approx(1.25 / 1.8)
    assert res[2]["robots"] is None and "b: infeasible (unreachable)" in res[2]["reason"]


def test_line_study_end_to_end(tmp_path):
    """2 drive variants x 2 operations; robots = ceil(cycle per part / takt) from the table."""
    path = write_study(tmp_path, axes=[{"key": "limits.torque_scale", "name": "drive",
                                        "values": [0.7, 1.0]}],
                       line={"takt_time": 0.5, "operations": [
                           {"name": "pick", "target": TARGETS[0]},
                           {"name": "place", "count": 2,
                            "set": {"start.position": TARGETS[0],
                                    "target.position": TARGETS[1]}}]})
    study = load_study(path)
    assert [c.operation for c in study.cases] == ["pick", "place"] * 2
    summary = run_study(study, tmp_path / "out", workers=2)
    rows = read_csv(tmp_path / "out" / "study.csv")
    line = read_csv(tmp_path / "out" / "line.csv")
    assert len(line) == 2
    for v, lrow in enumerate(line):
        mine = {r["operation"]: float(r["cycle_time_s"]) for r in rows
                if r["drive"] == lrow["drive"]}
        cpp = mine["pick"] + 2 * mine["place"]
        assert float(lrow["cycle_per_part_s"]) == pytest.approx(cpp, rel=1e-12)
        assert int(lrow["robots"]) == math.ceil(cpp / 0.5)
        assert summary["line"]["variants"][v]["robots"] == int(lrow["robots"])


def test_operation_and_axis_must_not_set_the_same_value(tmp_path):
    path = write_study(tmp_path, line={"takt_time": 1.0, "operations": [
        {"name": "pick", "target": [0.3, -0.3, 0.7]}]})
    with pytest.raises(ConfigError, match=r"line\.operations\[0\]\.set\.target\.position .*is "
                                          r"also swept by an axis"):
        load_study(path)


# ------------------------------------------------------------------------------------------------
# plots of a workspace study, Ctrl-C
# ------------------------------------------------------------------------------------------------
def test_workspace_study_writes_a_heat_map(tmp_path):
    path = write_study(tmp_path, plots=True, axes=[{"key": WS, "workspace": {"plane": {
        "origin": [0.30, -0.30, 0.70], "u": [0.05, 0.0, 0.0], "v": [0.0, 0.05, 0.0]},
        "spacing": 0.05}}])
    summary = run_study(load_study(path), tmp_path / "out", workers=2)
    assert summary["solved"] == 4
    rows = read_csv(tmp_path / "out" / "study.csv")
    assert sorted((float(r["target_u"]), float(r["target_v"])) for r in rows) == \
        [(0.0, 0.0), (0.0, 0.05), (0.05, 0.0), (0.05, 0.05)]
    plots = tmp_path / "out" / "plots"
    for name in ("cycle_time_heatmap.png", "solve_time_hist.png", "cycle_time_vs_target_u.png",
                 "cycle_time_vs_target_v.png"):
        assert (plots / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name


def test_ctrl_c_keeps_finished_cases_and_resumes(tmp_path):
    path = write_study(tmp_path, axes=[
        {"key": "robot.joints[5].link.mass", "values": MASSES},
        {"key": "target.position", "values": [TARGETS[0], TARGETS[1], [0.30, -0.30, 0.70],
                                              [0.40, -0.20, 0.70]]}])
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ocp.app.cli", "study", str(path), "--out", str(out),
           "--workers", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline and not list((out / "cases").glob("*.json")):
        time.sleep(0.05)
    time.sleep(0.3)
    proc.send_signal(signal.SIGINT)
    stdout, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    kept = list((out / "cases").glob("*.json"))
    assert 1 <= len(kept) < 8, stderr
    assert "interrupted" in stderr and "rerun the same command to resume" in stderr
    js = json.loads((out / "study.json").read_text())
    assert js["complete"] is False and js["not_run"] == 8 - len(kept)
    assert not list((out / "cases").glob(".*"))  # no half-written case file
    for p in kept:  # the worker that ran it was stopped with the study
        pid = int(json.loads(p.read_text())["worker"].rsplit(":", 1)[1])
        with pytest.raises(ProcessLookupError):
            for _ in range(100):
                os.kill(pid, 0)
                time.sleep(0.05)
    res = subprocess.run(cmd + ["--quiet"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stderr
    assert f"{len(kept)} finished earlier (skipped), {8 - len(kept)} to run" in res.stderr
    assert f"{len(kept)} reused, {8 - len(kept)} run" in res.stdout


# ------------------------------------------------------------------------------------------------
# the example studies
# ------------------------------------------------------------------------------------------------
EXAMPLES = sorted((ROOT / "configs" / "studies").glob("*.yaml"))


@pytest.mark.parametrize("path", EXAMPLES, ids=[p.stem for p in EXAMPLES])
def test_example_study_validates(path):
    study = load_study(path)
    assert study.cases and len({c.digest for c in study.cases}) == len(study.cases)


@pytest.mark.slow
def test_payload_example_runs(tmp_path):
    """Every case solves except where the drives cannot hold the part at the move's start
    (the 70 kg part at 0.6 of the drives, from the pick and the place point): those are
    infeasible, and their variant gets no robot count. Reference for which: the gravity torques
    at the case's start joints by Pinocchio (the same robot file, the case's payload) against
    the scaled effort limits."""
    import pinocchio as pin

    from ocp.problem.min_time import resolve_endpoint
    from tests.models.test_pinocchio import pinocchio_from_dict

    path = ROOT / "configs" / "studies" / "payload.yaml"
    study = load_study(path)
    summary = run_study(study, tmp_path, workers=2)
    rows = {int(r["case"]): r for r in read_csv(tmp_path / "study.csv")}
    assert summary["cases"] == len(rows) == 18
    for case in study.cases:
        job = job_from_dict(case.job, str(path))
        q, _ = resolve_endpoint(job.robot, job.start, "start", str(path))
        ref = pinocchio_from_dict(case.job["robot"])
        gravity = pin.computeGeneralizedGravity(ref.model, ref.data, q)
        holds = np.all(np.abs(gravity) <= job.robot.limits.effort * job.torque_scale)
        row = rows[case.index]
        assert row["status"] == ("solved" if holds else "infeasible"), (case.index, row)
        if not holds:
            assert "to hold the pose against gravity" in row["reason"], row["reason"]
    assert summary["infeasible"] == 2  # (the example as shipped: its docstring's variant)
    takt = summary["line"]["takt_time_s"]
    for e in summary["line"]["variants"]:
        v = e["values"]
        mine = [r for r in rows.values()
                if float(r["payload_kg"]) == v["payload_kg"] and float(r["drive"]) == v["drive"]]
        assert len(mine) == 3
        if all(r["status"] == "solved" for r in mine):
            assert e["robots"] == math.ceil(sum(float(r["cycle_time_s"]) for r in mine) / takt)
        else:
            assert e["robots"] is None and e["status"] != "ok", e


def test_case_digest_changes_with_the_code_version(monkeypatch):
    """A finished case is reused only on the same code: the digest hashes the source of models/
    and ocp/ (and library versions) as well as the job."""
    import ocp.app.job as job_mod
    from ocp.app.job import load_job

    job = load_job(ROOT / "configs" / "paper_6dof.yaml")
    before = job.digest
    assert load_job(ROOT / "configs" / "paper_6dof.yaml").digest == before  # stable
    monkeypatch.setattr(job_mod, "_CODE_VERSION", ["another-version"])
    assert job.digest != before


def test_key_path_through_a_move_section_the_base_leaves_out():
    """A move's `payload` and `law` are optional, like the job's sections: a key path may go
    through them (the section is made); any other missing segment names nothing."""
    from ocp.app.study import _PathError, assign

    doc = {"moves": [{"name": "a", "target": "start"}, {"name": "b", "target": "start"}]}
    assign(doc, ("moves", 1, "payload", "mass"), 2.0)
    assign(doc, ("moves", 0, "law", "type"), "path")
    assert doc["moves"] == [{"name": "a", "target": "start", "law": {"type": "path"}},
                            {"name": "b", "target": "start", "payload": {"mass": 2.0}}]
    with pytest.raises(_PathError, match="has no key 'tool'"):
        assign(doc, ("moves", 1, "tool", "mass"), 2.0)
    with pytest.raises(_PathError, match="index 0..1"):
        assign(doc, ("moves", 2, "payload", "mass"), 2.0)
