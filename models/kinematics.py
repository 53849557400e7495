"""Inverse kinematics of the gripper point (and optionally the tool orientation).

A small bound-constrained least-squares NLP (IPOPT) per geometry, built once and reused:

    min_q  |p(q) - p*|^2 + w_R |R(q) - R*|_F^2 + eps |q - q_seed|^2,   q in the joint limits
"""

from __future__ import annotations

from functools import lru_cache

import casadi as ca
import numpy as np

from .dynamics import Geometry, tool_pose
from .errors import raise_if_interrupted


@lru_cache(maxsize=16)
def _ik_solver(geom: Geometry, with_rotation: bool):
    n = geom.n_dof
    q = ca.SX.sym("q", n)
    target = ca.SX.sym("p", 3)
    seed = ca.SX.sym("seed", n)
    rot = ca.SX.sym("R", 9)
    pose = tool_pose(geom, q)
    err = pose[0:3, 3] - target
    cost = ca.sumsqr(err) + 1e-8 * ca.sumsqr(q - seed)
    if with_rotation:
        cost += 0.1 * ca.sumsqr(ca.vec(pose[0:3, 0:3]) - rot)
    opts = {"ipopt.print_level": 0, "print_time": False, "ipopt.tol": 1e-14,
            "ipopt.acceptable_tol": 1e-12, "ipopt.max_iter": 300, "ipopt.sb": "yes"}
    ls = ca.nlpsol("ik_ls", "ipopt", {"x": q, "p": ca.vertcat(target, seed, rot), "f": cost}, opts)
    g = err
    if with_rotation:
        g = ca.vertcat(g, ca.vec(pose[0:3, 0:3]) - rot)
    eq = ca.nlpsol("ik_eq", "ipopt", {"x": q, "p": ca.vertcat(target, seed, rot),
                                      "f": ca.sumsqr(q - seed), "g": g}, opts)
    return ls, eq


def inverse_kinematics(robot, position, seed=None, rotation=None, restarts: int = 8,
                       rng_seed: int = 0):
    """Joint values reaching ``position`` (3,) [m]; returns (q (n,), distance_m).

    ``distance_m`` is the remaining gripper distance from the target (0 when reachable): a
    target outside the workspace gives the best approach and how far it stays. ``seed`` (n,)
    selects the branch; further restarts from random configurations are tried if it fails.
    """
    ls_solver, eq_solver = _ik_solver(robot.geometry, rotation is not None)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    target = np.asarray(position, dtype=float)
    rot = np.zeros(9) if rotation is None else np.asarray(rotation, float).T.ravel()
    seeds = [np.clip(np.asarray(seed, float), lo, hi)] if seed is not None else []
    slo, shi = robot.sampling_bounds()  # finite even for a continuous joint
    seeds.append(0.5 * (slo + shi))
    rng = np.random.default_rng(rng_seed)
    seeds.extend(robot.random_configurations(restarts, rng))
    best = (None, np.inf, np.inf)
    ng = 3 + (9 if rotation is not None else 0)
    for s in seeds:
        par = np.concatenate([target, seeds[0], rot])
        # fewer joints than equations: the equality form is overconstrained, least squares only
        sol = None
        if robot.n_dof >= ng:
            sol = eq_solver(x0=s, p=par, lbx=lo, ubx=hi, lbg=np.zeros(ng), ubg=np.zeros(ng))
            raise_if_interrupted(eq_solver)
        if sol is None or not eq_solver.stats()["success"]:
            sol = ls_solver(x0=s, p=par, lbx=lo, ubx=hi)
            raise_if_interrupted(ls_solver)
        q = np.array(sol["x"]).ravel()
        dist = float(np.linalg.norm(robot.tool_position(q) - target))
        if rotation is not None:
            dist_r = float(np.linalg.norm(robot.forward_kinematics(q)[0:3, 0:3] - rotation))
            score = dist + dist_r
        else:
            score = dist
        if score < best[1] - 1e-12:
            best = (q, score, dist)
        if score < 1e-9:
            break
    return best[0], best[2]


def _position_and_jacobian(robot):
    """q (n,) -> (tool position (3,), tool Jacobian (3, n)): ``robot.tool_position`` and
    ``robot.tool_jacobian`` (the same Functions, the same numbers) in one call."""
    f = robot._wrapped.get("position_and_jacobian")
    if f is None:
        fp, fj = robot.functions["tool_position"], robot.functions["tool_jacobian"]
        q = ca.MX.sym("q", robot.n_dof)
        f = robot._wrapped["position_and_jacobian"] = ca.Function(
            "position_and_jacobian", [q], [fp(q), fj(q)])
    return f


def follow_path(robot, q_start, points, iterations: int = 8, hold_at_limits: bool = False):
    """Damped least-squares IK along gripper points (M, 3), each seeded by the previous.

    ``hold_at_limits``: a joint at a limit whose step points out of its range is left out of
    that step (its column of the Jacobian dropped), so that the other joints make up for it.
    Plain clipping instead takes many small steps there: from the paper job's start, with
    its q5 at a limit, 20 steps left 3.5 mm of gap where these reach the line."""
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    qs = np.zeros((len(points), robot.n_dof))
    q = np.asarray(q_start, float).copy()
    lam = 1e-4
    pos_jac = _position_and_jacobian(robot)
    damping = lam * np.eye(3)
    for k, target in enumerate(points):
        for _ in range(iterations):
            p, jac = pos_jac(q)
            err = target - np.array(p).ravel()
            if np.linalg.norm(err) < 1e-10:
                break
            jac = np.array(jac)
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping, err)
            if hold_at_limits:
                step = _held_step(jac, err, damping, q, step, lo, hi)
            q = np.clip(q + step, lo, hi)
        qs[k] = q
    return qs


def _held_step(jac, err, damping, q, step, lo, hi):
    """The damped least-squares step with the joints at a limit that it pushes outward left
    out, until no further joint is (at most once per joint)."""
    held = np.zeros(q.shape, bool)
    for _ in range(q.size):
        out = ~held & (((q <= lo) & (step < 0)) | ((q >= hi) & (step > 0)))
        if not out.any():
            break
        held |= out
        jac = np.where(held, 0.0, jac)
        step = jac.T @ np.linalg.solve(jac @ jac.T + damping, err)
    return step


def follow_pose_path(robot, q_start, points, keyframes: int = 21):
    """Joints along gripper points (M, 3) that also keep the tool's start orientation:
    inverse kinematics with the rotation at ``keyframes`` points spread along the path (each
    seeded by the previous), joints interpolated linearly in path length in between."""
    points = np.asarray(points, float)
    r0 = robot.forward_kinematics(np.asarray(q_start, float))[0:3, 0:3]
    arc = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(points, axis=0), axis=1))])
    if arc[-1] <= 0:
        return np.tile(np.asarray(q_start, float), (len(points), 1))
    keys = np.linspace(0.0, arc[-1], keyframes)
    kq = [np.asarray(q_start, float)]
    for a in keys[1:]:
        i = min(int(np.searchsorted(arc, a)), len(points) - 1)
        q, _ = inverse_kinematics(robot, points[i], seed=kq[-1], rotation=r0, restarts=2)
        kq.append(q)
    kq = np.array(kq)
    return np.column_stack([np.interp(arc, keys, kq[:, j]) for j in range(kq.shape[1])])
