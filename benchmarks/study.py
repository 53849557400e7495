"""Study benchmark: 100 cases of the paper robot over a workspace grid -> results/bench/study.md.

The study is ``configs/studies/workspace.yaml`` (the paper move, accel_decel law, 20 intervals,
a 10 x 10 grid of targets in the plane z = 0.75 m); ``--law path`` adds the same grid with the
path law. For each: a warm in-process reference (``run_job`` on WARM cases after one cold case,
the NLP built), then the whole study with 1 and with 2 local workers into a fresh directory:
cases per minute, per-case overhead (study wall time x workers / cases - the mean in-worker case
time), the NLP set-ups paid, CPU time used by the workers, and the 2-worker scaling.
Each configuration runs twice: with the NLP interpreted (``CYCLEOPT_CODEGEN=off``: what a
machine without a C compiler, or the first run of a structure, gets) and compiled (the default
``codegen: auto`` with the structure's library already in a fresh disk cache, as after a first
run).
Run: python benchmarks/study.py [--law accel_decel path] [--workers 1 2] [--nlp interpreted compiled]
"""

from __future__ import annotations

import argparse
import os
import resource
import statistics
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != ROOT / "benchmarks"]
sys.path.insert(0, str(ROOT))

import importlib.util  # noqa: E402

_spec = importlib.util.spec_from_file_location("_machine", ROOT / "benchmarks" / "_machine.py")
_machine = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_machine)

from ocp.app.job import job_from_dict  # noqa: E402
from ocp.app.pipeline import run_job  # noqa: E402
from ocp.app.study import assign, load_study, parse_key, run_study  # noqa: E402

STUDY = ROOT / "configs" / "studies" / "workspace.yaml"
WARM = 8  # warm in-process cases for the reference
TARGET = 100.0  # cases per minute on 2 cores (issue 5)


def load(law: str):
    study = load_study(STUDY)
    if law != "accel_decel":  # the same grid with another law: rebuild the case jobs
        for c in study.cases:
            assign(c.job, parse_key("law.type"), law)
            c.digest = job_from_dict(c.job, str(STUDY)).digest
        study.name += f"-{law}"
    return study


def warm_reference(study) -> dict:
    jobs = [job_from_dict(c.job, study.source) for c in study.cases[:WARM + 1]]
    t0 = time.perf_counter()
    first = run_job(jobs[0], Path("."), write=False)
    cold = time.perf_counter() - t0
    walls, solves = [], []
    for j in jobs[1:]:
        t0 = time.perf_counter()
        s = run_job(j, Path("."), write=False)
        walls.append(time.perf_counter() - t0)
        solves.append(s.get("solve_time_s") or float("nan"))
    return {"cold_s": cold, "setup_s": first.get("setup_time_s") or 0.0,
            "warm_case_s": statistics.median(walls), "warm_solve_s": statistics.median(solves)}


def _children_cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def run(study, workers: int) -> dict:
    with tempfile.TemporaryDirectory(prefix="cycleopt-bench-") as tmp:
        load0 = os.getloadavg()[0]
        cpu0 = _children_cpu()
        t0 = time.perf_counter()
        s = run_study(study, Path(tmp), workers=workers)
        wall = time.perf_counter() - t0
        cpu = _children_cpu() - cpu0
        import csv

        with open(Path(tmp) / "study.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
    case = [float(r["case_wall_s"]) for r in rows if r["case_wall_s"]]
    setup = [float(r["setup_time_s"]) for r in rows if r["setup_time_s"]]
    n = len(rows)
    return {"workers": workers, "cases": n, "solved": s["solved"], "wall_s": wall,
            "cpm": 60.0 * n / wall, "case_mean_s": statistics.mean(case),
            "case_median_s": statistics.median(case),
            "overhead_s": wall * workers / n - statistics.mean(case),
            "nlp_builds": s["nlp_builds"], "setup_paid_s": sum(setup), "cpu_s": cpu,
            "cpu_use": cpu / (wall * workers), "load_start": load0,
            "load_end": os.getloadavg()[0]}


def _commit() -> str:
    import subprocess

    try:
        rev = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, text=True,
                             capture_output=True, timeout=10, check=True).stdout.strip()
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"],
                               cwd=ROOT, text=True, capture_output=True, timeout=10).stdout
    except (OSError, subprocess.SubprocessError):
        return "unknown"
    return rev + (" (with uncommitted changes)" if dirty.strip() else "")


