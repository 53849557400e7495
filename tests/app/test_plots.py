"""ocp.app.plots: every figure is written as a valid PNG, atomically, and no figure stays open."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from models import load_robot
from ocp.app.plots import png_bytes, write_bar_chart, write_job_plots, write_study_plots
from ocp.profile.trajectory import Trajectory

PNG_MAGIC = b"\x89PNG\r\n\x1a\n"
MIN_BYTES = 10_000  # an empty 110-dpi canvas is a few kB; a drawn figure is tens of kB
JOB_FILES = ("joint_positions.png", "joint_velocities.png", "joint_accelerations.png",
             "joint_jerks.png", "efforts.png", "gripper_xyz.png", "gripper_path_3d.png")


@pytest.fixture(scope="module")
def robot(root):
    return load_robot(root / "configs" / "robots" / "paper_6dof.yaml")


def quintic(robot, duration: float, times: np.ndarray, with_effort: bool) -> Trajectory:
    """Rest-to-rest quintic blend between two configurations inside the joint range."""
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    q0, q1 = lo + 0.3 * (hi - lo), lo + 0.6 * (hi - lo)
    s = times / duration
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5
    dblend = (30 * s**2 - 60 * s**3 + 30 * s**4) / duration
    ddblend = (60 * s - 180 * s**2 + 120 * s**3) / duration**2
    d = q1 - q0
    q = q0 + blend[:, None] * d
    qd = dblend[:, None] * d
    qdd = ddblend[:, None] * d
    tau = robot.inverse_dynamics(q, qd, qdd) if with_effort else None
    return Trajectory(times, q, qd, qdd, tau)


def assert_png(path):
    assert path.is_file(), path
    data = path.read_bytes()
    assert data[:8] == PNG_MAGIC, path
    assert MIN_BYTES < len(data) < 3_000_000, (path, len(data))
    with Image.open(path) as im:  # Pillow's decoder, CRCs included, reads every row
        im.load()
        assert im.mode in ("RGB", "RGBA") and min(im.size) > 100, (path, im.mode, im.size)


@pytest.mark.parametrize("shape", [(1, 1), (2, 3), (37, 211), (400, 1210)])
def test_png_bytes_decode_to_the_same_pixels(shape):
    rng = np.random.default_rng(sum(shape))
    rgb = rng.integers(0, 256, (*shape, 3), dtype=np.uint8)
    rgb[: shape[0] // 2] = 255  # a flat part as in a figure, and noise that barely compresses
    with Image.open(io.BytesIO(png_bytes(rgb, dpi=110))) as im:
        assert im.mode == "RGB" and im.size == (shape[1], shape[0])
        np.testing.assert_array_equal(np.asarray(im), rgb)
        assert im.info["dpi"] == pytest.approx((110, 110), abs=0.01)


def test_png_bytes_refuses_other_arrays():
    for bad in (np.zeros((4, 4, 4), np.uint8), np.zeros((4, 4, 3)), np.zeros((4, 12), np.uint8)):
        with pytest.raises(ValueError, match="height, width, 3"):
            png_bytes(bad)


def assert_no_open_figures(directory):
    import matplotlib.pyplot as plt

    assert plt.get_fignums() == []
    assert not [p for p in directory.rglob("*") if p.name.startswith(".")], "temporary files left"


def test_job_plots_with_ocp_and_law_points(robot, tmp_path):
    final = quintic(robot, 2.0, np.arange(501) * 0.004, with_effort=True)
    # the OCP solution: coarser nodes, a repeated phase-boundary node, no stored effort
    t_ocp = np.sort(np.concatenate([np.linspace(0.0, 1.9, 31), [0.95]]))
    ocp = quintic(robot, 1.9, t_ocp, with_effort=False)
    p0 = robot.tool_position(final.position[0])
    p1 = robot.tool_position(final.position[-1])
    law = np.vstack([p0, 0.5 * (p0 + p1) + [0.0, 0.0, 0.1], p1])
    out = write_job_plots(tmp_path, robot, ocp, final, effort_scale=0.8, law_points=law,
                          title="synthetic")
    assert [p.name for p in out] == list(JOB_FILES)
    for p in out:
        assert p.parent == tmp_path / "plots"
        assert_png(p)
    assert_no_open_figures(tmp_path)


def test_job_plots_without_ocp_overwrite(robot, tmp_path):
    final = quintic(robot, 1.5, np.linspace(0.0, 1.5, 200), with_effort=False)
    first = write_job_plots(tmp_path, robot, None, final)
    second = write_job_plots(tmp_path, robot, None, final, title="again")  # replaces in place
    assert first == second
    for p in second:
        assert_png(p)
    assert sorted(p.name for p in (tmp_path / "plots").iterdir()) == sorted(JOB_FILES)
    assert_no_open_figures(tmp_path)


def test_job_plots_reject_wrong_joint_count(robot, tmp_path):
    final = quintic(robot, 1.0, np.linspace(0.0, 1.0, 50), with_effort=False)
    short = Trajectory(final.time, final.position[:, :3], final.velocity[:, :3],
                       final.acceleration[:, :3])
    with pytest.raises(ValueError, match="joints"):
        write_job_plots(tmp_path, robot, None, short)


def test_bar_chart(tmp_path):
    path = write_bar_chart(tmp_path / "cmp" / "cycle_time.png",
                           ["ocp", "topp-ra", "ruckig", "trapezoid"], [1.2, 1.35, None, 2.1],
                           "cycle time per strategy", "cycle time [s]")
    assert path == tmp_path / "cmp" / "cycle_time.png"
    assert_png(path)
    assert_no_open_figures(tmp_path)


def study_rows():
    rng = np.random.default_rng(0)
    rows = []
    for x in (0.3, 0.45, 0.6, 0.75):
        for y in (-0.4, -0.2, 0.0, 0.2):
            for law in ("straight", "accel_decel"):
                failed = x == 0.75 and y == 0.2
                rows.append({
                    "status": "failed" if failed else "solved",
                    "cycle_time_s": None if failed else 0.8 + x + abs(y) + 0.1 * (law == "straight"),
                    "solve_time_s": float(rng.uniform(0.5, 4.0)),
                    "target_x": x, "target_y": y, "law": law,
                    "via": [x, y, 0.3],
                })
    return rows


def test_study_plots(tmp_path):
    rows = study_rows()
    out = write_study_plots(tmp_path, rows, ["target_x", "law", "via", "task/weird name"])
    names = [p.name for p in out]
    assert names == ["cycle_time_vs_target_x.png", "cycle_time_vs_law.png",
                     "cycle_time_vs_via.png", "cycle_time_vs_task_weird_name.png",
                     "cycle_time_heatmap.png", "solve_time_hist.png"]
    for p in out:
        assert p.parent == tmp_path / "plots"
        assert_png(p)
    assert_no_open_figures(tmp_path)


def test_study_plots_without_grid_or_rows(tmp_path):
    rows = [{"status": "solved", "cycle_time_s": 1.0 + 0.1 * k, "solve_time_s": 2.0, "scale": k}
            for k in range(5)] + [{"status": "failed", "cycle_time_s": None,
                                   "solve_time_s": None, "scale": 5}]
    out = write_study_plots(tmp_path, rows, ["scale"])
    assert [p.name for p in out] == ["cycle_time_vs_scale.png", "solve_time_hist.png"]
    for p in out:
        assert_png(p)
    assert write_study_plots(tmp_path / "empty", [], ["scale"]) == []
    assert_no_open_figures(tmp_path)


# -- background drawing (issue 13: plots off the critical path) ----------------------------------
@pytest.mark.parametrize("count, prepared", [(1, False), (2, True)])
def test_start_job_plots_writes_every_figure_in_workers(robot, tmp_path, count, prepared):
    """The worker processes write the same files as drawing in process, and the pixels of a
    figure are the same (both draw from the same data with the same code): with one
    prestarted worker and one started on demand, and with both prestarted in one process that
    forks the second, each with its figures' axes made before the data arrives."""
    import multiprocessing

    from ocp.app.plots import prestart_plot_workers, start_job_plots, stop_plot_workers

    final = quintic(robot, 2.0, np.arange(501) * 0.004, with_effort=True)
    ocp = quintic(robot, 1.9, np.linspace(0.0, 1.9, 31), with_effort=False)
    prestart_plot_workers(count, n_dof=robot.n_dof if prepared else None,
                          revolute=robot.is_revolute if prepared else None)
    try:
        handle = start_job_plots(tmp_path / "bg", robot, ocp, final, effort_scale=0.8, title="bg")
        written = handle.wait()
    finally:
        stop_plot_workers()
    assert sorted(p.name for p in written) == sorted(JOB_FILES)
    local = write_job_plots(tmp_path / "fg", robot, ocp, final, effort_scale=0.8, title="bg")
    for p in local:
        bg = tmp_path / "bg" / "plots" / p.name
        assert_png(bg)
        assert bg.read_bytes() == p.read_bytes(), p.name
    assert handle.wait() == written  # a second wait returns the same, without new work
    assert not [p for p in (tmp_path / "bg").rglob(".*")], "temporary files left"
    assert not [c for c in multiprocessing.active_children() if c.name == "cycleopt-plots"]


