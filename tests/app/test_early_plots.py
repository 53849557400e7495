"""The job figures start as soon as the chosen table is certain (``ocp.app.pipeline``'s
``_EarlyPlots``: the law-timed table verified, while the other tables are made): every figure
is written, an earlier run's are replaced, and a failure after the start leaves no figure and
no worker behind."""

from __future__ import annotations

import multiprocessing
import time

import numpy as np
import pytest
import yaml

from ocp.app import candidates, pipeline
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


def test_figures_start_before_the_other_tables(slide_job, tmp_path, monkeypatch):
    """The figures are started while TOPP-RA's table is still to be made (recorded at the
    start: which tables existed), of the table that is then chosen; every figure is written
    and an earlier run's files in plots/ are gone."""
    seen = []
    start = pipeline._EarlyPlots.start

    def record(self, ctx, chosen):
        seen.append(([c.name for c in ctx.made], chosen))
        start(self, ctx, chosen)

    monkeypatch.setattr(pipeline._EarlyPlots, "start", record)
    out = tmp_path / "out"
    (out / "plots").mkdir(parents=True)
    (out / "plots" / "joint_velocities.png").write_bytes(b"an earlier run's")
    (out / "plots" / "gone.png").write_bytes(b"an earlier run's")
    summary = pipeline.run_job(slide_job, out)
    assert summary["status"] == "solved"
    assert len(seen) == 1
    made, chosen = seen[0]
    assert candidates.TOPPRA not in made and summary["profile_timing"] == chosen.name
    names = sorted(p.name for p in (out / "plots").iterdir())
    assert names == sorted(JOB_FILES)
    for name in JOB_FILES:
        assert_png(out / "plots" / name)
    table = np.genfromtxt(out / "setpoints.csv", delimiter=",", names=True)
    assert table.size == chosen.table.time.size
    assert not _workers_left()


def test_a_failure_after_the_start_leaves_no_figure(slide_job, tmp_path, monkeypatch):
    """A later table maker raises while the workers draw: the error reaches the caller, the
    workers are ended at once (none writes a figure afterwards) and plots/ holds nothing."""
    started = []
    start = pipeline._EarlyPlots.start

    def record(self, ctx, chosen):
        start(self, ctx, chosen)
        started.append(time.monotonic())

    def broken(ctx):
        time.sleep(0.3)  # the workers are drawing now
        raise RuntimeError("a table maker failed")

    monkeypatch.setattr(pipeline._EarlyPlots, "start", record)
    monkeypatch.setattr(candidates, "MAKERS", [candidates.ocp_sampled, candidates.law_timed,
                                               broken])
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match="a table maker failed"):
        pipeline.run_job(slide_job, out)
    assert started, "the figures were not started before the failure"
    assert not _workers_left()
    time.sleep(1.0)  # a worker that survived would write its figures by now
    left = list((out / "plots").glob("*")) if (out / "plots").exists() else []
    assert left == []
