"""Radau vs Hermite-Simpson on the straight-line laws: T, IPOPT status / iterations, dense law
residual and effort ratio (ocp.problem.verify), paper arm and a non-redundant 3-joint PUMA.

    PYTHONPATH=. python -m benchmarks.radau_laws ROBOT LAW SCHEME[:DEGREE] N...

(run as a module: benchmarks/ocp.py would shadow the ocp package); output in results/bench/radau.md.
"""

from __future__ import annotations

import copy
import sys
import time
from pathlib import Path

import numpy as np
import yaml

from models import load_robot
from models.kinematics import inverse_kinematics
from models.loader import robot_from_dict
from ocp.problem.min_time import MinTimeProblem
from ocp.problem.solve import solve_problem
from ocp.problem.transcription import Collocation
from ocp.problem.verify import verify_ocp

ROOT = Path(__file__).resolve().parents[1]
SOLVER = {"name": "ipopt", "max_iter": 3000, "tol": 1e-8, "print_level": 0, "max_cpu_time": 60.0}


def puma3():
    """The PUMA 560's first three joints (wrist centre + 0.1 m): 3 joints for a 3-D point."""
    data = yaml.safe_load((ROOT / "configs/robots/puma560.yaml").read_text())
    data = copy.deepcopy(data)
    data["name"] = "puma3"
    data["joints"] = data["joints"][:3]
    data["tool"] = {"offset": [0.0, 0.0, 0.1]}
    return robot_from_dict(data, "puma3")


def case(name):
    if name == "paper":
        robot = load_robot(ROOT / "configs/robots/paper_6dof.yaml")
        q0 = np.array([0.0, 3.14, 4.71, 0.0, 0.0, 3.14])
        return robot, q0, np.array([0.35, -0.25, 0.75])
    if name == "puma3":
        robot = puma3()
        q0 = np.array([0.0, -0.8, 1.2])
        return robot, q0, robot.tool_position(q0) + np.array([0.1, 0.15, -0.1])
    raise ValueError(name)


def run(name, law, scheme, degree, n):
    robot, q0, target = case(name)
    problem = MinTimeProblem(robot, law, q0.copy(), target.copy())
    hint, dist = inverse_kinematics(robot, target, seed=q0)
    t0 = time.perf_counter()
    res = solve_problem(problem, Collocation(n, scheme, degree), SOLVER, q_end_hint=hint)
    wall = time.perf_counter() - t0
    chk = verify_ocp(problem, res) if res.success else {}
    return {"robot": name, "scheme": scheme, "d": degree if scheme == "radau" else 2, "law": law,
            "N": n, "T": res.cycle_time, "status": res.status, "iter": res.iterations,
            "attempts": len(res.stats.get("attempts", [])),
            "law_mm": 1e3 * chk.get("law_residual_m", np.nan),
            "tau": chk.get("max_torque_ratio", np.nan), "wall": wall}


def fmt(r):
    return (f"| {r['robot']} | {r['scheme']} | {r['d']} | {r['law']} | {r['N']} | {r['T']:.5f} | "
            f"{r['status']} | {r['iter']} ({r['attempts']}) | {r['law_mm']:.2e} | {r['tau']:.4f} | "
            f"{r['wall']:.1f} |")


if __name__ == "__main__":
    name, law, sd = sys.argv[1], sys.argv[2], sys.argv[3]
    scheme, _, deg = sd.partition(":")
    scheme = {"hs": "hermite_simpson"}.get(scheme, scheme)
    for n in [int(x) for x in sys.argv[4:]]:
        print(fmt(run(name, law, scheme, int(deg or 3), n)), flush=True)
