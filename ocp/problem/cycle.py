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

``solve_cycle`` starts from the moves solved one by one and joined (a feasible point); where
IPOPT does not converge from there it tries other starts, the joined single-move IK guesses
first (its docstring; results/bench/cycles.md has the measurements).
"""

from __future__ import annotations

import dataclasses
import logging
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from models.errors import CycleoptError, is_interrupt, raise_if_interrupted

from ocp.problem.guess import initial_guess
from ocp.problem.min_time import MinTimeProblem
from ocp.problem.solve import OUT_OF_TIME, WarmStart, guess_from_result, solve_problem
from ocp.problem.transcription import (
    REGULARISATION,
    RESTO_MAX_ITER,
    WARM_OPTIONS,
    Collocation,
    OcpResult,
    TranscribedProblem,
)

log = logging.getLogger(__name__)

_CACHE: dict = {}
#: ``CycleTranscription.solve``'s status when its ``max_iter`` stopped IPOPT
BUDGET_SPENT = "Iteration_Budget_Spent"
#: its status when its ``cpu_end`` passed (IPOPT's own name for its ``max_cpu_time``)
CPU_SPENT = "Maximum_CpuTime_Exceeded"
#: its status when its ``attempt_end`` passed (a start's own share; the next one is tried)
ATTEMPT_TIME_SPENT = "Attempt_Time_Spent"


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
    #: the NLP point IPOPT returned, for a study's next case (``CycleTranscription.solve``)
    point: CyclePoint | None = field(default=None, repr=False)

    @property
    def durations(self) -> np.ndarray:
        """(M,) the moves' durations [s], dwells excluded."""
        return np.array([p.cycle_time for p in self.parts])

    @property
    def cycle_time(self) -> float:
        return float(np.sum(self.durations))


