"""Warm-started studies (issue 13, goal 3): each case's OCP starts from the nearest case of its
structure finished earlier in the same worker (the cold IK primal with the neighbour's
multipliers, re-scaled), and falls back to the cold start when that fails.

The reference is independent of the study machinery: every case solved cold by ``run_job`` on
its own (a fresh ``WarmStart``-free call). The study is the paper arm's accel_decel move to a
3 x 2 grid of targets (12 intervals) at solver.tol 1e-10, where the OCP is converged in the
joints the law leaves free as well (``ocp.app.study.WARM_TOL``).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import yaml

from models.errors import ConfigError
from ocp.app.job import job_from_dict
from ocp.app.study import _chunks, load_study, run_case, run_study
from tests.app.test_study import read_csv

ROOT = Path(__file__).resolve().parents[2]
BASE = ROOT / "configs" / "paper_6dof.yaml"
PLANE = {"origin": [0.40, -0.45, 0.75], "u": [0.10, 0.0, 0.0], "v": [0.0, 0.05, 0.0]}
SET = {"transcription.intervals": 12, "solver.tol": 1e-10}
CYCLE_REL = 1e-6  # the goal: the same cycle_time_s per case to 1e-6 relative


def write_study(directory: Path, **over) -> Path:
    data = {"name": "warm", "base": str(BASE), "plots": False, "set": dict(SET),
            "axes": [{"key": "target.position",
                      "workspace": {"plane": PLANE, "spacing": 0.05}}]}
    data.update(over)
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / "study.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return path


def cold(study, case) -> dict:
    """The independent reference: the case's job solved on its own, cold, by run_job."""
    from ocp.app.pipeline import run_job

    return run_job(job_from_dict(case.job, study.source), Path("."), write=False)


@pytest.fixture(scope="module")
def warm_run(tmp_path_factory):
    """The 6-case study with 2 local workers (warm starts on: tol 1e-10, warm_start auto),
    and every case solved cold by run_job."""
    d = tmp_path_factory.mktemp("warm")
    path = write_study(d)
    study = load_study(path)
    summary = run_study(study, d / "out", workers=2)
    rows = read_csv(d / "out" / "study.csv")
    refs = [cold(study, c) for c in study.cases]
    return study, summary, rows, refs


# ------------------------------------------------------------------------------------------------
# the same tables as cold solves, in fewer iterations
# ------------------------------------------------------------------------------------------------
def test_warm_study_gives_the_cold_cycle_time_of_every_case(warm_run):
    study, summary, rows, refs = warm_run
    assert study.warm_start and summary["warm_start"]["enabled"]
    assert len(rows) == len(refs) == 6
    for row, ref in zip(rows, refs):
        assert row["status"] == ref["status"] == "solved", row
        for key in ("cycle_time_s", "ocp_cycle_time_s"):
            got, want = float(row[key]), float(ref[key])
            assert abs(got - want) <= CYCLE_REL * want, (row["case"], key, got, want)
        # the verification columns are the chosen table's, as in the cold run: the same
        # table up to the solver's precision (the two OCP solutions are not the same bits)
        for key in ("max_torque_ratio", "max_velocity_ratio", "max_jerk_ratio"):
            assert float(row[key]) == pytest.approx(ref["verification"][key], rel=1e-4,
                                                    abs=1e-9), (row["case"], key)


def test_each_worker_warm_starts_from_its_nearest_finished_case(warm_run):
    study, summary, rows, _ = warm_run
    # 2 workers, contiguous runs of the cases: 0 1 2 | 3 4 5; the first of each run is cold
    runs = _chunks([c.index for c in study.cases], 2)
    assert runs == [[0, 1, 2], [3, 4, 5]]
    feats = {c.index: np.array(c.features) for c in study.cases}
    for run in runs:
        first, *rest = run
        assert rows[first]["warm_start"] == "cold" and rows[first]["warm_start_from"] == ""
        for k in rest:
            src = int(rows[k]["warm_start_from"])
            assert rows[k]["warm_start"] == "warm", rows[k]
            done = [j for j in run if j < k]  # finished before it in the same worker
            assert src in done
            dist = {j: float(np.sum((feats[j] - feats[k]) ** 2)) for j in done}
            assert dist[src] == min(dist.values())
    assert summary["warm_start"]["warm"] == 4 and summary["warm_start"]["cold"] == 2
    js = json.loads((Path(study.source).parent / "out" / "study.json").read_text())
    assert js["warm_start"]["warm"] == 4


def test_warm_started_cases_take_fewer_iterations(warm_run):
    _, _, rows, refs = warm_run
    warm = [k for k, r in enumerate(rows) if r["warm_start"] == "warm"]
    assert len(warm) == 4
    warm_its = sum(int(rows[k]["iterations"]) for k in warm)
    cold_its = sum(int(refs[k]["iterations"]) for k in warm)
    assert 0 < warm_its < cold_its, (warm_its, cold_its)