def test_figures_made_in_advance_are_taken_and_draw_the_same(robot, tmp_path, monkeypatch):
    """A plot worker makes its figures' axes and ticks before the data arrives (``_prepare``):
    each job figure takes the one made for it (none is left over, none is made again) and the
    PNG is byte for byte the one of a figure made at the draw."""
    from ocp.app import plots

    final = quintic(robot, 2.0, np.arange(501) * 0.004, with_effort=True)
    ocp = quintic(robot, 1.9, np.linspace(0.0, 1.9, 31), with_effort=False)
    fresh = write_job_plots(tmp_path / "fresh", robot, ocp, final, title="ahead")
    kinds = {bool(r) for r in robot.is_revolute}
    assert kinds == {True, False}  # the paper arm: the positions figure has both panels
    monkeypatch.setattr(plots, "_GRIDS", {})
    monkeypatch.setattr(plots, "_READY", {})
    for group in plots.JOB_FIGURE_GROUPS:
        plots._prepare(group, robot.n_dof, robot.is_revolute)
    assert set(plots._READY) == {("joint_positions", 2), ("gripper_xyz",), ("gripper_path_3d",)}
    made = {key: id(fig) for key, (fig, _) in plots._READY.items()}
    taken = []
    real_save = plots._save
    monkeypatch.setattr(plots, "_save", lambda fig, path: taken.append(id(fig))
                        or real_save(fig, path))
    ahead = write_job_plots(tmp_path / "ahead", robot, ocp, final, title="ahead")
    assert plots._READY == {}
    assert set(made.values()) <= set(taken)
    for a, b in zip(fresh, ahead):
        assert a.name == b.name and a.read_bytes() == b.read_bytes(), a.name


