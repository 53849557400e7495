"""Locks left by killed runs: a killed process that its parent has not yet waited for (a
zombie), and a lock file that a kill left empty or cut short, are stale, not a live run.

Before the fix: ``process_start`` read a zombie's ``/proc/<pid>/stat`` as a live process, so
rerunning ``solve`` into the folder of a run just killed by a script (``Popen.kill()`` without
``wait()``) exited 2 "another run (pid N) is writing this output folder"; and an empty or
truncated lock (a kill between creating the lock and writing it, or a damaged file) counted as
live for 30 minutes ("another run (pid -1)"). The lock is now written complete before it
appears (a hard link of a finished file), so no reader sees it empty; an output lock that is
a folder is one line, exit 2 (it raised IsADirectoryError).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from models import codegen
from ocp.app import outdir
from ocp.app.outdir import lock_path

from .test_concurrent_solves import _job


@pytest.fixture
def zombie():
    """A child process that has ended but is not waited for (state Z)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    deadline = time.monotonic() + 30
    while _stat(proc.pid)[0] != "Z" and time.monotonic() < deadline:  # ended, not reaped
        time.sleep(0.01)
    assert _stat(proc.pid)[0] == "Z"
    yield proc
    proc.wait()


def _stat(pid) -> list[str]:
    with open(f"/proc/{pid}/stat") as fh:
        stat = fh.read()
    return stat[stat.rfind(")") + 2:].split()  # state, ppid, ..., start time at [19]


def _lock_of(pid, token="") -> str:
    """The lock text a live process ``pid`` wrote (its real start time, also once a zombie)."""
    return f"{pid} {_stat(pid)[19]} {token}\n"


def test_a_zombie_is_no_live_process(zombie):
    assert codegen.process_start(zombie.pid) is None
    assert codegen.process_start(os.getpid()) is not None


def test_output_lock_of_a_killed_unreaped_run_is_stale(tmp_path, cli, zombie):
    out = tmp_path / "out"
    out.mkdir()
    lock_path(out).write_text(_lock_of(zombie.pid))
    job = _job(tmp_path, "z", t=("[0.35, -0.25, 0.75]", "[3.0, 0.0, 0.5]"))  # unreachable
    rc, lines, _ = cli("solve", job, "--out", out)
    assert rc == 2 and len(lines) == 1 and "unreachable" in lines[0], lines


def test_codegen_lock_of_a_killed_unreaped_compiler_is_stale(tmp_path, zombie):
    lock = tmp_path / "nlp_k.lock"
    lock.write_text(_lock_of(zombie.pid, "tok"))
    assert codegen.lock_holder(lock) is None


@pytest.mark.parametrize("text", ["", "\n", "123", "12a 7 t", "\0\0\0"])
def test_empty_or_cut_lock_is_stale(tmp_path, cli, text):
    lock = tmp_path / "nlp_k.lock"
    lock.write_text(text)
    assert codegen.lock_holder(lock) is None
    out = tmp_path / "out"
    out.mkdir()
    lock_path(out).write_text(text)
    job = _job(tmp_path, "e", t=("[0.35, -0.25, 0.75]", "[3.0, 0.0, 0.5]"))  # unreachable
    rc, lines, _ = cli("solve", job, "--out", out)
    assert rc == 2 and len(lines) == 1 and "unreachable" in lines[0], lines
    assert not lock_path(out).exists()


def test_a_lock_of_the_old_format_still_holds_while_young(tmp_path):
    lock = tmp_path / "nlp_k.lock"
    lock.write_text("4242-0123456789abcdef\n")  # a token only (older versions)
    assert codegen.lock_holder(lock) == -1


@pytest.mark.parametrize("take", ["output", "codegen"])
def test_a_lock_never_appears_without_its_content(tmp_path, monkeypatch, take):
    """A kill while the lock is being written leaves no lock (here: the write fails)."""
    lock = tmp_path / ".out.lock"

    def cut(*args, **kw):
        raise KeyboardInterrupt  # as a kill at this instant: nothing after it runs

    monkeypatch.setattr(codegen, "lock_text", cut)
    monkeypatch.setattr(outdir, "lock_text", cut)
    with pytest.raises(KeyboardInterrupt):
        if take == "output":
            outdir._take(lock)
        else:
            codegen._take_lock(lock)
    assert not lock.exists()