@dataclass
class CyclePoint:
    """A cycle NLP's solution as IPOPT returned it: the multipliers of its bounds and rows, and
    per move the parameters and t_ref its part was scaled by."""

    lam_x: np.ndarray
    lam_g: np.ndarray
    pars: list
    t_refs: list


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
        self.budget = _IterationBudget(nlp["x"].numel(), self.ng, nlp["p"].numel())
        self._nlp, self._options = nlp, {**_ipopt_options(solver),
                                         "iteration_callback": self.budget}
        self._variants: dict = {}  # (``_variant``)
        self.solver = ca.nlpsol("cycle", "ipopt", nlp, self._options)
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

    def _variant(self, name: str, options: dict, extra_objective=None):
        """Another IPOPT on this NLP (CasADi fixes nlpsol options at creation), built at its
        first use and kept, ``extra_objective()`` (of the decision variables alone) added to
        its objective; its set-up counts in ``setup_time``. It reuses the first solver's
        derivative functions: generating them again was nearly all of a variant's set-up
        (a 4-move Panda cycle: 6.9 s, now 0.9 s)."""
        if name not in self._variants:
            t0 = time.perf_counter()
            oracle, derivatives = self._derivatives(extra_objective)
            opts = {k: v for k, v in {**self._options, **options}.items() if k != "expand"}
            self._variants[name] = ca.nlpsol(name, "ipopt", oracle, {**opts, **derivatives})
            self.setup_time += time.perf_counter() - t0
        return self._variants[name]

    def _derivatives(self, extra_objective=None) -> tuple:
        """(the NLP as an expanded Function, nlpsol's derivative options): the first solver's
        Hessian of the Lagrangian, constraint Jacobian and objective gradient, with the extra
        objective's own terms added (its Hessian weighted by the objective's multiplier)."""
        x, p, f, g = (self._nlp[k] for k in ("x", "p", "f", "g"))
        hess = self.solver.get_function("nlp_hess_l")
        jac = self.solver.get_function("nlp_jac_g")
        grad = self.solver.get_function("nlp_grad_f")
        if extra_objective is None:
            oracle = ca.Function("nlp", [x, p], [f, g], ["x", "p"], ["f", "g"]).expand()
            return oracle, {"hess_lag": hess, "jac_g": jac, "grad_f": grad}
        extra = extra_objective()
        oracle = ca.Function("nlp", [x, p], [f + extra, g], ["x", "p"], ["f", "g"]).expand()
        e = ca.Function("extra", [x], [extra]).expand()
        xs = ca.SX.sym("x", x.sparsity())
        e_hess = ca.Function("extra_hess", [xs], [ca.triu(ca.hessian(e(xs), xs)[0])])
        e_grad = ca.Function("extra_grad", [xs], [ca.gradient(e(xs), xs)])
        h_in = [ca.MX.sym(n, hess.sparsity_in(i)) for i, n in enumerate(hess.name_in())]
        xm, pm, lam_f = h_in[0], h_in[1], h_in[2]
        f0, grad_f = grad(xm, pm)
        return oracle, {
            "hess_lag": ca.Function("nlp_hess_l", h_in, [hess(*h_in) + lam_f * e_hess(xm)],
                                    hess.name_in(), hess.name_out()),
            "jac_g": jac,
            "grad_f": ca.Function("nlp_grad_f", [xm, pm], [f0 + e(xm), grad_f + e_grad(xm)],
                                  grad.name_in(), grad.name_out())}

    def feasible_solver(self):
        """IPOPT with ``FEASIBLE_START_OPTIONS``, the path law regularised (the start from
        the moves alone, and from a finer mesh)."""
        return self._variant("cycle_feasible", FEASIBLE_START_OPTIONS, self._law_regulariser)

    def _law_regulariser(self):
        """The path law's z-accelerations regularised like the joints' (``REGULARISATION``):
        in Hermite-Simpson every node's z'' up by c and every midpoint's down by c/2 leaves
        every defect unchanged (results/bench/cycles.md), a direction with no curvature
        along which IPOPT's steps were ~1e17 long: a Panda cycle with a path via failed from
        its feasible start in 600 iterations and solves in 52 with it. Only in this solver
        (the start from the moves alone, most cycles' solve): the IK start's NLP is without
        it (in single moves it cost iterations: paper path 77 -> 167). Its share of the
        objective is below 1e-6 at the optimum."""
        extra = ca.MX(0)
        for tp in self.parts:
            if "UZ" in tp.cols.v:
                uz = tp.cols.v["UZ"]
                extra = extra + REGULARISATION * ca.sumsqr(uz) / uz.numel()
        return extra

    def solve(self, problems: list[MinTimeProblem], hints: list | None = None,
              guesses: list | None = None, max_iter: int | None = None,
              feasible: bool = False, point: CyclePoint | None = None,
              cpu_end: float | None = None, attempt_end: float | None = None) -> CycleResult:
        """Solve from the single-move guesses (each move from the previous target's IK
        joints to its own, rest to rest; ``hints``) or from ``guesses`` (one per move, the keys
        of ``TranscribedProblem.solve``'s), joined into one start point. ``max_iter``: stop
        after that many iterations (``status`` "Iteration_Budget_Spent"), below the solver's
        own ``max_iter``. ``feasible``: the guesses are a (nearly) feasible point, kept as it
        is (``feasible_solver``). ``point``: the guesses are a neighbour's solution, started
        with its multipliers (``warm_solver``; a study). ``cpu_end``: stop once this
        process's CPU time (``time.process_time``) passes it (status ``CPU_SPENT``; the
        solver's own ``max_cpu_time`` is fixed at its creation, the budget is the whole
        cycle's); ``attempt_end``: likewise, this attempt's own share (status
        ``ATTEMPT_TIME_SPENT``)."""
        if guesses is None:
            guesses = [initial_guess(p, tp, h) for tp, p, h in zip(self.parts, problems, hints)]
        starts = [tp.start_point(p, g) for tp, p, g in zip(self.parts, problems, guesses)]
        cat = {key: np.concatenate([s[key] for s in starts])
               for key in ("par", "lbx", "ubx", "w0")}
        links = [np.zeros(size) for _, size in self.g_kinds[self.n_part_kinds:]]  # eq rows
        lbg = np.concatenate([s["lbg"] for s in starts] + links)
        ubg = np.concatenate([s["ubg"] for s in starts] + links)
        solver = self.feasible_solver() if feasible else self.solver
        duals = {}
        if point is not None:
            solver = self.warm_solver()
            duals = self._warm_duals(point, starts)
        if attempt_end is not None and (cpu_end is None or attempt_end < cpu_end):
            self.budget.arm(max_iter, attempt_end, ATTEMPT_TIME_SPENT)
        else:
            self.budget.arm(max_iter, cpu_end)
        t0 = time.perf_counter()
        sol = solver(x0=cat["w0"], p=cat["par"], lbx=cat["lbx"], ubx=cat["ubx"],
                     lbg=lbg, ubg=ubg, **duals)
        spent = self.budget.spent
        self.budget.arm(None)
        raise_if_interrupted(None if spent else solver)
        solve_time = time.perf_counter() - t0
        stats = solver.stats()
        wopt = np.array(sol["x"]).ravel()
        parts, offset = [], 0
        for tp, p, s in zip(self.parts, problems, starts):
            size = tp.layout.size
            parts.append(tp.result(p, wopt[offset:offset + size], s["t_ref"], stats, 0.0))
            offset += size
        status = spent or str(stats.get("return_status", "unknown"))
        return CycleResult(parts, bool(stats.get("success", False)) and not spent, status,
                           int(stats.get("iter_count", -1)), solve_time, self.setup_time,
                           {k: stats[k] for k in stats
                            if isinstance(stats[k], (int, float, str, bool))},
                           CyclePoint(np.array(sol["lam_x"]).ravel(),
                                      np.array(sol["lam_g"]).ravel(),
                                      [s["par"] for s in starts],
                                      [s["t_ref"] for s in starts]))

    def warm_solver(self):
        """IPOPT with the single moves' warm-start options (``WARM_OPTIONS``: the given
        multipliers, pushes 1e-3; a study)."""
        return self._variant("cycle_warm", WARM_OPTIONS)

    def _warm_duals(self, point: CyclePoint, starts: list) -> dict:
        """A neighbour's multipliers re-scaled to this case (as
        ``TranscribedProblem.warm_start_point`` does for one move): the objective is the
        cycle time over the sum of the parts' t_ref, so every multiplier scales with the
        ratio r of the old sum to the new; row and variable scales per part."""
        r = float(np.sum(point.t_refs)) / float(np.sum([s["t_ref"] for s in starts]))
        lam_x, lam_g = [], []
        ox = og = 0
        for tp, old, new in zip(self.parts, point.pars, starts):
            nx, ng = tp.layout.size, tp.ng
            lx, lg = tp.rescaled_multipliers(point.lam_x[ox:ox + nx], point.lam_g[og:og + ng],
                                             old, new["par"], r)
            lam_x.append(lx)
            lam_g.append(lg)
            ox, og = ox + nx, og + ng
        lam_g.append(r * point.lam_g[og:])  # the links between the moves
        return {"lam_x0": np.concatenate(lam_x), "lam_g0": np.concatenate(lam_g)}


