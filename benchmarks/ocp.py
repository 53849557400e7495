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

from ocp.app.job import load_job  # noqa: E402
from ocp.app.pipeline import build_problem  # noqa: E402
from ocp.problem.solve import solve_problem  # noqa: E402
from ocp.problem.build import _CACHE  # noqa: E402
from ocp.problem.transcription import Collocation  # noqa: E402

RUNS = 5
COMPILED: dict = {}  # intervals -> compiled solve median of the same job (a later process)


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


def _child(n: int, torque_scale: float) -> None:
    """One 'later process' (``--child N TORQUE_SCALE``): build the NLP with the default codegen
    (auto) and print JSON with its set-up, whether it loaded the compiled library, and the
    median of RUNS solves."""
    import dataclasses
    import json

    from ocp.problem.guess import initial_guess
    from ocp.problem.transcription import TranscribedProblem

    job = load_job(ROOT / "configs" / "paper_6dof.yaml")
    job = dataclasses.replace(job, torque_scale=torque_scale)  # a job differing in numbers
    problem, q_hint = build_problem(job)
    solver = {k: v for k, v in job.solver.items() if k != "codegen"}
    tp = TranscribedProblem(problem, Collocation(n, job.scheme, job.degree), solver)
    times, iters, fn = [], [], []
    for _ in range(RUNS):
        r = tp.solve(problem, initial_guess(problem, tp, q_hint))
        times.append(r.solve_time)
        iters.append(r.iterations)
        fn.append(_fn_time(r.stats))
    print(json.dumps({"setup": tp.setup_time, "compiled": tp.compiled,
                      "solve": statistics.median(times), "iterations": statistics.median(iters),
                      "fn": statistics.median(fn), "T": r.cycle_time}))


def _codegen_rows() -> list[str]:
    """The default (codegen auto) across processes, in an empty cache: the first process builds
    in process and starts the background compilation; once it is done, a later process of the
    same structure (another torque scale) loads the library."""
    import json
    import os
    import re
    import subprocess
    import tempfile

    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        env = {**os.environ, "CYCLEOPT_CACHE": tmp}
        env.pop("CYCLEOPT_CODEGEN", None)

        def child(n, scale):
            out = subprocess.run([sys.executable, __file__, "--child", str(n), str(scale)],
                                 env=env, capture_output=True, text=True, check=True).stdout
            return json.loads(out.strip().splitlines()[-1])

        for n in (25, 50, 100):
            first = child(n, 1.0)
            t0 = time.perf_counter()
            while list(Path(tmp).glob("nlp_*.lock")):
                time.sleep(0.2)
            waited = time.perf_counter() - t0
            logs = "".join(f.read_text() for f in Path(tmp).glob("nlp_*.log"))
            m = re.findall(r"generated and compiled in ([0-9.]+) s", logs)
            compile_s = float(m[-1]) if m else float("nan")
            later = child(n, 1.0)  # the same job again
            other = child(n, 0.8)  # a job differing only in numbers
            rows.append(f"| {n} | {first['setup']:.2f} | {first['solve']:.3f} | {compile_s:.1f} "
                        f"({waited:.1f} after exit) | {later['setup']:.3f} | "
                        f"{later['compiled']} | {later['solve']:.3f} | {later['fn']:.3f} | "
                        f"{later['iterations']:.0f} | {other['setup']:.3f} | {other['compiled']} "
                        f"| {other['solve']:.3f} | {other['iterations']:.0f} |")
            COMPILED[n] = later['solve']
            print(rows[-1], flush=True)
            for f in Path(tmp).glob("nlp_*.log"):
                f.unlink()
    return rows


def main() -> None:
    job = load_job(ROOT / "configs" / "paper_6dof.yaml")
    problem, q_hint = build_problem(job)
    rows, frows = [], []
    for n in (25, 50, 100):
        method = Collocation(n, job.scheme, job.degree)
        res, setup, times, iters, st = _measure(problem, q_hint, method,
                                                {**job.solver, "codegen": False})
        rows.append((n, res.status, res.cycle_time, statistics.median(times), min(times),
                     max(times), statistics.median(iters), setup, _fn_time(st)))
        print(rows[-1], flush=True)
        fres, fsetup, ftimes, fiters, _ = _measure(problem, q_hint, method,
                                                   {**job.solver, "name": "fatrop",
                                                    "codegen": False})
        frows.append((n, fres.status, fres.cycle_time, statistics.median(ftimes),
                      statistics.median(fiters), fsetup))
        print(frows[-1], flush=True)
    cg = _codegen_rows()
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
    lines += ["", f"Interpreted (first run of a structure, or `codegen: false`): "
              f"{target:.3f} s at 50 intervals (target 0.5 s; the compiled default below).", "",
              "## fatrop on the same discretisation in stage-wise form (`solver.name: fatrop`)",
              "", "| intervals | status | T [s] | solve median [s] | iterations | set-up [s] |",
              "|---|---|---|---|---|---|"]
    for r in frows:
        lines.append(f"| {r[0]} | {r[1]} | {r[2]:.5f} | {r[3]:.3f} | {r[4]:.0f} | {r[5]:.2f} |")
    lines += ["", "## The default across processes (`solver.codegen: auto`), empty disk cache", "",
              "First process: the NLP is expanded in process (set-up as above) and a detached, "
              "niced process compiles it (-O1) into the cache. Later processes: the same job, "
              "and the same structure with other numbers (torque scale 0.8 instead of 1.0), "
              f"load the library. Solve and fn eval: median of {RUNS} solves from the IK guess; each "
              "process is a fresh `python`.", "",
              "| intervals | first: set-up [s] | first: solve [s] | background compile [s] | "
              "same job later: set-up [s] | compiled | solve [s] | fn eval [s] | iterations | "
              "torque scale 0.8 later: set-up [s] | compiled | solve [s] | iterations |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|", *cg, "",
              f"Target (issue 3) with the default after the first run (compiled): solve <= 0.5 s "
              f"at 50 intervals: {'met' if COMPILED.get(50, 9) <= 0.5 else 'NOT met'} "
              f"({COMPILED.get(50, float('nan')):.3f} s); set-up skipped by a second run of the "
              f"same job and of a job differing only in numbers (set-up columns)."]
    out = ROOT / "results" / "bench" / "ocp.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    if len(sys.argv) == 4 and sys.argv[1] == "--child":
        _child(int(sys.argv[2]), float(sys.argv[3]))
    else:
        main()
