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

Stage k, ``x_k = [q, z, qd/v_ref, zd/v_ref_z, a_prev/a_ref (channels), T_hat (P), A (P, accel_decel) |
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

import casadi as ca
import numpy as np

from models.dynamics import tool_pose

from ocp.problem.min_time import MinTimeProblem
from ocp.problem.transcription import (
    REGULARISATION,
    Collocation,
    Layout,
    Mesh,
    OcpResult,
    TranscribedProblem,
    motion_basis,
    parameter_layout,
    row_bounds,
)

log = logging.getLogger(__name__)

BIG = 1e20


class StagewiseProblem(TranscribedProblem):
    """The HS transcription in stage-wise form, solved by fatrop (or IPOPT, for comparison)."""

    def __init__(self, problem: MinTimeProblem, method: Collocation, solver: dict):
        if method.scheme != "hermite_simpson":
            raise ValueError("the stage-wise (fatrop) transcription is Hermite-Simpson only")
        t0 = time.perf_counter()
        self.method = method
        self.structure = problem.structure_key()
        self.solver_opts = dict(solver)
        robot = problem.robot
        n = self.n = robot.n_dof
        P = self.n_phases = problem.n_phases
        nint = method.intervals
        intervals = [nint // 2, nint - nint // 2] if P == 2 else [nint]
        self.dmat = None
        self.mesh = Mesh(P, intervals, np.array([0.0, 0.5, 1.0]), "hermite_simpson")
        self.law = law = problem.law
        self.target_joints = problem.q_target is not None
        self.keep_orientation = problem.keep_orientation
        self.v0_nonzero = bool(np.any(problem.v0 != 0))
        self.ts_mask = problem.torque_speed_slope > 0
        nz = self.nz = {"free": 0, "path": 1, "accel_decel": 1, "constant_acceleration": 3}[law]
        m = self.m = n + nz
        na = self.na = n + (1 if law == "path" else 0)  # channels with a quadratic acceleration
        ng_law = {"accel_decel": P, "constant_acceleration": 3}.get(law, 0)
        N = self.N = nint
        phase_of = [k for k, nk in enumerate(intervals) for _ in range(nk)]
        self.phase_of = phase_of
        switch = {intervals[0]} if P == 2 else set()  # stage where the second phase starts

        # stage layout
        xs = self.xl = Layout()
        xs.add("y", m)
        xs.add("yd", m)
        xs.add("ap", na)
        xs.add("T", P)
        if ng_law:
            xs.add("g", ng_law)
        us = self.ul = Layout()
        us.add("a0", na)
        us.add("am", na)
        us.add("a1", na)
        nx, nu = xs.size, us.size
        self.nx, self.nu = nx, nu
        X = [ca.MX.sym(f"x{k}", nx) for k in range(N + 1)]
        U = [ca.MX.sym(f"u{k}", nu) for k in range(N)]
        parts = []
        for k in range(N):
            parts += [X[k], U[k]]
        parts.append(X[N])
        w = ca.vertcat(*parts)

        # parameters: as the collocation transcription (same ``parameters()``)
        self.par = par = parameter_layout(n, m)
        p = ca.MX.sym("p", par.size)
        pv = par.unpack(p)
        col = ca.vec
        theta = col(pv["theta"])
        p0, pT, v0 = col(pv["p0"]), col(pv["pT"]), col(pv["v0"])
        t_ref, l_ref = pv["T_ref"][0], pv["L_ref"][0]
        vr, ar, tr = col(pv["v_ref"]), col(pv["a_ref"]), col(pv["tau_ref"])
        kts = col(pv["ts_k"])
        ach = ar[0:na]  # acceleration scales of the quadratic channels

        # per-point functions (SX)
        qs, qds = ca.SX.sym("q", n), ca.SX.sym("qd", n)
        pose = tool_pose(robot.geometry, qs)
        basis = motion_basis(robot)
        self.law_rank = basis.shape[1]
        bt = ca.DM(basis.T)
        p_sym, r_sym = pose[0:3, 3], pose[0:3, 0:3]
        self.pose_fn = ca.Function("pose", [qs], [p_sym, ca.vec(r_sym)])
        pos_fn = ca.Function("p", [qs], [p_sym])
        vel_fn = ca.Function("v", [qs, qds], [ca.jtimes(p_sym, qs, qds)])
        rdot = ca.reshape(ca.jtimes(ca.vec(r_sym), qs, qds), 3, 3)
        wm = ca.mtimes(r_sym.T, rdot)
        r0s = ca.SX.sym("R0", 3, 3)
        mm = ca.mtimes(r0s.T, r_sym)
        ori_fn = ca.Function("ori", [qs, qds, r0s],
                             [ca.vertcat(mm[2, 1] - mm[1, 2], mm[0, 2] - mm[2, 0],
                                         mm[1, 0] - mm[0, 1]),
                              ca.vertcat(wm[2, 1], wm[0, 2], wm[1, 0])])
        idyn = robot.parametric_functions["inverse_dynamics"]
        lim = robot.limits
        lo, hi = lim.position_lower, lim.position_upper

        g, eq, kinds = [], [], []
        stage: list = []  # this stage's path constraints, written after its gap

        def add(expr, kind, lb=None, ub=None):
            stage.append((ca.vec(expr), kind, lb, ub))

        def flush(gap=None):
            # fatrop's block layout: stage k's gap-closing rows, then its path constraints
            items = ([(gap, "eq", None, None)] if gap is not None else []) + stage
            for e, kind, lb, ub in items:
                g.append(e)
                kinds.append((kind, e.numel(), lb, ub))
                eq.extend([kind == "eq"] * e.numel())
            stage.clear()

        def unpack(xk):
            return xs.unpack(xk)

        def actual(xv):
            y = col(xv["y"])
            yd = col(xv["yd"]) * vr
            return y, yd

        def zacc(xv, uv, which, ph):
            """(m,) accelerations of all channels at 'a0' | 'am' | 'a1' (actual units)."""
            a = col(uv[which]) * ach
            if law == "accel_decel":
                return ca.vertcat(a, col(xv["g"])[ph] * ar[n])
            if law == "constant_acceleration":
                return ca.vertcat(a, col(xv["g"]))
            return a

        ts_idx = np.flatnonzero(self.ts_mask).tolist()

        def efforts(qq, vv, aa):
            """Effort rows (and torque-speed lines) of one point."""
            tau = idyn(qq, vv, aa, theta)
            add(tau / tr, "effort")
            for s1 in (1, -1) if ts_idx else ():
                for s2 in (1, -1):
                    add((s1 * tau[ts_idx] + s2 * vv[ts_idx] * kts[ts_idx]) / tr[ts_idx], "ts")

        v_scale = l_ref / t_ref
        last = N
        for k in range(N + 1):
            xv = unpack(X[k])
            y, yd = actual(xv)
            q, qd = y[0:n], yd[0:n]
            if k < N:
                uv = us.unpack(U[k])
                # acceleration continuity (not at the start, not at the phase switch)
                if 0 < k and k not in switch:
                    add(col(uv["a0"]) - col(xv["ap"]), "eq")
                ph = phase_of[k]
                a0, am, a1 = (zacc(xv, uv, s, ph) for s in ("a0", "am", "a1"))
                h = col(xv["T"])[ph] * t_ref / intervals[ph]
                y_m = y + h / 2 * yd + h**2 / 96 * (7 * a0 + 6 * am - a1)
                yd_m = yd + h / 24 * (5 * a0 + 8 * am - a1)
                y_1 = y + h * yd + h**2 / 6 * (a0 + 2 * am)
                yd_1 = yd + h / 6 * (a0 + 4 * am + a1)
                # efforts at the node (a0) and the midpoint (am)
                efforts(q, qd, a0[0:n])
                efforts(y_m[0:n], yd_m[0:n], am[0:n])
                if np.any(problem.jerk_mask):  # jerk at both ends of the interval
                    jx = np.flatnonzero(problem.jerk_mask).tolist()
                    jl = col(pv["j_lim"])[jx]
                    c0 = -3 * a0[jx] + 4 * am[jx] - a1[jx]
                    c1 = a0[jx] - 4 * am[jx] + 3 * a1[jx]
                    for c in (c0, c1):
                        add((c - jl * h) / ar[jx], "le0")
                        add((c + jl * h) / ar[jx], "ge0")
                # the midpoint's position and velocity limits (bounds at the nodes)
                add(y_m[0:n], "box", lo, hi)
                add(yd_m[0:n] / vr[0:n], "box", -np.ones(n), np.ones(n))
            if k == N or k in switch:
                # the end (of the motion, or of the first phase): the previous interval's end
                # acceleration (at the switch the next phase starts with its own, above)
                efforts(q, qd, col(xv["ap"])[0:n] * ach[0:n])
            # the law at the interval ends (nodes k >= 1)
            if k >= 1 and law != "free":
                z, zd = y[n:], yd[n:]
                if law in ("path", "accel_decel"):
                    where, speed = p0 + (pT - p0) * z, (pT - p0) * zd
                else:
                    where, speed = z, zd
                if not (k == last and self.target_joints):
                    add(ca.mtimes(bt, pos_fn(q) - where) / l_ref, "eq")
                if k != last or law == "constant_acceleration":
                    add(ca.mtimes(bt, vel_fn(q, qd) - speed) / v_scale, "eq")
            elif k == last and law == "free" and not self.target_joints:
                add(ca.mtimes(bt, pos_fn(q) - pT) / l_ref, "eq")
            if k == 0 and law == "constant_acceleration" and self.v0_nonzero:
                add(ca.mtimes(bt, vel_fn(q, qd) - v0) / ca.fmax(ca.norm_2(v0), 1e-3), "eq")
            if self.keep_orientation and k >= 1:
                r0 = ca.reshape(col(pv["R0"]), 3, 3)
                o_pos, o_vel = ori_fn(q, qd, r0)
                if not (k == last and self.target_joints):
                    add(o_pos, "eq")
                if k != last or law == "constant_acceleration":
                    add(o_vel, "eq")
            if k < N:  # the gap to the next stage
                nxt = [y_1, yd_1 / vr, col(uv["a1"]), col(xv["T"])]
                if ng_law:
                    nxt.append(col(xv["g"]))
                flush(X[k + 1] - ca.vertcat(*nxt))
            else:
                flush()
        gexpr = ca.vertcat(*g)
        self.g_kinds = kinds
        self.ng = gexpr.numel()
        x0v = unpack(X[0])
        u_all = ca.vertcat(*[U[k] for k in range(N)])
        objective = ca.sum1(col(x0v["T"])) + REGULARISATION * ca.sumsqr(u_all) / u_all.numel()
        nlp = {"x": w, "p": p, "f": objective, "g": gexpr}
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
                         "ipopt.mu_strategy": "adaptive", "ipopt.sb": "yes"})
        self.solver_name = name
        self.solver = ca.nlpsol("mintime_stagewise", name, nlp, opts)
        self.setup_time = time.perf_counter() - t0
        log.info("built stage-wise NLP (%s): %d variables, %d constraints in %.2f s", name,
                 w.numel(), self.ng, self.setup_time)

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
                  "ap": -alim_ch, "T": np.full(P, 1e-3 / t_ref)}
            hi = {"y": np.concatenate([lim.position_upper, np.full(m - n, BIG)]),
                  "yd": np.concatenate([np.ones(n), np.full(m - n, BIG)]),
                  "ap": alim_ch, "T": np.full(P, 1e3 / t_ref)}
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
