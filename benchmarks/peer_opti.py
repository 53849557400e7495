"""Side by side: this pipeline against a hand-written CasADi ``Opti`` + IPOPT formulation of the
same free-path move -> results/bench/peer.md.

The move: the paper arm from the paper's start joints to the gripper target of
``configs/paper_6dof_free.yaml``, at rest at both ends, free path, minimum time, with the
robot's torque, velocity, acceleration and position limits. The OCP's jerk rows are switched
off (``transcription.jerk: false``), so both solve the same continuous problem.

The peer ("the usual way by hand", written below, nothing of ``ocp`` used): ``casadi.Opti``,
trapezoidal collocation on N intervals (states q, qd at the nodes, the accelerations qdd at the
nodes as controls, q_{k+1} = q_k + h/2 (qd_k + qd_{k+1}), the same for qd), T = N h free;
efforts tau_k = ID(q_k, qd_k, qdd_k) at every node with the robot's own CasADi inverse dynamics
(``robot.functions["inverse_dynamics"]``), the gripper at the target at the end
(``robot.functions["tool_position"]``), IPOPT (MUMPS) with ``expand: True``; initial guess:
the straight joint-space line to the IK target joints (``models.kinematics``), T = 1 s.

Timed in one run, each a median of ``--runs``:

- whole command: a fresh process each, start to exit: ``python -m ocp solve JOB`` (warm disk
  cache, so the compiled NLP; with its default outputs: tables verified, files written, plots)
  and the peer script ``python benchmarks/peer_opti.py --peer`` (imports, IK, Opti build, solve);
- solve: IPOPT's wall time in each (``solve_time_s`` of summary.json; for the peer a second
  ``opti.solve()`` from the same guess, which reuses the nlpsol Opti built in the first; the
  whole command's peer run contains only the first);
- T: the OCP's minimum time of each (same continuous problem, different discretisation: within
  1 % is the goal).
Run: python benchmarks/peer_opti.py [--runs 5] [--intervals 50]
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
JOB = ROOT / "configs" / "paper_6dof_free.yaml"
TARGET_RATIO = 3.0
TARGET_T_REL = 0.01


def peer_solve(intervals: int) -> dict:
    """The hand-written Opti formulation; returns T, times and IPOPT's statistics."""
    t_start = time.perf_counter()
    import casadi as ca
    import numpy as np
    import yaml

    sys.path.insert(0, str(ROOT))
    from models import load_robot
    from models.kinematics import inverse_kinematics

    job = yaml.safe_load(JOB.read_text())
    robot = load_robot(JOB.parent / job["robot"])
    q0 = np.array(job["start"]["joints"], float)
    p_target = np.array(job["target"]["position"], float)
    q_goal, _ = inverse_kinematics(robot, p_target, seed=q0)
    lim = robot.limits
    n, N = robot.n_dof, intervals
    idyn = robot.functions["inverse_dynamics"]
    tool = robot.functions["tool_position"]

    t_build = time.perf_counter()
    opti = ca.Opti()
    q = opti.variable(n, N + 1)
    qd = opti.variable(n, N + 1)
    qdd = opti.variable(n, N + 1)
    T = opti.variable()
    h = T / N
    opti.minimize(T)
    for k in range(N):
        opti.subject_to(q[:, k + 1] == q[:, k] + h / 2 * (qd[:, k] + qd[:, k + 1]))
        opti.subject_to(qd[:, k + 1] == qd[:, k] + h / 2 * (qdd[:, k] + qdd[:, k + 1]))
    tau = idyn.map(N + 1)(q, qd, qdd)
    eff = ca.DM(lim.effort)
    opti.subject_to(opti.bounded(-ca.repmat(eff, 1, N + 1), tau, ca.repmat(eff, 1, N + 1)))
    vmax = ca.repmat(ca.DM(lim.velocity), 1, N + 1)
    opti.subject_to(opti.bounded(-vmax, qd, vmax))
    acc = np.where(np.isfinite(lim.acceleration), lim.acceleration, 1e3)
    amax = ca.repmat(ca.DM(acc), 1, N + 1)
    opti.subject_to(opti.bounded(-amax, qdd, amax))
    lo = ca.repmat(ca.DM(lim.position_lower), 1, N + 1)
    hi = ca.repmat(ca.DM(lim.position_upper), 1, N + 1)
    opti.subject_to(opti.bounded(lo, q, hi))
    opti.subject_to(q[:, 0] == q0)
    opti.subject_to(qd[:, 0] == 0)
    opti.subject_to(qd[:, N] == 0)
    opti.subject_to(tool(q[:, N]) == p_target)
    opti.subject_to(opti.bounded(1e-3, T, 100.0))
    s = np.linspace(0.0, 1.0, N + 1)
    opti.set_initial(q, q0[:, None] + np.outer(q_goal - q0, s))
    opti.set_initial(qd, np.outer(q_goal - q0, np.ones(N + 1)))
    opti.set_initial(qdd, 0.0)
    opti.set_initial(T, 1.0)
    opti.solver("ipopt", {"expand": True, "print_time": False},
                {"print_level": 0, "sb": "yes", "tol": 1e-8, "max_iter": 3000})
    t_solve = time.perf_counter()
    sol = opti.solve()  # builds the nlpsol (expansion, derivatives), then solves
    t_end = time.perf_counter()
    stats = opti.stats()
    result = {"T": float(sol.value(T)), "iterations": int(stats["iter_count"]),
              "status": stats["return_status"], "opti_solve_call_s": t_end - t_solve,
              "build_s": t_solve - t_build, "script_s": t_end - t_start}
    # the same solve again from the same guess: Opti reuses its nlpsol, so this is IPOPT alone
    t0, c0 = time.perf_counter(), time.process_time()
    again = opti.solve()
    result["solve_s"] = time.perf_counter() - t0
    result["solve_cpu_s"] = time.process_time() - c0
    result["T_again"] = float(again.value(T))
    return result


