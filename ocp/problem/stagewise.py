"""Hermite-Simpson in stage-wise form, for fatrop (CasADi's structure-exploiting OCP solver).

fatrop's ``structure_detection: auto`` needs the decision vector ordered stage by stage,
``x_0, u_0, x_1, u_1, ..., x_N``, and each stage's gap closed explicitly,
``x_{k+1} = F_k(x_k, u_k)``, with only stage-local path constraints. The collocation of
``transcription.TranscribedProblem`` couples the midpoint and end states implicitly, so this
class writes the same discretisation differently: per interval the acceleration of every
channel (the joints and, for ``path``, sigma) is the quadratic through its values at the start,
the midpoint and the end (``u_k = [a0, am, a1]``, exactly what Hermite-Simpson assumes), and the
states are its exact integrals

    y(h)   = y0 + h yd0 + h^2 / 6 (a0 + 2 am)          yd(h)   = yd0 + h / 6 (a0 + 4 am + a1)
    y(h/2) = y0 + h/2 yd0 + h^2 / 96 (7 a0 + 6 am - a1)  yd(h/2) = yd0 + h / 24 (5 a0 + 8 am - a1)

(Simpson's rule is exact for these, so the end-point relations are the HS defects; the
midpoint state is the exact quartic instead of HS's cubic-Hermite midpoint, an O(h^4)
difference). Acceleration continuity is a stage-local equality ``a0_k = a_prev_k`` with
``a_prev`` (the previous interval's a1) carried in the state, and dropped at the accel_decel
phase switch, where the HS mesh also has two controls. The phase durations (and the law's
constant accelerations) are states with identity dynamics.

Stage k, ``x_k = [q, z, qd/v_ref, zd/v_ref_z, a_prev/a_ref (channels), T_hat (P),
A (P, accel_decel) |
w (3, constant_acceleration)]``, ``u_k = [a0, am, a1] / a_ref`` per channel. Path constraints
of stage k: acceleration continuity, efforts (and torque-speed lines) at the node and the
midpoint, the midpoint's position and velocity limits, the law (position and velocity at the
node, as in the HS transcription). The result is reported on the HS mesh (node and midpoint
states, three accelerations per interval), so ``OcpResult`` and everything downstream are the
same.
"""

from __future__ import annotations

import logging
import time
from types import SimpleNamespace

import casadi as ca
import numpy as np

from models.dynamics import tool_pose
from models.errors import raise_if_interrupted

from ocp.problem.min_time import MinTimeProblem
from ocp.problem.transcription import (
    MIN_PHASE_S,
    REGULARISATION,
    RESTO_MAX_ITER,
    Collocation,
    Layout,
    Mesh,
    OcpResult,
    TranscribedProblem,
    motion_basis,
    parameter_layout,
    phase_upper,
    row_bounds,
)

log = logging.getLogger(__name__)

BIG = 1e20


