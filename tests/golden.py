"""The golden file of the example jobs (architecture issue: "no change in behaviour, shown").

``python -m tests.golden`` records, for every ``configs/*.yaml`` at its own mesh, ``status``,
``cycle_time_s``, ``ocp_cycle_time_s``, ``profile_timing`` and ``iterations``, and the
comparison table of every job with ``compare:``, into ``tests/data/golden.json``. It was
recorded before the packages were reshaped; ``tests/app/test_golden.py`` runs the jobs again
and compares (times to 1e-6 relative, the same ``profile_timing``). Interpreted NLPs
(``CYCLEOPT_CODEGEN=off``), as in the test suite.

Machine variants: IPOPT's iterates depend on floating-point rounding, which depends on the
processor (OpenBLAS and numpy pick their kernels by its instruction set). The same code gives
other iteration counts and, where the joint path is not unique (a redundant arm), other
executable tables on an AMD EPYC without AVX-512 than on the Intel Xeon the file was first
recorded on (5 of 8 jobs; their OCP times agree to 1e-9). So each job holds a list of records,
one per kind of machine (``recorded_on``), and a run must equal one of them. ``python -m
tests.golden`` adds this machine's record where it differs from every recorded one (run it on
the code *before* a change, never to make a change pass); ``--replace`` starts the file anew.

Changes of behaviour on purpose are edited into every record of the job by hand, with a
``note`` saying what changed and why (``differences`` compares only the figures): session 9,
the paper path job's table 0.796 -> 0.784 s (``ocp.profile.position_limits``).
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


def machine() -> str:
    """What the records of one kind of machine are told apart by (``recorded_on``)."""
    import platform

    import numpy as np

    cpu = "unknown cpu"
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    feats = np.show_config.__globals__.get("CONFIG", {})  # (numpy >= 1.26)
    simd = feats.get("SIMD Extensions", {}).get("found", [])
    return f"{cpu}, {platform.machine()}" + (f", SIMD {' '.join(simd)}" if simd else "")


def same(key: str, got, want, rel: float = 1e-6) -> bool:
    """Times to ``rel`` relative, anything else exactly."""
    if key.endswith("_s") and want is not None and got is not None:
        return abs(got - want) <= rel * abs(want)
    return got == want


def differences(got: dict, want: dict) -> list[str]:
    """Where the figures of one job ``got`` differ from one record ``want``."""
    diffs = [f"{k}: {got.get(k)!r} != {want.get(k)!r}" for k in JOB_KEYS
             if not same(k, got.get(k), want.get(k))]
    for i, (g, w) in enumerate(zip(got.get("compare") or [], want.get("compare") or [])):
        diffs += [f"compare[{i}].{k}: {g.get(k)!r} != {w.get(k)!r}" for k in COMPARE_KEYS
                  if not same(k, g.get(k), w.get(k))]
    if len(got.get("compare") or []) != len(want.get("compare") or []):
        diffs.append("compare: another number of strategies")
    return diffs


def records(entry) -> list[dict]:
    """A job's records (the first file held one dict per job, recorded on Intel)."""
    return entry if isinstance(entry, list) else [entry]


def main(argv=None) -> int:
    os.environ.setdefault("CYCLEOPT_CODEGEN", "off")
    replace = "--replace" in (sys.argv[1:] if argv is None else argv)
    golden = {} if replace or not GOLDEN.is_file() else json.loads(GOLDEN.read_text())
    here = machine()
    for p in example_jobs():
        got = run_example(p)
        known = records(golden.get(p.name, []))
        if not any(not differences(got, r) for r in known):
            known.append({**got, "recorded_on": here})
        golden[p.name] = known
    GOLDEN.write_text(json.dumps(golden, indent=1, sort_keys=True) + "\n")
    print(json.dumps(golden, indent=1, sort_keys=True))
    return 0


if __name__ == "__main__":
    sys.exit(main())
