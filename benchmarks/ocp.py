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


def main() -> None:
    job = load_job(ROOT / "configs" / "paper_6dof.yaml")
    problem, q_hint = build_problem(job)
    rows = []
    for n in (25, 50, 100):
        method = Collocation(n, job.scheme, job.degree)
        _CACHE.clear()
        t0 = time.perf_counter()
        res = solve_problem(problem, method, job.solver, q_end_hint=q_hint)
        first = time.perf_counter() - t0
        setup = first - res.solve_time
        times, iters, stats = [], [], []
        for _ in range(RUNS):
            r = solve_problem(problem, method, job.solver, q_end_hint=q_hint)
            times.append(r.solve_time)
            iters.append(r.iterations)
            stats.append(r.stats)
        med = statistics.median(times)
        st = stats[len(stats) // 2]
        fn = sum(v for k, v in st.items() if k.startswith("t_proc_nlp_"))
        total = st.get("t_proc_total", float("nan"))
        rows.append((n, res.status, res.cycle_time, med, min(times), max(times),
                     statistics.median(iters), setup, fn, total))
        print(rows[-1], flush=True)
    lines = [markdown_header("OCP benchmark: paper job (accel_decel, Hermite-Simpson)"), "",
             f"Warm solve = `solve_problem` with the NLP already built (a direct solve from the "
             f"IK guess; coarse-to-fine continuation only if that fails); median of {RUNS} runs. "
             "Set-up = symbolic build + IPOPT set-up (first run in the process).",
             "'fn eval' is IPOPT's time in function/derivative evaluations (median run); "
             "the rest of the solve time is linear algebra (MUMPS) and IPOPT itself.", "",
             "| intervals | status | T [s] | solve median [s] | min | max | iterations | "
             "set-up [s] | fn eval [s] |", "|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.5f} | {r[3]:.3f} | {r[4]:.3f} | {r[5]:.3f} | "
                     f"{r[6]:.0f} | {r[7]:.2f} | {r[8]:.3f} |")
    target = next(r for r in rows if r[0] == 50)[3]
    lines += ["", f"Target (issue 3): solve <= 0.5 s at 50 intervals: "
              f"{'met' if target <= 0.5 else 'NOT met'} ({target:.2f} s)."]
    out = ROOT / "results" / "bench" / "ocp.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
