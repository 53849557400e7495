"""Issue 15 §3-4: study records are data, not trust; the case folder's problems are one line;
one study at a time per folder; Ctrl-C at any moment is exit 130, one line, resumable.

Before the fix: a record with only digest and status was taken as solved; cycle_time_s a
string or a list, nlp_built a string raised; a negative cycle_time_s was accepted; a case
file that is a folder and a cases path that is a file raised; two studies on one folder both
ran every case; Ctrl-C while workers started printed their tracebacks.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from ocp.app.outdir import lock_path
from ocp.app.study import case_file, load_study, read_record

from .conftest import ROOT

STUDY = """name: small
base: {base}
set:
  transcription.intervals: 12
  plots: false
axes:
  - key: limits.torque_scale
    values: [0.9, 1.0]
"""


@pytest.fixture
def study_file(tmp_path):
    p = tmp_path / "study.yaml"
    p.write_text(STUDY.format(base=ROOT / "configs" / "paper_6dof.yaml"))
    return p


def _valid(digest):
    cols = ("max_torque_ratio", "max_velocity_ratio", "max_acceleration_ratio",
            "max_jerk_ratio", "law_residual_m")
    return {"digest": digest, "status": "solved", "reason": "", "summary": {"status": "solved"},
            "cycle_time_s": 1.08, "ocp_cycle_time_s": 0.94, "solve_time_s": 0.5,
            "setup_time_s": 0.1, "nlp_built": 1, "iterations": 20, **{c: 0.9 for c in cols},
            "case_wall_s": 2.0, "worker": "h:1", "finished_at": "2026-01-01T00:00:00Z"}


@pytest.mark.parametrize("damage", [
    "shape", "cycle string", "cycle list", "cycle negative", "cycle nan string",
    "nlp_built string", "iterations float", "not a mapping", "summary list", "status bad"])
def test_bad_record_is_not_trusted(tmp_path, damage, caplog):
    digest = "d" * 16
    rec = _valid(digest)
    if damage == "shape":
        rec = {"digest": digest, "status": "solved"}
    elif damage == "cycle string":
        rec["cycle_time_s"] = "1.0"
    elif damage == "cycle list":
        rec["cycle_time_s"] = [1.0]
    elif damage == "cycle negative":
        rec["cycle_time_s"] = -1.0
    elif damage == "cycle nan string":
        rec["cycle_time_s"] = None  # solved without a cycle time
    elif damage == "nlp_built string":
        rec["nlp_built"] = "1"
    elif damage == "iterations float":
        rec["iterations"] = 2.5
    elif damage == "not a mapping":
        rec = [digest, "solved"]
    elif damage == "summary list":
        rec["summary"] = []
    elif damage == "status bad":
        rec["status"] = "done"
    p = case_file(tmp_path, digest)
    p.parent.mkdir()
    p.write_text(json.dumps(rec))
    assert read_record(tmp_path, digest) is None
    assert len([r for r in caplog.records if "not a valid case record" in r.message]) == 1
    p.write_text(json.dumps(_valid(digest)))  # the reference: a valid record is read
    assert read_record(tmp_path, digest) == _valid(digest)


def test_damaged_record_is_rerun(tmp_path, cli, caplog):
    study_file = tmp_path / "one.yaml"  # one case
    study_file.write_text(STUDY.format(base=ROOT / "configs" / "paper_6dof.yaml").replace(
        "[0.9, 1.0]", "[1.0]"))
    out = tmp_path / "out"
    rc, lines, _ = cli("study", study_file, "--out", out, "--workers", "1", "--quiet")
    assert rc == 0, lines
    (d0,) = (c.digest for c in load_study(study_file).cases)
    good = json.loads(case_file(out, d0).read_text())
    case_file(out, d0).write_text(json.dumps({**good, "cycle_time_s": "fast"}))
    rc, lines, _ = cli("study", study_file, "--out", out, "--workers", "1", "--quiet")
    assert rc == 0, lines
    warned = [r.message for r in caplog.records if "not a valid case record" in r.message]
    assert len(warned) == 1, warned
    rec = read_record(out, d0)
    assert rec is not None and rec["status"] == "solved"
    assert abs(rec["cycle_time_s"] - good["cycle_time_s"]) < 1e-6  # run again, same result


def test_case_file_that_is_a_folder(tmp_path, study_file, cli):
    out = tmp_path / "out"
    digest = load_study(study_file).cases[0].digest
    case_file(out, digest).mkdir(parents=True)
    rc, lines, seconds = cli("study", study_file, "--out", out, "--quiet")
    assert rc == 2 and len(lines) == 1 and "is a folder" in lines[0], lines


def test_cases_path_that_is_a_file(tmp_path, study_file, cli):
    out = tmp_path / "out"
    out.mkdir()
    (out / "cases").write_text("x")
    rc, lines, _ = cli("study", study_file, "--out", out, "--quiet")
    assert rc == 2 and len(lines) == 1 and "is a file" in lines[0], lines


def test_second_study_on_a_folder_refuses(tmp_path, study_file, cli):
    out = tmp_path / "out"
    out.mkdir()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        from models.codegen import lock_text

        lock_path(out).write_text(lock_text(live.pid, "t"))
        rc, lines, _ = cli("study", study_file, "--out", out, "--quiet")
        assert rc == 2 and len(lines) == 1 and f"pid {live.pid}" in lines[0], lines
        assert not (out / "cases").exists()  # nothing run
    finally:
        live.kill()
        live.wait()


def _interrupt(study_file, out, after_s):
    env = {**os.environ, "CYCLEOPT_CODEGEN": "off", "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "ocp", "study", str(study_file), "--out",
                             str(out), "--workers", "2", "--quiet"], cwd=ROOT, env=env,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    time.sleep(after_s)
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does: the whole group
    out_, err = proc.communicate(timeout=120)
    assert "Traceback" not in err, err
    # the start line ("N cases: ... to run on 2 local workers") is the study's own report
    return proc.returncode, [ln for ln in err.splitlines()
                             if ln.strip() and not re.match(r"\d+ cases: ", ln)]


@pytest.mark.parametrize("after_s", [1.5])
def test_ctrl_c_while_workers_start(tmp_path, study_file, after_s):
    rc, lines = _interrupt(study_file, tmp_path / "out", after_s)
    assert rc == 130 and len(lines) == 1, lines


@pytest.mark.slow
def test_ctrl_c_at_many_moments_then_resume(tmp_path, study_file, cli):
    out = tmp_path / "out"
    for after_s in (0.3, 0.8, 1.2, 2.0, 3.0, 4.0, 6.0):
        rc, lines = _interrupt(study_file, out, after_s)
        # interrupted: one line saying so; finished before the signal (the earlier runs' cases
        # are kept, so a later run may have little left): quiet, nothing
        assert (rc == 130 and len(lines) == 1) or (rc == 0 and not lines), (after_s, rc, lines)
    rc, lines, _ = cli("study", study_file, "--out", out, "--quiet")
    assert rc == 0, lines
    for c in load_study(study_file).cases:
        assert read_record(out, c.digest)["status"] == "solved"


def _children(pid) -> list[int]:
    """The live processes whose parent is ``pid``."""
    from models.codegen import process_start

    kids = []
    for d in os.listdir("/proc"):
        if not d.isdigit():
            continue
        try:
            with open(f"/proc/{d}/stat") as fh:
                stat = fh.read()
        except OSError:
            continue
        fields = stat[stat.rfind(")") + 2:].split()
        if fields[1] == str(pid) and process_start(int(d)) is not None:
            kids.append(int(d))
    return kids


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGKILL])
def test_workers_end_with_a_killed_study(tmp_path, sig):
    """A study killed by a signal it cannot handle (``kill PID``, a supervisor's SIGKILL):
    its worker processes end too. Before the fix they lived on for good (idle, holding the
    study's stdout open, so a caller reading it waited forever)."""
    from models.codegen import process_start

    study_file = tmp_path / "study.yaml"
    study_file.write_text(STUDY.format(base=ROOT / "configs" / "paper_6dof.yaml").replace(
        "[0.9, 1.0]", "[0.8, 0.9, 1.0, 1.1, 1.2, 1.3]"))
    env = {**os.environ, "CYCLEOPT_CODEGEN": "off", "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "ocp", "study", str(study_file), "--out",
                             str(tmp_path / "out"), "--workers", "2", "--quiet"], cwd=ROOT,
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    workers: set[int] = set()

    def look():
        for k in _children(proc.pid):
            try:
                if b"spawn_main" in Path(f"/proc/{k}/cmdline").read_bytes():
                    workers.add(k)
            except OSError:
                pass

    try:
        deadline = time.monotonic() + 60
        while not workers and proc.poll() is None and time.monotonic() < deadline:
            look()
            time.sleep(0.05)
        assert workers, f"the study's workers never started (exit {proc.poll()})"
        time.sleep(0.5)  # (running their initializer or a case by now)
        look()
        os.kill(proc.pid, sig)
        proc.wait(timeout=30)
        deadline = time.monotonic() + 20
        while any(process_start(w) for w in workers) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not [w for w in workers if process_start(w)], "workers outlived the study"
    finally:
        for w in workers:  # never leave them behind, whatever happened
            if process_start(w):
                os.kill(w, signal.SIGKILL)
        if proc.poll() is None:
            proc.kill()
            proc.wait()
