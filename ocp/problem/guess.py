"""Initial guesses: inverse kinematics along the law (not a straight line in joint space)."""

from __future__ import annotations

import numpy as np

from models.kinematics import follow_path, follow_pose_path
from ocp.problem.min_time import MinTimeProblem, beyond
from ocp.problem.transcription import TranscribedProblem


GUESS_SLOWDOWN = 2.5


def joint_time_estimate(problem: MinTimeProblem, q_end: np.ndarray) -> float:
    """Slowest joint's rest-to-rest time under its velocity and acceleration limits."""
    lim = problem.robot.limits
    dq = np.abs(q_end - problem.q_start)
    vmax = problem.velocity_limit
    amax = np.where(np.isfinite(lim.acceleration), lim.acceleration, 5.0 * vmax)
    t_bang = 2.0 * np.sqrt(dq / amax)
    t_trap = dq / vmax + vmax / amax
    t = np.where(dq * amax <= vmax**2, t_bang, t_trap)
    if problem.jerk_limited:  # the acceleration ramps: about a / J more
        jerk = lim.jerk
        t = t + np.where(problem.jerk_mask & (dq > 0), amax / np.where(np.isfinite(jerk), jerk,
                                                                         np.inf), 0.0)
    return float(max(np.max(t), 0.05))


#: the free law's straight-line guess "missed" its target when its last point is farther from
#: it than this, per metre of the robot's reach (the line's IK converges to ~1e-10 m)
GUESS_MISS = 1e-4


def _line_missed(problem: MinTimeProblem, q_end: np.ndarray) -> bool:
    """Whether the free law's straight-line guess ended away from the target (a joint limit
    stopped its IK): ``problem.law == "free"``, gripper at ``q_end`` farther than GUESS_MISS
    per metre of reach from ``p_target``."""
    if problem.law != "free":
        return False
    miss = float(np.linalg.norm(np.ravel(problem.robot.tool_position(q_end)) - problem.p_target))
    return beyond(miss, GUESS_MISS, problem.robot)


def sigma_min_jerk(s):
    """Rest-to-rest progress 0 -> 1 with zero acceleration at both ends (10 s^3 - 15 s^4 +
    6 s^5): the guess for a jerk-limited OCP. Returns (sigma, dsigma/ds)."""
    s = np.clip(s, 0.0, 1.0)
    return 10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4


def sigma_rest_to_rest(s):
    """Smooth rest-to-rest progress 0 -> 1 (accel/decel halves) for s in [0, 1]."""
    s = np.clip(s, 0.0, 1.0)
    return np.where(s < 0.5, 2 * s**2, 1 - 2 * (1 - s) ** 2)


def initial_guess(problem: MinTimeProblem, tp: TranscribedProblem, q_end_hint=None) -> dict:
    """Guess for ``tp.solve``: the law's gripper points at the node times, joints by IK."""
    robot = problem.robot
    p0, pT = problem.p_start, problem.p_target
    q_end = problem.q_target if problem.q_target is not None else q_end_hint
    # a slow guess (2.5 x the slowest joint's kinematic time): IPOPT converges faster and far
    # more evenly from a motion inside the limits than from one too fast to be feasible
    # (measured on the example jobs at 30, 40 and 50 intervals: at most 77 iterations with 2.5,
    # outliers of 500-1100 with 1.5 or 2.0 on the jerk-limited path laws)
    t_total = GUESS_SLOWDOWN * joint_time_estimate(problem, q_end if q_end is not None else problem.q_start)
    vmax = problem.velocity_limit
    for _ in range(8):  # slow the guess down until it respects the velocity limits
        durations = np.full(tp.n_phases, t_total / tp.n_phases)
        times = tp.mesh.node_times(durations)
        s = times / t_total
        if problem.law == "constant_acceleration":
            w = 2 * (pT - p0 - problem.v0 * t_total) / t_total**2
            pts = p0 + np.outer(times, problem.v0) + 0.5 * np.outer(times**2, w)
            z, zd = pts, problem.v0 + np.outer(times, w)
        elif problem.jerk_limited:
            w = None
            sig, dsig = sigma_min_jerk(s)
            pts = p0 + np.outer(sig, pT - p0)
            z = sig[:, None]
            zd = (dsig / t_total)[:, None]
        else:
            w = None
            sig = sigma_rest_to_rest(s)
            pts = p0 + np.outer(sig, pT - p0)
            z = sig[:, None]
            zd = (np.where(s < 0.5, 4 * s, 4 * (1 - s)) / t_total)[:, None]
        q = (follow_pose_path(robot, problem.q_start, pts) if problem.keep_orientation
             else follow_path(robot, problem.q_start, pts))
        q[0] = problem.q_start
        blend = sigma_min_jerk(s)[0] if problem.jerk_limited else sigma_rest_to_rest(s)
        if problem.q_target is not None:  # blend the IK path into the requested final joints
            q = q + np.outer(blend, problem.q_target - q[-1])
        elif _line_missed(problem, q[-1]) and q_end_hint is not None:
            # the free law only fixes the end point: where the straight line's IK ran into a
            # joint limit and stopped short of the target, go in joint space to the target's
            # IK solution instead (inside the limits, since both ends are)
            q = problem.q_start + np.outer(blend, np.asarray(q_end_hint, float) - problem.q_start)
        qd = np.gradient(q, times, axis=0)
        qd[0] = 0.0
        if problem.law != "constant_acceleration":
            qd[-1] = 0.0
        ratio = float(np.max(np.abs(qd) / vmax))
        if ratio <= 0.9:
            break
        t_total *= ratio / 0.8
    qdd_nodes = np.gradient(qd, times, axis=0)
    ctrl = tp.mesh.control_nodes
    guess = {"T": durations, "q": q, "qd": qd, "qdd": qdd_nodes[ctrl]}
    if problem.law == "free":
        return guess
    guess["z"], guess["zd"] = z, zd
    if problem.law == "constant_acceleration":
        guess["w"] = w
    elif problem.jerk_limited:
        sc = np.clip(s[ctrl], 0.0, 1.0)
        guess["zdd"] = ((60 * sc - 180 * sc**2 + 120 * sc**3) / t_total**2)[:, None]
        guess["A"] = np.array([4.0, -4.0]) / t_total**2
    else:
        acc = 4.0 / t_total**2
        guess["zdd"] = np.where(s[ctrl] < 0.5, acc, -acc)[:, None]
        guess["A"] = np.array([acc, -acc])
    return guess
