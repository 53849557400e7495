"""Work-cycle benchmark: set-up and solve time against the number of moves -> results/bench/cycles.md.

The paper's arm moves between two gripper points, M = 1, 2, 4, 8 moves (free law, 12 intervals
per move), once with every move a stop and once with every move but the last a via (fly-by).
Per M: the NLP set-up (built once, in a fresh process per configuration would add the import
time), the IPOPT solve time (median of REPEATS solves of the same NLP from the same guess: the
joined IK guesses, which shows how the NLP scales; ``solve_cycle`` itself starts from the
moves solved alone, results/bench/cycles.md, session 12),
iterations and the OCP cycle time. The solve should grow about linearly with M (the KKT system
is banded: each move couples only with its neighbours).

Run: python benchmarks/cycles.py [--moves 1 2 4 8] [--repeats 3]
"""

from __future__ import annotations

import argparse
import statistics
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != ROOT / "benchmarks"]
sys.path.insert(0, str(ROOT))

import importlib.util  # noqa: E402

_spec = importlib.util.spec_from_file_location("_machine", ROOT / "benchmarks" / "_machine.py")
_machine = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(_machine)

from ocp.app.cycle import build_cycle  # noqa: E402
from ocp.app.job import job_from_dict, read_job_dict  # noqa: E402
from ocp.problem.cycle import CycleTranscription  # noqa: E402

POINTS = ([0.35, -0.25, 0.75], [0.25, -0.45, 0.65])


def cycle_job(moves: int, via: bool) -> dict:
    data = read_job_dict(ROOT / "configs" / "paper_6dof.yaml")
    data.pop("target")
    data.pop("law")
    data["moves"] = [{"target": {"position": POINTS[k % 2]}, "via": via and k < moves - 1}
                     for k in range(moves)]
    data["transcription"] = {"intervals": 12}
    data["plots"] = False
    return data


def measure(moves: int, via: bool, repeats: int) -> dict:
    job = job_from_dict(cycle_job(moves, via), "bench")
    setup = build_cycle(job)
    t0 = time.perf_counter()
    ct = CycleTranscription(setup.problems, setup.methods, job.solver)
    setup_s = time.perf_counter() - t0
    times, res = [], None
    for _ in range(repeats):
        res = ct.solve(setup.problems, setup.hints)
        times.append(res.solve_time)
    return {"moves": moves, "via": via, "setup_s": setup_s,
            "solve_s": statistics.median(times), "iterations": res.iterations,
            "status": res.status, "ocp_T": res.cycle_time}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moves", type=int, nargs="+", default=[1, 2, 4, 8])
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args(argv)
    rows = [measure(m, via, args.repeats) for via in (False, True) for m in args.moves]
    lines = [_machine.markdown_header("Work cycles: time against the number of moves"), "",
             "Paper arm, free law, 12 intervals per move, two gripper points in turn; IPOPT "
             f"(interpreted, expanded SX); solve = median of {args.repeats} solves of the same "
             "NLP from the same guess.", "",
             "| moves | vias | set-up (s) | solve (s) | solve / move (s) | iterations | status | "
             "OCP T (s) |", "|---:|---|---:|---:|---:|---:|---|---:|"]
    for r in rows:
        lines.append(f"| {r['moves']} | {'fly-by' if r['via'] else 'stops'} | "
                     f"{r['setup_s']:.2f} | {r['solve_s']:.3f} | "
                     f"{r['solve_s'] / r['moves']:.3f} | {r['iterations']} | {r['status']} | "
                     f"{r['ocp_T']:.4f} |")
    text = "\n".join(lines) + "\n"
    out = ROOT / "results" / "bench" / "cycles.md"
    out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
