"""Study benchmark: 100 cases of the paper robot over a workspace grid -> results/bench/study.md.

The study is ``configs/studies/workspace.yaml`` (the paper move, accel_decel law, 20 intervals,
a 10 x 10 grid of targets in the plane z = 0.75 m, solver.tol 1e-10); ``--law path`` runs the
same grid with the path law. Every configuration runs the whole study into a fresh directory,
with 1 and with 2 local workers: cases per minute, per-case time inside the workers, the
overhead of the study machinery, IPOPT iterations (median and total), CPU use and load.

Configurations (issue 13, goal 3): the cases started cold (``warm_start: false``: every case
from its IK guess, as before issue 13) or warm (``warm_start: true``: from the nearest case
finished in the same worker), at the study's solver.tol (1e-10) and at the default 1e-8. For each
tolerance and worker count the warm table is compared with the cold one case by case
(``cycle_time_s``, and ``ocp_cycle_time_s`` to say why a case differs).

``--nlp compiled`` (default): the structure's library in a fresh disk cache, as after a first
run; ``interpreted``: ``CYCLEOPT_CODEGEN=off``.
Run: python benchmarks/study.py [--law accel_decel path] [--workers 1 2] [--start cold warm]
     [--tol 1e-10 1e-8] [--nlp compiled interpreted]
"""

from __future__ import annotations

import argparse
import copy
import csv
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
from ocp.app.study import assign, load_study, parse_key, run_study  # noqa: E402

STUDY = ROOT / "configs" / "studies" / "workspace.yaml"
TARGET = 300.0  # cases per minute on 2 workers (issue 13, goal 3)
BEFORE = ("126 cases/min on 2 workers and 73 on 1 (compiled NLP, cold starts, every case the "
          "whole pipeline; commit 2afa161, results/bench/study.md of 2026-12-13)")
SAME = 1e-6  # relative: the same cycle_time_s
#: what was measured once, by hand, to choose the design (not re-measured by this script)
NOTES = """## How the warm start was chosen (measured 2026-12-17 on this machine, in one process)

All on the workspace study at 20 intervals, the 100 cases in two contiguous runs of 50 (as 2
workers), each case from the nearest finished case of its run, compared with each case solved
cold (OCP T and `cycle_time_s`). IPOPT iterations over the 100 cases, cold: 4541 (tol 1e-8).

- **The neighbour's primal (and durations) as well as its multipliers**, moved onto the new
  target (Gauss-Newton steps of the joints onto the new line, velocities and accelerations
  corrected): 2023-2350 iterations, but the OCP converged to *another local optimum* in 13 to
  35 of 100 cases (T up to 50 % longer), the error carried on from neighbour to neighbour
  (the chain 84 -> 85 -> 86 -> 87 drifted 2 %, 12 %, 22 % away). The IK joint path with the
  neighbour's timing: the same 13; the IK guess slowed or sped to the neighbour's T: 11; the
  neighbour's primal without multipliers: 36. **Shipped: the cold IK primal with the
  neighbour's multipliers** (re-scaled to the case's t_ref and parameters): 2561 iterations,
  the cold optimum in 96 cases, in the 4 others (73, 74, 84, 94) a better one (OCP T 4-14 %
  shorter), never a worse one. The cold IK primal with zero multipliers (warm-start options
  only): 6713 iterations.
- **IPOPT options** of the warm solve (with that start): `warm_start_bound_push` and
  `warm_start_mult_bound_push` 1e-3: 2561; 1e-6: 2683; 1e-9: 3276 (and a worse optimum in one
  case); 1e-2: 3420; left unset: 3217; 1e-3 with `mu_strategy monotone`: 3145, with
  `mu_oracle probing` 3847, `loqo` 3213; `nlp_scaling_method none`: 2561. MUMPS without
  scaling: the same time per iteration; SPRAL: 12x slower per iteration.
- **Why solver.tol 1e-10 in the study**: at the default tol 1e-8 IPOPT stops once T is
  converged; the joints the straight line leaves free (3 of the paper arm's 6), fixed only by
  the 1e-6 acceleration regulariser, are not (case 74: the cold solve at 1e-8 ends 0.31 rad
  from the 1e-12 solution, a warm one 0.014 rad; both at 1e-12 agree to 1e-9 rad). The table
  made from the OCP motion (Ruckig, path repair, TOPP-RA fallback) depends on those joints, so
  at 1e-8 `cycle_time_s` depends on where IPOPT stopped: cold at 1e-8 against cold at 1e-10
  agree in 50 of 100 cases, cold at 1e-8 against cold with single-threaded BLAS in 98 (MUMPS'
  rounding moves the iterates of 8), warm against cold at 1e-8 in 49-50 (the table above), at 1e-9
  in 94, at 1e-10 and 1e-12 in 96 (the 4 local optima). Cold iterations: 4541 (1e-8), 5173
  (1e-9), 5274 (1e-10), 5406 (1e-12); warm: 2563, 2599, 2634, 2902.
- **Lean study cases** (`run_job(lean=True)`): no TOPP-RA table when the law-timed table
  verified and is kept (`postprocess.timing: law`), no `compare:` strategies, no smoothing
  diagnostics (path deviations, tracking error: reported as null in the case record's
  summary); the same `cycle_time_s` and verification figures (checked on 33 cold cases).
  Exact speed-ups of the smoothing (the same tables, checked on 25-34 cold cases each time,
  cycle_time_s, OCP T and iterations bit for bit): accelerations only in the FIR window search,
  the samples of largest jerk checked first, Ruckig's targets clipped in one batch; the robot's
  reach cached per geometry; one CasADi call for the IK path's position and Jacobian. In one
  process, per case (warm, tol 1e-8): 1.03 s before (cold), 0.375 s warm, 0.33 s with these.
- **Threads**: the workers' BLAS/OpenMP libraries ran 1.3 threads per worker; with 2 workers on
  2 cores they competed (0.39 s per case against 0.31 s with one thread each): local workers
  now start with one thread each (`THREAD_ENV`).
"""


