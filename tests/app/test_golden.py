"""No change in behaviour, shown: every example job at its own mesh gives what it gave before the
architecture change (``tests/data/golden.json``, recorded by ``python -m tests.golden`` on the
code before the packages were reshaped): the same ``status`` and ``profile_timing``, times to
1e-6 relative, the same iteration counts, and the same comparison tables, as recorded on a
machine of the same kind (tests/golden.py: rounding differs between processors)."""

from __future__ import annotations

import json

import pytest

from tests.golden import GOLDEN, differences, example_jobs, records, run_example

RECORDED = json.loads(GOLDEN.read_text())
JOBS = [p for p in example_jobs() if p.name in RECORDED]


def test_golden_file_covers_the_original_example_jobs():
    assert len(RECORDED) >= 7 and len(JOBS) == len(RECORDED)


@pytest.mark.parametrize("path", JOBS, ids=[p.stem for p in JOBS])
def test_example_job_matches_the_golden_file(path):
    """The job's figures equal one of its records (one per kind of machine: tests/golden.py)."""
    got = run_example(path)
    tried = [(r.get("recorded_on", "the first machine"), differences(got, r))
             for r in records(RECORDED[path.name])]
    assert any(not diffs for _, diffs in tried), f"{path.name}: " + " | ".join(
        f"against the record of {where}: " + "; ".join(diffs) for where, diffs in tried)
