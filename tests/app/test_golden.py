"""No change in behaviour, shown: every example job at its own mesh gives what it gave before the
architecture change (``tests/data/golden.json``, recorded by ``python -m tests.golden`` on the
code before the packages were reshaped): the same ``status`` and ``profile_timing``, times to
1e-6 relative, the same iteration counts, and the same comparison tables."""

from __future__ import annotations

import json

import pytest

from tests.golden import COMPARE_KEYS, GOLDEN, JOB_KEYS, example_jobs, run_example

GOLDEN_REL = 1e-6
RECORDED = json.loads(GOLDEN.read_text())
JOBS = [p for p in example_jobs() if p.name in RECORDED]


def same(key: str, got, want) -> bool:
    if key.endswith("_s") and want is not None and got is not None:
        return abs(got - want) <= GOLDEN_REL * abs(want)
    return got == want


def test_golden_file_covers_the_original_example_jobs():
    assert len(RECORDED) >= 7 and len(JOBS) == len(RECORDED)


@pytest.mark.parametrize("path", JOBS, ids=[p.stem for p in JOBS])
def test_example_job_matches_the_golden_file(path):
    want = RECORDED[path.name]
    got = run_example(path)
    diffs = [f"{k}: {got.get(k)!r} != {want.get(k)!r}" for k in JOB_KEYS
             if not same(k, got.get(k), want.get(k))]
    for i, (g, w) in enumerate(zip(got.get("compare") or [], want.get("compare") or [])):
        diffs += [f"compare[{i}].{k}: {g.get(k)!r} != {w.get(k)!r}" for k in COMPARE_KEYS
                  if not same(k, g.get(k), w.get(k))]
    if len(got.get("compare") or []) != len(want.get("compare") or []):
        diffs.append("compare: another number of strategies")
    assert not diffs, f"{path.name}: " + "; ".join(diffs)