class _IterationBudget(ca.Callback):
    """IPOPT's iteration callback: asks it to stop after ``arm(limit, cpu_end)`` iterations
    or once this process's CPU time passes ``cpu_end`` (None: no limit). IPOPT then ends in
    User_Requested_Stop, which ``spent`` (the status to report instead, or None) tells apart
    from a Ctrl-C (``models.errors.raise_if_interrupted``)."""

    def __init__(self, nx: int, ng: int, npar: int):
        ca.Callback.__init__(self)
        self._sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "p": npar, "lam_p": npar}
        self.limit, self.count, self.spent = None, 0, None
        self.cpu_end, self.cpu_status = None, CPU_SPENT
        self.construct("iteration_budget", {})

    def arm(self, limit: int | None, cpu_end: float | None = None,
            cpu_status: str = CPU_SPENT) -> None:
        self.limit, self.count, self.spent = limit, 0, None
        self.cpu_end = cpu_end
        self.cpu_status = cpu_status

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "stop"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        return ca.Sparsity.scalar() if name == "f" else ca.Sparsity.dense(self._sizes[name], 1)

    def eval(self, arg):
        self.count += 1
        # (the callback sees iteration 0, the start, too: ``count - 1`` iterations are done)
        if self.limit is not None and self.count - 1 >= self.limit:
            self.spent = BUDGET_SPENT
        elif self.cpu_end is not None and time.process_time() >= self.cpu_end:
            self.spent = self.cpu_status
        return [1 if self.spent else 0]


