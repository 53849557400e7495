"""Issue 15 §3: a Dask worker killed in the middle of a study (LocalCluster with processes):
every case still finishes on the other workers and the table is complete.

This held before the changes of issue 15 too (Dask reschedules the tasks of a dead worker;
the nanny restarts it); the test keeps it so.
"""

from __future__ import annotations

import csv
import os
import signal
import threading
import time

import pytest

from ocp.app.study import CASES_DIR, load_study, run_study

from .conftest import ROOT

STUDY = """name: dask-kill
base: {base}
set:
  transcription.intervals: 12
  plots: false
axes:
  - key: limits.torque_scale
    values: {values}
"""


def _kill_one_worker_after_first_case(client, out, done: list):
    pids = client.run(os.getpid)  # worker address -> pid
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline:
        if (out / CASES_DIR).is_dir() and any((out / CASES_DIR).glob("*.json")):
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            done.append(victim)
            return
        time.sleep(0.02)


@pytest.mark.slow  # ~50 s on the shared 2-core machine (cluster start-up, 5 cases)
@pytest.mark.parametrize("values", ["[0.8, 0.85, 0.9, 0.95, 1.0]"])
def test_killed_worker_loses_no_case(tmp_path, values):
    distributed = pytest.importorskip("distributed")
    path = tmp_path / "study.yaml"
    path.write_text(STUDY.format(base=ROOT / "configs" / "paper_6dof.yaml", values=values))
    out = tmp_path / "out"
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  host="127.0.0.1", dashboard_address=None) as cluster, \
            distributed.Client(cluster) as client:
        killed: list = []
        killer = threading.Thread(target=_kill_one_worker_after_first_case,
                                  args=(client, out, killed), daemon=True)
        killer.start()
        summary = run_study(load_study(path), out, scheduler=cluster.scheduler_address)
        killer.join(timeout=5)
    assert killed, "no worker was killed"
    assert summary["lost"] == 0 and summary["solved"] == len(load_study(path).cases), summary
    with open(out / "study.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert len(rows) == len(load_study(path).cases)
    assert all(r["status"] == "solved" and float(r["cycle_time_s"]) > 0 for r in rows)