def _children_cpu() -> float:
    t = os.times()
    return t.children_user + t.children_system


def _peer_process(intervals: int) -> tuple[float, dict]:
    c0 = _children_cpu()
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, str(Path(__file__).resolve()), "--peer",
                           "--intervals", str(intervals)], capture_output=True, text=True,
                          cwd=ROOT, timeout=900)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    res = json.loads(proc.stdout.strip().splitlines()[-1])
    res["process_cpu_s"] = _children_cpu() - c0 - res["solve_cpu_s"]
    return wall - (res["solve_s"]), res  # the whole command of a user solves once


def _job_file(tmp: Path, intervals: int, plots: bool) -> Path:
    import yaml

    data = yaml.safe_load(JOB.read_text())
    data["robot"] = str((JOB.parent / data["robot"]).resolve())
    data["transcription"] = {"intervals": intervals, "scheme": "hermite_simpson", "jerk": False}
    data["plots"] = plots
    path = tmp / f"peer_job_{int(plots)}.yaml"
    path.write_text(yaml.safe_dump(data))
    return path


def _ours_process(job: Path, out: Path, cache: Path) -> tuple[float, dict]:
    env = dict(os.environ, CYCLEOPT_CACHE=str(cache))
    env.pop("CYCLEOPT_CODEGEN", None)
    c0 = _children_cpu()
    t0 = time.perf_counter()
    proc = subprocess.run([sys.executable, "-m", "ocp", "solve", str(job), "--out", str(out)],
                          capture_output=True, text=True, cwd=ROOT, env=env, timeout=900)
    wall = time.perf_counter() - t0
    if proc.returncode != 0:
        raise RuntimeError(proc.stderr[-2000:])
    summary = json.loads((out / "summary.json").read_text())
    summary["process_cpu_s"] = _children_cpu() - c0  # plot workers included
    return wall, summary