#: IPOPT options of a cycle solve from a feasible point (the moves solved one by one and
#: joined, the first start; the cycle on a finer mesh, a fallback): IPOPT's
#: default start moves every variable 1e-2 off its bounds and opens the barrier at mu = 0.1,
#: which undoes the point's feasibility (a time-optimal motion sits on its bounds); kept
#: within 1e-6 of it, with a small barrier. Such a cycle can then stall at its optimum with a
#: scaled primal infeasibility of ~1e-4 it cannot reduce (nearly dependent law and defect
#: rows, as ``ocp.problem.solve._restart`` describes for one move) and wander in the
#: restoration phase: 10 iterations in a row within 1e-4 are accepted (its T is then the
#: tightly converged one to 1e-6; the OCP check and the table's verification still apply).
#: A fuzzed PUMA cycle (30/8/8 intervals) that failed from every start in 1618 iterations
#: solves in 36-55 iterations (results/bench/cycles.md). Its NLP also regularises the path
#: law's z-accelerations (``_law_regulariser``).
FEASIBLE_START_OPTIONS = {"ipopt.warm_start_init_point": "yes",
                          "ipopt.warm_start_bound_push": 1e-6,
                          "ipopt.warm_start_mult_bound_push": 1e-6, "ipopt.mu_init": 1e-4,
                          "ipopt.acceptable_tol": 1e-4, "ipopt.acceptable_iter": 10}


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
        ct.cache_key = ("cycle", key)  # (a study's warm-start store files solutions by it)
    return ct


#: The iterations of a start from the moves alone or the IK guesses (the default ``max_iter``
#: is 3000): from the IK guesses the example cycles took 90-200, random ones at most 252, and
#: one that has not converged by then is most often stalled in a region it will not leave (a
#: path move then home at 12 intervals: primal infeasibility ~1.3 for 3000 iterations, 53 s).
FIRST_ATTEMPT_ITER = 600
#: Statuses after which no other start is tried (the user's time is spent, or the solve was
#: stopped)
NO_FALLBACK = OUT_OF_TIME
#: A start from a feasible point (the moves alone, a finer mesh) may take as much CPU time as
#: ``ATTEMPT_SHARE_ITER`` iterations at the first attempt's pace (at least ``MIN_ATTEMPT_CPU``
#: s), then the next start is tried: such a start usually takes 14-55 iterations at that pace,
#: but a fuzzed Panda cycle's took 1.7 s an iteration against 0.13 s (its first attempt went
#: on to solve in 69 iterations, after 300 s in that start).
ATTEMPT_SHARE_ITER = FIRST_ATTEMPT_ITER
MIN_ATTEMPT_CPU = 5.0


#: A warm start's iterations (studies): from a finished neighbour the example cycles took
#: 18-26 (cold 43-120); one that has not converged by then is solved cold
WARM_ITER = 200