# ------------------------------------------------------------------------------------------------
# a bad neighbour: the cold start, as without warm starts
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("how", ["the warm solve fails", "a point of another structure"])
def test_failed_warm_start_falls_back_to_cold_and_solves(tmp_path, monkeypatch, how):
    from ocp.problem import build, solve, transcription

    study = load_study(write_study(tmp_path))
    a, b = study.cases[0], study.cases[1]
    scope = f"test-fallback-{how}"  # this test's own entries of the process's warm store
    monkeypatch.setattr(build, "_CACHE", {})  # fresh NLPs (and warm solvers) for this test
    if how == "the warm solve fails":  # IPOPT stopped after 2 iterations: not solved
        monkeypatch.setitem(transcription.WARM_OPTIONS, "ipopt.max_iter", 2)
    else:
        real = solve.WarmStore.nearest

        def other_structure(self, key, features):
            near = real(self, key, features)
            if near is not None:
                p = near.point
                near = solve._Stored(near.features, near.label, transcription.SolutionPoint(
                    p.x[:-3], p.lam_x[:-3], p.lam_g, p.par, p.t_ref))
            return near

        monkeypatch.setattr(solve.WarmStore, "nearest", other_structure)
    first = run_case(a.job, study.source, {"features": a.features, "case": a.index,
                                           "scope": scope})
    assert first["status"] == "solved" and first["warm_start"] == "cold"
    rec = run_case(b.job, study.source, {"features": b.features, "case": b.index,
                                         "scope": scope})
    ref = cold(study, b)
    assert rec["status"] == "solved", rec["reason"]
    assert rec["warm_start"] == "fallback" and rec["warm_start_from"] == a.index
    assert abs(rec["cycle_time_s"] - ref["cycle_time_s"]) <= CYCLE_REL * ref["cycle_time_s"]
    if how == "the warm solve fails":  # the failed attempt's iterations are counted too
        assert rec["iterations"] == ref["iterations"] + 2
    else:
        assert rec["iterations"] == ref["iterations"]


# ------------------------------------------------------------------------------------------------
# the multipliers' re-scaling: rows are (physical) x row_scales(p)
# ------------------------------------------------------------------------------------------------
def test_row_scales_follow_the_rows_when_t_ref_changes(tmp_path):
    """The same physical point scaled with two t_ref: every constraint row divided by its
    ``row_scales`` is the same number (the bookkeeping the multipliers are re-scaled with)."""
    import casadi as ca

    from ocp.app.stages import build_problem
    from ocp.problem.build import transcribe
    from ocp.problem.guess import initial_guess
    from ocp.problem.transcription import Collocation

    study = load_study(write_study(tmp_path))
    job = job_from_dict(study.cases[0].job, study.source)
    problem, hint = build_problem(job)
    tp = transcribe(problem, Collocation(job.intervals, job.scheme, job.degree), job.solver)
    guess = initial_guess(problem, tp, hint)
    slow = {**guess, "T": np.asarray(guess["T"]) * 1.7}  # only t_ref differs ...
    s1, s2 = tp.start_point(problem, guess), tp.start_point(problem, slow)
    assert s2["t_ref"] == pytest.approx(1.7 * s1["t_ref"])
    # ... the physical point is the same: x1 * sigma1 = x2 * sigma2
    x2 = s1["w0"] * tp.variable_scales(s1["par"]) / tp.variable_scales(s2["par"])
    g = ca.Function("g", [tp.cols.w, tp.cols.p], [tp.g])
    g1 = np.array(g(s1["w0"], s1["par"])).ravel()
    g2 = np.array(g(x2, s2["par"])).ravel()
    r1, r2 = tp.row_scales(s1["par"]), tp.row_scales(s2["par"])
    assert not np.allclose(r1, r2)  # t_ref scales some rows (the law's states and velocity)
    phys1, phys2 = g1 / r1, g2 / r2
    assert np.allclose(phys1, phys2, rtol=1e-9, atol=1e-12 * np.abs(phys1).max())
    # and with the scales left out the rows would not match: the check can fail
    assert not np.allclose(g1, g2, rtol=1e-6)


# ------------------------------------------------------------------------------------------------
# the study file key and the case features
# ------------------------------------------------------------------------------------------------
def test_warm_start_key(tmp_path):
    assert load_study(write_study(tmp_path / "a")).warm_start  # auto, tol 1e-10: on
    loose = write_study(tmp_path / "b", set={"transcription.intervals": 12})
    assert not load_study(loose).warm_start  # auto, the default tol 1e-8: off (as before)
    assert load_study(write_study(tmp_path / "c", set={"transcription.intervals": 12},
                                  warm_start=True)).warm_start
    assert not load_study(write_study(tmp_path / "d", warm_start=False)).warm_start
    with pytest.raises(ConfigError, match="warm_start.*expected true, false or auto"):
        load_study(write_study(tmp_path / "e", warm_start="yes"))
    with pytest.raises(ConfigError, match="warm_start"):
        load_study(write_study(tmp_path / "f", warm_start=1))
    # a cycle of several moves: auto leaves it cold at any tol (README), true warm-starts it
    cycle = {"name": "warm-cycle", "base": str(ROOT / "configs" / "paper_6dof_cycle.yaml"),
             "plots": False, "set": dict(SET),
             "axes": [{"key": "moves[2].payload.mass", "values": [0.0, 2.0]}]}
    for name, over, on in (("g", {}, False), ("h", {"warm_start": True}, True)):
        (tmp_path / name).mkdir()
        (tmp_path / name / "study.yaml").write_text(yaml.safe_dump(cycle | over))
        assert load_study(tmp_path / name / "study.yaml").warm_start is on


def test_case_features_normalise_numbers_and_one_hot_the_rest(tmp_path):
    path = write_study(tmp_path, axes=[
        {"key": "robot.joints[5].link.mass", "values": [10.0, 20.0, 30.0]},
        {"key": "postprocess.timing", "values": ["law", "fastest"]}])
    study = load_study(path)
    f = np.array([c.features for c in study.cases])
    assert f.shape == (6, 3)
    assert np.allclose(f[:, 0], [0, 0, 0.5, 0.5, 1, 1])  # mass / its span
    assert np.allclose(f[:, 1:], [[1, 0], [0, 1]] * 3)  # timing: one-hot


def test_off_study_records_off(tmp_path):
    study = load_study(write_study(tmp_path, warm_start=False))
    c = study.cases[0]
    rec = run_case(c.job, study.source)
    assert rec["status"] == "solved" and rec["warm_start"] == "off"
    assert rec["warm_start_from"] is None