def _log_calls(monkeypatch, module, name, log):
    """Wrap ``module.name`` to append this process's pid to the file ``log`` at each call (the
    plot workers are forked: the wrapper goes with them)."""
    import os

    real = getattr(module, name)

    def logged(*args, **kwargs):
        with open(log, "a") as fh:
            fh.write(f"{os.getpid()}\n")
        return real(*args, **kwargs)
    monkeypatch.setattr(module, name, logged)


def _pids(log):
    return log.read_text().split() if log.exists() else []


fork_only = pytest.mark.skipif(
    "fork" not in __import__("multiprocessing").get_all_start_methods(),
    reason="the leading worker forks the others only with the fork start method")


@fork_only
@pytest.mark.parametrize("shape_later", [False, True])
def test_the_leading_worker_makes_every_figure_before_it_forks(robot, tmp_path, monkeypatch,
                                                               shape_later):
    """With fork, the leading plot worker makes every group's figures before it forks the
    others: four figures in all (the per-joint grid two groups draw on, made once), all in one
    process, whether the robot's shape came with the start or in a later message."""
    from ocp.app import plots

    log = tmp_path / "figures.log"
    _log_calls(monkeypatch, plots, "_new_figure", log)
    final = quintic(robot, 2.0, np.arange(501) * 0.004, with_effort=True)
    ocp = quintic(robot, 1.9, np.linspace(0.0, 1.9, 31), with_effort=False)
    if shape_later:
        plots.prestart_plot_workers()
        plots.prepare_plot_workers(robot.n_dof, robot.is_revolute)
    else:
        plots.prestart_plot_workers(n_dof=robot.n_dof, revolute=robot.is_revolute)
    try:
        written = plots.start_job_plots(tmp_path / "bg", robot, ocp, final, title="x").wait()
    finally:
        plots.stop_plot_workers()
    assert sorted(p.name for p in written) == sorted(JOB_FILES)
    pids = _pids(log)
    assert len(pids) == 4 and len(set(pids)) == 1, pids