class StagewiseProblem(TranscribedProblem):
    """The HS transcription in stage-wise form, solved by fatrop (or IPOPT, for comparison)."""

    WARM_STARTS = False  # its own solve and layout: cases start from the IK guess

    def __init__(self, problem: MinTimeProblem, method: Collocation, solver: dict):
        if method.scheme != "hermite_simpson":
            raise ValueError("the stage-wise (fatrop) transcription is Hermite-Simpson only")
        t0 = time.perf_counter()
        self._stage_structure(problem, method, solver)
        c = self._stage_symbols(problem)
        g, eq, kinds = self._stage_rows(problem, c)
        self._stage_solver(c, g, eq, kinds, solver)
        self.setup_time = time.perf_counter() - t0
        log.info("built stage-wise NLP (%s): %d variables, %d constraints in %.2f s",
                 self.solver_name, c.w.numel(), self.ng, self.setup_time)

    def _stage_structure(self, problem: MinTimeProblem, method: Collocation, solver: dict):
        """The mesh, the law's channels and the stage layouts x_k, u_k (module docstring)."""
        self.method = method
        self.structure = problem.structure_key()
        self.solver_opts = dict(solver)
        n = self.n = problem.robot.n_dof
        P = self.n_phases = problem.n_phases
        nint = method.intervals
        intervals = self.intervals = [nint // 2, nint - nint // 2] if P == 2 else [nint]
        self.dmat = None
        self.mesh = Mesh(P, intervals, np.array([0.0, 0.5, 1.0]), "hermite_simpson")
        self.law = law = problem.law
        self.target_joints = problem.q_target is not None
        self.keep_orientation = problem.keep_orientation
        self.v0_nonzero = bool(np.any(problem.v0 != 0))
        self.ts_mask = problem.torque_speed_slope > 0
        nz = self.nz = {"free": 0, "path": 1, "accel_decel": 1, "constant_acceleration": 3}[law]
        self.m = n + nz
        na = self.na = n + (1 if law == "path" else 0)  # channels with a quadratic acceleration
        self.ng_law = {"accel_decel": P, "constant_acceleration": 3}.get(law, 0)
        self.N = nint
        self.phase_of = [k for k, nk in enumerate(intervals) for _ in range(nk)]
        self.switch = {intervals[0]} if P == 2 else set()  # stage where phase 2 starts
        xs = self.xl = Layout()
        xs.add("y", self.m)
        xs.add("yd", self.m)
        xs.add("ap", na)
        xs.add("T", P)
        if self.ng_law:
            xs.add("g", self.ng_law)
        us = self.ul = Layout()
        for name in ("a0", "am", "a1"):
            us.add(name, na)
        self.nx, self.nu = xs.size, us.size

    def _stage_symbols(self, problem: MinTimeProblem) -> SimpleNamespace:
        """The stage variables (ordered x_0, u_0, ..., x_N), the parameters (as the
        collocation transcription: same ``parameters()``) and the per-point SX functions."""
        n, N, robot = self.n, self.N, problem.robot
        X = [ca.MX.sym(f"x{k}", self.nx) for k in range(N + 1)]
        U = [ca.MX.sym(f"u{k}", self.nu) for k in range(N)]
        parts = []
        for k in range(N):
            parts += [X[k], U[k]]
        parts.append(X[N])
        self.par = parameter_layout(n, self.m)
        p = ca.MX.sym("p", self.par.size)
        pv = self.par.unpack(p)
        col = ca.vec
        c = SimpleNamespace(X=X, U=U, w=ca.vertcat(*parts), p=p, pv=pv,
                            theta=col(pv["theta"]), p0=col(pv["p0"]), pT=col(pv["pT"]),
                            v0=col(pv["v0"]), t_ref=pv["T_ref"][0], l_ref=pv["L_ref"][0],
                            vr=col(pv["v_ref"]), ar=col(pv["a_ref"]), tr=col(pv["tau_ref"]),
                            kts=col(pv["ts_k"]))
        c.ach = c.ar[0:self.na]  # acceleration scales of the quadratic channels
        qs, qds = ca.SX.sym("q", n), ca.SX.sym("qd", n)
        pose = tool_pose(robot.geometry, qs)
        basis = motion_basis(robot)
        self.law_rank = basis.shape[1]
        c.bt = ca.DM(basis.T)
        p_sym, r_sym = pose[0:3, 3], pose[0:3, 0:3]
        self.pose_fn = ca.Function("pose", [qs], [p_sym, ca.vec(r_sym)])
        c.pos_fn = ca.Function("p", [qs], [p_sym])
        c.vel_fn = ca.Function("v", [qs, qds], [ca.jtimes(p_sym, qs, qds)])
        rdot = ca.reshape(ca.jtimes(ca.vec(r_sym), qs, qds), 3, 3)
        wm = ca.mtimes(r_sym.T, rdot)
        r0s = ca.SX.sym("R0", 3, 3)
        mm = ca.mtimes(r0s.T, r_sym)
        c.ori_fn = ca.Function("ori", [qs, qds, r0s],
                               [ca.vertcat(mm[2, 1] - mm[1, 2], mm[0, 2] - mm[2, 0],
                                           mm[1, 0] - mm[0, 1]),
                                ca.vertcat(wm[2, 1], wm[0, 2], wm[1, 0])])
        c.idyn = robot.parametric_functions["inverse_dynamics"]
        c.lo, c.hi = robot.limits.position_lower, robot.limits.position_upper
        c.jerk_mask = problem.jerk_mask
        c.ts_idx = np.flatnonzero(self.ts_mask).tolist()
        return c

    def _stage_rows(self, problem: MinTimeProblem, c):
        """The rows stage by stage, in fatrop's block layout: stage k's gap-closing rows, then
        its path constraints. Returns (rows, equality flags, kinds)."""
        g, eq, kinds = [], [], []
        stage: list = []  # this stage's path constraints, written after its gap

        def add(expr, kind, lb=None, ub=None):
            stage.append((ca.vec(expr), kind, lb, ub))

        def flush(gap=None):
            items = ([(gap, "eq", None, None)] if gap is not None else []) + stage
            for e, kind, lb, ub in items:
                g.append(e)
                kinds.append((kind, e.numel(), lb, ub))
                eq.extend([kind == "eq"] * e.numel())
            stage.clear()

        n, N, col = self.n, self.N, ca.vec
        for k in range(N + 1):
            xv = self.xl.unpack(c.X[k])
            y, yd = col(xv["y"]), col(xv["yd"]) * c.vr
            if k < N:
                uv = self.ul.unpack(c.U[k])
                y_1, yd_1 = self._interval_rows(c, k, xv, uv, y, yd, add)
            if k == N or k in self.switch:
                # the end (of the motion, or of the first phase): the previous interval's end
                # acceleration (at the switch the next phase starts with its own, above)
                self._efforts(c, y[0:n], yd[0:n], col(xv["ap"])[0:n] * c.ach[0:n], add)
            self._node_rows(c, k, y, yd, add)
            if k < N:  # the gap to the next stage
                nxt = [y_1, yd_1 / c.vr, col(uv["a1"]), col(xv["T"])]
                if self.ng_law:
                    nxt.append(col(xv["g"]))
                flush(c.X[k + 1] - ca.vertcat(*nxt))
            else:
                flush()
        return g, eq, kinds

    def _zacc(self, c, xv, uv, which, ph):
        """(m,) accelerations of all channels at 'a0' | 'am' | 'a1' (actual units)."""
        a = ca.vec(uv[which]) * c.ach
        if self.law == "accel_decel":
            return ca.vertcat(a, ca.vec(xv["g"])[ph] * c.ar[self.n])
        if self.law == "constant_acceleration":
            return ca.vertcat(a, ca.vec(xv["g"]))
        return a

    def _efforts(self, c, qq, vv, aa, add) -> None:
        """Effort rows (and torque-speed lines) of one point."""
        tau = c.idyn(qq, vv, aa, c.theta)
        add(tau / c.tr, "effort")
        idx = c.ts_idx
        for s1 in (1, -1) if idx else ():
            for s2 in (1, -1):
                add((s1 * tau[idx] + s2 * vv[idx] * c.kts[idx]) / c.tr[idx], "ts")

    def _interval_rows(self, c, k: int, xv, uv, y, yd, add):
        """Stage k's interval: acceleration continuity, efforts at the node and the midpoint,
        jerk at both ends, the midpoint's limits. Returns the end state (y(h), yd(h))."""
        n, col = self.n, ca.vec
        # acceleration continuity (not at the start, not at the phase switch)
        if 0 < k and k not in self.switch:
            add(col(uv["a0"]) - col(xv["ap"]), "eq")
        ph = self.phase_of[k]
        a0, am, a1 = (self._zacc(c, xv, uv, s, ph) for s in ("a0", "am", "a1"))
        h = col(xv["T"])[ph] * c.t_ref / self.intervals[ph]
        y_m = y + h / 2 * yd + h**2 / 96 * (7 * a0 + 6 * am - a1)
        yd_m = yd + h / 24 * (5 * a0 + 8 * am - a1)
        y_1 = y + h * yd + h**2 / 6 * (a0 + 2 * am)
        yd_1 = yd + h / 6 * (a0 + 4 * am + a1)
        self._efforts(c, y[0:n], yd[0:n], a0[0:n], add)
        self._efforts(c, y_m[0:n], yd_m[0:n], am[0:n], add)
        if np.any(c.jerk_mask):  # jerk at both ends of the interval
            jx = np.flatnonzero(c.jerk_mask).tolist()
            jl = col(c.pv["j_lim"])[jx]
            c0 = -3 * a0[jx] + 4 * am[jx] - a1[jx]
            c1 = a0[jx] - 4 * am[jx] + 3 * a1[jx]
            for cc in (c0, c1):
                add((cc - jl * h) / c.ar[jx], "le0")
                add((cc + jl * h) / c.ar[jx], "ge0")
        # the midpoint's position and velocity limits (bounds at the nodes)
        add(y_m[0:n], "box", c.lo, c.hi)
        add(yd_m[0:n] / c.vr[0:n], "box", -np.ones(n), np.ones(n))
        return y_1, yd_1

    def _node_rows(self, c, k: int, y, yd, add) -> None:
        """The law at the interval ends (nodes k >= 1), the initial velocity of
        constant_acceleration, and the kept orientation."""
        n, law, last, col = self.n, self.law, self.N, ca.vec
        q, qd = y[0:n], yd[0:n]
        v_scale = c.l_ref / c.t_ref
        if k >= 1 and law != "free":
            z, zd = y[n:], yd[n:]
            if law in ("path", "accel_decel"):
                where, speed = c.p0 + (c.pT - c.p0) * z, (c.pT - c.p0) * zd
            else:
                where, speed = z, zd
            if not (k == last and self.target_joints):
                add(ca.mtimes(c.bt, c.pos_fn(q) - where) / c.l_ref, "eq")
            if k != last or law == "constant_acceleration":
                add(ca.mtimes(c.bt, c.vel_fn(q, qd) - speed) / v_scale, "eq")
        elif k == last and law == "free" and not self.target_joints:
            add(ca.mtimes(c.bt, c.pos_fn(q) - c.pT) / c.l_ref, "eq")
        if k == 0 and law == "constant_acceleration" and self.v0_nonzero:
            add(ca.mtimes(c.bt, c.vel_fn(q, qd) - c.v0) / ca.fmax(ca.norm_2(c.v0), 1e-3), "eq")
        if self.keep_orientation and k >= 1:
            r0 = ca.reshape(col(c.pv["R0"]), 3, 3)
            o_pos, o_vel = c.ori_fn(q, qd, r0)
            if not (k == last and self.target_joints):
                add(o_pos, "eq")
            if k != last or law == "constant_acceleration":
                add(o_vel, "eq")

    def _stage_solver(self, c, g, eq, kinds, solver: dict) -> None:
        gexpr = ca.vertcat(*g)
        self.g_kinds = kinds
        self.ng = gexpr.numel()
        x0v = self.xl.unpack(c.X[0])
        u_all = ca.vertcat(*c.U)
        objective = ca.sum1(ca.vec(x0v["T"])) + REGULARISATION * ca.sumsqr(u_all) / u_all.numel()
        nlp = {"x": c.w, "p": c.p, "f": objective, "g": gexpr}
        self.compiled = False
        name = solver.get("name", "fatrop")
        opts = {"print_time": False, "expand": True}
        if name == "fatrop":
            opts.update({"structure_detection": "auto", "equality": eq,
                         "fatrop.print_level": int(solver.get("print_level", 0)),
                         "fatrop.tol": float(solver.get("tol", 1e-8)),
                         "fatrop.max_iter": int(solver.get("max_iter", 3000))})
        else:
            opts.update({"ipopt.print_level": int(solver.get("print_level", 0)),
                         "ipopt.tol": float(solver.get("tol", 1e-8)),
                         "ipopt.max_iter": int(solver.get("max_iter", 3000)),
                         "ipopt.max_cpu_time": float(solver.get("max_cpu_time", 300.0)),
                         "ipopt.mu_strategy": "adaptive", "ipopt.sb": "yes",
                         "ipopt.max_resto_iter": RESTO_MAX_ITER})
        self.solver_name = name
        self.solver = ca.nlpsol("mintime_stagewise", name, nlp, opts)

    # ----- numbers of one problem --------------------------------------------------------
    def _stage_bounds(self, problem, t_ref):
        n, m, na, P, N = self.n, self.m, self.na, self.n_phases, self.N
        lim = problem.robot.limits
        xs, us = self.xl, self.ul
        lbx, ubx = [], []
        _vr, ar = self.v_ref(problem, t_ref), self.a_ref(problem, t_ref)
        acc = lim.acceleration * getattr(problem, "acceleration_scale", 1.0)
        alim = np.where(np.isfinite(acc), acc / ar[:n], BIG)
        alim_ch = np.concatenate([alim, [BIG]]) if na > n else alim
        for k in range(N + 1):
            lo = {"y": np.concatenate([lim.position_lower, np.full(m - n, -BIG)]),
                  "yd": np.concatenate([-np.ones(n), np.full(m - n, -BIG)]),
                  "ap": -alim_ch, "T": np.full(P, MIN_PHASE_S / t_ref)}
            hi = {"y": np.concatenate([lim.position_upper, np.full(m - n, BIG)]),
                  "yd": np.concatenate([np.ones(n), np.full(m - n, BIG)]),
                  "ap": alim_ch, "T": np.full(P, phase_upper(t_ref) / t_ref)}
            if "g" in xs.slices:
                size = xs.shapes["g"][0]
                lo["g"], hi["g"] = np.full(size, -BIG), np.full(size, BIG)
                if self.law == "accel_decel":
                    lo["g"], hi["g"] = np.array([0.0, -BIG]), np.array([BIG, 0.0])
            if k == 0:
                lo["y"][:n] = hi["y"][:n] = problem.q_start
                if not self.v0_nonzero:
                    lo["yd"][:n] = hi["yd"][:n] = 0.0
                if self.law in ("path", "accel_decel"):
                    lo["y"][n] = hi["y"][n] = 0.0
                    lo["yd"][n] = hi["yd"][n] = 0.0
                elif self.law == "constant_acceleration":
                    vz = self._law_scales(problem, t_ref)[0]
                    lo["y"][n:] = hi["y"][n:] = problem.p_start
                    lo["yd"][n:] = hi["yd"][n:] = problem.v0 / vz
            if k == N:
                if self.law != "constant_acceleration":
                    lo["yd"][:n] = hi["yd"][:n] = 0.0
                if self.target_joints:
                    lo["y"][:n] = hi["y"][:n] = problem.q_target
                if self.law in ("path", "accel_decel"):
                    lo["y"][n] = hi["y"][n] = 1.0
                    lo["yd"][n] = hi["yd"][n] = 0.0
                elif self.law == "constant_acceleration":
                    lo["y"][n:] = hi["y"][n:] = problem.p_target
            lbx.append(xs.pack(lo))
            ubx.append(xs.pack(hi))
            jm = np.concatenate([problem.jerk_mask, np.zeros(na - n, bool)])
            if k == N and np.any(jm):  # a jerk-limited motion ends with zero acceleration
                lbx[-1][xs.slices["ap"]][jm] = 0.0
                ubx[-1][xs.slices["ap"]][jm] = 0.0
            if k < N:
                ulo = {s: -alim_ch.copy() for s in ("a0", "am", "a1")}
                uhi = {s: alim_ch.copy() for s in ("a0", "am", "a1")}
                if k == 0 and np.any(jm):  # and starts with zero acceleration
                    ulo["a0"][jm] = uhi["a0"][jm] = 0.0
                lbx.append(us.pack(ulo))
                ubx.append(us.pack(uhi))
        lbg, ubg = [], []
        for kind, size, lb, ub in self.g_kinds:
            if kind == "box":  # rows with their own bounds
                lbg.append(np.asarray(lb, float))
                ubg.append(np.asarray(ub, float))
            else:
                lo_g, hi_g = row_bounds(kind, size)
                lbg.append(lo_g)
                ubg.append(hi_g)
        return (np.concatenate(lbx), np.concatenate(ubx), np.concatenate(lbg),
                np.concatenate(ubg))

    def _pack_guess(self, problem, guess, t_ref):
        """The HS-mesh guess (``guess.initial_guess``) as stage vectors."""
        n, _m, na, N = self.n, self.m, self.na, self.N
        mesh = self.mesh
        vr, ar = self.v_ref(problem, t_ref), self.a_ref(problem, t_ref)
        z = guess.get("z", np.zeros((mesh.n_nodes, 0)))
        zd = guess.get("zd", np.zeros((mesh.n_nodes, 0)))
        y = np.hstack([guess["q"], z])
        yd = np.hstack([guess["qd"], zd]) / vr
        acc = guess["qdd"]  # (C, n)
        if self.law == "path":
            acc = np.hstack([acc, guess["zdd"]])
        acc = acc / ar[:na]
        T = np.asarray(guess["T"], float) / t_ref
        gl = None
        if self.law == "accel_decel":
            gl = np.asarray(guess["A"], float) / ar[n]
        elif self.law == "constant_acceleration":
            gl = np.asarray(guess["w"], float)
        out = []
        cp = mesh.control_pos
        for k in range(N + 1):
            node = 2 * k
            ph = self.phase_of[min(k, N - 1)]
            if k == 0:
                ap = acc[cp[(0, 0)]]
            else:
                php = self.phase_of[k - 1]
                ap = acc[cp[(php, node)]]
            vals = {"y": y[node], "yd": yd[node], "ap": ap, "T": T}
            if gl is not None:
                vals["g"] = gl
            out.append(self.xl.pack(vals))
            if k < N:
                out.append(self.ul.pack({"a0": acc[cp[(ph, node)]], "am": acc[cp[(ph, node + 1)]],
                                         "a1": acc[cp[(ph, node + 2)]]}))
        return np.concatenate(out)

    def solve(self, problem: MinTimeProblem, guess: dict) -> OcpResult:
        if problem.structure_key() != self.structure:
            raise ValueError("problem structure differs from the transcribed one")
        n, _m, _na, N, _P = self.n, self.m, self.na, self.N, self.n_phases
        t_ref = float(np.sum(guess["T"]))
        par = self.parameters(problem, t_ref)
        lbx, ubx, lbg, ubg = self._stage_bounds(problem, t_ref)
        w0 = np.clip(self._pack_guess(problem, guess, t_ref), lbx, ubx)
        t0 = time.perf_counter()
        sol = self.solver(x0=w0, p=par, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
        raise_if_interrupted(self.solver)
        solve_time = time.perf_counter() - t0
        stats = self.solver.stats()
        wopt = np.array(sol["x"]).ravel()
        vr, ar = self.v_ref(problem, t_ref), self.a_ref(problem, t_ref)
        nx, nu = self.nx, self.nu
        xs_ = [self.xl.unpack(wopt[k * (nx + nu): k * (nx + nu) + nx]) for k in range(N + 1)]
        us_ = [self.ul.unpack(wopt[k * (nx + nu) + nx: (k + 1) * (nx + nu)]) for k in range(N)]
        durations = xs_[0]["T"].ravel() * t_ref
        mesh = self.mesh
        K, C = mesh.n_nodes, mesh.n_controls
        q = np.zeros((K, n))
        qd = np.zeros((K, n))
        qdd = np.zeros((C, n))
        for k in range(N + 1):
            q[2 * k] = xs_[k]["y"].ravel()[:n]
            qd[2 * k] = xs_[k]["yd"].ravel()[:n] * vr[:n]
        for k in range(N):
            ph = self.phase_of[k]
            h = durations[ph] / mesh.intervals[ph]
            a0, am, a1 = (us_[k][s].ravel()[:n] * ar[:n] for s in ("a0", "am", "a1"))
            y0, v0_ = q[2 * k], qd[2 * k]
            q[2 * k + 1] = y0 + h / 2 * v0_ + h**2 / 96 * (7 * a0 + 6 * am - a1)
            qd[2 * k + 1] = v0_ + h / 24 * (5 * a0 + 8 * am - a1)
            cp = mesh.control_pos
            qdd[cp[(ph, 2 * k)]] = a0
            qdd[cp[(ph, 2 * k + 1)]] = am
            qdd[cp[(ph, 2 * k + 2)]] = a1
        times = mesh.node_times(durations)
        ctimes = times[mesh.control_nodes]
        robot = problem.robot
        tau = robot.inverse_dynamics(q[mesh.control_nodes], qd[mesh.control_nodes], qdd)
        traj = self._trajectory(problem, durations, q, qd, qdd, times)
        law_acc = xs_[0]["g"].ravel() if self.law == "constant_acceleration" else None
        success = bool(stats.get("success", False))
        status = str(stats.get("return_status", "unknown"))
        if self.solver_name == "fatrop":  # fatrop reports a number: name it like IPOPT does
            status = "Solve_Succeeded" if success else f"fatrop_return_flag_{status}"
        return OcpResult(
            success=success, status=status, cycle_time=float(np.sum(durations)),
            durations=durations, node_times=times, q=q, qd=qd, qdd_controls=qdd,
            tau_controls=tau, control_times=ctimes,
            iterations=int(stats.get("iter_count", -1)), solve_time=solve_time,
            setup_time=self.setup_time, law_acceleration=law_acc, trajectory=traj,
            stats={k: stats[k] for k in stats if isinstance(stats[k], (int, float, str, bool))})