def solve_cycle(problems: list[MinTimeProblem], methods: list[Collocation], solver: dict,
                hints: list, warm: WarmStart | None = None,
                start: list[OcpResult] | None = None,
                cpu_seconds: float | None = None) -> CycleResult:
    """Solve the cycle from the moves solved one by one (``_moves_alone``: a feasible point of
    the cycle's NLP; ``feasible_solver``, at most ``FIRST_ATTEMPT_ITER`` iterations and half
    the CPU time left). If a move alone fails or that start does, in turn until one solves:
    from the moves' IK guesses (at most ``FIRST_ATTEMPT_ITER`` iterations); on a coarse mesh
    (fewer than ``FINE_INTERVALS`` per move), from the cycle solved on twice as many
    intervals; the IK start continued from its last iterate with the rest of ``max_iter``. If
    none solves, the IK start's result stands. ``stats["attempts"]`` lists the attempts;
    iterations and solve time count them all.

    The moves alone come first because the IK start, rest to rest through every via on the
    straight joint-space lines, led IPOPT to local optima 1.5-84 % slower on 15 of 65 random
    cycles and failed on 2 more (0.6 % faster on one), and on the README's paper cycle took 189 iterations (21 s)
    where the moves alone and their start took 6.8 s to the same T (results/bench/cycles.md,
    session 12).

    ``warm`` (studies, ``ocp.problem.solve.WarmStart``): first from the nearest finished case
    of the same structure (its moves' node values and its multipliers, re-scaled: primal and
    dual; at most ``WARM_ITER`` iterations), then as above; a solved cycle is kept for the
    next cases.

    ``solver["max_cpu_time"]`` is the budget of the whole solve, every attempt's CPU time
    together (each IPOPT's own is the same number), or ``cpu_seconds`` where given (a
    caller's budget): once it is spent no other start is tried and the status is
    ``CPU_SPENT``.

    ``start`` (``ocp.app.refine``): the moves' solutions on another mesh of the same cycle,
    resampled onto this one and solved from first (attempt ``"refine"``, at most
    ``FIRST_ATTEMPT_ITER`` iterations); then, if that fails, everything above."""
    ct = transcribe_cycle(problems, methods, solver)
    max_iter = int(solver.get("max_iter", 3000))
    clock = _CpuBudget(float(solver.get("max_cpu_time", 300.0)) if cpu_seconds is None
                       else cpu_seconds)
    near, how = None, "warm"
    if warm is not None:
        near = _from_a_neighbour(ct, problems, warm, min(max_iter, WARM_ITER), clock)
    if near is None and start is not None:
        how = "refine"
        near = _from_another_mesh(ct, problems, start, min(max_iter, FIRST_ATTEMPT_ITER), clock)
    source = warm.source if near is not None and how == "warm" else None
    if near is not None and near.success:
        near.stats["attempts"] = [{"start": how, **({"from": source} if how == "warm" else {}),
                                   "status": near.status, "iterations": near.iterations}]
        return _kept(warm, near)
    run = _Attempts(near, source, clock, how)
    res = _from_moves_alone(ct, problems, methods, solver, hints, run, max_iter,
                            _CpuBudget(MOVES_ALONE_SHARE * max(clock.left(), 0.0)))
    if res is not None and (res.success or res.status in NO_FALLBACK):
        return _kept(warm, run.result())
    log.info("cycle solve from the moves alone failed (%s); trying other starts",
             res.status if res is not None else run.log[-1]["status"])
    later = [name for name, _ in FALLBACKS if name != "finer mesh"
             or max(m.intervals for m in methods) < FINE_INTERVALS]
    if run.tried and clock.left() <= 0:
        return _kept(warm, _out_of_time(run, ["ik", *later]))
    first = _from_the_ik_guesses(ct, problems, hints, run, max_iter)
    if first.success or first.status in NO_FALLBACK:
        return _kept(warm, run.result())
    for k, (_, attempt) in enumerate(FALLBACKS):
        if clock.left() <= 0:
            return _kept(warm, _out_of_time(run, [n for n in later
                                                  if n in dict(FALLBACKS[k:])]))
        res = attempt(ct, problems, methods, solver, hints, run, max_iter)
        if res is not None and (res.success or res.status == CPU_SPENT):
            break
    return _kept(warm, run.result())


class _CpuBudget:
    """The CPU seconds left of a cycle solve's ``max_cpu_time`` (this process's CPU time:
    IPOPT's own measure)."""

    def __init__(self, seconds: float):
        self.end = time.process_time() + seconds

    def left(self) -> float:
        return self.end - time.process_time()


