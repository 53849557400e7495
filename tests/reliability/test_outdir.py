"""ocp.app.outdir: the swap of an output folder and the clean-up after a killed run, also on
the two-rename fallback (systems without renameat2's exchange)."""

from __future__ import annotations

import subprocess
import sys

import pytest

from ocp.app import outdir


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def _old_set(out):
    out.mkdir()
    (out / "summary.json").write_text("old")
    (out / "setpoints.csv").write_text("old")
    (out / "plots").mkdir()
    (out / "plots" / "a.png").write_text("old")
    (out / "mine.txt").write_text("user")


@pytest.mark.parametrize("exchange", [True, False])
def test_swap(tmp_path, monkeypatch, exchange):
    if not exchange:
        monkeypatch.setattr(outdir, "_exchange", lambda a, b: False)
    out = tmp_path / "job"
    _old_set(out)
    with outdir.staged_outputs(out) as stage:
        (stage / "summary.json").write_text("new")
        (stage / "report.html").write_text("new")  # written later: part of the set too
    assert sorted(p.name for p in out.iterdir()) == ["mine.txt", "report.html", "summary.json"]
    assert (out / "summary.json").read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["job"]  # no leftovers, no lock


def test_exception_keeps_the_old_set(tmp_path):
    out = tmp_path / "job"
    _old_set(out)
    with pytest.raises(KeyboardInterrupt):
        with outdir.staged_outputs(out) as stage:
            (stage / "summary.json").write_text("new")
            raise KeyboardInterrupt
    assert (out / "summary.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["job"]


def test_recover_rolls_a_killed_two_rename_swap_forward(tmp_path):
    out = tmp_path / "job"
    stage = tmp_path / f".job.staging-{_dead_pid()}-ab12"
    stage.mkdir()
    (stage / "summary.json").write_text("new")
    (stage / ".complete").write_text("")
    old = tmp_path / f".job.old-{_dead_pid()}-cd34"
    _old_set(old)
    outdir.recover(out)
    assert (out / "summary.json").read_text() == "new"
    assert (out / "mine.txt").read_text() == "user"  # salvaged from the old set
    assert sorted(p.name for p in tmp_path.iterdir()) == ["job"]


def test_recover_rolls_back_without_a_complete_staging(tmp_path):
    out = tmp_path / "job"
    stage = tmp_path / f".job.staging-{_dead_pid()}-ab12"
    stage.mkdir()
    (stage / "summary.json").write_text("half")
    old = tmp_path / f".job.old-{_dead_pid()}-cd34"
    _old_set(old)
    outdir.recover(out)
    assert (out / "summary.json").read_text() == "old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["job"]


def test_recover_spares_a_live_runs_staging(tmp_path):
    out = tmp_path / "job"
    _old_set(out)
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        mine = tmp_path / f".job.staging-{live.pid}-ab12"
        mine.mkdir()
        dead = tmp_path / f".job.staging-{_dead_pid()}-ef56"
        dead.mkdir()
        outdir.recover(out)
        assert mine.is_dir() and not dead.exists()
    finally:
        live.kill()
        live.wait()
