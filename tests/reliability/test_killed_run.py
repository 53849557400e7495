"""Issue 15 §2: a solve killed (kill -9) at any moment leaves the output folder holding the
previous complete set or the new complete set; the next run cleans up what it left.

Before the fix: a kill just after the old summary.json was removed left the old tables without
a summary (and .tmp files no run removed).
"""

from __future__ import annotations

import csv
import hashlib
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import JOB, ROOT

OLD_CYCLE, NEW_CYCLE = 0.004, 0.002


def _job(tmp_path, cycle, plots) -> Path:
    text = JOB.read_text().replace("robots/paper_6dof.yaml",
                                   str(ROOT / "configs" / "robots" / "paper_6dof.yaml"))
    text += f"plots: {'true' if plots else 'false'}\n"
    text = text.replace("intervals: 50", "intervals: 16").replace(
        "cycle: 0.004", f"cycle: {cycle}")
    path = tmp_path / f"job_{cycle}.yaml"
    path.write_text(text)
    return path


def _popen(job, out):
    env = {**os.environ, "CYCLEOPT_CODEGEN": "off", "PYTHONPATH": str(ROOT)}
    return subprocess.Popen([sys.executable, "-m", "ocp", "solve", str(job), "--out", str(out)],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, start_new_session=True)


def _snapshot(folder: Path) -> dict[str, str]:
    """Relative path -> sha256 of every file under ``folder``."""
    return {str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
            for p in sorted(folder.rglob("*")) if p.is_file()}


def _table_step(path: Path) -> tuple[int, float]:
    with open(path, newline="") as fh:
        rows = list(csv.DictReader(fh))
    return len(rows), float(rows[1]["time"]) - float(rows[0]["time"])


def _check(out: Path, old: dict, new_names: set, new_rows: int):
    """The invariant: exactly the old files, or a complete new set (same names as an unkilled
    run of the new job, its summary solved at the new cycle, a table of the new job)."""
    now = _snapshot(out)
    if now == old:
        return "old"
    assert set(now) == new_names, sorted(set(now) ^ new_names)
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "solved" and summary["cycle_s"] == NEW_CYCLE
    rows, step = _table_step(out / "setpoints.csv")
    assert rows == new_rows and abs(step - NEW_CYCLE) < 1e-12
    return "new"


def _reference(tmp_path_factory, plots):
    """An unkilled run of the new job (its file names, table length and duration), and an
    old set made from a copy of it: another summary (the old cycle), a user's own file, and a
    plot even when the jobs have none (it must not survive into the new set)."""
    tmp = tmp_path_factory.mktemp("kill")
    new_job = _job(tmp, NEW_CYCLE, plots)
    ref = tmp / "ref"
    t0 = time.perf_counter()
    assert _popen(new_job, ref).wait(timeout=600) == 0
    duration = time.perf_counter() - t0
    rows, _ = _table_step(ref / "setpoints.csv")
    names = set(_snapshot(ref)) | {"notes.txt"}
    assert any(n.startswith("plots/") for n in names) == plots
    base = _copy(ref, tmp / "base")
    summary = json.loads((base / "summary.json").read_text())
    summary["cycle_s"] = OLD_CYCLE
    (base / "summary.json").write_text(json.dumps(summary))
    (base / "notes.txt").write_text("the user's own file\n")
    (base / "plots").mkdir(exist_ok=True)
    (base / "plots" / "old_only.png").write_bytes(b"old plot")
    return tmp, new_job, base, names, rows, duration


@pytest.fixture(scope="module")
def reference(tmp_path_factory):  # the new run without plots (fast)
    return _reference(tmp_path_factory, plots=False)


@pytest.fixture(scope="module")
def reference_plots(tmp_path_factory):
    return _reference(tmp_path_factory, plots=True)


def _copy(src: Path, dst: Path):
    import shutil

    shutil.copytree(src, dst)
    return dst


def _kill_by_event(job, out, k):
    """Start the solve; kill it at the k-th change seen in the folder or its parent."""
    proc = _popen(job, out)
    seen, events = None, 0
    while proc.poll() is None:
        try:
            sig = (sorted(os.listdir(out.parent)),
                   sorted((e.name, e.stat().st_size) for e in os.scandir(out)))
        except OSError:  # the folder is being swapped
            sig = None
        if seen is not None and sig != seen:
            events += 1
            if events >= k:
                break
        seen = sig
    if proc.poll() is None:
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    return events


def _kill_at(job, out, seconds):
    proc = _popen(job, out)
    try:
        proc.wait(timeout=seconds)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()


def _run_kills(reference, events, fractions):
    tmp, new_job, base, names, rows, duration = reference
    old = _snapshot(base)
    seen = {"old": 0, "new": 0}
    for i, k in enumerate(events):
        out = _copy(base, tmp / f"ev{k}_{i}_{time.monotonic_ns()}")
        _kill_by_event(new_job, out, k)
        seen[_check(out, old, names, rows)] += 1
    for i, f in enumerate(fractions):
        out = _copy(base, tmp / f"t{i}_{time.monotonic_ns()}")
        _kill_at(new_job, out, f * duration)
        seen[_check(out, old, names, rows)] += 1
    # the next run into the last killed folder completes, and no leftover of the killed run stays
    assert _popen(new_job, out).wait(timeout=600) == 0
    assert _check(out, old, names, rows) == "new"
    assert [p.name for p in out.parent.glob(f".{out.name}*")] == []
    assert (out / "notes.txt").read_text() == "the user's own file\n"
    return seen


def test_kill_while_writing(reference):
    """Short version: jobs without plots (the old set has one all the same: it must go),
    killed at the 3rd change of the folders (staging created, files being written)."""
    seen = _run_kills(reference, events=[3], fractions=[])
    assert sum(seen.values()) == 1


@pytest.mark.slow
def test_kill_at_many_points(reference_plots):
    seen = _run_kills(reference_plots, events=list(range(1, 16)),
                      fractions=[0.3, 0.5, 0.7, 0.8, 0.85, 0.9, 0.95, 0.98, 1.0])
    assert seen["old"] and seen["new"], seen  # both sides of the swap were hit