SUBSET_SCRIPT = """
import sys
import numpy as np
from models import load_robot
from ocp.app import plots
from ocp.profile.trajectory import Trajectory
robot = load_robot(sys.argv[1])
t = np.linspace(0.0, 2.0, 201)
q = np.outer(np.sin(t), np.full(robot.n_dof, 0.1))
traj = Trajectory(t, q, np.gradient(q, t, axis=0), np.zeros_like(q),
                  np.zeros_like(q))
groups = plots.JOB_FIGURE_GROUPS[:2]
plots.prestart_plot_workers()
written = plots.start_job_plots(sys.argv[2], robot, None, traj, groups=groups).wait()
plots.stop_plot_workers()
print(" ".join(sorted(p.stem for p in written)))
"""


@fork_only
def test_prestarted_workers_draw_a_subset_of_groups_without_the_shape(root, tmp_path):
    """Workers prestarted without the robot's shape, asked for two of their three groups: the
    leader must not wait for the third connection (it would never hear from it) before it
    forks and draws. (In a process of its own: a hang fails the test after 120 s.)"""
    import subprocess
    import sys

    from ocp.app.plots import JOB_FIGURE_GROUPS

    out = subprocess.run([sys.executable, "-c", SUBSET_SCRIPT,
                          str(root / "configs" / "robots" / "paper_6dof.yaml"), str(tmp_path)],
                         capture_output=True, text=True, timeout=120, cwd=root, check=True)
    expected = sorted(n for g in JOB_FIGURE_GROUPS[:2] for n in g)
    assert out.stdout.split() == expected, out.stderr[-2000:]


@pytest.mark.parametrize("in_process", [False, True])
def test_glyphs_the_font_lacks_are_said_once(robot, tmp_path, caplog, capfd, monkeypatch,
                                             in_process):
    """A title in a script the figures' font lacks: matplotlib warns once per glyph, figure and
    worker (21 lines for 3 glyphs); the job says it in one log line, and nothing else reaches
    the terminal: figures drawn by workers, or in process when no worker can start."""
    import logging

    from ocp.app import plots
    from ocp.app.plots import start_job_plots

    if in_process:
        def no_processes(*args, **kwargs):
            raise OSError("Resource temporarily unavailable")
        monkeypatch.setattr(plots, "_start_workers", no_processes)
    final = quintic(robot, 2.0, np.arange(201) * 0.01, with_effort=True)
    with caplog.at_level(logging.WARNING, logger="ocp.app.plots"):
        written = start_job_plots(tmp_path, robot, None, final, title="セル 7").wait()
    assert len(written) == len(JOB_FILES)
    lines = [r.getMessage() for r in caplog.records if "glyph" in r.getMessage()]
    assert len(lines) == 1 and "セ" in lines[0] and "ル" in lines[0], lines
    assert "Glyph" not in capfd.readouterr().err


@fork_only
def test_workers_ended_before_any_data_fork_nothing(tmp_path, monkeypatch):
    """Plot workers stopped before the job sends anything (a job that fails early) end
    without forking processes that would only see the stop."""
    import multiprocessing
    import time

    from ocp.app import plots

    log = tmp_path / "served.log"
    _log_calls(monkeypatch, plots, "_serve", log)
    plots.prestart_plot_workers()
    procs = {id(w.process): w.process.proc for w in plots._IDLE}
    time.sleep(0.1)
    for worker in list(plots._IDLE):  # the stop message, and time to act on it
        worker.conn.send(None)
    for proc in procs.values():
        proc.join(timeout=30)
    plots.stop_plot_workers()
    assert all(p.exitcode is not None for p in procs.values())
    assert _pids(log) == []
    assert not [c for c in multiprocessing.active_children() if c.name == "cycleopt-plots"]


def test_start_job_plots_reports_a_failed_figure(robot, tmp_path):
    """A figure that cannot be written fails ``wait()`` with its name (no silent success)."""
    from ocp.app.plots import start_job_plots

    final = quintic(robot, 2.0, np.arange(101) * 0.02, with_effort=True)
    (tmp_path / "plots").mkdir()
    (tmp_path / "plots" / "efforts.png").mkdir()  # a folder where the file must go
    handle = start_job_plots(tmp_path, robot, None, final)
    with pytest.raises(RuntimeError, match="efforts"):
        handle.wait()


