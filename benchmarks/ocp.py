"""OCP benchmark: the paper job at 25, 50, 100 intervals -> results/bench/ocp.md.

Solve time (median of RUNS warm solves, the NLP already built), iterations, set-up time (first
build of the NLP in this process), and where IPOPT's time goes (its own timing statistics).
Run: python benchmarks/ocp.py
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
# this script is named like the package it measures: drop its own folder from the path
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != ROOT / "benchmarks"]
sys.path.insert(0, str(ROOT))

import importlib.util  # noqa: E402

_spec = importlib.util.spec_from_file_location("_machine", ROOT / "benchmarks" / "_machine.py")
_machine = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_machine)
markdown_header = _machine.markdown_header

from ocp.job import load_job  # noqa: E402
from ocp.pipeline import build_problem  # noqa: E402
from ocp.solve import solve_problem  # noqa: E402
from ocp.transcription import _CACHE, Collocation  # noqa: E402

RUNS = 5


def _measure(problem, q_hint, method, solver):
    """(first result, set-up s, solve times, iterations, median stats) for one solver."""
    _CACHE.clear()
    t0 = time.perf_counter()
    res = solve_problem(problem, method, solver, q_end_hint=q_hint)
    first = time.perf_counter() - t0
    setup = first - res.solve_time
    times, iters, stats = [], [], []
    for _ in range(RUNS):
        r = solve_problem(problem, method, solver, q_end_hint=q_hint)
        times.append(r.solve_time)
        iters.append(r.iterations)
        stats.append(r.stats)
    order = sorted(range(RUNS), key=lambda i: times[i])
    return res, setup, times, iters, stats[order[RUNS // 2]]


def _fn_time(st: dict) -> float:
    if "t_wall_nlp_f" in st:
        return sum(v for k, v in st.items() if k.startswith("t_wall_nlp_"))
    return float("nan")


def _codegen_rows(problem, q_hint, job) -> list[str]:
    """Set-up with solver.codegen: first process (generate + compile), later processes (load)."""
    import os
    import tempfile

    from ocp.transcription import TranscribedProblem

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        os.environ["CYCLEOPT_CACHE"] = tmp
        try:
            for n in (25, 50):
                method = Collocation(n, job.scheme, job.degree)
                solver = {**job.solver, "codegen": True}
                t0 = time.perf_counter()
                TranscribedProblem(problem, method, solver)
                miss = time.perf_counter() - t0
                t0 = time.perf_counter()
                tp = TranscribedProblem(problem, method, solver)
                hit = time.perf_counter() - t0
                from ocp.guess import initial_guess

                times = []
                for _ in range(RUNS):
                    r = tp.solve(problem, initial_guess(problem, tp, q_hint))
                    times.append(r.solve_time)
                rows.append(f"| {n} | {miss:.1f} | {hit:.2f} | {statistics.median(times):.3f} | "
                            f"{r.iterations} |")
        finally:
            os.environ.pop("CYCLEOPT_CACHE", None)
    return rows


def main() -> None:
    job = load_job(ROOT / "configs" / "paper_6dof.yaml")
    problem, q_hint = build_problem(job)
    rows, frows = [], []
    for n in (25, 50, 100):
        method = Collocation(n, job.scheme, job.degree)
        res, setup, times, iters, st = _measure(problem, q_hint, method, job.solver)
        rows.append((n, res.status, res.cycle_time, statistics.median(times), min(times),
                     max(times), statistics.median(iters), setup, _fn_time(st)))
        print(rows[-1], flush=True)
        fres, fsetup, ftimes, fiters, _ = _measure(problem, q_hint, method,
                                                   {**job.solver, "name": "fatrop"})
        frows.append((n, fres.status, fres.cycle_time, statistics.median(ftimes),
                      statistics.median(fiters), fsetup))
        print(frows[-1], flush=True)
    cg = _codegen_rows(problem, q_hint, job)
    lines = [markdown_header("OCP benchmark: paper job (accel_decel, Hermite-Simpson)"), "",
             f"Warm solve = `solve_problem` with the NLP already built (a direct solve from the "
             f"IK guess; coarse-to-fine continuation only if that fails); median of {RUNS} runs. "
             "Set-up = symbolic build + solver set-up (first run in the process).",
             "'fn eval' is IPOPT's time in function/derivative evaluations (median run); "
             "the rest of the solve time is linear algebra (MUMPS) and IPOPT itself.", "",
             "## IPOPT on the collocation NLP (the default)", "",
             "| intervals | status | T [s] | solve median [s] | min | max | iterations | "
             "set-up [s] | fn eval [s] |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.5f} | {r[3]:.3f} | {r[4]:.3f} | {r[5]:.3f} | "
                     f"{r[6]:.0f} | {r[7]:.2f} | {r[8]:.3f} |")
    target = next(r for r in rows if r[0] == 50)[3]
    lines += ["", f"Target (issue 3): solve <= 0.5 s at 50 intervals: "
              f"{'met' if target <= 0.5 else 'NOT met'} ({target:.3f} s).", "",
              "## fatrop on the same discretisation in stage-wise form (`solver.name: fatrop`)",
              "", "| intervals | status | T [s] | solve median [s] | iterations | set-up [s] |",
              "|---|---|---|---|---|---|"]
    for r in frows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.5f} | {r[3]:.3f} | {r[4]:.0f} | {r[5]:.2f} |")
    lines += ["", "## Set-up cached on disk (`solver.codegen: true`)", "",
              "The NLP's functions generated as C, compiled once (-O0) and cached by the "
              "serialized NLP; a later process with the same structure (any numbers) loads "
              "the library. Solve = IPOPT from the IK guess with the compiled functions.", "",
              "| intervals | first process: generate + compile [s] | later process: set-up "
              "[s] | solve median [s] | iterations |", "|---|---|---|---|---|", *cg]
    out = ROOT / "results" / "bench" / "ocp.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
