"""Locks left by killed runs: a killed process that its parent has not yet waited for (a
zombie) is dead, so its lock is stale.

Before the fix: ``process_start`` read a zombie's ``/proc/<pid>/stat`` as a live process, so
rerunning ``solve`` into the folder of a run just killed by a script (``Popen.kill()`` without
``wait()``) exited 2 "another run (pid N) is writing this output folder"; a killed, unreaped
study or background compiler held its lock the same way.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time

import pytest

from models import codegen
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