def load(law: str, tol: float, warm: bool):
    """The workspace study with ``law``, every case at solver.tol ``tol``, warm starts on/off."""
    study = load_study(STUDY)
    for c in study.cases:
        if law != "accel_decel":
            assign(c.job, parse_key("law.type"), law)
        assign(c.job, parse_key("solver.tol"), float(tol))
        c.digest = job_from_dict(c.job, str(STUDY)).digest
    if law != "accel_decel":
        study.name += f"-{law}"
    study.warm_start, study.warm_start_mode = warm, warm
    return study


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
        with open(Path(tmp) / "study.csv", newline="") as fh:
            rows = list(csv.DictReader(fh))
    case = [float(r["case_wall_s"]) for r in rows if r["case_wall_s"]]
    its = [int(r["iterations"]) for r in rows if r["iterations"]]
    n = len(rows)
    return {"workers": workers, "cases": n, "solved": s["solved"], "wall_s": wall,
            "cpm": 60.0 * n / wall, "case_mean_s": statistics.mean(case),
            "case_median_s": statistics.median(case),
            "overhead_s": wall * workers / n - statistics.mean(case),
            "its_median": statistics.median(its), "its_total": sum(its),
            "warm": s["warm_start"], "nlp_builds": s["nlp_builds"], "cpu_s": cpu,
            "cpu_use": cpu / (wall * workers), "load_start": load0,
            "load_end": os.getloadavg()[0], "rows": rows}


def agreement(cold_rows: list[dict], warm_rows: list[dict]) -> dict:
    """Case by case: warm against cold cycle_time_s; the cases that differ, with why (the OCP
    T differs: another local optimum; or the same T and another table)."""
    diffs, rel_max, same = [], 0.0, 0
    for c, w in zip(cold_rows, warm_rows):
        assert c["case"] == w["case"]
        if not (c["cycle_time_s"] and w["cycle_time_s"]):
            if c["status"] != w["status"]:
                diffs.append((int(c["case"]), None, None, f"{c['status']} vs {w['status']}"))
            continue
        a, b = float(c["cycle_time_s"]), float(w["cycle_time_s"])
        rel = (b - a) / a
        rel_max = max(rel_max, abs(rel))
        if abs(rel) <= SAME:
            same += 1
            continue
        oa, ob = float(c["ocp_cycle_time_s"]), float(w["ocp_cycle_time_s"])
        orel = (ob - oa) / oa
        why = (f"another local optimum of the OCP (T {100 * orel:+.1f} %)" if abs(orel) > SAME
               else "the same OCP T (to 1e-6), another table")
        diffs.append((int(c["case"]), rel, orel, why))
    return {"same": same, "compared": len(cold_rows), "rel_max": rel_max, "diffs": diffs}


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

    job = job_from_dict(copy.deepcopy(study.cases[0].job), study.source)
    problem, _ = build_problem(job)
    tp = TranscribedProblem(problem, Collocation(job.intervals, job.scheme, job.degree),
                            {**job.solver, "codegen": True})
    assert tp.compiled, "no C compiler: the compiled mode cannot be measured"