#: the iterations of each IPOPT run of a move solved alone (single moves take 13-190 with
#: their fallbacks): the paper cycle on 8 intervals spent 4757 iterations (32 s) on a move
#: alone that failed, where the IK start then solved in 38
MOVE_ALONE_ITER = 300
#: what a start of the cycle's own making (the moves alone, joined) may raise and still leave
#: the other starts to try (a Ctrl-C in disguise is re-raised: ``is_interrupt``)
START_ERRORS = (CycleoptError, RuntimeError, ValueError, ArithmeticError)
#: the share of the CPU time left that the start from the moves alone may take (the IK start
#: keeps the rest: a fuzzed Panda cycle's feasible start took 1.7 s an iteration against
#: 0.13 s from the IK guesses)
MOVES_ALONE_SHARE = 0.5


def _from_the_ik_guesses(ct, problems, hints, run, max_iter) -> CycleResult:
    """The cycle from the joined single-move IK guesses (at most ``FIRST_ATTEMPT_ITER``
    iterations); its pace sets the CPU share of a later feasible start."""
    c0 = time.process_time()
    first = ct.solve(problems, hints, max_iter=min(max_iter, FIRST_ATTEMPT_ITER),
                     cpu_end=run.clock.end)
    run.first = run.add("ik", first)
    run.attempt_cpu = max(MIN_ATTEMPT_CPU, ATTEMPT_SHARE_ITER * (time.process_time() - c0)
                          / max(first.iterations, 1))
    return first


def _out_of_time(run, starts: list) -> CycleResult:
    """The result once the CPU budget is spent, the starts not tried listed."""
    for start in starts:
        run.log.append({"start": start, "status": f"not tried: {CPU_SPENT}", "iterations": 0})
    run.out_of_time = True
    return run.result()


def _from_a_neighbour(ct, problems, warm: WarmStart, budget: int,
                      clock: _CpuBudget) -> CycleResult | None:
    """The cycle solved from the nearest stored case's moves (None: no neighbour stored);
    fills in ``warm``'s source and status as ``ocp.problem.solve`` does for one move."""
    warm.store_key = warm.key(ct)
    stored = warm.store.nearest(warm.store_key, warm.features)
    if stored is None or not _resumable(stored.point):
        return None
    warm.source = stored.label
    try:
        guesses = [guess_from_result(p, r, tp, exact=True)
                   for p, r, tp in zip(problems, stored.point.parts, ct.parts)]
        res = ct.solve(problems, guesses=guesses, max_iter=budget, point=stored.point.point,
                       cpu_end=clock.end)
    except (ValueError, RuntimeError) as exc:  # (as for one move: a bad point, an IPOPT error)
        if is_interrupt(exc):
            raise
        warm.status, warm.reason = "fallback", f"{type(exc).__name__}: {exc}"
        log.info("cycle warm start from %s failed (%s); cold start", stored.label, warm.reason)
        return None
    warm.iterations = res.iterations
    if res.success:
        warm.status = "warm"
    else:
        warm.status, warm.reason = "fallback", f"solver status {res.status}"
        log.info("cycle warm start from %s: %s; cold start", stored.label, res.status)
    return res


def _from_another_mesh(ct, problems, start: list[OcpResult], budget: int,
                       clock: _CpuBudget) -> CycleResult | None:
    """The cycle solved from its moves' solutions on another mesh, resampled onto this one
    (a nearly feasible point: ``feasible_solver``); None if that start raised (logged: the
    other starts follow)."""
    try:
        guesses = [guess_from_result(p, r, tp) for p, r, tp in zip(problems, start, ct.parts)]
        return ct.solve(problems, guesses=guesses, max_iter=budget, feasible=True,
                        cpu_end=clock.end)
    except START_ERRORS as exc:
        if is_interrupt(exc):
            raise
        log.info("cycle from another mesh: %s: %s", type(exc).__name__, exc)
        return None


def _kept(warm: WarmStart | None, res: CycleResult) -> CycleResult:
    """``res``, stored for the next cases of a study if it solved."""
    if warm is not None and warm.store_key is not None and res.success:
        warm.store.add(warm.store_key, warm.features, warm.label, res)
    return res