def _ours_solve_cpu(job: Path, cache: Path, runs: int) -> float:
    """CPU seconds of this pipeline's solve (``solve_problem``, compiled NLP), in process."""
    os.environ["CYCLEOPT_CACHE"] = str(cache)
    sys.path.insert(0, str(ROOT))
    from ocp.app.job import load_job
    from ocp.app.pipeline import build_problem
    from ocp.problem.solve import solve_problem
    from ocp.problem.transcription import Collocation

    j = load_job(job)
    problem, qh = build_problem(j)
    method = Collocation(j.intervals, j.scheme, j.degree)
    solve_problem(problem, method, j.solver, q_end_hint=qh)  # builds (loads) the NLP
    cpu = []
    for _ in range(runs):
        c0 = time.process_time()
        solve_problem(problem, method, j.solver, q_end_hint=qh)
        cpu.append(time.process_time() - c0)
    return statistics.median(cpu)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--runs", type=int, default=5)
    ap.add_argument("--intervals", type=int, default=50)
    ap.add_argument("--ours-intervals", type=int, default=None,
                    help="this pipeline's mesh (default: --intervals); HS at 25 intervals is "
                         "as close to the optimum as trapezoidal at 50")
    ap.add_argument("--peer", action="store_true", help="run the peer formulation and print JSON")
    ap.add_argument("--out", default=str(ROOT / "results" / "bench" / "peer.md"))
    args = ap.parse_args(argv)
    if args.peer:
        print(json.dumps(peer_solve(args.intervals)))
        return 0
    import importlib.util

    spec = importlib.util.spec_from_file_location("_machine", ROOT / "benchmarks" / "_machine.py")
    machine = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(machine)
    info = machine.machine_info()
    med = statistics.median
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        cache = tmp / "cache"
        rows = {}
        ours_n = args.ours_intervals or args.intervals
        for plots in (True, False):
            job = _job_file(tmp, ours_n, plots)
            _ours_process(job, tmp / "prime", cache)  # first run: starts the compilation
            while list(cache.glob("nlp_*.lock")):
                time.sleep(0.5)
            ours, peer = [], []
            for i in range(args.runs):  # in turn, so that drifting load hits both alike
                ours.append(_ours_process(job, tmp / f"o{i}", cache))
                if plots:
                    peer.append(_peer_process(args.intervals))
            rows[plots] = ours
            if plots:
                peers = peer
        ours_solve_cpu = _ours_solve_cpu(_job_file(tmp, ours_n, False), cache, args.runs)
    ours_w = med(w for w, _ in rows[True])
    ours_np = med(w for w, _ in rows[False])
    ours_solve = med(s["solve_time_s"] for _, s in rows[True] + rows[False])
    peer_w = med(w for w, _ in peers)
    peer_solve_s = med(p["solve_s"] for _, p in peers)
    peer_build = med(p["build_s"] for _, p in peers)
    peer_cpu = med(p["process_cpu_s"] for _, p in peers)
    peer_solve_cpu = med(p["solve_cpu_s"] for _, p in peers)
    T_ours = rows[True][0][1]["ocp_cycle_time_s"]
    T_peer = peers[0][1]["T"]
    dT = abs(T_peer - T_ours) / T_ours
    s0 = rows[True][0][1]
    lines = [machine.markdown_header("Peer comparison: the same free move, hand-written Opti + "
                                     "IPOPT", info).rstrip(),
             f"- load average at end: {' / '.join(f'{x:.2f}' for x in os.getloadavg())}",
             f"- intervals: this pipeline {ours_n} (Hermite-Simpson), the peer {args.intervals} "
             f"(trapezoidal); runs: {args.runs} (medians)", "",
             __doc__.split("\n\n", 1)[1].rsplit("Run:", 1)[0].strip(), "",
             "| | this pipeline | hand-written Opti | ratio (Opti / pipeline) |",
             "|---|---|---|---|",
             f"| whole command, wall [s] | {ours_w:.3f} (plots: false {ours_np:.3f}) | "
             f"{peer_w:.3f} | {peer_w / ours_w:.2f} (plots: false {peer_w / ours_np:.2f}) |",
             f"| whole command, CPU [s] | {med(s['process_cpu_s'] for _, s in rows[True]):.3f} "
             f"(plots: false {med(s['process_cpu_s'] for _, s in rows[False]):.3f}) | "
             f"{peer_cpu:.3f} | {peer_cpu / med(s['process_cpu_s'] for _, s in rows[True]):.2f} "
             f"(plots: false {peer_cpu / med(s['process_cpu_s'] for _, s in rows[False]):.2f}) |",
             f"| solve (IPOPT), wall [s] | {ours_solve:.3f} | {peer_solve_s:.3f} | "
             f"{peer_solve_s / ours_solve:.2f} |",
             f"| solve (IPOPT), CPU [s] | {ours_solve_cpu:.3f} | {peer_solve_cpu:.3f} | "
             f"{peer_solve_cpu / ours_solve_cpu:.2f} |",
             f"| NLP set-up in the process [s] | {med(s['setup_time_s'] for _, s in rows[True]):.3f}"
             f" (compiled NLP: {s0.get('compiled_nlp')}) | {peer_build:.3f} (Opti build) + "
             f"{med(p['opti_solve_call_s'] for _, p in peers) - peer_solve_s:.3f} (nlpsol in the "
             f"first solve) | |",
             f"| iterations | {s0['iterations']} | {peers[0][1]['iterations']} | |",
             f"| OCP T [s] | {T_ours:.5f} | {T_peer:.5f} | relative difference {dT:.2%} |",
             f"| executable table [s] | {s0['cycle_time_s']:.4f} (verified, jerk-limited) | "
             f"none (the OCP's nodes only) | |", "",
             f"Goal (issue 13): >= {TARGET_RATIO:g}x faster than the hand-written formulation "
             f"with the same T within {TARGET_T_REL:.0%}: whole command "
             f"{'met' if peer_w / ours_w >= TARGET_RATIO else 'NOT met'} "
             f"({peer_w / ours_w:.2f}x), solve "
             f"{'met' if peer_solve_s / ours_solve >= TARGET_RATIO else 'NOT met'} "
             f"({peer_solve_s / ours_solve:.2f}x wall, {peer_solve_cpu / ours_solve_cpu:.2f}x CPU)"
             f"; T {'within' if dT <= TARGET_T_REL else 'NOT within'}"
             f" 1 % ({dT:.2%}).", ""]
    text = "\n".join(lines)
    Path(args.out).write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