def _fmt_tol(t: float) -> str:
    return f"{t:.0e}".replace("e-0", "e-")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--law", nargs="+", default=["accel_decel"])
    ap.add_argument("--workers", nargs="+", type=int, default=[1, 2])
    ap.add_argument("--start", nargs="+", default=["cold", "warm"], choices=["cold", "warm"])
    ap.add_argument("--tol", nargs="+", type=float, default=[1e-10, 1e-8])
    ap.add_argument("--nlp", nargs="+", default=["compiled"],
                    choices=["interpreted", "compiled"])
    args = ap.parse_args()
    header = _machine.markdown_header("Study benchmark: 100-case workspace grid, paper robot")
    header += f"Code: commit {_commit()}.\n\n"
    cache = tempfile.mkdtemp(prefix="cycleopt-bench-cache-")
    results = {}  # (mode, law, tol, start) -> [run per workers]
    for mode in args.nlp:
        for law in args.law:
            _nlp_mode(mode, load(law, args.tol[0], False), cache)
            for tol in args.tol:
                for start in args.start:
                    study = load(law, tol, start == "warm")
                    runs = []
                    for w in args.workers:
                        r = run(study, w)
                        print(mode, law, tol, start, {k: v for k, v in r.items()
                                                      if k != "rows"}, flush=True)
                        runs.append(r)
                    results[(mode, law, tol, start)] = runs
    lines = [header,
             f"Study: `{STUDY.relative_to(ROOT)}` (the paper move, 100 targets on a 10 x 10 grid "
             "in the plane z = 0.75 m, 20 intervals). Each run starts from an empty results "
             "directory (no case reused), local workers (spawn), the compiled NLP in the disk "
             "cache unless the row says interpreted. Before issue 13: " + BEFORE + ".",
             "",
             "- start: `cold` every case from its IK guess (`warm_start: false`, what every "
             "study did before); `warm` from the nearest case of the same structure finished "
             "in the same worker (the IK primal with that case's multipliers, re-scaled);",
             "- tol: IPOPT's tolerance of every case (`solver.tol`; the example study sets "
             "1e-10, the default is 1e-8);",
             "- case (worker): mean wall time of a case inside a worker (`case_wall_s`); "
             "overhead / case: wall x workers / cases - that (process start, imports, NLP load, "
             "dispatch, case files, tables, plots, report);",
             "- iterations: IPOPT iterations per case (median, and total over the 100 cases; a "
             "failed warm attempt counts too);",
             "- CPU use: CPU time of the worker processes / (wall x workers); below 1 means the "
             "workers waited for the CPU (another engineer benchmarks on this machine) or "
             "idled.",
             "",
             "| NLP | law | tol | start | workers | cases/min | wall [s] | solved | warm / cold "
             "/ fallback | case (worker) mean / median [s] | overhead / case [s] | iterations "
             "median / total | CPU use | load avg start / end |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for (mode, law, tol, start), runs in results.items():
        for r in runs:
            wst = r["warm"]
            lines.append(
                f"| {mode} | {law} | {_fmt_tol(tol)} | {start} | {r['workers']} | "
                f"{r['cpm']:.1f} | {r['wall_s']:.1f} | {r['solved']}/{r['cases']} | "
                f"{wst['warm']} / {wst['cold']} / {wst['fallback']} | "
                f"{r['case_mean_s']:.3f} / {r['case_median_s']:.3f} | {r['overhead_s']:.3f} | "
                f"{r['its_median']:g} / {r['its_total']} | {r['cpu_use']:.2f} | "
                f"{r['load_start']:.2f} / {r['load_end']:.2f} |")
    lines += ["", "Warm against cold, case by case (the same configuration and worker count; "
              f"'same': cycle_time_s within {SAME:g} relative):", "",
              "| NLP | law | tol | workers | same cycle_time_s | max rel diff | iterations "
              "total cold -> warm | cases that differ (case: cycle_time_s rel diff, why) |",
              "|---|---|---|---|---|---|---|---|"]
    for (mode, law, tol, start), runs in results.items():
        if start != "warm" or (mode, law, tol, "cold") not in results:
            continue
        for cr, wr in zip(results[(mode, law, tol, "cold")], runs):
            ag = agreement(cr["rows"], wr["rows"])
            shown = "; ".join(f"{k}: {rel:+.3f}, {why}" if rel is not None else f"{k}: {why}"
                              for k, rel, _, why in ag["diffs"][:12])
            if len(ag["diffs"]) > 12:
                shown += f"; ... ({len(ag['diffs']) - 12} more)"
            lines.append(f"| {mode} | {law} | {_fmt_tol(tol)} | {wr['workers']} | "
                         f"{ag['same']}/{ag['compared']} | {ag['rel_max']:.2e} | "
                         f"{cr['its_total']} -> {wr['its_total']} | {shown or 'none'} |")
    lines.append("")
    for (mode, law, tol, start), runs in results.items():
        by = {r["workers"]: r for r in runs}
        if start == "warm" and 2 in by:
            met = by[2]["cpm"] >= TARGET
            lines.append(f"- {mode}, {law}, tol {_fmt_tol(tol)}, warm, 2 workers: "
                         f"{by[2]['cpm']:.1f} cases/min (target {TARGET:.0f}: "
                         f"{'met' if met else 'NOT met'}; CPU use {by[2]['cpu_use']:.2f}).")
    lines += ["", "Measured while another engineer benchmarked on the same 2 CPUs (load average "
              "and CPU use columns): rows with a CPU use well below 1 understate what the study "
              "machinery can do.", "", NOTES]
    out = ROOT / "results" / "bench" / "study.md"
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
