"""Issue 15 §3: one run at a time writes an output folder; a second refuses with one line
naming the first's pid; a lock whose process is dead does not block.

Before the fix: two solves of different jobs into one --out could end with one job's
summary.json and the other job's plots.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

from ocp.app.outdir import lock_path

from .conftest import JOB, ROOT


def _job(tmp_path, name, **subs):
    text = JOB.read_text().replace("robots/paper_6dof.yaml",
                                   str(ROOT / "configs" / "robots" / "paper_6dof.yaml"))
    text = text.replace("name: paper-move", f"name: {name}").replace("intervals: 50",
                                                                     "intervals: 16")
    for old, new in subs.values():
        text = text.replace(old, new)
    path = tmp_path / f"{name}.yaml"
    path.write_text(text + "plots: false\n")
    return path


def test_second_solve_refuses_naming_the_first(tmp_path, cli):
    out = tmp_path / "out"
    env = {**os.environ, "CYCLEOPT_CODEGEN": "off", "PYTHONPATH": str(ROOT)}
    first = subprocess.Popen([sys.executable, "-m", "ocp", "solve", str(_job(tmp_path, "a")),
                              "--out", str(out)], cwd=ROOT, env=env,
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    lock = lock_path(out)
    deadline = time.monotonic() + 120
    while not lock.exists() and first.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    assert lock.exists(), "the first run never took the lock"
    rc, lines, _ = cli("solve", _job(tmp_path, "b", t=("0.35, -0.25", "0.30, -0.25")),
                       "--out", out)
    assert rc == 2 and len(lines) == 1, lines
    assert f"pid {first.pid}" in lines[0]
    assert not (out / "summary.json").exists()  # the refused run wrote nothing
    first.send_signal(signal.SIGINT)  # Ctrl-C: the first run ends (130) and releases the lock
    assert first.wait(timeout=120) in (0, 130), first.stderr.read()
    assert not lock.exists()
    if (out / "summary.json").exists():  # it had finished: its own complete result
        assert json.loads((out / "summary.json").read_text())["job"] == "a"


def test_lock_of_a_dead_run_is_stale(tmp_path, cli):
    out = tmp_path / "out"
    out.mkdir()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock = lock_path(out)
    lock.write_text(f"{dead.pid} 1 x\n")
    # unreachable target: bad input found after the lock is taken (run_job)
    job = _job(tmp_path, "c", t=("[0.35, -0.25, 0.75]", "[3.0, 0.0, 0.5]"))
    rc, lines, _ = cli("solve", job, "--out", out)
    assert rc == 2 and len(lines) == 1 and "unreachable" in lines[0], lines
    assert not lock.exists()  # released on this exit too
