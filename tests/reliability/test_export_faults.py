"""Issue 15 §6: ``cycleopt export`` exports the job's motion or nothing.

Before the fix: a truncated or empty retimed.npz and a summary.json that is a list or a string
raised; another job's retimed.npz, summary.json or setpoints.csv copied into the folder gave an
export of the wrong motion with exit 0; the law-timed paper job (table 1.084 s) re-exported at
0.002 s with TOPP-RA's timing (0.936 s), also after setpoints.csv was deleted.
"""

from __future__ import annotations

import csv
import json
import shutil

import pytest

from .conftest import JOB, ROOT


def _solve(tmp_path_factory, name, target):
    from ocp.app.cli import main

    tmp = tmp_path_factory.mktemp(name)
    text = JOB.read_text().replace("robots/paper_6dof.yaml",
                                   str(ROOT / "configs" / "robots" / "paper_6dof.yaml"))
    text = text.replace("[0.35, -0.25, 0.75]", target).replace("name: paper-move",
                                                                f"name: {name}")
    job = tmp / "job.yaml"
    job.write_text(text + "plots: false\n")
    assert main(["solve", str(job), "--out", str(tmp / "out")]) == 0
    return tmp / "out"


@pytest.fixture(scope="module")
def solved(tmp_path_factory):
    """The README's law-timed job (accel_decel, timing: law) and another job (other target)."""
    a = _solve(tmp_path_factory, "a", "[0.35, -0.25, 0.75]")
    b = _solve(tmp_path_factory, "b", "[0.30, -0.30, 0.70]")
    assert json.loads((a / "summary.json").read_text())["profile_timing"] == "law (OCP)"
    return a, b


@pytest.fixture
def folder(solved, tmp_path):
    return shutil.copytree(solved[0], tmp_path / "a")


def _times(path):
    with open(path, newline="") as fh:
        return [float(r["time"]) for r in csv.DictReader(fh)]


def _refused(cli, folder, *extra, match=""):
    rc, lines, _ = cli("export", folder, *extra)
    assert rc == 2 and len(lines) == 1, (rc, lines)
    assert match in lines[0], lines[0]
    assert not list(folder.glob("setpoints_*")), "no table is written"


@pytest.mark.parametrize("damage", ["truncated npz", "empty npz", "summary list",
                                    "summary string", "summary not json"])
def test_damaged_files(cli, folder, damage):
    npz, sj = folder / "retimed.npz", folder / "summary.json"
    if damage == "truncated npz":
        npz.write_bytes(npz.read_bytes()[: npz.stat().st_size // 2])
    elif damage == "empty npz":
        npz.write_bytes(b"")
    elif damage == "summary list":
        sj.write_text("[1, 2]")
    elif damage == "summary string":
        sj.write_text('"solved"')
    else:
        sj.write_text("{")
    _refused(cli, folder, "--cycle", "0.002")


@pytest.mark.parametrize("name", ["retimed.npz", "summary.json", "setpoints.csv"])
def test_files_of_another_job(cli, solved, folder, name):
    shutil.copy(solved[1] / name, folder / name)
    _refused(cli, folder, "--cycle", "0.004", match="")


def test_law_timing_is_kept_or_refused(cli, folder):
    table = _times(folder / "setpoints.csv")
    # at the job's own cycle with its table: the same table (the law's timing)
    rc, lines, _ = cli("export", folder, "--format", "csv")
    assert rc == 0, lines
    (out,) = folder.glob("setpoints_*.csv")
    assert _times(out) == table
    out.unlink()
    # another cycle, or the table deleted: only TOPP-RA's motion is stored -> refused
    _refused(cli, folder, "--cycle", "0.002", match="law's timing")
    (folder / "setpoints.csv").unlink()
    _refused(cli, folder, match="law's timing")


@pytest.mark.parametrize("command", ["export", "report"])
def test_a_folder_being_written_is_refused(cli, folder, command):
    """``export`` and ``report`` write into a job's folder: while a solve holds the folder's
    lock (it is about to swap a new result in) they refuse in one line, exit 2, instead of
    writing a table or report made from the old result into the new one."""
    import subprocess
    import sys

    from models.codegen import lock_text
    from ocp.app.outdir import lock_path

    before = (folder / "report.html").read_bytes()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    try:
        lock_path(folder).write_text(lock_text(live.pid, ""))
        rc, lines, _ = cli(command, folder)
        assert rc == 2 and len(lines) == 1 and f"pid {live.pid}" in lines[0], lines
        assert not list(folder.glob("setpoints_*"))
        assert (folder / "report.html").read_bytes() == before
    finally:
        live.kill()
        live.wait()
    rc, lines, _ = cli(command, folder)  # the lock's process has ended: stale
    assert rc == 0, lines
    assert not lock_path(folder).exists()
