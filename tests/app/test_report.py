"""report.html of a job and a study, ``cycleopt report DIR``, and what limits the cycle of a
job solved by the pipeline.

The job is the one-joint slide of tests/profile/test_limiting.py (prismatic x, no gravity,
m = 10 kg, F = 100 N, v = 1 m/s, over 1 m) with an acceleration limit 20 m/s^2 above F / m and
a jerk limit J = 2000 m/s^3: the fastest move ramps its acceleration to a = F / m = 10 at J,
holds it (the torque limit) for v / a - a / J = 0.095 s, cruises at the velocity limit for
d / v - (v / a + a / J) = 0.895 s, and mirrors that (T = 1.105 s). The pipeline's table
(TOPP-RA + Ruckig, a whole number of 2 ms cycles) must show exactly that structure in
``limiting``: effort, then velocity, then effort, with the shares of the closed form to within
the table's smoothing (SHARE_ABS).
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
import yaml

from ocp.app.cli import main
from ocp.app.report_job import moves_figure

M, F, V, D, A_MAX, J = 10.0, 100.0, 1.0, 1.0, 20.0, 2000.0
A = F / M
T_HOLD = V / A - A / J
T_CRUISE = D / V - (V / A + A / J)
T_MOVE = 2 * (V / A + A / J) + T_CRUISE
SHARE_ABS = 0.03      # shares: the retimed table's ramps are not exactly the 7-phase optimum
REPORT_MAX_BYTES = 6e6


def slide_job(directory: Path) -> Path:
    robot = {"name": "slide", "gravity": [0.0, 0.0, 0.0], "joints": [
        {"name": "x", "type": "prismatic_x",
         "limits": {"position": [-0.2, 1.2], "velocity": V, "acceleration": A_MAX, "jerk": J,
                    "effort": F}, "link": {"mass": M}}]}
    (directory / "slide.yaml").write_text(yaml.safe_dump(robot))
    job = {"name": "slide-move", "robot": "slide.yaml", "start": {"joints": [0.0]},
           "target": {"joints": [D]}, "law": {"type": "free"},
           "transcription": {"intervals": 30}, "postprocess": {"cycle": 0.002}, "plots": False}
    path = directory / "slide_move.yaml"
    path.write_text(yaml.safe_dump(job))
    return path


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """The slide job solved by ``cycleopt solve``: (out dir, summary, printed line)."""
    d = tmp_path_factory.mktemp("slide")
    out = d / "out"
    import contextlib
    import io

    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        assert main(["solve", str(slide_job(d)), "--out", str(out)]) == 0
    return out, json.loads((out / "summary.json").read_text()), buf.getvalue()


def test_pipeline_limiting_is_the_closed_form(solved):
    _, s, line = solved
    assert s["status"] == "solved"
    T = s["cycle_time_s"]
    assert T == pytest.approx(T_MOVE, abs=0.02)
    share = s["limiting_share"]["x"]
    assert share["effort"] == pytest.approx(2 * T_HOLD / T, abs=SHARE_ABS)
    assert share["velocity"] == pytest.approx(T_CRUISE / T, abs=SHARE_ABS)
    assert "acceleration" not in share  # 20 m/s^2 is never reached: F / m is the limit
    seq = [(iv["quantity"], iv["from_s"], iv["to_s"]) for iv in s["limiting"]
           if iv["quantity"] in ("effort", "velocity")]
    assert [q for q, *_ in seq] == ["effort", "velocity", "effort"]
    (_, _e0, e1), (_, v0, v1), (_, e2, e3) = seq
    assert e1 <= v0 and v1 <= e2  # the torque-limited ramps around the velocity-limited cruise
    assert v0 == pytest.approx(V / A + A / J, abs=0.02)
    assert e3 == pytest.approx(T - A / J, abs=0.02)
    assert re.search(r"limited by x velocity \d+ %, x effort \d+ %", line), line


def test_job_report_is_self_contained_and_rewritten_from_the_files(solved, tmp_path):
    out, _, _ = solved
    html = (out / "report.html").read_text(encoding="utf-8")
    assert (out / "report.html").stat().st_size < REPORT_MAX_BYTES
    assert not re.search(r"<script[^>]+src=", html), "no external script"
    from plotly.offline import get_plotlyjs

    assert html.count(get_plotlyjs()[:2000]) == 1  # plotly.js inline, once (the browser test
    # blocks every host name: a page that fetched anything would log an error there)
    for div in ("plot-table", "plot-3d"):
        assert f'id="{div}"' in html
    assert (out / "ocp.npz").is_file()
    before = (out / "report.html").read_bytes()
    (out / "report.html").unlink()
    assert main(["report", str(out)]) == 0
    assert (out / "report.html").read_bytes() == before  # the same page from the files alone


def test_report_works_after_export(solved, capsys):
    out, _, _ = solved
    assert main(["export", str(out), "--cycle", "0.004"]) == 0
    assert (out / "setpoints_0.004.csv").is_file()
    assert main(["report", str(out)]) == 0
    assert "report.html" in capsys.readouterr().out


@pytest.mark.parametrize("make", ["missing", "empty", "file"])
def test_report_bad_dir_is_one_line_exit_2(tmp_path, capsys, make):
    d = tmp_path / "x"
    if make == "empty":
        d.mkdir()
    elif make == "file":
        d.write_text("no folder")
    assert main(["report", str(d)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(d) in err[0]


def test_failed_run_removes_the_report(solved, tmp_path):
    import shutil

    from ocp.app.export import write_failure

    out = tmp_path / "copy"
    shutil.copytree(solved[0], out)
    write_failure(out, {"job": "slide-move", "reason": "test"})
    assert not (out / "report.html").exists() and not (out / "ocp.npz").exists()


MOVES = [{"name": "approach", "start_s": 0.0, "end_s": 0.4, "dwell_s": 0.0, "via": True},
         {"name": "pick", "start_s": 0.4, "end_s": 0.9, "dwell_s": 0.3, "via": False},
         {"name": "place", "start_s": 1.2, "end_s": 1.8, "dwell_s": 0.1, "via": False}]


def test_moves_timeline_of_a_synthetic_cycle():
    move, dwell, via = moves_figure(MOVES)["data"]  # a figure dict (no plotly, issue 13)
    np.testing.assert_allclose(np.asarray(move["base"], float), [0.0, 0.4, 1.2])
    np.testing.assert_allclose(np.asarray(move["x"], float), [0.4, 0.5, 0.6])
    np.testing.assert_allclose(np.asarray(dwell["base"], float), [0.4, 0.9, 1.8])
    np.testing.assert_allclose(np.asarray(dwell["x"], float), [0.0, 0.3, 0.1])
    assert list(via["y"]) == ["approach"]


def cycle_folder(solved, tmp_path) -> Path:
    """The solved slide folder with a synthetic ``moves`` list in its summary."""
    import shutil

    out = tmp_path / "cycle"
    shutil.copytree(solved[0], out)
    s = json.loads((out / "summary.json").read_text())
    s["moves"] = MOVES
    (out / "summary.json").write_text(json.dumps(s))
    assert main(["report", str(out)]) == 0
    return out


def test_job_report_draws_the_moves_timeline(solved, tmp_path):
    out = cycle_folder(solved, tmp_path)
    assert 'id="plot-moves"' in (out / "report.html").read_text(encoding="utf-8")


def test_study_writes_its_report(tmp_path):
    """A real 2-case study (the slide at two torque scales): report.html with both cases,
    their limits from the records, and ``cycleopt report`` rewrites it."""
    from ocp.app.study import load_study, run_study

    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({
        "name": "slide-drives", "base": str(slide_job(tmp_path)), "mode": "grid",
        "plots": False, "axes": [{"key": "limits.torque_scale", "values": [0.8, 1.0]}]}))
    out = tmp_path / "out"
    summary = run_study(load_study(study), out, workers=1)
    assert summary["solved"] == 2
    html = (out / "report.html").read_text(encoding="utf-8")
    assert len(re.findall(r'<tr data-case="\d+"', html)) == 2
    assert 'id="plot-axis-limits.torque_scale"' in html  # the axis name defaults to its key
    assert "limited by x velocity" in html  # the case records carry limiting_share
    before = (out / "report.html").read_bytes()
    assert main(["report", str(out)]) == 0
    assert (out / "report.html").read_bytes() == before


def test_decimation_keeps_every_peak():
    from ocp.app.report_html import decimate

    t = np.arange(100_000) * 1e-4
    y = np.sin(t)
    y[[1234, 56_789]] = [7.0, -9.0]
    td, yd = decimate(t, y, 1000)
    assert td.size <= 1002 and np.all(np.diff(td) > 0)
    assert yd.max() == 7.0 and yd.min() == -9.0 and td[0] == t[0] and td[-1] == t[-1]


def test_long_six_joint_table_report_stays_under_6_mb(tmp_path):
    """A 20 s table of the paper arm at 4 ms (5001 rows), written with the exporter's own
    formats (no solve): the report decimates it to stay under 6 MB, and computes what limits
    it from the table when summary.json has no ``limiting``."""
    from models import load_robot
    from ocp.app.export import retimed_npz, setpoints_csv, summary_json
    from ocp.profile.trajectory import QuarticPieces, Trajectory

    robot = load_robot(Path(__file__).resolve().parents[2] / "configs/robots/paper_6dof.yaml")
    t = np.arange(5001) * 0.004
    w = 2 * np.pi / t[-1]
    q0 = np.array([0.0, 3.14, 4.71, 0.0, 0.05, 3.14])
    amp = np.array([0.5, 0.2, 0.2, 0.5, 0.04, 0.5])
    s = (1 - np.cos(w * t))[:, None]
    q, qd, qdd = q0 + amp * s, amp * w * np.sin(w * t)[:, None], amp * w**2 * np.cos(w * t)[:, None]
    eff = np.reshape(robot.inverse_dynamics(q, qd, qdd), q.shape)
    table = Trajectory(t, q, qd, qdd, eff)
    (tmp_path / "setpoints.csv").write_text(setpoints_csv(robot, table))
    pieces = QuarticPieces(np.array([0.0]), np.array([t[-1]]), q0[None, :], np.zeros((1, 6)),
                           np.zeros((1, 3, 6)))
    (tmp_path / "retimed.npz").write_bytes(retimed_npz(robot, None, {"cycle": 0.004}, pieces))
    (tmp_path / "summary.json").write_text(summary_json(
        {"status": "solved", "job": "long", "cycle_time_s": t[-1], "law": "free"}))
    assert main(["report", str(tmp_path)]) == 0
    size = (tmp_path / "report.html").stat().st_size
    assert size < REPORT_MAX_BYTES, size
    html = (tmp_path / "report.html").read_text(encoding="utf-8")
    assert "computed from the table" in html


def test_report_of_a_failed_job_says_why(solved, tmp_path):
    import shutil

    from ocp.app.export import write_failure

    out = tmp_path / "failed"
    shutil.copytree(solved[0], out)
    write_failure(out, {"job": "slide-move", "reason": "solver status Infeasible_Problem"})
    assert main(["report", str(out)]) == 0
    html = (out / "report.html").read_text(encoding="utf-8")
    assert "failed: solver status Infeasible_Problem" in html and 'id="plot-table"' not in html


def test_per_move_shares_are_named_after_the_moves(solved, tmp_path):
    """A cycle's summary with ``segment_share`` (job_limiting(..., segments=moves)): the
    report names each move's top limit."""
    from ocp.profile.limiting import describe

    out = cycle_folder(solved, tmp_path)
    s = json.loads((out / "summary.json").read_text())
    s["segment_share"] = [{"start_s": m["start_s"], "end_s": m["end_s"],
                           "share": {"x": {"velocity": 0.25 * (i + 1)}}}
                          for i, m in enumerate(MOVES)]
    (out / "summary.json").write_text(json.dumps(s))
    assert main(["report", str(out)]) == 0
    html = (out / "report.html").read_text(encoding="utf-8")
    for i, m in enumerate(MOVES):
        assert f"<td>{m['name']}</td>" in html
        assert describe({"x": {"velocity": 0.25 * (i + 1)}}) in html


