"""Without a C compiler: is loading a saved ``nlpsol`` Function cheaper than building it again?
-> results/bench/nlp_serialize.md.

The paper job (accel_decel, Hermite-Simpson, 50 intervals), ``codegen: off``. For the expanded
NLP (``expand: true``, what a study solves when nothing is compiled), the MX form
(``expand: false``, what ``cycleopt solve`` uses for an interpreted NLP) with its constraint
Jacobian and Lagrangian Hessian assembled from the point functions (``ocp.problem.derivatives``,
the default), and the MX form with CasADi's own derivatives (``block_derivatives: false``):

- build: ``TranscribedProblem`` set-up (symbolic NLP + ``nlpsol``: expansion to SX and the
  derivative functions) in a fresh process;
- save: ``Function.save`` of the solver, file size;
- load: ``Function.load`` of that file in a fresh process (what a disk cache would do);
- solve: IPOPT from the IK guess with the loaded solver (iterations and T must equal the built
  one's);
- per function: serialized size and deserialisation time of the expanded derivative functions.

CPU seconds (process time) and wall seconds, medians of ``--runs`` fresh processes each (one
BLAS thread, as ``cycleopt`` runs); CPU is the figure that the machine's load does not inflate.
Run: python benchmarks/nlp_serialize.py [--runs 3]
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
JOB = ROOT / "configs" / "paper_6dof.yaml"
TARGET_SETUP = 0.3  # s, issue 13 goal 2


FORMS = {  # name: (expand, block_derivatives)
    "sx": (True, True),
    "mx-block": (False, True),
    "mx-casadi": (False, False),
}
LABELS = {"sx": "expanded SX",
          "mx-block": "MX, block derivatives (default of `cycleopt solve`)",
          "mx-casadi": "MX, CasADi's derivatives"}


def _problem(form: str):
    sys.path.insert(0, str(ROOT))
    from ocp.app.job import load_job
    from ocp.app.pipeline import build_problem
    from ocp.problem.transcription import Collocation

    job = load_job(JOB)
    expand, block = FORMS[form]
    job.solver.update({"codegen": "off", "expand": expand, "block_derivatives": block})
    problem, qh = build_problem(job)
    return job, problem, qh, Collocation(job.intervals, job.scheme, job.degree)


def _child(mode: str, form: str, path: str) -> dict:
    import casadi as ca

    job, problem, qh, method = _problem(form)
    expand = FORMS[form][0]
    from ocp.problem.build import transcribe
    from ocp.problem.solve import solve_problem

    out = {}
    if mode == "build":
        c, w = time.process_time(), time.perf_counter()
        tp = transcribe(problem, method, job.solver)
        out.update(build_cpu=time.process_time() - c, build_wall=time.perf_counter() - w)
        c, w = time.process_time(), time.perf_counter()
        tp.solver.save(path)
        out.update(save_cpu=time.process_time() - c, save_wall=time.perf_counter() - w,
                   bytes=os.path.getsize(path))
        if expand:
            per = {}
            for name in ("nlp_g", "nlp_jac_g", "nlp_hess_l"):
                f = tp.solver.get_function(name)
                s = f.serialize()
                c = time.process_time()
                ca.Function.deserialize(s)
                per[name] = {"instructions": int(f.n_instructions()), "bytes": len(s),
                             "deserialize_cpu": time.process_time() - c}
            out["functions"] = per
    else:
        tp = transcribe(problem, method, job.solver)  # the symbolic part is needed anyway
        c, w = time.process_time(), time.perf_counter()
        tp.solver = ca.Function.load(path)
        out.update(load_cpu=time.process_time() - c, load_wall=time.perf_counter() - w)
    res = solve_problem(problem, method, job.solver, q_end_hint=qh)
    out.update(T=res.cycle_time, iterations=res.iterations, solve_wall=res.solve_time,
               status=res.status)
    return out


def _run(mode: str, form: str, path: Path) -> dict:
    sys.path.insert(0, str(ROOT))
    from ocp.app.threads import single_threaded

    env = dict(os.environ, CYCLEOPT_CODEGEN="off")
    single_threaded(env)  # one BLAS thread, as ``cycleopt`` runs (ocp.app.cli.one_blas_thread)
    proc = subprocess.run([sys.executable, __file__, "--child", mode, form, str(path)], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=1200)
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    return json.loads(proc.stdout.strip().splitlines()[-1])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=3)
    ap.add_argument("--child", nargs=3)
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "nlp_serialize.md"))
    args = ap.parse_args(argv)
    if args.child:
        print(json.dumps(_child(*args.child)))
        return 0
    import importlib.util

    spec = importlib.util.spec_from_file_location("_machine", ROOT / "benchmarks" / "_machine.py")
    machine = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(machine)
    head = machine.markdown_header("Saving and loading the nlpsol Function (no C compiler)")
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for form in FORMS:
            path = Path(tmp) / f"nlp_{form}.casadi"
            builds = [_run("build", form, path) for _ in range(args.runs)]
            loads = [_run("load", form, path) for _ in range(args.runs)]
            rows.append((form, builds, loads))
    med = statistics.median
    lines = [head, __doc__.split("\n\n", 1)[1].strip(), "",
             "| NLP form | build CPU [s] | build wall [s] | file [MB] | save CPU [s] | "
             "load CPU [s] | load wall [s] | solve (built) [s] | solve (loaded) [s] | "
             "iterations built / loaded | T built / loaded [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for form, b, ld in rows:
        lines.append(
            f"| {LABELS[form]} | "
            f"{med(r['build_cpu'] for r in b):.3f} | {med(r['build_wall'] for r in b):.3f} | "
            f"{b[0]['bytes'] / 1e6:.1f} | {med(r['save_cpu'] for r in b):.3f} | "
            f"{med(r['load_cpu'] for r in ld):.3f} | {med(r['load_wall'] for r in ld):.3f} | "
            f"{med(r['solve_wall'] for r in b):.3f} | {med(r['solve_wall'] for r in ld):.3f} | "
            f"{b[0]['iterations']} / {ld[0]['iterations']} | {b[0]['T']:.7f} / "
            f"{ld[0]['T']:.7f} |")
    per = rows[0][1][0]["functions"]
    lines += ["", "Expanded derivative functions (one run):", "",
              "| function | SX instructions | serialized [MB] | deserialize CPU [s] |",
              "|---|---|---|---|"]
    for name, f in per.items():
        lines.append(f"| {name} | {f['instructions']} | {f['bytes'] / 1e6:.1f} | "
                     f"{f['deserialize_cpu']:.3f} |")
    b_cpu = med(r["build_cpu"] for r in rows[0][1])
    l_cpu = med(r["load_cpu"] for r in rows[0][2])
    mx_cpu = med(r["build_cpu"] for r in rows[1][1])
    lines += ["", f"Goal (issue 13): a second run of a structure without a C compiler sets up in "
              f"<= {TARGET_SETUP} s. Loading the saved expanded solver takes {l_cpu:.2f} s CPU "
              f"against {b_cpu:.2f} s to build it (no gain); the MX NLP with its block derivatives "
              f"builds in {mx_cpu:.2f} s CPU, with no cache: "
              f"{'met' if mx_cpu <= TARGET_SETUP else 'NOT met'}.", ""]
    text = "\n".join(lines)
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
