"""The job figures start as soon as the chosen table is certain (``ocp.app.pipeline``'s
``_EarlyPlots``: the law-timed table verified, while the other tables are made): every figure
is written, none of them is removed by the writing of the files, an earlier run's outputs are
replaced, and a failure after the start leaves no figure and no worker behind."""

from __future__ import annotations

import multiprocessing
import time

import pytest
import yaml

from ocp.app import candidates, pipeline, plots
from ocp.app.job import load_job

from .test_plots import JOB_FILES, assert_png

SLIDE = {"name": "slide", "gravity": [0.0, 0.0, 0.0], "joints": [
    {"name": "x", "type": "prismatic_x",
     "limits": {"position": [-0.2, 1.2], "velocity": 1.0, "acceleration": 4.0, "jerk": 80.0,
                "effort": 100.0}, "link": {"mass": 2.0}}]}


@pytest.fixture
def slide_job(tmp_path):
    (tmp_path / "slide.yaml").write_text(yaml.safe_dump(SLIDE))
    job = {"name": "slide-move", "robot": "slide.yaml", "start": {"joints": [0.0]},
           "target": {"joints": [0.5]}, "law": {"type": "accel_decel"},
           "transcription": {"intervals": 20}, "postprocess": {"cycle": 0.004}}
    (tmp_path / "job.yaml").write_text(yaml.safe_dump(job))
    return load_job(tmp_path / "job.yaml")


def _workers_left():
    return [c for c in multiprocessing.active_children() if c.name == "cycleopt-plots"]


def _after_a_figure(out, maker):
    """``maker``, run once a figure of this run is in ``out/plots`` (the workers draw)."""
    def wrapped(*args, **kwargs):
        deadline = time.monotonic() + 30.0
        while not list((out / "plots").glob("*.png")):
            assert time.monotonic() < deadline, "no figure was drawn before the next step"
            time.sleep(0.02)
        return maker(*args, **kwargs)
    return wrapped


def test_figures_start_before_the_other_tables(slide_job, tmp_path, monkeypatch):
    """The figures are started before TOPP-RA's table is made (it waits here until one is
    written), of the very table then written; the files written afterwards keep them, all
    seven are there, and an earlier run's summary and figures are gone."""
    out = tmp_path / "out"
    (out / "plots").mkdir(parents=True)
    (out / "plots" / "gone.png").write_bytes(b"an earlier run's")
    (out / "summary.json").write_text('{"status": "solved"}')
    seen = {}
    start, write_job = pipeline._EarlyPlots.start, pipeline.write_job

    def record_start(self, ctx, chosen):
        start(self, ctx, chosen)
        seen["started"] = chosen
        seen["cleared"] = not (out / "summary.json").exists() and \
            not (out / "plots" / "gone.png").exists()

    def record_write(out_, ctx, chosen, *args, **kw):
        seen["written"] = chosen
        return write_job(out_, ctx, chosen, *args, **kw)

    monkeypatch.setattr(pipeline._EarlyPlots, "start", record_start)
    monkeypatch.setattr(pipeline, "write_job", record_write)
    monkeypatch.setattr(candidates, "MAKERS", [
        candidates.ocp_sampled, candidates.law_timed,
        _after_a_figure(out, candidates.toppra_ruckig), candidates.point_to_point])
    plots.prestart_plot_workers(n_dof=1)  # (warm: they draw while the next table waits)
    summary = pipeline.run_job(slide_job, out)
    assert summary["status"] == "solved"
    assert seen["started"] is seen["written"] and seen["cleared"]
    assert sorted(p.name for p in (out / "plots").iterdir()) == sorted(JOB_FILES)
    for name in JOB_FILES:
        assert_png(out / "plots" / name)
    assert not _workers_left()


def test_a_failure_after_the_start_leaves_no_figure(slide_job, tmp_path, monkeypatch):
    """A later table maker raises once the workers have written a figure: the error reaches
    the caller, the workers are ended at once (none writes a figure afterwards) and the
    figures written are removed."""
    out = tmp_path / "out"

    def broken(ctx):
        raise RuntimeError("a table maker failed")

    monkeypatch.setattr(candidates, "MAKERS", [candidates.ocp_sampled, candidates.law_timed,
                                               _after_a_figure(out, broken)])
    with pytest.raises(RuntimeError, match="a table maker failed"):
        pipeline.run_job(slide_job, out)
    assert not _workers_left()
    time.sleep(1.0)  # a worker that survived would write its figures by now
    left = list((out / "plots").glob("*")) if (out / "plots").exists() else []
    assert left == []


def test_a_failure_writing_the_files_leaves_no_figure(slide_job, tmp_path, monkeypatch):
    """The files cannot be written (a full disk, say) while the figures are drawn: the error
    reaches the caller, and no figure of this run is left (nor any worker)."""
    from ocp.app import export

    out = tmp_path / "out"

    def full_disk(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(export, "write_outputs", _after_a_figure(out, full_disk))
    with pytest.raises(OSError, match="No space left"):
        pipeline.run_job(slide_job, out)
    assert not _workers_left()
    time.sleep(1.0)
    left = list((out / "plots").glob("*")) if (out / "plots").exists() else []
    assert left == []
