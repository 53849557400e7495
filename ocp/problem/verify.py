"""Verification of an OCP solution between its nodes (issue: dense torque check, law residual,
forward simulation drift)."""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from ocp.problem.min_time import MinTimeProblem
from ocp.problem.transcription import OcpResult


def law_points(problem: MinTimeProblem, res: OcpResult, times: np.ndarray) -> np.ndarray | None:
    """The law's gripper point at ``times`` (M, 3) for the OCP's timing; None for ``free``."""
    p0, pT = problem.p_start, problem.p_target
    if problem.law == "constant_acceleration":
        w = res.law_acceleration
        return p0 + np.outer(times, problem.v0) + 0.5 * np.outer(times**2, w)
    if problem.law == "accel_decel":
        t1, t2 = res.durations
        tt = t1 + t2
        local = times - t1
        sigma = np.where(times <= t1, times**2 / (t1 * tt),
                         t1 / tt + 2 * local / tt - local**2 / (t2 * tt))
        return p0 + np.outer(np.clip(sigma, 0, 1), pT - p0)
    return None


def distance_to_law_path(problem: MinTimeProblem, res: OcpResult, points: np.ndarray) -> float:
    """Largest distance [m] of gripper points (M, 3) from the law's geometric path (timing
    ignored): the segment for path/accel_decel, the parabola for constant_acceleration."""
    p0, pT = problem.p_start, problem.p_target
    if problem.law in ("path", "accel_decel"):
        d = pT - p0
        ll = float(d @ d)
        s = np.clip(((points - p0) @ d) / ll, 0, 1) if ll > 0 else np.zeros(len(points))
        return float(np.max(np.linalg.norm(points - (p0 + np.outer(s, d)), axis=1)))
    if problem.law == "constant_acceleration":
        curve = law_points(problem, res, np.linspace(0, res.cycle_time, 4001))
        best = np.full(len(points), np.inf)
        for chunk in range(0, len(curve), 500):
            c = curve[chunk:chunk + 500]
            dist = np.linalg.norm(points[:, None, :] - c[None, :, :], axis=2).min(axis=1)
            best = np.minimum(best, dist)
        return float(best.max())
    return 0.0


@lru_cache(maxsize=8)
def _step_integrator(geom, n: int):
    from models.dynamics import build_functions, theta_size

    fd = build_functions(geom)["forward_dynamics"]
    x = ca.SX.sym("x", 2 * n)
    tau0, tau1 = ca.SX.sym("tau0", n), ca.SX.sym("tau1", n)
    h = ca.SX.sym("h")
    theta = ca.SX.sym("theta", theta_size(n))
    s = ca.SX.sym("s")  # normalised time in [0, 1]
    tau = tau0 + s * (tau1 - tau0)
    qdd = fd(x[:n], x[n:], tau, theta)
    dae = {"x": x, "t": s, "p": ca.vertcat(tau0, tau1, h, theta),
           "ode": h * ca.vertcat(x[n:], qdd)}
    return ca.integrator("sim", "cvodes", dae, 0.0, 1.0,
                         {"abstol": 1e-10, "reltol": 1e-10, "max_num_steps": 20000})


def dense_times(res: OcpResult, factor: int = 10) -> np.ndarray:
    """Times ``factor`` x denser than the OCP's nodes, both ends included: where the motion
    between the nodes is checked."""
    return np.linspace(0.0, res.cycle_time, factor * (len(res.node_times) - 1) + 1)


