"""Where the time of a solve goes, per form and solver: the paper job at 50 intervals,
interpreted NLP (``codegen: off``), medians of 3 solves in one process from the IK guess.

Prints, per configuration, the solve's CPU seconds, iterations, T and CasADi's own per-function
statistics (``t_proc_nlp_*``, ``n_call_nlp_*``): the numbers of results/bench/ocp.md, section
"Why the stage-wise fatrop form is slower".
Run: python benchmarks/fatrop_profile.py [collocation-ipopt] [stagewise-fatrop] [stagewise-ipopt]
"""

from __future__ import annotations

import json
import statistics
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CONFIGS = {"collocation-ipopt": {"name": "ipopt"},
           "stagewise-fatrop": {"name": "fatrop"},
           "stagewise-ipopt": {"name": "ipopt", "stagewise": True}}


def _child(config: str) -> dict:
    sys.path.insert(0, str(ROOT))
    from ocp.app.job import load_job
    from ocp.app.pipeline import build_problem
    from ocp.problem.build import transcribe
    from ocp.problem.solve import solve_problem
    from ocp.problem.transcription import Collocation

    job = load_job(ROOT / "configs" / "paper_6dof.yaml")
    job.solver.update({"codegen": "off", **CONFIGS[config]})
    problem, qh = build_problem(job)
    method = Collocation(job.intervals, job.scheme, job.degree)
    tp = transcribe(problem, method, job.solver)
    runs = []
    for _ in range(3):
        c = time.process_time()
        res = solve_problem(problem, method, job.solver, q_end_hint=qh)
        st = tp.solver.stats()
        runs.append({"cpu": time.process_time() - c, "iterations": res.iterations,
                     "T": res.cycle_time, "status": res.status,
                     **{k: st[k] for k in st if k.startswith(("t_proc_nlp", "n_call_nlp"))}})
    med = {k: statistics.median(r[k] for r in runs) for k in runs[0]
           if isinstance(runs[0][k], (int, float))}
    med["status"] = runs[0]["status"]
    return med


def main(argv) -> int:
    if argv[:1] == ["--child"]:
        print(json.dumps(_child(argv[1])))
        return 0
    for config in argv or list(CONFIGS):
        out = subprocess.run([sys.executable, __file__, "--child", config], capture_output=True,
                             text=True, cwd=ROOT, timeout=900,
                             env={**__import__("os").environ, "CYCLEOPT_CODEGEN": "off"})
        r = json.loads(out.stdout.strip().splitlines()[-1])
        hess = (r["t_proc_nlp_hess_l"], r["n_call_nlp_hess_l"])
        jac = (r["t_proc_nlp_jac_g"], r["n_call_nlp_jac_g"])
        fn = sum(v for k, v in r.items() if k.startswith("t_proc_nlp"))
        print(f"{config}: solve CPU {r['cpu']:.3f} s, {r['iterations']:.0f} iterations, "
              f"T {r['T']:.8f} s ({r['status']}); Hessian {hess[0]:.3f} s / {hess[1]:.0f} = "
              f"{1e3 * hess[0] / hess[1]:.1f} ms; Jacobian {jac[0]:.3f} s / {jac[1]:.0f} = "
              f"{1e3 * jac[0] / jac[1]:.1f} ms; rest per iteration "
              f"{1e3 * (r['cpu'] - fn) / r['iterations']:.1f} ms")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
