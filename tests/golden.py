"""The golden file of the example jobs (architecture issue: "no change in behaviour, shown").

``python -m tests.golden`` records, for every ``configs/*.yaml`` at its own mesh, ``status``,
``cycle_time_s``, ``ocp_cycle_time_s``, ``profile_timing`` and ``iterations``, and the
comparison table of every job with ``compare:``, into ``tests/data/golden.json``. It was
recorded before the packages were reshaped; ``tests/app/test_golden.py`` runs the jobs again
and compares (times to 1e-6 relative, the same ``profile_timing``). Interpreted NLPs
(``CYCLEOPT_CODEGEN=off``), as in the test suite.
"""

from __future__ import annotations

import json
import os
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
GOLDEN = ROOT / "tests" / "data" / "golden.json"
JOB_KEYS = ("status", "cycle_time_s", "ocp_cycle_time_s", "profile_timing", "iterations")
COMPARE_KEYS = ("strategy", "law", "status", "cycle_time_s", "ocp_cycle_time_s")


def run_example(path: Path) -> dict:
    """The golden figures of one example job, solved in this process (no files written)."""
    from ocp import job_from_dict, read_job_dict, run_job

    job = job_from_dict(read_job_dict(path), str(path))
    with tempfile.TemporaryDirectory() as tmp:
        summary = run_job(job, Path(tmp), write=False, plots=False)
    out = {k: summary.get(k) for k in JOB_KEYS}
    if summary.get("compare"):
        out["compare"] = [{k: e.get(k) for k in COMPARE_KEYS} for e in summary["compare"]]
    return out


def example_jobs() -> list[Path]:
    return sorted((ROOT / "configs").glob("*.yaml"))


def main() -> int:
    os.environ.setdefault("CYCLEOPT_CODEGEN", "off")
    golden = {p.name: run_example(p) for p in example_jobs()}
    GOLDEN.write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")
    print(json.dumps(golden, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