class _Attempts:
    """The attempts of one cycle solve: what each started from and how it ended, every result
    (to count their iterations and time once), and the winner. ``near``: a failed warm start
    before the cold attempts, from the stored case ``source``. ``first``: the IK start's
    result (what a failed cycle reports), once it ran."""

    def __init__(self, near: CycleResult | None = None, source=None,
                 clock: _CpuBudget | None = None, near_start: str = "warm"):
        self.first, self.tried, self.log = None, [], []
        self.clock = clock or _CpuBudget(float("inf"))
        self.out_of_time = False  # (an attempt not tried for want of CPU time)
        self.attempt_cpu = None  # (a finer mesh's start: its CPU share, s)
        if near is not None:
            self.tried.append(near)
            self.log.append({"start": near_start,
                             **({"from": source} if near_start == "warm" else {}),
                             "status": near.status, "iterations": near.iterations})
        self.extra_iterations, self.extra_time = 0, 0.0  # solves outside the cycle's NLP

    def add(self, start: str, res: CycleResult, **more) -> CycleResult:
        self.tried.append(res)
        self.log.append({"start": start, "status": res.status, "iterations": res.iterations,
                         **more})
        return res

    def result(self) -> CycleResult:
        res = next((r for r in reversed(self.tried) if r.success), self.first or self.tried[-1])
        for other in self.tried:
            if other is not res:
                res.iterations += other.iterations
                res.solve_time += other.solve_time
        res.iterations += self.extra_iterations  # (every IPOPT iteration the job took)
        res.solve_time += self.extra_time
        if not res.success and (self.out_of_time or self.tried[-1].status == CPU_SPENT):
            res.status = CPU_SPENT  # (the budget ended the search: the user's max_cpu_time)
        if res.status == BUDGET_SPENT:  # (what the user's max_iter would have said)
            res.status = "Maximum_Iterations_Exceeded"
        res.stats["attempts"] = self.log
        return res


def _from_moves_alone(ct, problems, methods, solver, hints, run, max_iter, share):
    """The cycle from its moves solved alone and joined, within ``share`` (a ``_CpuBudget``:
    the moves alone and the joined start together). An error in any of it is a failed start
    (the start is of the cycle's own making; the IK start follows)."""
    alone, spent, spent_time = _moves_alone(problems, methods, solver, hints, share)
    run.extra_iterations += spent
    run.extra_time += spent_time
    if alone is None:
        run.out_of_time = run.clock.left() <= 0
        status = (f"not finished: {CPU_SPENT}" if run.out_of_time else
                  f"not finished: {ATTEMPT_TIME_SPENT}" if share.left() <= 0 else
                  "a move alone failed")
        run.log.append({"start": "moves alone", "status": status, "iterations": 0,
                        "moves_iterations": spent})
        return None
    try:
        res = ct.solve(problems, guesses=[guess_from_result(p, r, tp, exact=True)
                                          for p, r, tp in zip(problems, alone, ct.parts)],
                       max_iter=min(max_iter, FIRST_ATTEMPT_ITER), feasible=True,
                       cpu_end=run.clock.end, attempt_end=share.end)
    except START_ERRORS as exc:
        if is_interrupt(exc):
            raise
        log.info("cycle from the moves alone: %s: %s", type(exc).__name__, exc)
        run.log.append({"start": "moves alone", "status": f"error: {type(exc).__name__}",
                        "iterations": 0, "moves_iterations": spent})
        return None
    return run.add("moves alone", res, moves_iterations=spent)


#: a cycle on fewer intervals per move than this is tried on twice as many when it fails
#: (a 3-move paper arm cycle on 10 intervals ran into the restoration phase from every start;
#: on 20 it solved in 66 iterations)
FINE_INTERVALS = 20