def test_cycle_limiting_gives_each_move_its_share():
    """Two moves of the closed-form slide trapezoid (tests/profile/test_limiting.py), the
    second a path move along the line y = 5 mm while the slide moves along y = 0: the path
    tolerance (5 mm) binds on every row of that move and of no other; each move's segment
    share of effort and velocity is the closed form of its own half."""
    from types import SimpleNamespace

    from ocp.app.report import cycle_limiting
    from tests.profile.test_limiting import CYCLE, TA, TC, T, slide_robot, trapezoid_table

    robot = slide_robot()
    one = trapezoid_table()
    n = one.time.size
    from ocp.profile.trajectory import Trajectory

    def cat(a):
        return np.concatenate([a, a[1:]])

    table = Trajectory(np.arange(2 * n - 1) * CYCLE, cat(one.position), cat(one.velocity),
                       cat(one.acceleration), cat(one.effort))
    move_of_row = np.r_[np.zeros(n, int), np.ones(n - 1, int)]
    line = SimpleNamespace(law="path", robot=robot, p_start=np.array([0.0, 0.005, 0.0]),
                           p_target=np.array([1.0, 0.005, 0.0]))
    problems = [SimpleNamespace(law="free", robot=robot), line]
    moves = [{"start_s": 0.0, "end_s": T, "dwell_s": 0.0},
             {"start_s": T, "end_s": 2 * T, "dwell_s": 0.0}]
    job = SimpleNamespace(torque_scale=1.0, path_tolerance=0.005)
    res = cycle_limiting(job, problems, [None, None], table, move_of_row, moves)
    first, second = (s["share"] for s in res["segment_share"])
    tol = 2 * CYCLE / T
    for sh in (first, second):
        assert sh["x"]["effort"] == pytest.approx(2 * TA / T, abs=tol)
        assert sh["x"]["velocity"] == pytest.approx((TC + 0.02 * TA) / T, abs=tol)
    assert "gripper" not in first
    assert second["gripper"]["path"] == pytest.approx(1.0, abs=tol)
    assert res["limiting_share"]["gripper"]["path"] == pytest.approx(0.5, abs=tol)
