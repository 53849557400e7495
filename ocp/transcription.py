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
points (bounds = +-effort limit / tau_ref at solve time), the law at every node after the
first, boundary conditions (bounds), the law's own end condition.
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from models.dynamics import tool_pose
from models.errors import SolveError

from .problem import MinTimeProblem
from .trajectory import Trajectory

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
        if self.scheme == "radau":
            self.controls = [(k, i, j) for k, nk in enumerate(self.intervals) for i in range(nk)
                             for j in range(1, self.tau.size)]
            self.control_nodes = [self.index[c] for c in self.controls]
        else:  # HS: controls at every node
            self.control_nodes = list(range(self.n_nodes))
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

        lay = self.layout = Layout()
        lay.add("T", self.n_phases)
        lay.add("X", mesh.n_nodes, 2 * n)
        lay.add("U", mesh.n_controls, n)
        if self.law == "constant_acceleration":
            lay.add("w", 3)
        w = ca.MX.sym("w", lay.size)
        v = lay.unpack(w)

        # ----- parameters (numbers that change between jobs of one structure) -------------
        from models.dynamics import theta_size
        self.par = par = Layout()
        par.add("theta", theta_size(n))
        par.add("p0", 3)
        par.add("pT", 3)
        par.add("v0", 3)
        par.add("R0", 9)
        par.add("e1", 3)
        par.add("e2", 3)
        par.add("T_ref", 1)
        par.add("v_ref", n)
        par.add("a_ref", n)
        par.add("tau_ref", n)
        par.add("L_ref", 1)
        par.add("ts_k", n)
        p = ca.MX.sym("p", par.size)
        pv = par.unpack(p)
        theta = pv["theta"].T if pv["theta"].shape[0] != 1 else pv["theta"]
        theta = ca.vec(pv["theta"])
        col = ca.vec  # (rows, 1) -> column
        p0, pT, v0 = col(pv["p0"]), col(pv["pT"]), col(pv["v0"])
        t_ref, l_ref = pv["T_ref"][0], pv["L_ref"][0]
        v_ref, a_ref, tau_ref = col(pv["v_ref"]).T, col(pv["a_ref"]).T, col(pv["tau_ref"]).T

        durations = v["T"] * t_ref  # (P, 1)
        xs = v["X"]
        q_nodes = xs[:, 0:n]  # (K, n)
        qd_nodes = xs[:, n:2 * n] * ca.repmat(v_ref, mesh.n_nodes, 1)
        qdd_ctrl = v["U"] * ca.repmat(a_ref, mesh.n_controls, 1)

        fns = robot.parametric_functions
        g_list, lbg_kind = [], []

        def add(expr, kind):
            g_list.append(ca.vec(expr))
            lbg_kind.append((kind, expr.numel()))

        # ----- collocation defects --------------------------------------------------------
        defects = []
        ctrl_pos = {node: c for c, node in enumerate(mesh.control_nodes)}
        for k, nk in enumerate(intervals):
            h = durations[k] / nk
            for i in range(nk):
                ids = [mesh.index[(k, i, j)] for j in range(tau.size)]
                qi = q_nodes[ids, :]
                qdi = qd_nodes[ids, :]
                if method.scheme == "radau":
                    dq = ca.mtimes(ca.DM(self.dmat), qi) / h  # (d, n)
                    dqd = ca.mtimes(ca.DM(self.dmat), qdi) / h
                    uu = qdd_ctrl[[ctrl_pos[c] for c in ids[1:]], :]
                    defects.append((dq - qdi[1:, :]) / ca.repmat(v_ref, tau.size - 1, 1))
                    defects.append((dqd - uu) / ca.repmat(a_ref, tau.size - 1, 1))
                else:  # Hermite-Simpson, separated form; nodes 0, mid, 1
                    u = qdd_ctrl[[ctrl_pos[c] for c in ids], :]
                    f_q, f_v = qdi, u
                    defects.append((qi[1, :] - 0.5 * (qi[0, :] + qi[2, :])
                                    - h / 8 * (f_q[0, :] - f_q[2, :])) / (h * v_ref))
                    defects.append((qi[2, :] - qi[0, :]
                                    - h / 6 * (f_q[0, :] + 4 * f_q[1, :] + f_q[2, :])) / (h * v_ref))
                    defects.append((qdi[1, :] - 0.5 * (qdi[0, :] + qdi[2, :])
                                    - h / 8 * (f_v[0, :] - f_v[2, :])) / (h * a_ref))
                    defects.append((qdi[2, :] - qdi[0, :]
                                    - h / 6 * (f_v[0, :] + 4 * f_v[1, :] + f_v[2, :])) / (h * a_ref))
        add(ca.vertcat(*[ca.vec(dd) for dd in defects]), "eq")

        # ----- efforts at the control points ----------------------------------------------
        idm = fns["inverse_dynamics"].map(mesh.n_controls)
        qc = q_nodes[mesh.control_nodes, :]
        qdc = qd_nodes[mesh.control_nodes, :]
        tau_c = idm(qc.T, qdc.T, qdd_ctrl.T, ca.repmat(theta, 1, mesh.n_controls)).T  # (C, n)
        add(tau_c / ca.repmat(tau_ref, mesh.n_controls, 1), "effort")
        if np.any(self.ts_mask):
            k_ts = col(pv["ts_k"]).T
            idx = np.flatnonzero(self.ts_mask).tolist()
            for s1 in (1, -1):
                for s2 in (1, -1):
                    expr = (s1 * tau_c[:, idx] + s2 * qdc[:, idx] * ca.repmat(k_ts[:, idx],
                            mesh.n_controls, 1)) / ca.repmat(tau_ref[:, idx], mesh.n_controls, 1)
                    add(expr, "ts")
        self.tau_fn_inputs = None

        # ----- the law on the tool point --------------------------------------------------
        q_sym = ca.SX.sym("q", n)
        pose = tool_pose(robot.geometry, q_sym)
        pose_fn = ca.Function("pose", [q_sym], [pose[0:3, 3], ca.vec(pose[0:3, 0:3])])
        law_nodes = list(range(1, mesh.n_nodes))
        if self.target_joints:
            law_nodes = law_nodes[:-1]  # the last node is fixed by bounds
        pos_m = pose_fn.map(mesh.n_nodes)
        p_all, r_all = pos_m(q_nodes.T)  # (3, K), (9, K)
        starts = [0] + [None] * (self.n_phases - 1)
        law_terms = []
        last = mesh.n_nodes - 1
        for node in law_nodes:
            k, i, s = mesh.nodes[node]
            local = durations[k] * (i + s) / intervals[k]  # time within phase k
            pq = p_all[:, node]
            if self.law == "constant_acceleration":
                t = local
                law_terms.append((pq - (p0 + v0 * t + 0.5 * col(v["w"]) * t**2)) / l_ref)
            elif self.law == "accel_decel":
                t1, t2 = durations[0], durations[1]
                if k == 0:
                    sigma = local**2 / (t1 * (t1 + t2))
                else:
                    sigma = t1 / (t1 + t2) + 2 * local / (t1 + t2) - local**2 / (t2 * (t1 + t2))
                law_terms.append((pq - (p0 + (pT - p0) * sigma)) / l_ref)
            elif self.law == "path":
                if node == last:
                    law_terms.append((pq - pT) / l_ref)
                else:
                    d = pq - p0
                    law_terms.append(ca.vertcat(ca.dot(col(pv["e1"]), d),
                                                ca.dot(col(pv["e2"]), d)) / l_ref)
            elif self.law == "free" and node == last:
                law_terms.append((pq - pT) / l_ref)
        del starts
        if law_terms:
            add(ca.vertcat(*law_terms), "eq")
        if self.law == "constant_acceleration":
            t_end = durations[0]
            add((p0 + v0 * t_end + 0.5 * col(v["w"]) * t_end**2 - pT) / l_ref, "eq")
            if self.v0_nonzero:
                jac = ca.jacobian(pose[0:3, 3], q_sym)
                jf = ca.Function("jv", [q_sym, ca.SX.sym("qd", n)],
                                 [ca.mtimes(jac, ca.SX.sym("qd", n))])
                qs, qds = ca.SX.sym("q", n), ca.SX.sym("qd", n)
                jf = ca.Function("jv", [qs, qds], [ca.mtimes(ca.substitute(jac, q_sym, qs), qds)])
                add((jf(q_nodes[0, :].T, qd_nodes[0, :].T) - v0) / ca.fmax(ca.norm_2(v0), 1e-3),
                    "eq")
        if self.keep_orientation:
            r0 = ca.reshape(col(pv["R0"]), 3, 3)
            terms = []
            for node in law_nodes:
                rq = ca.reshape(r_all[:, node], 3, 3)
                m = ca.mtimes(r0.T, rq)
                terms.append(ca.vertcat(m[2, 1] - m[1, 2], m[0, 2] - m[2, 0], m[1, 0] - m[0, 1]))
            add(ca.vertcat(*terms), "eq")

        g = ca.vertcat(*g_list)
        self.g_kinds = lbg_kind
        self.ng = g.numel()
        objective = ca.sum1(v["T"])
        nlp = {"x": w, "p": p, "f": objective, "g": g}
        name = solver.get("name", "ipopt")
        opts = {"print_time": False}
        if name == "ipopt":
            opts.update({
                "ipopt.print_level": int(solver.get("print_level", 0)),
                "ipopt.tol": float(solver.get("tol", 1e-8)),
                "ipopt.max_iter": int(solver.get("max_iter", 3000)),
                "ipopt.max_cpu_time": float(solver.get("max_cpu_time", 300.0)),
                "ipopt.mu_strategy": "adaptive",
                "ipopt.sb": "yes",
                "ipopt.linear_solver": "mumps",
            })
            self.solver = ca.nlpsol("mintime", "ipopt", nlp, opts)
        else:
            opts.update({"fatrop.print_level": int(solver.get("print_level", 0)),
                         "structure_detection": "auto", "expand": True})
            self.solver = ca.nlpsol("mintime", "fatrop", nlp, opts)
        self.pose_fn = pose_fn
        self.setup_time = time.perf_counter() - t0
        log.info("built NLP: %d variables, %d constraints in %.2f s", lay.size, self.ng,
                 self.setup_time)

    # ----- numbers of one problem --------------------------------------------------------
    def parameters(self, problem: MinTimeProblem, t_ref: float) -> np.ndarray:
        robot = problem.robot
        n = self.n
        p0, pT = problem.p_start, problem.p_target
        d = pT - p0
        length = float(np.linalg.norm(d))
        u = d / length if length > 1e-12 else np.array([1.0, 0.0, 0.0])
        helper = np.array([1.0, 0.0, 0.0]) if abs(u[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
        e1 = np.cross(u, helper)
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(u, e1)
        r0 = robot.forward_kinematics(problem.q_start)[0:3, 0:3]
        vals = {
            "theta": robot.theta, "p0": p0, "pT": pT, "v0": problem.v0, "R0": r0.T.ravel(),
            "e1": e1, "e2": e2, "T_ref": t_ref, "v_ref": self.v_ref(problem),
            "a_ref": self.a_ref(problem), "tau_ref": problem.effort_limit,
            "L_ref": max(length, 0.05), "ts_k": problem.torque_speed_slope,
        }
        del n
        return self.par.pack(vals)

    @staticmethod
    def v_ref(problem):
        return problem.velocity_limit

    @staticmethod
    def a_ref(problem):
        acc = problem.robot.limits.acceleration
        return np.where(np.isfinite(acc), acc, 5.0 * problem.velocity_limit)

    def bounds(self, problem: MinTimeProblem, t_ref: float):
        n, mesh, lay = self.n, self.mesh, self.layout
        lim = problem.robot.limits
        vref = self.v_ref(problem)
        big = 1e20
        lb = {"T": np.full(self.n_phases, 1e-3 / t_ref), "X": None, "U": None}
        ub = {"T": np.full(self.n_phases, 1e3 / t_ref)}
        xl = np.tile(np.concatenate([lim.position_lower, -np.ones(n)]), (mesh.n_nodes, 1))
        xu = np.tile(np.concatenate([lim.position_upper, np.ones(n)]), (mesh.n_nodes, 1))
        xl[0, :n] = xu[0, :n] = problem.q_start
        if not self.v0_nonzero:
            xl[0, n:] = xu[0, n:] = 0.0
        if self.law != "constant_acceleration":
            xl[-1, n:] = xu[-1, n:] = 0.0
        if self.target_joints:
            xl[-1, :n] = xu[-1, :n] = problem.q_target
        lb["X"], ub["X"] = xl, xu
        lb["U"] = np.full((mesh.n_controls, n), -big)
        ub["U"] = np.full((mesh.n_controls, n), big)
        if self.law == "constant_acceleration":
            lb["w"], ub["w"] = np.full(3, -big), np.full(3, big)
        del vref
        lbg, ubg = [], []
        tau_ratio = np.ones(n)
        for kind, size in self.g_kinds:
            if kind == "eq":
                lbg.append(np.zeros(size))
                ubg.append(np.zeros(size))
            elif kind == "effort":
                lbg.append(np.tile(-tau_ratio, size // n))
                ubg.append(np.tile(tau_ratio, size // n))
            elif kind == "ts":
                lbg.append(np.full(size, -big))
                ubg.append(np.ones(size))
        return lay.pack(lb), lay.pack(ub), np.concatenate(lbg), np.concatenate(ubg)

    def solve(self, problem: MinTimeProblem, guess: dict) -> OcpResult:
        """Solve for ``problem``'s numbers from ``guess`` (keys T (P,), q (K,n), qd, qdd (C,n))."""
        if problem.structure_key() != self.structure:
            raise ValueError("problem structure differs from the transcribed one")
        n = self.n
        t_ref = float(np.sum(guess["T"]))
        par = self.parameters(problem, t_ref)
        lbx, ubx, lbg, ubg = self.bounds(problem, t_ref)
        vref, aref = self.v_ref(problem), self.a_ref(problem)
        x0 = {"T": np.asarray(guess["T"]) / t_ref,
              "X": np.hstack([guess["q"], guess["qd"] / vref]),
              "U": guess["qdd"] / aref}
        if self.law == "constant_acceleration":
            x0["w"] = guess.get("w", np.zeros(3))
        w0 = np.clip(self.layout.pack(x0), lbx, ubx)
        t0 = time.perf_counter()
        sol = self.solver(x0=w0, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        solve_time = time.perf_counter() - t0
        stats = self.solver.stats()
        wopt = np.array(sol["x"]).ravel()
        v = self.layout.unpack(wopt)
        durations = v["T"].ravel() * t_ref
        q = v["X"][:, :n]
        qd = v["X"][:, n:] * vref
        qdd = v["U"] * aref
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
            stats={k: stats[k] for k in stats if isinstance(stats[k], (int, float, str, bool))},
        )

    # ----- dense reconstruction ----------------------------------------------------------
    def _trajectory(self, problem, durations, q, qd, qdd, times) -> Trajectory:
        mesh = self.mesh
        n = self.n
        starts = np.concatenate([[0.0], np.cumsum(durations)[:-1]])
        intervals = mesh.intervals
        ctrl_pos = {node: c for c, node in enumerate(mesh.control_nodes)}
        tau = mesh.tau
        bounds = []  # (t_start, h, node ids)
        for k, nk in enumerate(intervals):
            h = durations[k] / nk
            for i in range(nk):
                ids = [mesh.index[(k, i, j)] for j in range(tau.size)]
                bounds.append((starts[k] + i * h, h, ids))
        t_starts = np.array([b[0] for b in bounds])
        scheme = self.method.scheme

        def interp(t):
            t = np.atleast_1d(np.asarray(t, dtype=float))
            out_q = np.zeros((t.size, n))
            out_qd = np.zeros((t.size, n))
            out_qdd = np.zeros((t.size, n))
            which = np.clip(np.searchsorted(t_starts, t, side="right") - 1, 0, len(bounds) - 1)
            for b in np.unique(which):
                sel = which == b
                ts, h, ids = bounds[b]
                s = np.clip((t[sel] - ts) / h, 0.0, 1.0)
                if scheme == "radau":
                    qv, _ = lagrange_eval(tau, q[ids], s)
                    qdv, dqd = lagrange_eval(tau, qd[ids], s)
                    out_q[sel], out_qd[sel], out_qdd[sel] = qv, qdv, dqd / h
                else:
                    u = qdd[[ctrl_pos[c] for c in ids]]
                    # states: cubic Hermite on (q, qd) / (qd, qdd) at the interval ends
                    from .trajectory import hermite_sample
                    tk = np.array([0.0, h])
                    qv, _, _ = hermite_sample(tk, q[[ids[0], ids[2]]], qd[[ids[0], ids[2]]],
                                              s * h)
                    qdv, _, _ = hermite_sample(tk, qd[[ids[0], ids[2]]], u[[0, 2]], s * h)
                    uv, _ = lagrange_eval(tau, u, s)
                    out_q[sel], out_qd[sel], out_qdd[sel] = qv, qdv, uv
            return out_q, out_qd, out_qdd

        q_s, qd_s, qdd_s = interp(times)
        eff = problem.robot.inverse_dynamics(q_s, qd_s, qdd_s)
        return Trajectory(times, q, qd, qdd_s, eff, label="ocp", interpolant=interp)


_CACHE: dict = {}


def transcribe(problem: MinTimeProblem, method: Collocation, solver: dict) -> TranscribedProblem:
    """The NLP for ``problem``'s structure, built once per process and reused."""
    key = (problem.structure_key(), method.key(), tuple(sorted(solver.items())))
    tp = _CACHE.get(key)
    if tp is None:
        tp = TranscribedProblem(problem, method, solver)
        _CACHE[key] = tp
    else:
        log.debug("reusing NLP for structure %s", key[1:])
    return tp


def raise_on_failure(res: OcpResult) -> None:
    if not res.success:
        raise SolveError(f"solver status {res.status}", status=res.status, result=res)