def _from_a_finer_mesh(ct, problems, methods, solver, hints, run, max_iter):
    if max(m.intervals for m in methods) >= FINE_INTERVALS:
        return None
    fine_methods = [Collocation(2 * m.intervals, m.scheme, m.degree) for m in methods]
    fine = transcribe_cycle(problems, fine_methods, solver)
    on_fine = fine.solve(problems, hints, max_iter=min(max_iter, FIRST_ATTEMPT_ITER),
                         cpu_end=run.clock.end)
    run.extra_iterations += on_fine.iterations
    run.extra_time += on_fine.solve_time
    if not on_fine.success:
        run.log.append({"start": "finer mesh", "status": f"{2 * methods[0].intervals} "
                        f"intervals: {on_fine.status}", "iterations": 0,
                        "fine_iterations": on_fine.iterations})
        return None
    res = ct.solve(problems, guesses=[guess_from_result(p, r, tp)
                                      for p, r, tp in zip(problems, on_fine.parts, ct.parts)],
                   max_iter=min(max_iter, FIRST_ATTEMPT_ITER), feasible=True,
                   cpu_end=run.clock.end, attempt_end=time.process_time() + run.attempt_cpu)
    return run.add("finer mesh", res, fine_iterations=on_fine.iterations)


def _continued(ct, problems, methods, solver, hints, run, max_iter):
    first = run.first
    left = max_iter - first.iterations
    if first.status != BUDGET_SPENT or left <= 0 or not _resumable(first):
        return None
    res = ct.solve(problems, guesses=[guess_from_result(p, r, tp)
                                      for p, r, tp in zip(problems, first.parts, ct.parts)],
                   max_iter=left, cpu_end=run.clock.end)
    return run.add("ik, continued", res)


#: the other starts after the moves alone and the IK start failed, in turn (``solve_cycle``),
#: by their names in ``stats["attempts"]``
FALLBACKS = (("finer mesh", _from_a_finer_mesh), ("ik, continued", _continued))


def _resumable(res: CycleResult) -> bool:
    return all(p.trajectory is not None and np.all(np.isfinite(p.durations))
               and np.all(np.asarray(p.durations) > 0) and np.all(np.isfinite(p.q))
               and np.all(np.isfinite(p.qd)) for p in res.parts)


def _moves_alone(problems: list[MinTimeProblem], methods: list[Collocation], solver: dict,
                 hints: list, clock: _CpuBudget | None = None
                 ) -> tuple[list[OcpResult] | None, int, float]:
    """Every move solved on its own, in order, each a stop from where the last one ended
    (``solve_problem``, with its own fallbacks; a via reached exactly, at rest): joined, they
    are a feasible point of the cycle's NLP (at rest where it may move). (results or None if
    a move fails or ``clock`` runs out, iterations and solve time spent)."""
    q, out, spent, spent_time = np.asarray(problems[0].q_start, float), [], 0, 0.0
    # (interpreted: a compiled library of each move alone would serve nothing afterwards;
    # a start, so a move that does not converge soon gives way: ``MOVE_ALONE_ITER``)
    solver = {**solver, "codegen": "off",
              "max_iter": min(int(solver.get("max_iter", 3000)), MOVE_ALONE_ITER)}
    for k, (p, m, hint) in enumerate(zip(problems, methods, hints)):
        if clock is not None and clock.left() <= 0:
            return None, spent, spent_time
        alone = dataclasses.replace(p, q_start=q, start_linked=False, start_moving=False,
                                    end_moving=False, end_tolerance=0.0)
        try:
            res = solve_problem(alone, m, solver, q_end_hint=hint,
                                cpu_end=None if clock is None else clock.end)
        except START_ERRORS as exc:
            if is_interrupt(exc):
                raise
            # (a start of the cycle's own making, not the job: the other starts remain)
            log.info("move %d alone: %s: %s", k, type(exc).__name__, exc)
            return None, spent, spent_time
        spent += res.iterations
        spent_time += res.solve_time
        log.info("move %d alone: %s, T = %.4f s", k, res.status, res.cycle_time)
        if not res.success:
            return None, spent, spent_time
        out.append(res)
        q = np.asarray(res.q[-1], float)
    return out, spent, spent_time
