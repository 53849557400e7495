"""A work cycle of several moves as one OCP: every move is a phase with its own duration(s),
law, payload (its robot's dynamic parameters) and mesh; one transition per boundary.

Phase k is the single-move transcription of its ``MinTimeProblem`` (``TranscribedProblem``
built without a solver); the cycle stacks their decision vectors, parameters and constraint
rows, and adds the transitions between phase k and k + 1:

* every boundary: the joint positions are continuous (q at k's last node = q at k+1's first);
* a via (``problem.end_moving``): the joint velocities too, and where both phases keep the jerk
  limits, the accelerations (the jerk between them is then bounded like inside a phase); the
  via condition itself is phase k's law row at its last node (through the point, or within
  ``end_tolerance`` of it: an inequality);
* a stop: both sides are at rest by their bounds (and at zero acceleration where jerk is kept).

The objective is the sum of the durations, sum_k T_ref_k * sum(T_hat_k) / sum_k T_ref_k (each
phase's durations are scaled by its own T_ref), plus the phases' acceleration regularisers.
Dwells are constants, added by the caller. A cycle of one move is that move's own NLP
(``ocp.problem.build.transcribe``).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from models.errors import raise_if_interrupted

from ocp.problem.guess import initial_guess
from ocp.problem.min_time import MinTimeProblem
from ocp.problem.transcription import (
    RESTO_MAX_ITER,
    Collocation,
    OcpResult,
    TranscribedProblem,
)

log = logging.getLogger(__name__)

_CACHE: dict = {}


@dataclass
class CycleResult:
    """The solved cycle: one ``OcpResult`` per move (times from that move's start), and the
    solver's figures for the whole NLP."""

    parts: list[OcpResult]
    success: bool
    status: str
    iterations: int
    solve_time: float
    setup_time: float
    stats: dict = field(default_factory=dict)

    @property
    def durations(self) -> np.ndarray:
        """(M,) the moves' durations [s], dwells excluded."""
        return np.array([p.cycle_time for p in self.parts])

    @property
    def cycle_time(self) -> float:
        return float(np.sum(self.durations))


class CycleTranscription:
    """The NLP of a cycle's structure (the phases' structures and methods, and the kinds of
    transition); ``solve(problems, hints)`` plugs in a cycle's numbers."""

    def __init__(self, problems: list[MinTimeProblem], methods: list[Collocation],
                 solver: dict):
        t0 = time.perf_counter()
        self.parts = [TranscribedProblem(p, m, solver, build_solver=False)
                      for p, m in zip(problems, methods)]
        self.structure = tuple(p.structure_key() for p in problems)
        rows, kinds = [], []
        for tp in self.parts:
            rows.append(tp.g)
            kinds.extend(tp.g_kinds)
        for k in range(len(self.parts) - 1):
            for expr in self._transition(k, problems[k], problems[k + 1]):
                rows.append(ca.vec(expr))
                kinds.append(("eq", expr.numel()))
        self.g_kinds = kinds
        self.n_part_kinds = sum(len(tp.g_kinds) for tp in self.parts)
        g = ca.vertcat(*rows)
        self.ng = g.numel()
        t_refs = [tp.cols.t_ref for tp in self.parts]
        total = sum(t_refs[1:], t_refs[0])
        f = sum((r * ca.sum1(tp.cols.v["T"]) for r, tp in zip(t_refs, self.parts)),
                ca.MX(0)) / total
        f = f + sum((tp.regulariser for tp in self.parts), ca.MX(0))
        nlp = {"x": ca.vertcat(*[tp.cols.w for tp in self.parts]),
               "p": ca.vertcat(*[tp.cols.p for tp in self.parts]), "f": f, "g": g}
        self.solver = ca.nlpsol("cycle", "ipopt", nlp, _ipopt_options(solver))
        self.setup_time = time.perf_counter() - t0
        log.info("built cycle NLP: %d moves, %d variables, %d constraints in %.2f s",
                 len(self.parts), nlp["x"].numel(), self.ng, self.setup_time)

    def _transition(self, k: int, before: MinTimeProblem, after: MinTimeProblem) -> list:
        """The rows joining phase k to phase k + 1 (module docstring)."""
        a, b = self.parts[k], self.parts[k + 1]
        n = a.n
        qa, qb = a.cols.Y[0:n, -1], b.cols.Y[0:n, 0]
        rows = [qa - qb]
        if before.end_moving:
            v_ref = a.cols.v_refc[0:n]
            rows.append((a.cols.Yd[0:n, -1] - b.cols.Yd[0:n, 0]) / v_ref)
            if a.jerk_limited and b.jerk_limited:
                a_ref = a.cols.a_refc[0:n]
                rows.append((a.cols.Qdd[:, -1] - b.cols.Qdd[:, 0]) / a_ref)
        return rows

    def solve(self, problems: list[MinTimeProblem], hints: list) -> CycleResult:
        """Solve from the single-move guesses (each move from the previous target's IK
        joints to its own, rest to rest), joined into one start point."""
        starts = [tp.start_point(p, initial_guess(p, tp, h))
                  for tp, p, h in zip(self.parts, problems, hints)]
        cat = {key: np.concatenate([s[key] for s in starts])
               for key in ("par", "lbx", "ubx", "w0")}
        links = [np.zeros(size) for _, size in self.g_kinds[self.n_part_kinds:]]  # eq rows
        lbg = np.concatenate([s["lbg"] for s in starts] + links)
        ubg = np.concatenate([s["ubg"] for s in starts] + links)
        t0 = time.perf_counter()
        sol = self.solver(x0=cat["w0"], p=cat["par"], lbx=cat["lbx"], ubx=cat["ubx"],
                          lbg=lbg, ubg=ubg)
        raise_if_interrupted(self.solver)
        solve_time = time.perf_counter() - t0
        stats = self.solver.stats()
        wopt = np.array(sol["x"]).ravel()
        parts, offset = [], 0
        for tp, p, s in zip(self.parts, problems, starts):
            size = tp.layout.size
            parts.append(tp.result(p, wopt[offset:offset + size], s["t_ref"], stats, 0.0))
            offset += size
        status = str(stats.get("return_status", "unknown"))
        return CycleResult(parts, bool(stats.get("success", False)), status,
                           int(stats.get("iter_count", -1)), solve_time, self.setup_time,
                           {k: stats[k] for k in stats
                            if isinstance(stats[k], (int, float, str, bool))})


def _ipopt_options(solver: dict) -> dict:
    return {"print_time": False,
            "ipopt.print_level": int(solver.get("print_level", 0)),
            "ipopt.tol": float(solver.get("tol", 1e-8)),
            "ipopt.max_iter": int(solver.get("max_iter", 3000)),
            "ipopt.max_cpu_time": float(solver.get("max_cpu_time", 300.0)),
            "ipopt.mu_strategy": "adaptive", "ipopt.sb": "yes",
            "ipopt.max_resto_iter": RESTO_MAX_ITER,
            "ipopt.linear_solver": "mumps",
            # expanded always: the unexpanded (MX) form sets up faster but solved the paper
            # cycle in 29 s against 16 s (5 moves x 20 intervals, same optimum)
            "expand": True}


def transcribe_cycle(problems: list[MinTimeProblem], methods: list[Collocation],
                     solver: dict) -> CycleTranscription:
    """The cycle NLP for this structure, built once per process and reused (IPOPT,
    interpreted: the compiled-NLP cache covers single moves)."""
    key = (tuple(p.structure_key() for p in problems), tuple(m.key() for m in methods),
           tuple(sorted(solver.items())))
    ct = _CACHE.get(key)
    if ct is None:
        ct = _CACHE[key] = CycleTranscription(problems, methods, solver)
    return ct


def solve_cycle(problems: list[MinTimeProblem], methods: list[Collocation], solver: dict,
                hints: list) -> CycleResult:
    return transcribe_cycle(problems, methods, solver).solve(problems, hints)
