"""How the problem is transcribed: direct collocation with free phase durations.

``Collocation(intervals=N, scheme="radau"|"hermite_simpson", degree=d)`` turns a
``MinTimeProblem`` into an NLP that is built once per ``problem.structure_key()`` and reused:
every number that may change between jobs of one structure (start, target, limits, payload and
inertias, gravity) is an NLP parameter or a bound, never part of the expressions.

Dimension symbols: ``n`` joints, ``P`` phases (2 for accel_decel, else 1), ``N_k`` intervals of
phase k (N split evenly), ``d`` collocation points per interval (Radau: ``degree``; HS: 2,
midpoint and end), ``K`` nodes (all state points, phase boundaries shared), ``C`` control points.

Decision vector, in this order (unpacked by ``Layout.unpack``, never by index arithmetic):

    T_hat  (P,)      phase durations / T_ref
    X_hat  (K, 2n)   [q, qd / v_ref] at every node
    U_hat  (C, n)    qdd / a_ref at every control point (Radau: collocation points;
                     HS: every node)
    w      (3,)      constant_acceleration only: gripper acceleration [m/s^2]

Constraints (scaled to order one): collocation defects, efforts tau/tau_ref at the control
points (bounds = +-effort limit / tau_ref at solve time), the law (Hermite-Simpson: position and
velocity at the interval ends; Radau: position at the interval ends and velocity at the last
d - 1 collocation points of each interval; see the law section), boundary conditions (bounds),
the law's own end condition. The law rows are projected on the directions the tool can move in
(``motion_basis``). Both schemes impose d rows per interval and task direction, the joint
polynomial's d free values per joint, so a non-redundant arm with a fully timed law has exactly
the degrees of freedom it needs; rows the boundary bounds already give are dropped.

Each constraint group is one mapped SX function (of an interval, a control point or a node), so
the MX graph stays small and building it takes milliseconds; its constraint Jacobian and
Lagrangian Hessian are assembled from those functions' own (``ocp.problem.derivatives``), for
the MX form and the compiled library. What costs is expanding it (``expand: true``: one SX
graph and its derivatives, ~2.5 s at 50 intervals). ``solver["codegen"]``:

- ``auto`` (default; ``$CYCLEOPT_CODEGEN`` overrides the default): if the NLP of this structure
  is compiled in the disk cache (``models.codegen``, keyed by the serialized NLP, so any change
  of code or structure misses it), IPOPT loads the library (~0.05 s) and evaluates compiled
  code (about 25 % faster solves); else the NLP is expanded in process and a detached
  background process compiles it (15-20 s, ``-O1``) for the next process, or for
  ``transcribe`` of the same structure later in this one.
- ``on`` / ``True``: compile now if it is not cached (first run waits for the compiler).
- ``off`` / ``False``: always the expanded, interpreted NLP.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from types import SimpleNamespace

import casadi as ca
import numpy as np

from models.dynamics import tool_pose
from models.errors import SolveError, raise_if_interrupted

from ocp.problem.derivatives import PointCalls
from ocp.problem.min_time import MinTimeProblem
from ocp.profile.trajectory import QuarticPieces, Trajectory

log = logging.getLogger(__name__)


def radau_matrices(degree: int):
    """(tau (d+1,), D (d, d+1)): Radau points with 0 prepended, derivative of the basis."""
    tau = np.array([0.0] + ca.collocation_points(degree, "radau"))
    d = degree
    dmat = np.zeros((d, d + 1))
    for k in range(d + 1):
        others = np.delete(tau, k)
        basis = np.poly1d(others, r=True) / np.prod(tau[k] - others)
        deriv = basis.deriv()
        for j in range(1, d + 1):
            dmat[j - 1, k] = deriv(tau[j])
    return tau, dmat


def lagrange_eval(tau_nodes, values, s):
    """Interpolate ``values`` (d+1, m) at local times s (M,): returns (value, d/ds)."""
    m = tau_nodes.size
    out = np.zeros((s.size, values.shape[1]))
    dout = np.zeros_like(out)
    for k in range(m):
        others = np.delete(tau_nodes, k)
        basis = np.poly1d(others, r=True) / np.prod(tau_nodes[k] - others)
        out += basis(s)[:, None] * values[k]
        dout += basis.deriv()(s)[:, None] * values[k]
    return out, dout


@dataclass
class Collocation:
    intervals: int = 50
    scheme: str = "radau"
    degree: int = 3

    def key(self) -> tuple:
        return (self.intervals, self.scheme, self.degree if self.scheme == "radau" else 2)


@dataclass
class Mesh:
    """Node bookkeeping: phase, interval, and local times of every node and control point."""

    n_phases: int
    intervals: list[int]
    tau: np.ndarray  # local points in [0, 1] of one interval, 0 first
    scheme: str

    def __post_init__(self):
        nodes = []  # (phase, interval, local tau)
        for k, nk in enumerate(self.intervals):
            for i in range(nk):
                start = 0 if (k == 0 and i == 0) else 1
                for j in range(start, self.tau.size):
                    nodes.append((k, i, self.tau[j]))
        self.nodes = nodes
        self.n_nodes = len(nodes)
        # node index of interval (k, i)'s local point j
        self.index = {}
        pos = 0
        for k, nk in enumerate(self.intervals):
            for i in range(nk):
                first = 0 if (k == 0 and i == 0) else None
                for j in range(self.tau.size):
                    if j == 0 and first is None:
                        self.index[(k, i, 0)] = pos - 1
                        continue
                    self.index[(k, i, j)] = pos
                    pos += 1
        # control points as (phase, node); HS has one at every node of a phase, so a phase
        # boundary node carries two (the law's acceleration may jump there)
        if self.scheme == "radau":
            self.controls = [(k, self.index[(k, i, j)]) for k, nk in enumerate(self.intervals)
                             for i in range(nk) for j in range(1, self.tau.size)]
        else:
            self.controls = [(k, self.index[(k, i, j)]) for k, nk in enumerate(self.intervals)
                             for i in range(nk) for j in range(self.tau.size)
                             if not (j == 0 and i > 0)]
        self.control_nodes = [node for _, node in self.controls]
        self.control_pos = {kn: c for c, kn in enumerate(self.controls)}
        self.n_controls = len(self.control_nodes)

    def node_times(self, durations) -> np.ndarray:
        """Absolute times (K,) of the nodes for numeric phase durations."""
        starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
        return np.array([starts[k] + durations[k] * (i + s) / self.intervals[k]
                         for k, i, s in self.nodes])


class Layout:
    """Named slices of the decision vector (opty's parse_free/fill_free)."""

    def __init__(self):
        self.slices, self.shapes, self.size = {}, {}, 0

    def add(self, name, rows, cols=1):
        self.slices[name] = slice(self.size, self.size + rows * cols)
        self.shapes[name] = (rows, cols)
        self.size += rows * cols

    def unpack(self, w):
        """dict name -> array (rows, cols) (row-major), for numpy or CasADi vectors."""
        out = {}
        for name, sl in self.slices.items():
            rows, cols = self.shapes[name]
            part = w[sl]
            if isinstance(part, np.ndarray):
                out[name] = part.reshape(rows, cols)
            else:
                out[name] = ca.reshape(part, cols, rows).T
        return out

    def pack(self, values: dict) -> np.ndarray:
        w = np.zeros(self.size)
        for name, sl in self.slices.items():
            w[sl] = np.asarray(values[name], dtype=float).reshape(-1)
        return w


@dataclass
class OcpResult:
    success: bool
    status: str
    cycle_time: float
    durations: np.ndarray
    node_times: np.ndarray
    q: np.ndarray  # (K, n)
    qd: np.ndarray
    qdd_controls: np.ndarray  # (C, n)
    tau_controls: np.ndarray  # (C, n)
    control_times: np.ndarray
    iterations: int
    solve_time: float
    setup_time: float
    law_acceleration: np.ndarray | None
    trajectory: Trajectory = field(repr=False)
    stats: dict = field(default_factory=dict, repr=False)
    #: the NLP point IPOPT returned (primal and dual), for a warm start of a neighbour
    point: SolutionPoint | None = field(default=None, repr=False)
    #: the gripper law's states as solved (physical): "z", "zd" at the nodes, "zdd" at the
    #: controls (path law), "A" (accel_decel); None where the law has none or not known
    law_nodes: dict | None = field(default=None, repr=False)


@dataclass
class SolutionPoint:
    """A solution of one ``TranscribedProblem`` as IPOPT returned it: the scaled primal ``x``,
    the bound and constraint multipliers, and the parameters ``par`` (with ``t_ref``) it was
    scaled by. ``TranscribedProblem.warm_start_point`` turns it into the start of another case
    of the same structure (re-scaled to that case's t_ref and parameters)."""

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    par: np.ndarray
    t_ref: float


class TranscribedProblem:
    """The NLP of one structure; ``solve(problem, guess)`` plugs in a problem's numbers."""

    def __init__(self, problem: MinTimeProblem, method: Collocation, solver: dict, *,
                 build_solver: bool = True):
        """Build the NLP of ``problem``'s structure: the constraint groups in the order of the
        module docstring (defects, efforts and torque-speed, jerk, the law, the initial
        velocity, the kept orientation); boundary conditions and limits are bounds
        (``bounds``), set per job. ``build_solver=False``: the symbols and rows only (a phase
        of a cycle, ``ocp.problem.cycle``)."""
        t0 = time.perf_counter()
        self._structure(problem, method, solver)
        cols = self._symbols(problem.robot)
        self._rows: list = []
        self._row_scales: list = []
        self.calls = PointCalls()  # the point functions' calls, for the block derivatives
        self._defects(cols)
        self._efforts(problem, cols)
        self._jerk(problem, cols)
        law = self._law_functions(problem.robot)
        self._law_rows(cols, law)
        self._initial_velocity(cols, law)
        self._orientation(cols, law)
        self._assemble(cols)
        self.cols = cols
        self.compiled = False
        if build_solver:
            self._make_solver(cols, solver)
        self.setup_time = time.perf_counter() - t0
        log.info("built NLP: %d variables, %d constraints in %.2f s", self.layout.size,
                 self.ng, self.setup_time)

    # ----- the structure: mesh, law states, decision vector -------------------------------
    def _structure(self, problem: MinTimeProblem, method: Collocation, solver: dict) -> None:
        self.method = method
        self.structure = problem.structure_key()
        self.solver_opts = dict(solver)
        n = self.n = problem.robot.n_dof
        self.n_phases = problem.n_phases
        nint = method.intervals
        self.intervals = [nint // 2, nint - nint // 2] if self.n_phases == 2 else [nint]
        if method.scheme == "radau":
            tau, self.dmat = radau_matrices(method.degree)
        else:
            tau, self.dmat = np.array([0.0, 0.5, 1.0]), None
        self.tau = tau
        self.mesh = mesh = Mesh(self.n_phases, self.intervals, tau, method.scheme)
        self.law = problem.law
        self.target_joints = problem.q_target is not None
        self.keep_orientation = problem.keep_orientation
        self.v0_nonzero = bool(np.any(problem.v0 != 0))
        self.start_moving, self.end_moving = problem.start_moving, problem.end_moving
        self.end_tolerance = problem.end_tolerance > 0  # a via passed within a distance
        self.ts_mask = problem.torque_speed_slope > 0
        # law states z (appended to q): sigma in [0, 1] along the segment (path, accel_decel),
        # the law's own gripper point (constant_acceleration), none (free)
        self.nz = {"free": 0, "path": 1, "accel_decel": 1, "constant_acceleration": 3}[self.law]
        m = self.m = n + self.nz
        lay = self.layout = Layout()
        lay.add("T", self.n_phases)
        lay.add("X", mesh.n_nodes, 2 * m)
        lay.add("U", mesh.n_controls, n)
        if self.law == "path":
            lay.add("UZ", mesh.n_controls, 1)
        elif self.law == "accel_decel":
            lay.add("A", self.n_phases)
        elif self.law == "constant_acceleration":
            lay.add("w", 3)
        self.par = parameter_layout(n, m)

    def _symbols(self, robot) -> SimpleNamespace:
        """The decision vector w and parameters p, and the node columns every group works on:
        Y (m, K) = [q; z] at the nodes, Yd its velocities, Ydd (m, C) the accelerations at the
        control points. The constraints are a few mapped SX functions of one interval / control
        point / node, so the MX graph is small, derivatives are generated per point (fast
        set-up) and the NLP serializes small."""
        n, m, mesh, lay = self.n, self.m, self.mesh, self.layout
        w = ca.MX.sym("w", lay.size)
        p = ca.MX.sym("p", self.par.size)
        pv = self.par.unpack(p)
        col = ca.vec  # (rows, 1) -> column
        K, C = mesh.n_nodes, mesh.n_controls
        c = SimpleNamespace(w=w, p=p, pv=pv, v=lay.unpack(w), theta=ca.vec(pv["theta"]),
                            p0=col(pv["p0"]), pT=col(pv["pT"]), v0=col(pv["v0"]),
                            t_ref=pv["T_ref"][0], l_ref=pv["L_ref"][0], K=K, C=C,
                            v_refc=col(pv["v_ref"]), a_refc=col(pv["a_ref"]),
                            tau_refc=col(pv["tau_ref"]), fns=robot.parametric_functions)
        XT = ca.reshape(w[lay.slices["X"]], 2 * m, K)
        UT = ca.reshape(w[lay.slices["U"]], n, C)
        c.t_hat = w[lay.slices["T"]]
        c.Y = XT[0:m, :]
        c.Yd = XT[m:2 * m, :] * c.v_refc
        c.Qdd = UT * c.a_refc[0:n]
        zdd = self._law_accelerations(w, c)
        c.Ydd = c.Qdd if zdd is None else ca.vertcat(c.Qdd, zdd)
        self._interval_indices(c)
        return c

    def _law_accelerations(self, w, c):
        """(nz, C) accelerations of the law states at the control points (None: free)."""
        lay, n, C = self.layout, self.n, c.C
        if self.law == "path":
            return ca.reshape(w[lay.slices["UZ"]], 1, C) * c.a_refc[n]
        if self.law == "accel_decel":
            ctrl_phase = np.array([k for k, _ in self.mesh.controls])
            sel = np.zeros((self.n_phases, C))
            sel[ctrl_phase, np.arange(C)] = 1.0
            return ca.mtimes(w[lay.slices["A"]].T, ca.DM(sel)) * c.a_refc[n]
        if self.law == "constant_acceleration":
            return ca.repmat(w[lay.slices["w"]], 1, C)
        return None

    def _interval_indices(self, c) -> None:
        """Per interval: its node and control columns, and its step h (1, N) = T_k / N_k."""
        mesh, npts = self.mesh, self.tau.size
        node_idx, ctrl_idx, h_sel = [], [], []
        for k, nk in enumerate(self.intervals):
            for i in range(nk):
                ids = [mesh.index[(k, i, j)] for j in range(npts)]
                node_idx.extend(ids)
                cids = ids if self.method.scheme != "radau" else ids[1:]
                ctrl_idx.extend(mesh.control_pos[(k, cc)] for cc in cids)
                row = np.zeros(self.n_phases)
                row[k] = 1.0 / nk
                h_sel.append(row)
        c.node_idx, c.ctrl_idx, c.n_int = node_idx, ctrl_idx, len(h_sel)
        c.h_row = ca.mtimes((c.t_hat * c.t_ref).T, ca.DM(np.array(h_sel).T))

    def _add(self, expr, kind: str, scale=None) -> None:
        """A group of constraint rows of one kind (``_ROW_BOUNDS``). ``scale`` (an expression
        of the parameters p only, one entry per row of ``vec(expr)``, default 1): the row is a
        physical quantity times ``scale``. Only warm starts use it (``warm_start_point``: a
        neighbour's multipliers re-scaled to this case's parameters); the NLP does not."""
        size = expr.numel()
        if scale is None:
            scale = ca.DM.ones(size)
        scale = ca.vec(scale)
        if scale.numel() != size:
            raise ValueError(f"row scale of {scale.numel()} entries for {size} rows")
        self._rows.append((ca.vec(expr), (kind, size)))
        self._row_scales.append(scale)

    # ----- the constraint groups -----------------------------------------------------------
    def _defects(self, c) -> None:
        """Collocation defects (q and z alike), one mapped function per interval."""
        m, npts, radau = self.m, self.tau.size, self.method.scheme == "radau"
        yb, ydb = ca.SX.sym("y", m, npts), ca.SX.sym("yd", m, npts)
        nu = npts - 1 if radau else npts
        ub, hs_, vr_, ar_ = ca.SX.sym("u", m, nu), ca.SX.sym("h"), ca.SX.sym("vr", m), \
            ca.SX.sym("ar", m)
        if radau:
            dm = ca.DM(self.dmat.T)  # (d+1, d)
            dq = ca.mtimes(yb, dm) / hs_
            dqd = ca.mtimes(ydb, dm) / hs_
            dfx = ca.vertcat(ca.vec((dq - ydb[:, 1:]) / ca.repmat(vr_, 1, nu)),
                             ca.vec((dqd - ub) / ca.repmat(ar_, 1, nu)))
        else:  # Hermite-Simpson, separated form; points 0, mid, 1
            q0_, qm_, q1_ = yb[:, 0], yb[:, 1], yb[:, 2]
            v0_, vm_, v1_ = ydb[:, 0], ydb[:, 1], ydb[:, 2]
            a0_, am_, a1_ = ub[:, 0], ub[:, 1], ub[:, 2]
            dfx = ca.vertcat(
                (qm_ - 0.5 * (q0_ + q1_) - hs_ / 8 * (v0_ - v1_)) / (hs_ * vr_),
                (q1_ - q0_ - hs_ / 6 * (v0_ + 4 * vm_ + v1_)) / (hs_ * vr_),
                (vm_ - 0.5 * (v0_ + v1_) - hs_ / 8 * (a0_ - a1_)) / (hs_ * ar_),
                (v1_ - v0_ - hs_ / 6 * (a0_ + 4 * am_ + a1_)) / (hs_ * ar_))
        defect_fn = ca.Function("defects", [yb, ydb, ub, hs_, vr_, ar_], [dfx])
        ivr, iar = 1 / c.v_refc, 1 / c.a_refc  # per interval (h is physical, not a scale)
        one = ca.vertcat(ca.repmat(ivr, nu, 1), ca.repmat(iar, nu, 1)) if radau else \
            ca.vertcat(ivr, ivr, iar, iar)
        self._add(self.calls(defect_fn, c.n_int, c.Y[:, c.node_idx], c.Yd[:, c.node_idx],
                             c.Ydd[:, c.ctrl_idx], c.h_row, c.v_refc, c.a_refc)[0],
                  "eq", ca.repmat(one, c.n_int, 1))

    def _efforts(self, problem: MinTimeProblem, c) -> None:
        """Efforts at the control points (bounded +-1 after scaling by the effort limit), and
        the four torque-speed rows of the joints with ``effort_at_max_velocity``."""
        n, cn = self.n, self.mesh.control_nodes
        qc, qdc = c.Y[0:n, cn], c.Yd[0:n, cn]
        tau_c = self.calls(c.fns["inverse_dynamics"], c.C, qc, qdc, c.Qdd, c.theta)[0]  # (n, C)
        self._add(tau_c / c.tau_refc, "effort", ca.repmat(1 / c.tau_refc, c.C, 1))
        if np.any(self.ts_mask):
            k_ts = ca.vec(c.pv["ts_k"])
            idx = np.flatnonzero(self.ts_mask).tolist()
            for s1 in (1, -1):
                for s2 in (1, -1):
                    self._add((s1 * tau_c[idx, :] + s2 * qdc[idx, :] * k_ts[idx])
                              / c.tau_refc[idx], "ts", ca.repmat(1 / c.tau_refc[idx], c.C, 1))

    def _jerk(self, problem: MinTimeProblem, c) -> None:
        """Jerk limits (HS: the acceleration is quadratic per interval, its derivative linear,
        so bounding it at both ends bounds it everywhere)."""
        self.jerk_mask = problem.jerk_mask if self.method.scheme != "radau" else \
            np.zeros(self.n, bool)
        if not np.any(self.jerk_mask):
            return
        jidx = np.flatnonzero(self.jerk_mask).tolist()
        nj = len(jidx)
        aj, hj = ca.SX.sym("a", nj, 3), ca.SX.sym("h")
        jl, arj = ca.SX.sym("J", nj), ca.SX.sym("ar", nj)
        c0 = -3 * aj[:, 0] + 4 * aj[:, 1] - aj[:, 2]  # h * jerk at the interval start
        c1 = aj[:, 0] - 4 * aj[:, 1] + 3 * aj[:, 2]  # h * jerk at its end
        jerk_fn = ca.Function("jerk", [aj, hj, jl, arj],
                              [ca.vertcat((c0 - jl * hj) / arj, (c1 - jl * hj) / arj),
                               ca.vertcat((c0 + jl * hj) / arj, (c1 + jl * hj) / arj)])
        jl_p = ca.vec(c.pv["j_lim"])[jidx]
        up, lo_ = self.calls(jerk_fn, c.n_int, c.Qdd[jidx, c.ctrl_idx], c.h_row, jl_p,
                             c.a_refc[jidx])
        iarj = 1 / c.a_refc[jidx]
        per = ca.repmat(ca.vertcat(iarj, iarj), c.n_int, 1)
        self._add(up, "le0", per)
        self._add(lo_, "ge0", per)

    # ----- the law on the tool point --------------------------------------------------------
    # Hermite-Simpson: the law's position and velocity at the interval ends only; the
    # midpoint state is the cubic Hermite midpoint of the ends, so it follows the law to
    # O(h^4). Imposing the position at HS midpoints as well ties each interval's joint
    # accelerations to sigma's second differences through an undamped recurrence: they
    # zig-zag, and the torque peaks make T several per cent too long (tests/problem/test_ocp.py).
    # Radau (degree d): the law's position at the interval end and its velocity
    # (J qd = law velocity) at the collocation points 2..d (the end included), d rows per
    # interval. With qd = q' at the collocation points, the Radau quadrature (exact to
    # degree 2d - 2) makes the one velocity not imposed follow to O(h^(2d-1)), so qd
    # interpolates the law's velocity at all d + 1 points and the accelerations at the
    # control points (where the efforts are bounded) are O(h^d). The former index-3 form
    # (position at every node) left the accelerations at O(h^(d-1)), zig-zagging from
    # interval to interval: paper path law T 1.7 % / 0.9 % too long at 20 / 40 intervals,
    # accel_decel did not converge, and a non-redundant arm got one row per task direction
    # too many (the last node's velocity, already zero by bounds). Measured alternatives
    # (results/bench/radau.md): velocity at every collocation point without positions
    # (positions drift; Error_In_Step_Computation on the paper constant_acceleration job at
    # 40 intervals), position at the end + velocity at the d - 1 interior points (needs a
    # special last interval; Solved_To_Acceptable_Level on paper accel_decel), position +
    # velocity at the end + acceleration rows inside (larger residual); all gave this T.
    def _law_functions(self, robot) -> SimpleNamespace:
        """The tool point's symbolic pose, velocity and body angular velocity, the directions
        it can move in (``motion_basis``), and the nodes that carry law rows."""
        n = self.n
        q_sym, qd_sym = ca.SX.sym("q", n), ca.SX.sym("qd", n)
        pose = tool_pose(robot.geometry, q_sym)
        basis = motion_basis(robot)  # (3, r): the directions the tool can move in at all
        self.law_rank = basis.shape[1]
        p_sym, r_sym = pose[0:3, 3], pose[0:3, 0:3]
        self.pose_fn = ca.Function("pose", [q_sym], [p_sym, ca.vec(r_sym)])
        rdot = ca.reshape(ca.jtimes(ca.vec(r_sym), q_sym, qd_sym), 3, 3)
        law = SimpleNamespace(q=q_sym, qd=qd_sym, p=p_sym, r=r_sym, bt=ca.DM(basis.T),
                              v=ca.jtimes(p_sym, q_sym, qd_sym),
                              wmat=ca.mtimes(r_sym.T, rdot))  # skew: the body angular velocity
        self.law_nodes, self.vel_nodes = self._law_node_lists()
        return law

    def _law_node_lists(self) -> tuple[list[int], list[int]]:
        mesh, last = self.mesh, self.mesh.n_nodes - 1
        # qd(T) = 0 by bounds (constant_acceleration and a via end moving)
        rest_end = self.law != "constant_acceleration" and not self.end_moving
        if self.method.scheme != "radau":
            ends = [i for i in range(1, mesh.n_nodes) if mesh.nodes[i][2] == 1.0]
            law_nodes = [i for i in ends if not (self.target_joints and i == last)]
            # velocity rows at the HS interval ends; the last one only where the end is not
            # at rest by bounds (constant_acceleration ends moving)
            vel_nodes = [i for i in ends if i != last or not rest_end]
        else:
            law_nodes, vel_nodes = radau_law_nodes(mesh, rest_end, self.target_joints)
        if self.start_moving and self.law != "free":
            vel_nodes = [0] + vel_nodes  # after a via: the start velocity follows the law too
        if self.law == "free":
            law_nodes = [last] if not self.target_joints else []
        if self.end_tolerance:
            law_nodes = [i for i in law_nodes if i != last]  # an inequality (_law_rows)
        return law_nodes, vel_nodes

    def _law_rows(self, c, law) -> None:
        """The law's position rows (law_nodes) and velocity rows (vel_nodes), projected on the
        directions the tool can move in."""
        n, nz = self.n, self.nz
        zs, zds = ca.SX.sym("z", nz), ca.SX.sym("zd", nz)
        a_s, b_s, lr, vs = ca.SX.sym("a", 3), ca.SX.sym("b", 3), ca.SX.sym("lr"), ca.SX.sym("vs")
        # the law's point: a + b z (segment laws), z (constant_acceleration), b (free: target)
        if self.law in ("path", "accel_decel"):
            where, speed = a_s + b_s * zs, b_s * zds
        elif self.law == "constant_acceleration":
            where, speed = zs, zds
        else:
            where, speed = b_s, ca.DM.zeros(3)
        law_fn = ca.Function("law", [law.q, law.qd, zs, zds, a_s, b_s, lr, vs],
                             [ca.mtimes(law.bt, law.p - where) / lr,
                              ca.mtimes(law.bt, law.v - speed) / vs])
        v_scale = c.l_ref / c.t_ref
        ab = (c.p0, c.pT - c.p0) if self.law in ("path", "accel_decel") else (c.p0, c.pT)
        Y, Yd = c.Y, c.Yd
        terms, scales = [], []
        if self.law_nodes:
            ln = self.law_nodes
            terms.append(self.calls(law_fn, len(ln), Y[0:n, ln], Yd[0:n, ln], Y[n:, ln],
                                    Yd[n:, ln], ab[0], ab[1], c.l_ref, v_scale)[0])
            scales.append(ca.repmat(1 / c.l_ref, terms[-1].numel(), 1))
        if self.vel_nodes and self.law != "free":
            vn = self.vel_nodes
            terms.append(self.calls(law_fn, len(vn), Y[0:n, vn], Yd[0:n, vn], Y[n:, vn],
                                    Yd[n:, vn], ab[0], ab[1], c.l_ref, v_scale)[1])
            scales.append(ca.repmat(1 / v_scale, terms[-1].numel(), 1))
        if terms:
            self._add(ca.vertcat(*[ca.vec(t) for t in terms]), "eq", ca.vertcat(*scales))
        if self.end_tolerance:  # |p(T) - target|^2 <= tol^2, scaled
            gap = law.p - b_s
            # in units of max(tol, 1 mm)^2: a sub-millimetre ball's own units made the row's
            # gradient ~2 J / tol at its edge (bit for bit the same form from 1 mm up)
            unit = ca.fmax(lr, TOL_UNIT)
            tol_fn = ca.Function("tol", [law.q, b_s, lr],
                                 [ca.sumsqr(gap) / unit**2 - lr**2 / unit**2])
            self._add(self.calls(tol_fn, 1, Y[0:n, -1], c.pT, c.pv["tol"][0])[0], "le0",
                      1 / ca.fmax(c.pv["tol"][0], TOL_UNIT) ** 2)

    def _initial_velocity(self, c, law) -> None:
        """constant_acceleration from a moving start: the tool's velocity at t = 0 is v0."""
        if not (self.law == "constant_acceleration" and self.v0_nonzero):
            return
        n = self.n
        v0_fn = ca.Function("v0", [law.q, law.qd], [ca.mtimes(law.bt, law.v)])
        v0_ref = ca.fmax(ca.norm_2(c.v0), 1e-3)
        v0_tool = self.calls(v0_fn, 1, c.Y[0:n, 0], c.Yd[0:n, 0])[0]
        self._add((v0_tool - ca.mtimes(law.bt, c.v0)) / v0_ref, "eq",
                  ca.repmat(1 / v0_ref, self.law_rank, 1))

    def _orientation(self, c, law) -> None:
        """orientation: keep: the tool rotation stays R0 (at the law's nodes; the free law at
        every HS interval end) and its angular velocity zero (at the velocity nodes)."""
        if not self.keep_orientation:
            return
        n, mesh, K = self.n, self.mesh, c.K
        last, hs = K - 1, self.method.scheme != "radau"
        r0s = ca.SX.sym("R0", 3, 3)
        mm = ca.mtimes(r0s.T, law.r)
        wm = law.wmat
        ori_fn = ca.Function("ori", [law.q, law.qd, r0s],
                             [ca.vertcat(mm[2, 1] - mm[1, 2], mm[0, 2] - mm[2, 0],
                                         mm[1, 0] - mm[0, 1]),
                              ca.vertcat(wm[2, 1], wm[0, 2], wm[1, 0])])
        r0 = ca.reshape(ca.vec(c.pv["R0"]), 3, 3)
        on = [i for i in self.law_nodes if i != 0] if self.law != "free" else \
            [i for i in range(1, K) if not hs or mesh.nodes[i][2] == 1.0]
        if self.law == "free" and self.target_joints:
            on = [i for i in on if i != last]
        terms = []
        Y, Yd = c.Y, c.Yd
        if on:
            terms.append(ca.vec(self.calls(ori_fn, len(on), Y[0:n, on], Yd[0:n, on], r0)[0]))
        von = self.vel_nodes if self.law != "free" else \
            [i for i in range(1, K) if hs and mesh.nodes[i][2] == 1.0 and i != last]
        if von:
            terms.append(ca.vec(self.calls(ori_fn, len(von), Y[0:n, von], Yd[0:n, von],
                                           r0)[1]))
        if terms:
            self._add(ca.vertcat(*terms), "eq")

    # ----- the NLP and its solver -----------------------------------------------------------
    def _assemble(self, c) -> None:
        """The rows, and the objective's parts: minimum time; a tiny acceleration regulariser
        makes the joints the law leaves free (and the timing of inactive stretches) unique
        without moving T measurably."""
        self.g = ca.vertcat(*[expr for expr, _ in self._rows])
        self.g_kinds = [kind for _, kind in self._rows]
        self.ng = self.g.numel()
        # per row: the factor that makes it from a physical quantity (``_add``); warm starts
        self.row_scale_fn = ca.Function("row_scale", [c.p], [ca.vertcat(*self._row_scales)])
        U = c.v["U"]
        self.regulariser = REGULARISATION * ca.sumsqr(U) / U.numel()
        self.objective = ca.sum1(c.v["T"]) + self.regulariser  # (the solver's and derivatives')

    @property
    def jerk_limited(self) -> bool:
        return bool(np.any(self.jerk_mask))

    def _make_solver(self, c, solver: dict) -> None:
        nlp = {"x": c.w, "p": c.p, "f": self.objective, "g": self.g}
        opts = {"print_time": False}
        if solver.get("name", "ipopt") != "ipopt":
            opts.update({"fatrop.print_level": int(solver.get("print_level", 0)),
                         "structure_detection": "auto",
                         "expand": bool(solver.get("expand", EXPAND))})
            self.solver = ca.nlpsol("mintime", "fatrop", nlp, opts)
            return
        opts.update({
            "ipopt.print_level": int(solver.get("print_level", 0)),
            "ipopt.tol": float(solver.get("tol", 1e-8)),
            "ipopt.max_iter": int(solver.get("max_iter", 3000)),
            "ipopt.max_cpu_time": float(solver.get("max_cpu_time", 300.0)),
            "ipopt.mu_strategy": "adaptive",
            "ipopt.max_resto_iter": RESTO_MAX_ITER,
            "ipopt.sb": "yes",
            "ipopt.linear_solver": "mumps",
            "expand": bool(solver.get("expand", EXPAND)),
        })
        self.codegen = codegen_mode(solver)
        self._blocks = bool(solver.get("block_derivatives", BLOCK_DERIVATIVES))
        self._derivatives = None
        lib = self._library(nlp) if self.codegen != "off" else None
        if lib is not None:
            opts.pop("expand")
            self.solver = ca.nlpsol("mintime", "ipopt", str(lib), opts)
        else:
            if not opts["expand"]:
                opts.update(self.derivatives())
            self.solver = ca.nlpsol("mintime", "ipopt", nlp, opts)
        self.compiled = lib is not None
        # the warm-start solver (``warm_solver``) is built from the same NLP or library, with
        # the warm-start options, once per process when the first warm start asks for it
        self._warm_source = (str(lib) if lib is not None else nlp, opts)

    def derivatives(self) -> dict:
        """nlpsol's ``jac_g`` and ``hess_lag`` assembled from the point functions
        (``ocp.problem.derivatives``; built once), or {}: ``block_derivatives`` off, or the rows
        lack their form (CasADi's own derivatives then)."""
        if self._blocks and self._derivatives is None:
            c = self.cols
            self._derivatives = self.calls.derivatives(c.w, c.p, self.objective, self.g) or {}
        return self._derivatives or {}

    def _library(self, nlp):
        """The compiled NLP library for this structure, or None (build it in process).

        ``on``: compile now if it is not cached (None, with a warning, without a C compiler).
        ``auto``: use the cached library if there is one; else start its compilation in a
        background process (``models.codegen.compile_nlp_in_background``) for the next process
        and ``transcribe`` of this structure, and return None."""
        from models import codegen
        from models.errors import ModelError

        self.oracle = codegen.nlp_oracle(nlp)
        # the library's derivatives are the block ones (its Hessian compiles in a fifth of the
        # time); the key says so, and the lookup does not need to build them
        self.variant = codegen.BLOCK_DERIVATIVES if self._blocks else ""
        if self.codegen == "on":
            lib = codegen.load_nlp_library(self.oracle, variant=self.variant)
            if lib is not None:  # (compile_nlp would say so too, after the derivatives)
                codegen.STATS["cache_hits"] += 1
                return lib
            try:
                return codegen.compile_nlp(self.oracle, derivatives=self.derivatives(),
                                           variant=self.variant)
            except ModelError as err:
                log.warning("%s; using the interpreted NLP", err)
                return None
        # reliability (issue 15): verified (size, sha256, key) and trial-loaded, else quarantined
        lib = codegen.load_nlp_library(self.oracle, variant=self.variant)
        if lib is None:
            codegen.compile_nlp_in_background(self.oracle, derivatives=self.derivatives(),
                                              variant=self.variant)
        else:
            codegen.STATS["cache_hits"] += 1
        return lib

    def library_ready(self) -> bool:
        """True when this interpreted NLP's compiled library has appeared in the cache since
        (``auto``): ``transcribe`` then swaps to it."""
        from models import codegen

        return (getattr(self, "codegen", "off") == "auto" and not self.compiled
                and codegen.nlp_library(self.oracle, variant=self.variant) is not None)

    # ----- numbers of one problem --------------------------------------------------------
    def parameters(self, problem: MinTimeProblem, t_ref: float) -> np.ndarray:
        robot = problem.robot
        p0, pT = problem.p_start, problem.p_target
        length = float(np.linalg.norm(pT - p0))
        r0 = robot.forward_kinematics(problem.q_start)[0:3, 0:3]
        vals = {
            "theta": robot.theta, "p0": p0, "pT": pT, "v0": problem.v0, "R0": r0.T.ravel(),
            "T_ref": t_ref, "v_ref": self.v_ref(problem, t_ref),
            "a_ref": self.a_ref(problem, t_ref), "tau_ref": problem.effort_limit,
            "L_ref": max(length, 0.05), "ts_k": problem.torque_speed_slope,
            "j_lim": OCP_JERK_MARGIN * np.where(np.isfinite(robot.limits.jerk),
                                                robot.limits.jerk, 1.0),
            "tol": max(problem.end_tolerance, 1e-9),
        }
        return self.par.pack(vals)

    def _law_scales(self, problem, t_ref):
        if self.law in ("path", "accel_decel"):
            return np.array([2.0 / t_ref]), np.array([4.0 / t_ref**2])
        if self.law == "constant_acceleration":
            length = max(float(np.linalg.norm(problem.p_target - problem.p_start)), 0.05)
            vz = max(2 * length / t_ref, float(np.linalg.norm(problem.v0)))
            return np.full(3, vz), np.full(3, 2 * length / t_ref**2)
        return np.zeros(0), np.zeros(0)

    def v_ref(self, problem, t_ref):
        return np.concatenate([problem.velocity_limit, self._law_scales(problem, t_ref)[0]])

    def a_ref(self, problem, t_ref):
        acc = problem.robot.limits.acceleration
        qa = np.where(np.isfinite(acc), acc, 5.0 * problem.velocity_limit)
        return np.concatenate([qa, self._law_scales(problem, t_ref)[1]])

    def bounds(self, problem: MinTimeProblem, t_ref: float):
        n, m, nz, mesh, lay = self.n, self.m, self.nz, self.mesh, self.layout
        lim = problem.robot.limits
        big = 1e20
        lb = {"T": np.full(self.n_phases, MIN_PHASE_S / t_ref)}
        ub = {"T": np.full(self.n_phases, phase_upper(t_ref) / t_ref)}
        zl, zu = np.full(nz, -big), np.full(nz, big)
        xl = np.tile(np.concatenate([lim.position_lower, zl, -np.ones(n), zl]), (mesh.n_nodes, 1))
        xu = np.tile(np.concatenate([lim.position_upper, zu, np.ones(n), zu]), (mesh.n_nodes, 1))
        if not problem.start_linked:  # a cycle's later move starts where the last ended
            xl[0, :n] = xu[0, :n] = problem.q_start
        if not (self.v0_nonzero or self.start_moving):
            xl[0, m:m + n] = xu[0, m:m + n] = 0.0
        if self.law != "constant_acceleration" and not self.end_moving:
            xl[-1, m:m + n] = xu[-1, m:m + n] = 0.0
        if self.target_joints:
            xl[-1, :n] = xu[-1, :n] = problem.q_target
        if self.law in ("path", "accel_decel"):
            xl[0, n] = xu[0, n] = 0.0
            xl[-1, n] = xu[-1, n] = 1.0
            if not self.start_moving:
                xl[0, m + n] = xu[0, m + n] = 0.0
            if not self.end_moving:
                xl[-1, m + n] = xu[-1, m + n] = 0.0
        elif self.law == "constant_acceleration":
            vz = self._law_scales(problem, t_ref)[0]
            xl[0, n:m] = xu[0, n:m] = problem.p_start
            xl[-1, n:m] = xu[-1, n:m] = problem.p_target
            xl[0, m + n:] = xu[0, m + n:] = problem.v0 / vz
        lb["X"], ub["X"] = xl, xu
        acc = lim.acceleration * getattr(problem, "acceleration_scale", 1.0)
        aq = self.a_ref(problem, t_ref)[:n]
        ulim = np.where(np.isfinite(acc), acc / aq, big)
        lb["U"] = np.tile(-ulim, (mesh.n_controls, 1))
        ub["U"] = np.tile(ulim, (mesh.n_controls, 1))
        jm = getattr(self, "jerk_mask", np.zeros(n, bool))
        if np.any(jm):  # a jerk-limited motion starts and ends (at rest) with zero acceleration
            ends = [c for c, moving in ((0, self.start_moving),
                                        (mesh.n_controls - 1, self.end_moving)) if not moving]
            for c in ends:
                lb["U"][c, jm] = ub["U"][c, jm] = 0.0
        if self.law == "path":
            lb["UZ"], ub["UZ"] = np.full(mesh.n_controls, -big), np.full(mesh.n_controls, big)
        elif self.law == "accel_decel":
            lb["A"], ub["A"] = np.array([0.0, -big]), np.array([big, 0.0])
        elif self.law == "constant_acceleration":
            lb["w"], ub["w"] = np.full(3, -big), np.full(3, big)
        lbg, ubg = [], []
        for kind, size in self.g_kinds:
            lo_g, hi_g = row_bounds(kind, size)
            lbg.append(lo_g)
            ubg.append(hi_g)
        return lay.pack(lb), lay.pack(ub), np.concatenate(lbg), np.concatenate(ubg)

    def solve(self, problem: MinTimeProblem, guess: dict) -> OcpResult:
        """Solve for ``problem``'s numbers from ``guess`` (keys T (P,), q (K,n), qd, qdd (C,n))."""
        if problem.structure_key() != self.structure:
            raise ValueError("problem structure differs from the transcribed one")
        start = self.start_point(problem, guess)
        return self._run(self.solver, problem, start)

    def _run(self, solver, problem: MinTimeProblem, start: dict) -> OcpResult:
        """One IPOPT call from ``start`` (``start_point``; with ``lam_x0``/``lam_g0`` if it has
        them); the OcpResult with its ``point``."""
        kw = {k: start[k] for k in ("lbx", "ubx", "lbg", "ubg")}
        for k in ("lam_x0", "lam_g0"):
            if k in start:
                kw[k] = start[k]
        t0 = time.perf_counter()
        sol = solver(x0=start["w0"], p=start["par"], **kw)
        raise_if_interrupted(solver)  # (a Ctrl-C inside IPOPT is no failure to retry)
        solve_time = time.perf_counter() - t0
        x = np.array(sol["x"]).ravel()
        res = self.result(problem, x, start["t_ref"], solver.stats(), solve_time)
        res.point = SolutionPoint(x, np.array(sol["lam_x"]).ravel(),
                                  np.array(sol["lam_g"]).ravel(), np.asarray(start["par"]),
                                  float(start["t_ref"]))
        return res

    # ----- warm starts: from a solved neighbour of the same structure --------------------
    WARM_STARTS = True  # this transcription can start IPOPT from a neighbour's solution

    @property
    def warm_starts(self) -> bool:
        """True when ``solve_warm`` can run (IPOPT, built with its solver)."""
        return self.WARM_STARTS and getattr(self, "_warm_source", None) is not None

    def warm_solver(self):
        """IPOPT with the warm-start options (``WARM_OPTIONS``) on the same NLP or compiled
        library as ``self.solver``: built once (the first warm start), then reused. CasADi
        fixes nlpsol options at creation, hence a second Function."""
        if getattr(self, "_warm", None) is None:
            t0 = time.perf_counter()
            source, opts = self._warm_source
            self._warm = ca.nlpsol("mintime_warm", "ipopt", source, {**opts, **WARM_OPTIONS})
            self.warm_setup_time = time.perf_counter() - t0
            log.info("built the warm-start solver in %.2f s", self.warm_setup_time)
        return self._warm

    def variable_scales(self, par: np.ndarray) -> np.ndarray:
        """Per decision variable, the factor it was divided by (x_hat = x / scale)."""
        pv = self.par.unpack(np.asarray(par, float))
        t_ref = float(pv["T_ref"].ravel()[0])
        vref, aref = pv["v_ref"].ravel(), pv["a_ref"].ravel()
        n, m, mesh = self.n, self.m, self.mesh
        s = {"T": np.full(self.n_phases, t_ref),
             "X": np.tile(np.concatenate([np.ones(m), vref]), (mesh.n_nodes, 1)),
             "U": np.tile(aref[:n], (mesh.n_controls, 1))}
        if self.law == "path":
            s["UZ"] = np.full(mesh.n_controls, aref[n])
        elif self.law == "accel_decel":
            s["A"] = np.full(self.n_phases, aref[n])
        elif self.law == "constant_acceleration":
            s["w"] = np.ones(3)
        return self.layout.pack(s)

    def row_scales(self, par: np.ndarray) -> np.ndarray:
        return np.array(self.row_scale_fn(np.asarray(par, float))).ravel()

    def warm_start_point(self, problem: MinTimeProblem, point: SolutionPoint,
                         guess: dict) -> dict:
        """The start of a warm solve of ``problem`` from a neighbour's solution ``point``.

        The NLP and the primal start are the cold solve's (``start_point(problem, guess)``,
        the IK guess: t_ref, parameters, bounds and w0), so that both solve the same problem
        from the same joints; the neighbour gives its multipliers, re-scaled to this case's
        numbers: the objective is T / t_ref, row i is (physical) x s_i(p) (``row_scales``),
        variable j is (physical) / sigma_j(p) (``variable_scales``), so with
        r = t_ref_old / t_ref_new, lam_g_new = r lam_g_old s_old / s_new and
        lam_x_new = r lam_x_old sigma_new / sigma_old.

        Why not the neighbour's primal (and durations) too: on the workspace study it took
        fewer iterations but converged to another local optimum (up to 50 % longer T) in 13 to
        35 of 100 cases, the error carried on from neighbour to neighbour; from the IK joints
        with the neighbour's multipliers the optimum is the cold one in 96 (the 4 others
        shorter). results/bench/study.md. ValueError if the point is not of this structure."""
        sizes = (np.size(point.x), np.size(point.lam_x), np.size(point.lam_g),
                 np.size(point.par))
        if sizes != (self.layout.size, self.layout.size, self.ng, self.par.size):
            raise ValueError("the warm-start point is not of this NLP's structure")
        start = self.start_point(problem, guess)
        start["lam_x0"], start["lam_g0"] = self.rescaled_multipliers(
            point.lam_x, point.lam_g, point.par, start["par"], point.t_ref / start["t_ref"])
        return start

    def rescaled_multipliers(self, lam_x, lam_g, par_old, par_new, r: float):
        """Multipliers of this NLP at parameters ``par_old`` for the same NLP at ``par_new``,
        the objective's scale changed by ``r`` (``warm_start_point``): r lam_x sigma_new /
        sigma_old and r lam_g s_old / s_new; non-finite ratios give 0."""
        with np.errstate(divide="ignore", invalid="ignore"):
            gs = self.row_scales(par_old) / self.row_scales(par_new)
            xs = self.variable_scales(par_new) / self.variable_scales(par_old)
            lam_g = r * np.asarray(lam_g, float) * gs
            lam_x = r * np.asarray(lam_x, float) * xs
        return (np.nan_to_num(lam_x, nan=0.0, posinf=0.0, neginf=0.0),
                np.nan_to_num(lam_g, nan=0.0, posinf=0.0, neginf=0.0))

    def solve_warm(self, problem: MinTimeProblem, point: SolutionPoint,
                   guess: dict) -> OcpResult:
        """``solve`` from a neighbour's solution (``warm_start_point``) with the warm-start
        solver; the same NLP as ``solve(problem, guess)``."""
        if problem.structure_key() != self.structure:
            raise ValueError("problem structure differs from the transcribed one")
        if not self.warm_starts:
            raise ValueError("this transcription has no warm-start solver")
        start = self.warm_start_point(problem, point, guess)
        return self._run(self.warm_solver(), problem, start)

    def start_point(self, problem: MinTimeProblem, guess: dict) -> dict:
        """The numbers of one solve: t_ref, parameters, bounds (lbx, ubx, lbg, ubg) and the
        scaled start point w0 (clipped into the bounds)."""
        t_ref = float(np.sum(guess["T"]))
        par = self.parameters(problem, t_ref)
        lbx, ubx, lbg, ubg = self.bounds(problem, t_ref)
        w0 = self.scaled_start(problem, guess, t_ref, lbx, ubx)
        return {"t_ref": t_ref, "par": par, "lbx": lbx, "ubx": ubx, "lbg": lbg, "ubg": ubg,
                "w0": w0}

    def scaled_start(self, problem: MinTimeProblem, guess: dict, t_ref: float, lbx,
                     ubx) -> np.ndarray:
        """A guess (physical: T, q, qd, qdd and the law's states) scaled by ``t_ref`` and the
        problem's references, clipped into the bounds."""
        n = self.n
        vref, aref = self.v_ref(problem, t_ref), self.a_ref(problem, t_ref)
        z, zd = guess.get("z", np.zeros((self.mesh.n_nodes, 0))), guess.get(
            "zd", np.zeros((self.mesh.n_nodes, 0)))
        x0 = {"T": np.asarray(guess["T"]) / t_ref,
              "X": np.hstack([guess["q"], z, np.hstack([guess["qd"], zd]) / vref]),
              "U": guess["qdd"] / aref[:n]}
        if self.law == "path":
            x0["UZ"] = guess["zdd"] / aref[n:]
        elif self.law == "accel_decel":
            x0["A"] = np.asarray(guess["A"]) / aref[n]
        elif self.law == "constant_acceleration":
            x0["w"] = guess["w"]
        return np.clip(self.layout.pack(x0), lbx, ubx)

    def result(self, problem: MinTimeProblem, wopt: np.ndarray, t_ref: float, stats: dict,
               solve_time: float) -> OcpResult:
        """The OcpResult of this NLP's part ``wopt`` of a solution."""
        n, m = self.n, self.m
        vref, aref = self.v_ref(problem, t_ref), self.a_ref(problem, t_ref)
        v = self.layout.unpack(wopt)
        durations = v["T"].ravel() * t_ref
        q = v["X"][:, :n]
        qd = v["X"][:, m:m + n] * vref[:n]
        qdd = v["U"] * aref[:n]
        times = self.mesh.node_times(durations)
        ctimes = times[self.mesh.control_nodes]
        robot = problem.robot
        tau = robot.inverse_dynamics(q[self.mesh.control_nodes], qd[self.mesh.control_nodes], qdd)
        traj = self._trajectory(problem, durations, q, qd, qdd, times)
        status = str(stats.get("return_status", "unknown"))
        return OcpResult(
            success=bool(stats.get("success", False)), status=status,
            cycle_time=float(np.sum(durations)), durations=durations, node_times=times, q=q,
            qd=qd, qdd_controls=qdd, tau_controls=tau, control_times=ctimes,
            iterations=int(stats.get("iter_count", -1)), solve_time=solve_time,
            setup_time=self.setup_time,
            law_acceleration=v["w"].ravel() if "w" in v else None, trajectory=traj,
            stats={**{k: stats[k] for k in stats
                      if isinstance(stats[k], (int, float, str, bool))},
                   "compiled_nlp": self.compiled},
            law_nodes=self._law_nodes(v, vref, aref),
        )

    def _law_nodes(self, v: dict, vref, aref) -> dict | None:
        """The law's states of an unpacked solution ``v``, physical (``OcpResult.law_nodes``)."""
        n, m = self.n, self.m
        if m == n:
            return None
        out = {"z": v["X"][:, n:m].copy(), "zd": v["X"][:, m + n:] * vref[n:]}
        if "UZ" in v:
            out["zdd"] = v["UZ"] * aref[n:]
        if "A" in v:
            out["A"] = np.asarray(v["A"], float).ravel() * aref[n]
        return out

    # ----- dense reconstruction ----------------------------------------------------------
    def _trajectory(self, problem, durations, q, qd, qdd, times) -> Trajectory:
        mesh = self.mesh
        n = self.n
        starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
        intervals = mesh.intervals
        ctrl_pos = mesh.control_pos
        tau = mesh.tau
        bounds = []  # (t_start, h, node ids)
        for k, nk in enumerate(intervals):
            h = durations[k] / nk
            for i in range(nk):
                ids = [mesh.index[(k, i, j)] for j in range(tau.size)]
                bounds.append((starts[k] + i * h, h, ids, k))
        t_starts = np.array([b[0] for b in bounds])
        scheme = self.method.scheme
        if scheme != "radau":  # per-interval data: the vectorised, storable HS interpolant
            # (the acceleration is the quadratic through the interval's three controls;
            # velocity and position are its exact integrals from the interval's start state,
            # which is what the HS end conditions state: Simpson is exact here)
            pieces = QuarticPieces(
                t_starts, np.array([b[1] for b in bounds]),
                np.array([q[b[2][0]] for b in bounds]), np.array([qd[b[2][0]] for b in bounds]),
                np.array([qdd[[ctrl_pos[(b[3], c)] for c in b[2]]] for b in bounds]))
            q_s, qd_s, qdd_s = pieces(times)
            eff = problem.robot.inverse_dynamics(q_s, qd_s, qdd_s)
            return Trajectory(times, q, qd, qdd_s, eff, label="ocp", interpolant=pieces)

        def interp(t):
            t = np.atleast_1d(np.asarray(t, dtype=float))
            which = np.clip(np.searchsorted(t_starts, t, side="right") - 1, 0, len(bounds) - 1)
            out_q = np.zeros((t.size, n))
            out_qd = np.zeros((t.size, n))
            out_qdd = np.zeros((t.size, n))
            for b in np.unique(which):
                sel = which == b
                ts, h, ids, _ = bounds[b]
                s = np.clip((t[sel] - ts) / h, 0.0, 1.0)
                qv, _ = lagrange_eval(tau, q[ids], s)
                qdv, dqd = lagrange_eval(tau, qd[ids], s)
                out_q[sel], out_qd[sel], out_qdd[sel] = qv, qdv, dqd / h
            return out_q, out_qd, out_qdd

        q_s, qd_s, qdd_s = interp(times)
        eff = problem.robot.inverse_dynamics(q_s, qd_s, qdd_s)
        return Trajectory(times, q, qd, qdd_s, eff, label="ocp", interpolant=interp)


def radau_law_nodes(mesh: Mesh, rest_end: bool, target_joints: bool):
    """(position nodes, velocity nodes) of the Radau law rows: the law's position at every
    interval end and its velocity at the interval's last d - 1 collocation points (all but the
    first), i.e. d rows per interval and task direction; rows the bounds already give are
    dropped (the last position if the target is given in joints, the last velocity if the end
    is at rest), as for Hermite-Simpson. See the law section of ``TranscribedProblem``."""
    d = mesh.tau.size - 1
    ivals = [(k, i) for k, nk in enumerate(mesh.intervals) for i in range(nk)]
    pos = [mesh.index[(k, i, d)] for k, i in ivals]
    vel = [mesh.index[(k, i, j)] for k, i in ivals for j in range(2, d + 1)]
    last = pos[-1]
    if target_joints:
        pos = pos[:-1]
    if rest_end:
        vel = [j for j in vel if j != last]
    return pos, vel


REGULARISATION = 1e-6
#: a via tolerance's row is in units of max(tolerance, TOL_UNIT)^2 [m^2]: a sub-millimetre
#: ball in its own units had a gradient ~2 J / tolerance at its edge, on which IPOPT crawled
TOL_UNIT = 1e-3
#: A phase's duration lies in [MIN_PHASE_S, phase_upper(t_ref)] (numerical safeguards, not
#: limits of the job): at most MAX_PHASE_S or 10 x the guess's duration t_ref, so that a slow
#: arm's long move is solved (the table's length is capped instead: MAX_TABLE_ROWS), where a
#: fixed 1000 s made it "Infeasible_Problem_Detected" with a hint about torques.
MIN_PHASE_S = 1e-3
MAX_PHASE_S = 1e3


def phase_upper(t_ref: float) -> float:
    return max(MAX_PHASE_S, 10.0 * float(t_ref))


#: IPOPT's ``max_resto_iter``: a solve that has spent this many successive iterations in the
#: restoration phase stops (status Maximum_Iterations_Exceeded) instead of running on to
#: ``max_iter``, so that ``solve_problem``'s next attempt starts. A solve that converges takes
#: 13-190 iterations in all on the example jobs; the PUMA 560 path law at 12 intervals (AMD
#: EPYC) reached T within 0.05 % of the optimum, primal infeasibility ~3e-6, and then stayed
#: in restoration for 2860 iterations (70 s) without leaving it.
RESTO_MAX_ITER = 200
# the OCP keeps jerk below this x the limit (room for the sampled table's rounding, and below
# smooth.JERK_MARGIN = 0.98 so that Ruckig's FIR reference needs no window)
OCP_JERK_MARGIN = 0.97
CODEGEN = "auto"  # default of solver.codegen (see codegen_mode and the module docstring)
CODEGEN_ENV = "CYCLEOPT_CODEGEN"  # overrides that default: auto | on | off
CODEGEN_VALUES = {True: "on", False: "off", "true": "on", "false": "off", "on": "on",
                  "off": "off", "auto": "auto"}
EXPAND = True  # expand the NLP to one SX graph (see results/bench/ocp.md for the trade-off)
# the MX NLP's constraint Jacobian and Lagrangian Hessian from its point functions'
# (``ocp.problem.derivatives``): nlpsol sets up in a fraction of the time it takes to
# differentiate the MX graph, and they evaluate faster
BLOCK_DERIVATIVES = True
#: IPOPT options of a warm solve (``TranscribedProblem.warm_solver``), on top of the cold ones:
#: start from the given multipliers (and the IK primal), pushed 1e-3 off the bounds. Measured
#: on the workspace study (results/bench/study.md): 2561 iterations for 100 cases (cold: 4541);
#: pushes of 1e-6 took 2683, 1e-9 3276, 1e-2 3420, and the two left unset 3217 (although
#: IPOPT documents 1e-3 as their default: measured, not explained)
WARM_OPTIONS = {"ipopt.warm_start_init_point": "yes", "ipopt.warm_start_bound_push": 1e-3,
                "ipopt.warm_start_mult_bound_push": 1e-3}


def parameter_layout(n: int, m: int) -> Layout:
    """The NLP parameter vector (every number of a job that may change within a structure),
    shared by both transcriptions so that ``parameters()`` packs either; m = n + law states."""
    from models.dynamics import theta_size

    par = Layout()
    for name, size in (("theta", theta_size(n)), ("p0", 3), ("pT", 3), ("v0", 3), ("R0", 9),
                       ("T_ref", 1), ("v_ref", m), ("a_ref", m), ("tau_ref", n), ("L_ref", 1),
                       ("ts_k", n), ("j_lim", n), ("tol", 1)):
        par.add(name, size)
    return par


_BIG = 1e20
_ROW_BOUNDS = {  # kind of constraint row -> (lower, upper), scaled rows
    "eq": (0.0, 0.0), "effort": (-1.0, 1.0), "ts": (-_BIG, 1.0), "le0": (-_BIG, 0.0),
    "ge0": (0.0, _BIG)}


def row_bounds(kind: str, size: int) -> tuple[np.ndarray, np.ndarray]:
    """(lbg, ubg) of ``size`` constraint rows of one kind (see ``_ROW_BOUNDS``)."""
    lo, hi = _ROW_BOUNDS[kind]
    return np.full(size, lo), np.full(size, hi)


def motion_basis(robot, samples: int = 24, tol: float = 1e-9) -> np.ndarray:
    """(3, r) orthonormal basis of every direction the tool point can ever move in.

    A tool confined to a line or a plane (few joints, or axes all parallel) makes some law
    rows 0 = 0 for every move; they are projected out, else IPOPT counts more equality rows
    than degrees of freedom. Depends on the geometry only (sampled over joint space)."""
    rng = np.random.default_rng(0)
    n = robot.n_dof
    qs = rng.uniform(-np.pi, np.pi, size=(samples, n))
    # one mapped call: (3, samples n), the Jacobians side by side (24 calls took 36 ms)
    jac = np.array(robot.functions["tool_jacobian"].map(samples)(qs.T))
    u, s, _ = np.linalg.svd(jac)
    rank = int(np.sum(s > tol * max(s.max(), 1.0)))
    return u[:, :max(rank, 1)]


def codegen_mode(solver: dict) -> str:
    """``solver["codegen"]`` as "auto", "on" or "off" (True/False mean on/off). Without the
    key: ``$CYCLEOPT_CODEGEN`` if set, else ``CODEGEN``."""
    import os

    from models.errors import ConfigError

    value = solver.get("codegen")
    where = "solver.codegen"
    if value is None:
        value, where = os.environ.get(CODEGEN_ENV) or CODEGEN, f"${CODEGEN_ENV}"  # "" = unset
    mode = CODEGEN_VALUES.get(value.strip().lower() if isinstance(value, str) else value)
    if mode is None:
        raise ConfigError(f"{where} = {value!r}: expected auto, on (true) or off (false)")
    return mode


def raise_on_failure(res: OcpResult) -> None:
    if not res.success:
        raise SolveError(f"solver status {res.status}", status=res.status, result=res)