@pytest.mark.parametrize("plots", [True, False])
def test_cli_solve_draws_in_the_early_workers(tmp_path, plots):
    """``cycleopt solve`` forks the plot workers before it loads the job (when the file asks
    for plots) and tells them the joints later: every figure is written and no worker is left;
    with ``plots: false`` none is started and no figure written."""
    import contextlib
    import io
    import multiprocessing

    import yaml

    from ocp.app.cli import main

    robot = {"name": "slide", "gravity": [0.0, 0.0, 0.0], "joints": [
        {"name": "x", "type": "prismatic_x",
         "limits": {"position": [-0.2, 1.2], "velocity": 1.0, "acceleration": 4.0, "jerk": 80.0,
                    "effort": 100.0}, "link": {"mass": 2.0}}]}
    (tmp_path / "slide.yaml").write_text(yaml.safe_dump(robot))
    job = {"name": "slide-move", "robot": "slide.yaml", "start": {"joints": [0.0]},
           "target": {"joints": [0.5]}, "law": {"type": "free"},
           "transcription": {"intervals": 20}, "postprocess": {"cycle": 0.004}, "plots": plots}
    (tmp_path / "job.yaml").write_text(yaml.safe_dump(job))
    out = tmp_path / "out"
    with contextlib.redirect_stdout(io.StringIO()):
        assert main(["solve", str(tmp_path / "job.yaml"), "--out", str(out)]) == 0
    if plots:
        for name in JOB_FILES:
            assert_png(out / "plots" / name)
    else:
        assert not (out / "plots").exists()
    assert not [c for c in multiprocessing.active_children() if c.name == "cycleopt-plots"]


def test_terminated_worker_takes_its_forks_along(tmp_path, monkeypatch):
    """The job's end (interrupted, failed) terminates the plot worker process: the processes
    it forked for the other groups must end too, not go on writing figures afterwards."""
    import multiprocessing
    import time

    from ocp.app import plots

    if multiprocessing.get_all_start_methods()[0] != "fork":
        pytest.skip("the shared worker process needs fork")
    late = tmp_path / "late"

    def slow_draw(out_dir, data, names):  # (the workers are forked: they run this)
        time.sleep(1.5)
        late.mkdir(exist_ok=True)
        (late / f"{names[0]}.txt").write_text("drawn")
        return []

    monkeypatch.setattr(plots, "draw_job_plots", slow_draw)
    plots.prestart_plot_workers(len(plots.JOB_FIGURE_GROUPS))
    try:
        handle = plots.JobPlots(tmp_path, {}, plots.JOB_FIGURE_GROUPS)
        time.sleep(0.5)  # each has its request
        procs = {id(w.process): w.process.proc for w, _ in handle._jobs}
        assert len(procs) == 1  # one process, which forked the other
        for proc in procs.values():
            proc.terminate()
            proc.join()
        time.sleep(2.0)
        assert not late.exists(), "a forked worker went on drawing"
    finally:
        plots.stop_plot_workers()


@pytest.mark.parametrize("delay", [0.05, 1.5])  # while importing matplotlib; waiting for data
def test_plot_workers_do_not_outlive_a_killed_job(tmp_path, delay):
    """A job process that ends without its exit handlers (SIGKILL, os._exit) leaves no plot
    worker behind: neither the worker it started nor the process that one forked."""
    import subprocess
    import sys
    import time
    from pathlib import Path

    if not Path("/proc/self/cmdline").exists():
        pytest.skip("needs /proc to find the processes")
    script = tmp_path / "job_killed_early.py"
    script.write_text("import os, sys, time\n"
                      "from ocp.app.plots import prestart_plot_workers\n"
                      "prestart_plot_workers(n_dof=6)\n"
                      f"time.sleep({delay})\n"
                      "os._exit(0)\n")
    subprocess.run([sys.executable, str(script)], check=True, timeout=60,
                   cwd=Path(__file__).resolve().parents[2])

    def left():
        out = []
        for d in Path("/proc").iterdir():
            try:
                if str(script).encode() in (d / "cmdline").read_bytes():
                    out.append(d.name)
            except OSError:
                pass
        return out

    deadline = time.monotonic() + 10.0
    while left() and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not left()
