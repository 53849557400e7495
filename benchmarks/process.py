"""Whole-command benchmark: ``cycleopt solve configs/paper_6dof.yaml`` as a user runs it ->
results/bench/process.md.

Each run is a fresh ``python -m ocp solve`` process (this script's ``--child`` mode, which
times the stages from inside by wrapping the pipeline's stage functions, then runs the CLI's
own ``main``). The parent measures the whole process from outside (start to exit). Stages:

- start-up + imports: process start until the CLI is imported (interpreter, numpy, casadi,
  yaml, cycleopt; toppra and matplotlib are not imported here any more);
- set-up: job and robot loading, IK, problem checks, NLP construction (``setup_time_s``);
- solve: IPOPT (``solve_time_s``);
- OCP check: ``verify_ocp`` (dense grid);
- tables: everything else in ``run_job`` before writing (TOPP-RA incl. its import, Ruckig,
  row verification, path checks);
- writing: ``write_outputs`` (summary, csv, json, npz);
- plots (wait): time the main process waits for the plot workers after starting them;
- plots (worker CPU): CPU seconds the plot workers spent (import + drawing), off the main path.

Cases: warm cache (the compiled NLP on disk, the default after a first run), ``plots: false``,
and the first run of a structure (an empty cache: NLP expanded in process, a background
compilation started; that background compiler is waited for between runs so that it does not
load the next one). Medians of ``--runs`` runs (default 5).
Run: python benchmarks/process.py [--runs 5]
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JOB = ROOT / "configs" / "paper_6dof.yaml"
TARGET_WARM = 1.5  # s, issue 13 goal 1
TARGET_FIRST = 4.0


def _child(job: str, out: str, result: str) -> int:
    t_main = time.time()
    sys.path.insert(0, str(ROOT))
    import ocp.app.cli as cli  # the CLI's imports: what `cycleopt` pays before any work
    cli.one_blas_thread()  # what the console script does before main()
    t_imports = time.time()
    spent: dict[str, float] = {}

    def timed(mod, name, key):
        owner = mod
        for part in name.split(".")[:-1]:
            owner = getattr(owner, part)
        attr = name.split(".")[-1]
        fn = getattr(owner, attr)

        def wrapper(*a, **k):
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                spent[key] = spent.get(key, 0.0) + time.perf_counter() - t0
        setattr(owner, attr, wrapper)

    # the stage functions are wrapped as their modules are imported, by the CLI itself: the
    # command imports in its own order (its plot workers start before the job's modules load)
    wraps = {"ocp.app.pipeline": [("run_job", "run_job"), ("build_cycle", "build_problem")],
             # the pipeline solves through refine's solve_and_check (mesh refinement)
             "ocp.app.refine": [("solve_moves", "solve_problem"), ("check_moves", "ocp_check")],
             "ocp.app.export": [("write_outputs", "writing")],
             "ocp.app.plots": [("start_job_plots", "plots_start"), ("JobPlots.wait", "plots_wait")],
             "ocp.app.report": [("write_job_report", "report")],
             "ocp.app.job": [("load_job", "load_job")]}
    _wrap_on_import(wraps, timed)
    rc = cli.main(["solve", job, "--out", out])
    t_end = time.time()
    children = os.times()
    summary = json.loads((Path(out) / "summary.json").read_text())
    Path(result).write_text(json.dumps({
        "t_main": t_main, "t_imports": t_imports, "t_end": t_end, "rc": rc, "spent": spent,
        "setup_time_s": summary.get("setup_time_s"), "solve_time_s": summary.get("solve_time_s"),
        "compiled": summary.get("compiled_nlp"), "cycle_time_s": summary.get("cycle_time_s"),
        "worker_cpu_s": children.children_user + children.children_system,
        "main_cpu_s": children.user + children.system}))
    cli.quick_exit(rc)  # what the console script does after main()
    return rc


def _wrap_on_import(wraps: dict, timed) -> None:
    """Call ``timed(module, name, key)`` for ``wraps[module]`` when the module is imported."""
    import importlib.abc
    import importlib.machinery

    class Finder(importlib.abc.MetaPathFinder):
        def find_spec(self, fullname, path, target=None):
            if fullname not in wraps:
                return None
            spec = importlib.machinery.PathFinder.find_spec(fullname, path)
            if spec is None or spec.loader is None:
                return spec
            exec_module = spec.loader.exec_module

            def exec_and_wrap(module):
                exec_module(module)
                for name, key in wraps[fullname]:
                    timed(module, name, key)
            spec.loader.exec_module = exec_and_wrap
            return spec

    for name in wraps:
        assert name not in sys.modules, f"{name} imported before the timers"
    sys.meta_path.insert(0, Finder())


def _run_once(job: Path, cache: Path, out: Path) -> dict:
    result = out.parent / f"{out.name}.json"
    env = dict(os.environ, CYCLEOPT_CACHE=str(cache))
    env.pop("CYCLEOPT_CODEGEN", None)
    t0 = time.time()
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--child", str(job),
                           str(out), str(result)], env=env, cwd=ROOT, capture_output=True,
                          text=True, timeout=600)
    wall = time.time() - t0
    if proc.returncode != 0:
        raise RuntimeError(f"run failed ({proc.returncode}): {proc.stderr[-2000:]}")
    r = json.loads(result.read_text())
    s = r["spent"]
    setup = float(r["setup_time_s"] or 0.0)
    solve_all = s.get("solve_problem", 0.0)
    run_job = s.get("run_job", 0.0)
    plots = s.get("plots_start", 0.0) + s.get("plots_wait", 0.0)
    stages = {
        "start-up + imports": r["t_imports"] - t0,
        "set-up": s.get("load_job", 0.0) + s.get("build_problem", 0.0) + setup,
        "solve": solve_all - setup,
        "OCP check": s.get("ocp_check", 0.0),
        "tables": run_job - s.get("build_problem", 0.0) - solve_all - s.get("ocp_check", 0.0)
        - s.get("writing", 0.0) - plots - s.get("report", 0.0),
        "writing": s.get("writing", 0.0),
        "report.html": s.get("report", 0.0),
        "plots (wait)": plots,
        "other (CLI)": (r["t_end"] - r["t_imports"]) - s.get("load_job", 0.0) - run_job,
        "exit": wall - (r["t_end"] - t0),
    }
    return {"wall": wall, "stages": stages, "worker_cpu": r["worker_cpu_s"],
            "main_cpu": r["main_cpu_s"],
            "compiled": r["compiled"], "cycle_time_s": r["cycle_time_s"]}


def _wait_for_compiler(cache: Path, limit: float = 120.0) -> None:
    t0 = time.time()
    while list(cache.glob("nlp_*.lock")) and time.time() - t0 < limit:
        time.sleep(0.5)


def _job_variant(tmp: Path, **over) -> Path:
    import yaml

    data = yaml.safe_load(JOB.read_text())
    data["robot"] = str((JOB.parent / data["robot"]).resolve())
    data.update(over)
    path = tmp / f"job_{'_'.join(f'{k}-{v}' for k, v in over.items()) or 'default'}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _median_row(runs: list[dict]) -> dict:
    keys = runs[0]["stages"].keys()
    return {"wall": statistics.median(r["wall"] for r in runs),
            "min": min(r["wall"] for r in runs), "max": max(r["wall"] for r in runs),
            "stages": {k: statistics.median(r["stages"][k] for r in runs) for k in keys},
            "worker_cpu": statistics.median(r["worker_cpu"] for r in runs),
            "main_cpu": statistics.median(r["main_cpu"] for r in runs),
            "compiled": all(r["compiled"] for r in runs), "n": len(runs),
            "cycle_time_s": runs[0]["cycle_time_s"]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--child", nargs=3, metavar=("JOB", "OUT", "RESULT"))
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "process.md"))
    args = ap.parse_args(argv)
    if args.child:
        return _child(*args.child)
    sys.path.insert(0, str(ROOT))
    import importlib.util

    spec = importlib.util.spec_from_file_location("_machine", ROOT / "benchmarks" / "_machine.py")
    machine = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(machine)
    info = machine.machine_info()
    # the README's set-up writes the sources' bytecode (an editable install does not, and
    # with PYTHONDONTWRITEBYTECODE nothing else would): time what a user's command does
    import compileall

    for pkg in ("ocp", "models"):
        compileall.compile_dir(str(ROOT / pkg), quiet=1)
    tmp = Path(tempfile.mkdtemp(prefix="cycleopt-process-"))
    rows = {}
    try:
        warm_cache = tmp / "cache-warm"
        default = _job_variant(tmp)
        _run_once(default, warm_cache, tmp / "prime")  # first run: starts the compilation
        _wait_for_compiler(warm_cache)
        _run_once(default, warm_cache, tmp / "prime2")  # warm-up of the OS file cache
        rows["warm cache, default plots"] = _median_row(
            [_run_once(default, warm_cache, tmp / f"warm{i}") for i in range(args.runs)])
        noplots = _job_variant(tmp, plots=False)
        rows["warm cache, plots: false"] = _median_row(
            [_run_once(noplots, warm_cache, tmp / f"np{i}") for i in range(args.runs)])
        first = []
        for i in range(max(3, args.runs // 2)):
            cache = tmp / f"cache-first{i}"
            first.append(_run_once(default, cache, tmp / f"first{i}"))
            _wait_for_compiler(cache)  # do not let the background compiler load the next run
        rows["first run of the structure (empty cache)"] = _median_row(first)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    text = _report(info, rows, args.runs)
    Path(args.out).write_text(text)
    print(text)
    return 0


def _report(info: dict, rows: dict, runs: int) -> str:
    import importlib.util

    spec = importlib.util.spec_from_file_location("_machine", ROOT / "benchmarks" / "_machine.py")
    machine = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(machine)
    try:
        load_end = " / ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:
        load_end = "unknown"
    head = machine.markdown_header("Whole-command benchmark: cycleopt solve configs/paper_6dof.yaml",
                                   info)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT,
                            capture_output=True, text=True).stdout.strip()
    lines = [head, f"- load average at end: {load_end}", f"- code: commit {commit} (+ working tree)",
             "", __doc__.split("\n\n", 1)[1].strip(), ""]
    stage_names = list(next(iter(rows.values()))["stages"].keys())
    lines.append("| case | runs | wall median [s] | min | max | " + " | ".join(
        f"{k} [s]" for k in stage_names) + " | main process CPU [s] | plot workers CPU [s] | compiled NLP | cycle [s] |")
    lines.append("|---" * (9 + len(stage_names)) + "|")
    for name, r in rows.items():
        lines.append(f"| {name} | {r['n']} | **{r['wall']:.3f}** | {r['min']:.3f} | "
                     f"{r['max']:.3f} | " + " | ".join(f"{r['stages'][k]:.3f}" for k in stage_names)
                     + f" | {r['main_cpu']:.2f} | {r['worker_cpu']:.2f} | {r['compiled']} | {r['cycle_time_s']:.4f} |")
    warm = rows["warm cache, default plots"]["wall"]
    first = rows["first run of the structure (empty cache)"]["wall"]
    lines += ["", f"Goal (issue 13): warm cache with default plots <= {TARGET_WARM} s: "
              f"{'met' if warm <= TARGET_WARM else 'NOT met'} ({warm:.3f} s); first run of a "
              f"structure <= {TARGET_FIRST} s: {'met' if first <= TARGET_FIRST else 'NOT met'} "
              f"({first:.3f} s).", "",
              "Stage medians are taken per stage (they need not add up to the wall median). "
              "'exit' is the time from the end of the CLI's work to the process's exit "
              "(interpreter shutdown, the plot workers' exit). The machine is shared with other "
              "engineers (see the load averages): medians of several runs, the min column is the "
              "least disturbed run.", ""]
    return "\n".join(lines)


if __name__ == "__main__":
    sys.exit(main())
