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
the MX graph stays small and building it takes milliseconds. What costs is ``nlpsol``'s set-up
(expansion to one SX graph and its derivatives: ~2 s at 50 intervals). ``solver["codegen"]``:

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

import casadi as ca
import numpy as np

from models.dynamics import tool_pose
from models.errors import SolveError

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


class TranscribedProblem:
    """The NLP of one structure; ``solve(problem, guess)`` plugs in a problem's numbers."""

    def __init__(self, problem: MinTimeProblem, method: Collocation, solver: dict):
        t0 = time.perf_counter()
        self.method = method
        self.structure = problem.structure_key()
        self.solver_opts = dict(solver)
        robot = problem.robot
        n = self.n = robot.n_dof
        self.n_phases = problem.n_phases
        nint = method.intervals
        if self.n_phases == 2:
            intervals = [nint // 2, nint - nint // 2]
        else:
            intervals = [nint]
        if method.scheme == "radau":
            tau, self.dmat = radau_matrices(method.degree)
        else:
            tau, self.dmat = np.array([0.0, 0.5, 1.0]), None
        self.mesh = mesh = Mesh(self.n_phases, intervals, tau, method.scheme)
        self.law = problem.law
        self.target_joints = problem.q_target is not None
        self.keep_orientation = problem.keep_orientation
        self.v0_nonzero = bool(np.any(problem.v0 != 0))
        self.ts_mask = problem.torque_speed_slope > 0

        # law states z (appended to q): sigma in [0, 1] along the segment (path, accel_decel),
        # the law's own gripper point (constant_acceleration), none (free)
        self.nz = nz = {"free": 0, "path": 1, "accel_decel": 1, "constant_acceleration": 3}[self.law]
        m = self.m = n + nz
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
        w = ca.MX.sym("w", lay.size)
        v = lay.unpack(w)

        # ----- parameters (numbers that change between jobs of one structure) -------------
        self.par = par = parameter_layout(n, m)
        p = ca.MX.sym("p", par.size)
        pv = par.unpack(p)
        theta = ca.vec(pv["theta"])
        col = ca.vec  # (rows, 1) -> column
        p0, pT, v0 = col(pv["p0"]), col(pv["pT"]), col(pv["v0"])
        t_ref, l_ref = pv["T_ref"][0], pv["L_ref"][0]

        # Everything below works on node columns: Y (m, K) = [q; z] at the nodes, Yd its
        # velocities, Ydd (m, C) the accelerations at the control points. The constraints are
        # a few mapped SX functions of one interval / control point / node, so the MX graph is
        # small, derivatives are generated per point (fast set-up) and the NLP serializes small.
        K, C = mesh.n_nodes, mesh.n_controls
        v_refc, a_refc, tau_refc = col(pv["v_ref"]), col(pv["a_ref"]), col(pv["tau_ref"])
        XT = ca.reshape(w[lay.slices["X"]], 2 * m, K)
        UT = ca.reshape(w[lay.slices["U"]], n, C)
        t_hat = w[lay.slices["T"]]
        Y = XT[0:m, :]
        Yd = XT[m:2 * m, :] * v_refc
        Qdd = UT * a_refc[0:n]
        ctrl_phase = np.array([k for k, _ in mesh.controls])
        if self.law == "path":
            zdd = ca.reshape(w[lay.slices["UZ"]], 1, C) * a_refc[n]
        elif self.law == "accel_decel":
            sel = np.zeros((self.n_phases, C))
            sel[ctrl_phase, np.arange(C)] = 1.0
            zdd = ca.mtimes(w[lay.slices["A"]].T, ca.DM(sel)) * a_refc[n]
        elif self.law == "constant_acceleration":
            zdd = ca.repmat(w[lay.slices["w"]], 1, C)
        else:
            zdd = None
        Ydd = Qdd if zdd is None else ca.vertcat(Qdd, zdd)

        fns = robot.parametric_functions
        g_list, lbg_kind = [], []

        def add(expr, kind):
            g_list.append(ca.vec(expr))
            lbg_kind.append((kind, expr.numel()))

        # ----- collocation defects (q and z alike), one mapped function per interval -------
        npts = tau.size
        node_idx, ctrl_idx, h_sel = [], [], []
        for k, nk in enumerate(intervals):
            for i in range(nk):
                ids = [mesh.index[(k, i, j)] for j in range(npts)]
                node_idx.extend(ids)
                cids = ids if method.scheme != "radau" else ids[1:]
                ctrl_idx.extend(mesh.control_pos[(k, c)] for c in cids)
                row = np.zeros(self.n_phases)
                row[k] = 1.0 / nk
                h_sel.append(row)
        n_int = len(h_sel)
        h_row = ca.mtimes((t_hat * t_ref).T, ca.DM(np.array(h_sel).T))  # (1, N) step sizes
        yb, ydb = ca.SX.sym("y", m, npts), ca.SX.sym("yd", m, npts)
        nu = npts if method.scheme != "radau" else npts - 1
        ub, hs_, vr_, ar_ = ca.SX.sym("u", m, nu), ca.SX.sym("h"), ca.SX.sym("vr", m), \
            ca.SX.sym("ar", m)
        if method.scheme == "radau":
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
        add(defect_fn.map(n_int)(Y[:, node_idx], Yd[:, node_idx], Ydd[:, ctrl_idx], h_row,
                                 v_refc, a_refc), "eq")

        # ----- efforts at the control points ----------------------------------------------
        cn = mesh.control_nodes
        qc, qdc = Y[0:n, cn], Yd[0:n, cn]
        tau_c = fns["inverse_dynamics"].map(C)(qc, qdc, Qdd, theta)  # (n, C)
        add(tau_c / tau_refc, "effort")
        if np.any(self.ts_mask):
            k_ts = col(pv["ts_k"])
            idx = np.flatnonzero(self.ts_mask).tolist()
            for s1 in (1, -1):
                for s2 in (1, -1):
                    add((s1 * tau_c[idx, :] + s2 * qdc[idx, :] * k_ts[idx]) / tau_refc[idx], "ts")

        # ----- jerk limits (HS: the acceleration is quadratic per interval, its derivative
        # linear, so bounding it at both ends bounds it everywhere) ------------------------
        self.jerk_mask = problem.jerk_mask if method.scheme != "radau" else np.zeros(n, bool)
        if np.any(self.jerk_mask):
            jidx = np.flatnonzero(self.jerk_mask).tolist()
            nj = len(jidx)
            aj, hj = ca.SX.sym("a", nj, 3), ca.SX.sym("h")
            jl, arj = ca.SX.sym("J", nj), ca.SX.sym("ar", nj)
            c0 = -3 * aj[:, 0] + 4 * aj[:, 1] - aj[:, 2]  # h * jerk at the interval start
            c1 = aj[:, 0] - 4 * aj[:, 1] + 3 * aj[:, 2]  # h * jerk at its end
            jerk_fn = ca.Function("jerk", [aj, hj, jl, arj],
                                  [ca.vertcat((c0 - jl * hj) / arj, (c1 - jl * hj) / arj),
                                   ca.vertcat((c0 + jl * hj) / arj, (c1 + jl * hj) / arj)])
            jl_p = col(pv["j_lim"])[jidx]
            up, lo_ = jerk_fn.map(n_int)(Qdd[jidx, ctrl_idx], h_row, jl_p, a_refc[jidx])
            add(up, "le0")
            add(lo_, "ge0")

        # ----- the law on the tool point --------------------------------------------------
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
        q_sym, qd_sym = ca.SX.sym("q", n), ca.SX.sym("qd", n)
        pose = tool_pose(robot.geometry, q_sym)
        basis = motion_basis(robot)  # (3, r): the directions the tool can move in at all
        self.law_rank = basis.shape[1]
        bt = ca.DM(basis.T)
        p_sym = pose[0:3, 3]
        r_sym = pose[0:3, 0:3]
        pose_fn = ca.Function("pose", [q_sym], [p_sym, ca.vec(r_sym)])
        v_sym = ca.jtimes(p_sym, q_sym, qd_sym)
        rdot = ca.reshape(ca.jtimes(ca.vec(r_sym), q_sym, qd_sym), 3, 3)
        wmat = ca.mtimes(r_sym.T, rdot)  # skew: the body angular velocity
        hs = method.scheme != "radau"
        last = K - 1
        rest_end = self.law != "constant_acceleration"  # qd(T) = 0 by bounds
        if hs:
            law_nodes = [i for i in range(1, K) if mesh.nodes[i][2] == 1.0]
            if self.target_joints:
                law_nodes = [i for i in law_nodes if i != last]  # fixed by bounds
            # velocity rows at the HS interval ends; the last one only where the end is not
            # at rest by bounds (constant_acceleration ends moving)
            vel_nodes = [i for i in range(1, K) if mesh.nodes[i][2] == 1.0
                         and (i != last or not rest_end)]
        else:
            law_nodes, vel_nodes = radau_law_nodes(mesh, rest_end, self.target_joints)
        if self.law == "free":
            law_nodes = [last] if not self.target_joints else []
        self.law_nodes, self.vel_nodes = law_nodes, vel_nodes
        zs, zds = ca.SX.sym("z", nz), ca.SX.sym("zd", nz)
        a_s, b_s, lr, vs = ca.SX.sym("a", 3), ca.SX.sym("b", 3), ca.SX.sym("lr"), ca.SX.sym("vs")
        # the law's point: a + b z (segment laws), z (constant_acceleration), b (free: target)
        if self.law in ("path", "accel_decel"):
            where, speed = a_s + b_s * zs, b_s * zds
        elif self.law == "constant_acceleration":
            where, speed = zs, zds
        else:
            where, speed = b_s, ca.DM.zeros(3)
        law_fn = ca.Function("law", [q_sym, qd_sym, zs, zds, a_s, b_s, lr, vs],
                             [ca.mtimes(bt, p_sym - where) / lr,
                              ca.mtimes(bt, v_sym - speed) / vs])
        v_scale = l_ref / t_ref
        ab = (p0, pT - p0) if self.law in ("path", "accel_decel") else (p0, pT)
        law_terms = []
        if law_nodes:
            ln = law_nodes
            law_terms.append(law_fn.map(len(ln))(Y[0:n, ln], Yd[0:n, ln], Y[n:, ln], Yd[n:, ln],
                                                 ab[0], ab[1], l_ref, v_scale)[0])
        if vel_nodes and self.law != "free":
            vn = vel_nodes
            law_terms.append(law_fn.map(len(vn))(Y[0:n, vn], Yd[0:n, vn], Y[n:, vn], Yd[n:, vn],
                                                 ab[0], ab[1], l_ref, v_scale)[1])
        if law_terms:
            add(ca.vertcat(*[ca.vec(t) for t in law_terms]), "eq")
        if self.law == "constant_acceleration" and self.v0_nonzero:
            v0_fn = ca.Function("v0", [q_sym, qd_sym], [ca.mtimes(bt, v_sym)])
            add((v0_fn(Y[0:n, 0], Yd[0:n, 0]) - ca.mtimes(bt, v0))
                / ca.fmax(ca.norm_2(v0), 1e-3), "eq")
        if self.keep_orientation:
            r0s = ca.SX.sym("R0", 3, 3)
            mm = ca.mtimes(r0s.T, r_sym)
            ori_fn = ca.Function("ori", [q_sym, qd_sym, r0s],
                                 [ca.vertcat(mm[2, 1] - mm[1, 2], mm[0, 2] - mm[2, 0],
                                             mm[1, 0] - mm[0, 1]),
                                  ca.vertcat(wmat[2, 1], wmat[0, 2], wmat[1, 0])])
            r0 = ca.reshape(col(pv["R0"]), 3, 3)
            on = [i for i in law_nodes if i != 0] if self.law != "free" else \
                [i for i in range(1, K) if not hs or mesh.nodes[i][2] == 1.0]
            if self.law == "free" and self.target_joints:
                on = [i for i in on if i != last]
            terms = []
            if on:
                terms.append(ca.vec(ori_fn.map(len(on))(Y[0:n, on], Yd[0:n, on], r0)[0]))
            von = vel_nodes if self.law != "free" else \
                [i for i in range(1, K) if hs and mesh.nodes[i][2] == 1.0 and i != last]
            if von:
                terms.append(ca.vec(ori_fn.map(len(von))(Y[0:n, von], Yd[0:n, von], r0)[1]))
            if terms:
                add(ca.vertcat(*terms), "eq")

        g = ca.vertcat(*g_list)
        self.g_kinds = lbg_kind
        self.ng = g.numel()
        # minimum time; a tiny acceleration regulariser makes the joints the law leaves free
        # (and the timing of inactive stretches) unique without moving T measurably
        objective = ca.sum1(v["T"]) + REGULARISATION * ca.sumsqr(v["U"]) / v["U"].numel()
        nlp = {"x": w, "p": p, "f": objective, "g": g}
        name = solver.get("name", "ipopt")
        opts = {"print_time": False}
        self.compiled = False
        if name == "ipopt":
            opts.update({
                "ipopt.print_level": int(solver.get("print_level", 0)),
                "ipopt.tol": float(solver.get("tol", 1e-8)),
                "ipopt.max_iter": int(solver.get("max_iter", 3000)),
                "ipopt.max_cpu_time": float(solver.get("max_cpu_time", 300.0)),
                "ipopt.mu_strategy": "adaptive",
                "ipopt.sb": "yes",
                "ipopt.linear_solver": "mumps",
                "expand": bool(solver.get("expand", EXPAND)),
            })
            self.codegen = codegen_mode(solver)
            lib = self._library(nlp) if self.codegen != "off" else None
            if lib is not None:
                opts.pop("expand")
                self.solver = ca.nlpsol("mintime", "ipopt", str(lib), opts)
            else:
                self.solver = ca.nlpsol("mintime", "ipopt", nlp, opts)
            self.compiled = lib is not None
        else:
            opts.update({"fatrop.print_level": int(solver.get("print_level", 0)),
                         "structure_detection": "auto",
                         "expand": bool(solver.get("expand", EXPAND))})
            self.solver = ca.nlpsol("mintime", "fatrop", nlp, opts)
        self.pose_fn = pose_fn
        self.setup_time = time.perf_counter() - t0
        log.info("built NLP: %d variables, %d constraints in %.2f s", lay.size, self.ng,
                 self.setup_time)

    def _library(self, nlp):
        """The compiled NLP library for this structure, or None (build it in process).

        ``on``: compile now if it is not cached (None, with a warning, without a C compiler).
        ``auto``: use the cached library if there is one; else start its compilation in a
        background process (``models.codegen.compile_nlp_in_background``) for the next process
        and ``transcribe`` of this structure, and return None."""
        from models import codegen
        from models.errors import ModelError

        self.oracle = codegen.nlp_oracle(nlp)
        if self.codegen == "on":
            try:
                return codegen.compile_nlp(self.oracle)
            except ModelError as err:
                log.warning("%s; using the interpreted NLP", err)
                return None
        # reliability (issue 15): verified (size, sha256, key) and trial-loaded, else quarantined
        lib = codegen.load_nlp_library(self.oracle)
        if lib is None:
            codegen.compile_nlp_in_background(self.oracle)
        else:
            codegen.STATS["cache_hits"] += 1
        return lib

    def library_ready(self) -> bool:
        """True when this interpreted NLP's compiled library has appeared in the cache since
        (``auto``): ``transcribe`` then swaps to it."""
        from models import codegen

        return (getattr(self, "codegen", "off") == "auto" and not self.compiled
                and codegen.nlp_library(self.oracle) is not None)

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
        lb = {"T": np.full(self.n_phases, 1e-3 / t_ref)}
        ub = {"T": np.full(self.n_phases, 1e3 / t_ref)}
        zl, zu = np.full(nz, -big), np.full(nz, big)
        xl = np.tile(np.concatenate([lim.position_lower, zl, -np.ones(n), zl]), (mesh.n_nodes, 1))
        xu = np.tile(np.concatenate([lim.position_upper, zu, np.ones(n), zu]), (mesh.n_nodes, 1))
        xl[0, :n] = xu[0, :n] = problem.q_start
        if not self.v0_nonzero:
            xl[0, m:m + n] = xu[0, m:m + n] = 0.0
        if self.law != "constant_acceleration":
            xl[-1, m:m + n] = xu[-1, m:m + n] = 0.0
        if self.target_joints:
            xl[-1, :n] = xu[-1, :n] = problem.q_target
        if self.law in ("path", "accel_decel"):
            xl[0, n] = xu[0, n] = 0.0
            xl[-1, n] = xu[-1, n] = 1.0
            xl[0, m + n] = xu[0, m + n] = 0.0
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
        if np.any(jm):  # a jerk-limited motion starts and ends with zero acceleration
            for c in (0, mesh.n_controls - 1):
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
        n = self.n
        t_ref = float(np.sum(guess["T"]))
        par = self.parameters(problem, t_ref)
        lbx, ubx, lbg, ubg = self.bounds(problem, t_ref)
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
        w0 = np.clip(self.layout.pack(x0), lbx, ubx)
        t0 = time.perf_counter()
        sol = self.solver(x0=w0, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        solve_time = time.perf_counter() - t0
        stats = self.solver.stats()
        wopt = np.array(sol["x"]).ravel()
        v = self.layout.unpack(wopt)
        durations = v["T"].ravel() * t_ref
        m = self.m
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
        )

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
# the OCP keeps jerk below this x the limit (room for the sampled table's rounding, and below
# smooth.JERK_MARGIN = 0.98 so that Ruckig's FIR reference needs no window)
OCP_JERK_MARGIN = 0.97
CODEGEN = "auto"  # default of solver.codegen (see codegen_mode and the module docstring)
CODEGEN_ENV = "CYCLEOPT_CODEGEN"  # overrides that default: auto | on | off
CODEGEN_VALUES = {True: "on", False: "off", "true": "on", "false": "off", "on": "on",
                  "off": "off", "auto": "auto"}
EXPAND = True  # expand the NLP to one SX graph (see results/bench/ocp.md for the trade-off)


def parameter_layout(n: int, m: int) -> Layout:
    """The NLP parameter vector (every number of a job that may change within a structure),
    shared by both transcriptions so that ``parameters()`` packs either; m = n + law states."""
    from models.dynamics import theta_size

    par = Layout()
    for name, size in (("theta", theta_size(n)), ("p0", 3), ("pT", 3), ("v0", 3), ("R0", 9),
                       ("T_ref", 1), ("v_ref", m), ("a_ref", m), ("tau_ref", n), ("L_ref", 1),
                       ("ts_k", n), ("j_lim", n)):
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
    jac = np.hstack([np.reshape(robot.tool_jacobian(q), (3, n)) for q in qs])  # (3, samples n)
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