def _nlp_mode(mode: str, study, cache: str) -> None:
    """Set the environment the workers inherit; for "compiled", compile the study's structure
    into ``cache`` first (the case jobs share one structure)."""
    if mode == "interpreted":
        os.environ["CYCLEOPT_CODEGEN"] = "off"
        return
    os.environ["CYCLEOPT_CODEGEN"] = "auto"
    os.environ["CYCLEOPT_CACHE"] = cache
    from ocp.app.pipeline import build_problem
    from ocp.problem.transcription import Collocation, TranscribedProblem

    job = job_from_dict(study.cases[0].job, study.source)
    problem, _ = build_problem(job)
    tp = TranscribedProblem(problem, Collocation(job.intervals, job.scheme, job.degree),
                            {**job.solver, "codegen": True})
    assert tp.compiled, "no C compiler: the compiled mode cannot be measured"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--law", nargs="+", default=["accel_decel", "path"])
    ap.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--nlp", nargs="+", default=["interpreted", "compiled"],
                    choices=["interpreted", "compiled"])
    args = ap.parse_args()
    header = _machine.markdown_header("Study benchmark: 100-case workspace grid, paper robot")
    header += f"Code: commit {_commit()}.\n\n"
    results = []
    cache = tempfile.mkdtemp(prefix="cycleopt-bench-cache-")
    import ocp.problem.build as transcription

    for mode in args.nlp:
        for law in args.law:
            study = load(law)
            _nlp_mode(mode, study, cache)
            transcription._CACHE.clear()
            ref = warm_reference(study)
            print(mode, law, ref, flush=True)
            runs = []
            for w in args.workers:
                r = run(study, w)
                print(mode, law, r, flush=True)
                runs.append(r)
            results.append((f"{law}, {mode}", ref, runs))
    lines = [header,
             f"Study: `{STUDY.relative_to(ROOT)}` (the paper move, {len(study.cases)} targets on a "
             "10 x 10 grid in the plane z = 0.75 m, 20 intervals); rows per law. Each study run "
             "starts from an empty results directory (no case reused), local workers (spawn).",
             "",
             "- warm case: median `run_job` wall time of "
             f"{WARM} cases in one process after a cold one (NLP already built): the unit of "
             "work a case is (solve + dense OCP check + TOPP-RA + Ruckig + row verification);",
             "- case (worker): mean wall time of a case inside a worker, as recorded in "
             "study.csv (`case_wall_s`);",
             "- overhead / case: study wall time x workers / cases - case (worker): what the "
             "study machinery adds per case (process start, imports, NLP build once per worker, "
             "dispatch, writing case files and tables, plots);",
             "- NLP builds / set-up paid: NLP constructions over the whole study and their total "
             "time (once per worker process and structure, never per case);",
             "- CPU use: CPU time of the worker processes / (wall time x workers); below 1 "
             "means the workers waited for the CPU (other agents share this machine) or idled.",
             "",
             "| law | workers | cases/min | wall [s] | solved | warm case [s] | warm solve [s] "
             "| case (worker) mean / median [s] | overhead / case [s] | NLP builds | set-up "
             "paid [s] | CPU use | load avg start / end |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for law, ref, runs in results:
        for r in runs:
            lines.append(
                f"| {law} | {r['workers']} | {r['cpm']:.1f} | {r['wall_s']:.1f} | "
                f"{r['solved']}/{r['cases']} | {ref['warm_case_s']:.3f} | "
                f"{ref['warm_solve_s']:.3f} | {r['case_mean_s']:.3f} / {r['case_median_s']:.3f} "
                f"| {r['overhead_s']:.3f} | {r['nlp_builds']} | {r['setup_paid_s']:.2f} | "
                f"{r['cpu_use']:.2f} | {r['load_start']:.2f} / {r['load_end']:.2f} |")
    lines.append("")
    for law, ref, runs in results:
        by = {r["workers"]: r for r in runs}
        if 1 in by and 2 in by:
            sc = by[2]["cpm"] / by[1]["cpm"]
            one = by[1]
            est = 2 * 60.0 / (one["case_mean_s"] + by[2]["overhead_s"])
            lines.append(f"- {law}: 2 workers run {sc:.2f}x the cases per minute of 1 "
                         f"(ideal 2.00; CPU use {by[2]['cpu_use']:.2f} with 2 workers vs "
                         f"{one['cpu_use']:.2f} with 1); one cold case in a fresh process "
                         f"(imports excluded, NLP set-up {ref['setup_s']:.2f} s) took "
                         f"{ref['cold_s']:.2f} s. Estimate, not a measurement: with both cores "
                         f"free, 2 workers at the 1-worker case time plus the 2-worker "
                         f"overhead would run {est:.0f} cases/min.")
    main2 = max((r["cpm"] for law, _, runs in results for r in runs
                 if law.startswith("accel_decel") and r["workers"] == 2), default=float("nan"))
    lines += ["", f"Target (issue 5): >= {TARGET:.0f} cases per minute on 2 cores for the paper "
              f"study (accel_decel, the paper's law): {'met' if main2 >= TARGET else 'NOT met'} "
              f"({main2:.1f} cases/min).", "",
              "Measured while other agents shared the 2 CPUs (see the load average and CPU use "
              "columns): a CPU use well below 1 means the workers were starved and that row "
              "understates what the study machinery can do.", ""]
    out = ROOT / "results" / "bench" / "study.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