def test_two_takers_one_holder(tmp_path):
    """The link-based creation is still exclusive."""
    lock = tmp_path / ".out.lock"
    outdir._take(lock)
    try:
        with pytest.raises(outdir.OutputFolderBusy, match=f"pid {os.getpid()}"):
            outdir._take(lock)
        assert codegen._take_lock(lock) is None
        assert codegen.lock_holder(lock) == os.getpid()
    finally:
        outdir._release(lock)
    assert not lock.exists()


def test_rerun_after_a_kill_without_wait(tmp_path):
    """End to end: a script kills a solve and, without waiting for it, runs it again."""
    from .conftest import ROOT

    out = tmp_path / "out"
    job = _job(tmp_path, "k")
    env = {**os.environ, "CYCLEOPT_CODEGEN": "off", "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "ocp", "solve", str(job), "--out", str(out)]
    first = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                             stderr=subprocess.DEVNULL)
    deadline = time.monotonic() + 120
    while not lock_path(out).exists() and time.monotonic() < deadline:
        time.sleep(0.01)
    assert lock_path(out).exists(), "the first run never took the lock"
    os.kill(first.pid, signal.SIGKILL)
    try:
        while _stat(first.pid)[0] != "Z" and time.monotonic() < deadline:
            time.sleep(0.01)  # dead, but not waited for
        again = subprocess.run(cmd, cwd=ROOT, env=env, capture_output=True, text=True,
                               timeout=300, check=False)
        assert again.returncode == 0, again.stderr
        assert (out / "summary.json").is_file()
    finally:
        first.wait()


def test_a_lock_that_is_a_folder_is_one_line(tmp_path, cli):
    out = tmp_path / "out"
    lock_path(out).mkdir()
    rc, lines, _ = cli("solve", _job(tmp_path, "f"), "--out", out)
    assert rc == 2 and len(lines) == 1 and "lock" in lines[0], lines


def test_an_output_folder_that_cannot_be_written_is_one_line(tmp_path, cli, read_only):
    ro = tmp_path / "ro"
    ro.mkdir()
    read_only(ro)
    rc, lines, _ = cli("solve", _job(tmp_path, "r"), "--out", ro / "out")
    assert rc == 2 and len(lines) == 1 and "read-only" in lines[0].lower(), lines


def test_two_runs_breaking_the_same_stale_lock_do_not_both_take_it(tmp_path, monkeypatch):
    """Two runs find the same stale output lock at once. Before the fix each checked it was
    stale and removed it; with the removal of one landing after the other had created its own
    lock, both went on writing the same folder. Here the removal is slowed (0.2 s) to open
    that window wide (the second removal after the first run's new lock): exactly one run may take the lock, the other is refused as busy."""
    import threading
    from pathlib import Path

    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()  # its pid names no live process: its lock is stale
    out = tmp_path / "out"
    lock = lock_path(out)
    lock.write_text(codegen.lock_text(dead.pid))
    assert codegen.lock_holder(lock) is None

    real_unlink = Path.unlink
    calls = []

    def slow_unlink(self, *a, **k):
        if self == lock:  # the first removal lands at 0.2 s, a second one later, at 0.5 s
            calls.append(self)
            time.sleep(0.2 if len(calls) == 1 else 0.5)
        return real_unlink(self, *a, **k)

    monkeypatch.setattr(Path, "unlink", slow_unlink)
    outcome = []
    start = threading.Barrier(2)

    def run():
        start.wait()
        try:
            outdir._take(lock)
            outcome.append("took")
        except outdir.OutputFolderBusy:
            outcome.append("busy")

    threads = [threading.Thread(target=run) for _ in range(2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert sorted(outcome) == ["busy", "took"]
    assert codegen.lock_holder(lock) == os.getpid()
