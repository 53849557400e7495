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
    """q (n,) -> (tool position (3,), tool Jacobian (3, n), dense): ``robot.tool_position``
    and ``robot.tool_jacobian`` (the same Functions, the same numbers) in one call."""
    f = robot._wrapped.get("position_and_jacobian")
    if f is None:
        fp, fj = robot.functions["tool_position"], robot.functions["tool_jacobian"]
        q = ca.MX.sym("q", robot.n_dof)
        f = robot._wrapped.setdefault("position_and_jacobian", ca.Function(
            "position_and_jacobian", [q], [fp(q), ca.densify(fj(q))]))
    return f


DLS_DAMPING = 1e-4  # of the damped least-squares step, m^2
DLS_CONVERGED = 1e-10  # m: a point this close needs no further step


def _held_step(robot) -> ca.Function:
    """(q (n,), target (3,)) -> q after one damped least-squares step towards the target, a
    joint that the step pushes out of its range held (its Jacobian column dropped, until no
    further joint is), clipped to the limits; no step once the point is within DLS_CONVERGED
    (where the numpy loop it replaced stopped)."""
    fp, fj = robot.functions["tool_position"], robot.functions["tool_jacobian"]
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    q, target = ca.SX.sym("q", robot.n_dof), ca.SX.sym("p", 3)
    damping = DLS_DAMPING * ca.SX.eye(3)

    def dls(jac, err):
        return ca.mtimes(jac.T, ca.solve(ca.mtimes(jac, jac.T) + damping, err))

    err, jac = target - fp(q), fj(q)
    step = dls(jac, err)
    held = ca.SX.zeros(robot.n_dof)
    for _ in range(robot.n_dof):  # each round holds the joints newly pushed out (none: same)
        out = (1 - held) * ca.logic_or(ca.logic_and(q <= lo, step < 0),
                                       ca.logic_and(q >= hi, step > 0))
        held = ca.fmax(held, out)
        step = dls(ca.mtimes(jac, ca.diag(1 - held)), err)
    q_next = ca.if_else(ca.norm_2(err) < DLS_CONVERGED, q, ca.fmin(ca.fmax(q + step, lo), hi))
    return ca.Function("held_step", [q, target], [q_next])


def _held_walk(robot, iterations: int, count: int) -> ca.Function:
    """``iterations`` of ``_held_step`` (``fold``) at each of ``count`` points, each seeded by
    the previous (``mapaccum``): (q_start (n,), points (3, count)) -> joints (n, count). One
    call instead of a Python loop of CasADi calls: the law-path check's 41 points x 20 steps
    0.027 s -> ~3 ms (issue 13). Remembered on the robot, per form and number of points."""
    key = ("held_walk", iterations, count)
    walk = robot._wrapped.get(key)
    if walk is None:
        point = robot._wrapped.get(("held_point", iterations))
        if point is None:
            step = _held_step(robot)
            q, target = ca.MX.sym("q", robot.n_dof), ca.MX.sym("p", 3)
            point = ca.Function("held_point", [q, target],
                                [step.fold(iterations)(q, ca.repmat(target, 1, iterations))])
            point = robot._wrapped.setdefault(("held_point", iterations), point)
        walk = robot._wrapped.setdefault(key, point.mapaccum("held_walk", count))
    return walk


def follow_path(robot, q_start, points, iterations: int = 8, hold_at_limits: bool = False):
    """Damped least-squares IK along gripper points (M, 3), each seeded by the previous.

    ``hold_at_limits``: a joint at a limit whose step points out of its range is left out of
    that step (its column of the Jacobian dropped), so that the other joints make up for it.
    Plain clipping instead takes many small steps there: from the paper job's start, with
    its q5 at a limit, 20 steps left 3.5 mm of gap where these reach the line."""
    points = np.asarray(points, float).reshape(-1, 3)
    if hold_at_limits and len(points):
        walk = _held_walk(robot, int(iterations), len(points))
        return np.array(walk(np.asarray(q_start, float), points.T)).T
    return _walk_in_numpy(robot, q_start, points, iterations)


def _walk_in_numpy(robot, q_start, points, iterations: int) -> np.ndarray:
    """``follow_path`` without holding, point by point in numpy (LAPACK's 3x3 solves). The
    initial guesses walk this way: IPOPT's path from a guess can turn on its last bits (the
    CasADi walk, the same steps to 1e-16, took the constant-acceleration example job to
    another local optimum, 0.912 -> 0.940 s), and the golden file holds these numbers."""
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    qs = np.zeros((len(points), robot.n_dof))
    q = np.asarray(q_start, float).copy()
    # evaluated in place through memoryviews: ~2 us a call where a call with numpy arguments
    # takes ~30 (the loop's cost, 0.09 s for the paper job's guess); a buffer per call, so
    # that threads never share one
    buffer, evaluate = _position_and_jacobian(robot).buffer()
    q_in, p_out = np.zeros(robot.n_dof), np.zeros(3)
    jac_out = np.zeros((robot.n_dof, 3))  # column-major (3, n): its transpose
    buffer.set_arg(0, memoryview(q_in))
    buffer.set_res(0, memoryview(p_out))
    buffer.set_res(1, memoryview(jac_out))
    damping = DLS_DAMPING * np.eye(3)
    for k, target in enumerate(points):
        for _ in range(iterations):
            q_in[:] = q
            evaluate()
            err = target - p_out
            if np.linalg.norm(err) < DLS_CONVERGED:
                break
            jac = np.ascontiguousarray(jac_out.T)  # (the layout np.array(DM) gives: BLAS
            # sums in another order for another layout, and the guess must keep its bits)
            step = jac.T @ np.linalg.solve(jac @ jac.T + damping, err)
            q = np.minimum(np.maximum(q + step, lo), hi)  # np.clip's numbers, a third the time
        qs[k] = q
    return qs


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