def verify_ocp(problem: MinTimeProblem, res: OcpResult, dense_factor: int = 10,
               simulate: bool = False) -> dict:
    """Figures of the OCP solution on a grid ``dense_factor`` x denser than its nodes; with
    ``simulate`` also ``simulation_drift`` (``simulate_drift``: a CVODES forward simulation of
    the OCP's efforts, 0.2 s on the paper job; no check and no table depends on it, so it is
    the job key ``verify.simulate``, off by default)."""
    robot = problem.robot
    traj = res.trajectory
    t = dense_times(res, dense_factor)
    q, qd, qdd = traj.sample(t)
    tau = robot.inverse_dynamics(q, qd, qdd)
    lim = problem.effort_limit
    out = {
        "dense_points": int(t.size),
        "max_torque_ratio": float(np.max(np.abs(tau) / lim)),
        "max_velocity_ratio": float(np.max(np.abs(qd) / problem.velocity_limit)),
    }
    acc = robot.limits.acceleration
    finite = np.isfinite(acc)
    out["max_acceleration_ratio"] = (float(np.max(np.abs(qdd[:, finite]) / acc[finite]))
                                     if finite.any() else None)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    out["max_position_violation"] = float(max(0.0, np.max(lo - q), np.max(q - hi)))
    tool = robot.tool_position(q)
    lp = law_points(problem, res, t)
    if lp is not None:
        out["law_residual_m"] = float(np.max(np.linalg.norm(tool - lp, axis=1)))
    elif problem.law == "path":
        out["law_residual_m"] = distance_to_law_path(problem, res, tool)
    else:
        out["law_residual_m"] = 0.0
    if problem.keep_orientation:
        out["orientation_residual_rad"] = orientation_residual(robot, problem.q_start, q)
    out["target_error_m"] = float(np.linalg.norm(tool[-1] - problem.p_target))
    if simulate:
        out["simulation_drift"] = simulate_drift(problem, res)
    return out


def orientation_residual(robot, q_start, q) -> float:
    """Largest rotation angle [rad] between the tool frame at joint positions ``q`` (M, n) and
    the tool frame at ``q_start`` (what ``orientation: keep`` holds)."""
    q = np.atleast_2d(np.asarray(q, float))
    fn = _rotation_fn(robot.geometry, robot.n_dof)
    r0 = np.array(fn(np.asarray(q_start, float))).reshape(3, 3, order="F")
    rs = np.array(fn.map(q.shape[0])(q.T)).reshape(3, 3, -1, order="F")
    cos = (np.einsum("ij,ijk->k", r0, rs) - 1.0) / 2.0  # (tr(R0^T R) - 1) / 2
    return float(np.max(np.arccos(np.clip(cos, -1.0, 1.0))))


@lru_cache(maxsize=8)
def _rotation_fn(geom, n: int):
    from models.dynamics import tool_pose

    qs = ca.SX.sym("q", n)
    return ca.Function("tool_rotation", [qs], [ca.vec(tool_pose(geom, qs)[0:3, 0:3])])


def simulate_drift(problem: MinTimeProblem, res: OcpResult) -> dict:
    """Apply the OCP's efforts (linear between nodes) to the forward dynamics; drift at the end."""
    robot = problem.robot
    n = robot.n_dof
    sim = _step_integrator(robot.geometry, n)
    times = res.node_times
    q_n, qd_n, qdd_n = res.trajectory.sample(times)
    tau_n = robot.inverse_dynamics(q_n, qd_n, qdd_n)
    x = np.concatenate([q_n[0], qd_n[0]])
    theta = robot.theta
    worst_q = 0.0
    for k in range(len(times) - 1):
        h = times[k + 1] - times[k]
        if h <= 0:
            continue
        try:
            x = np.array(sim(x0=x, p=np.concatenate([tau_n[k], tau_n[k + 1], [h],
                                                       theta]))["xf"]).ravel()
        except RuntimeError as exc:  # CVODES gave up (stiff or diverging open-loop motion)
            return {"failed": f"the forward simulation stopped in interval {k}: "
                              f"{str(exc).splitlines()[0][:200]}",
                    "max_joint_drift": None, "final_joint_drift": None,
                    "final_gripper_drift_m": None}
        worst_q = max(worst_q, float(np.max(np.abs(x[:n] - q_n[k + 1]))))
    tool_end = robot.tool_position(x[:n])
    return {"max_joint_drift": worst_q,
            "final_joint_drift": float(np.max(np.abs(x[:n] - q_n[-1]))),
            "final_gripper_drift_m": float(np.linalg.norm(tool_end - robot.tool_position(q_n[-1])))}
