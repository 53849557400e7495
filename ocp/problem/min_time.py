"""What the minimum-time problem is (not how it is transcribed): ``MinTimeProblem``.

Minimise the cycle time T subject to the robot's dynamics (inverse dynamics, effort limits,
optionally a linear torque-speed limit), joint position and velocity limits, a gripper law and
the boundary conditions. The law (on the tool point ``p(q)``):

* ``constant_acceleration``: p(t) = p0 + v0 t + 1/2 w t^2 on [0, T] (the paper writes w t^2;
  we use w as the acceleration, hence 1/2), w and T free, p(T) = target; the final velocity
  v0 + w T follows from the law (the move does not end at rest).
* ``accel_decel``: rest to rest along the segment p0 -> target: p = p0 + (target - p0) sigma(t),
  sigma'' = const > 0 on [0, T1], const < 0 on [T1, T1 + T2], T1 and T2 free (two phases).
* ``path``: the tool point stays on the segment, the timing is free; rest to rest.
* ``free``: only the end points are fixed, at rest.

The joints the law leaves free are the optimiser's, unless ``keep_orientation`` (the tool
rotation stays that of the start pose).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from models.errors import ConfigError
from models.kinematics import follow_path, inverse_kinematics
from models.robot import Robot


@dataclass
class MinTimeProblem:
    robot: Robot
    law: str
    q_start: np.ndarray  # (n,)
    p_target: np.ndarray  # (3,) gripper target
    q_target: np.ndarray | None = None  # (n,) if the target is given in joints
    initial_velocity: np.ndarray | None = None  # (3,) constant_acceleration only
    keep_orientation: bool = False
    effort_scale: float = 1.0
    velocity_scale: float = 1.0
    source: str = "<job>"
    limit_jerk: bool = False  # jerk limits of the robot file in the OCP (free, path; jobs: on)
    q_target_hint: np.ndarray | None = None  # target joints found by check_orientation
    # a move of a work cycle (ocp.problem.cycle): its start joints are the previous move's end
    # (q_start is then only the guess), it starts or ends moving at a via, and a via may be
    # passed within end_tolerance [m] of p_target
    start_linked: bool = False
    start_moving: bool = False
    end_moving: bool = False
    end_tolerance: float = 0.0

    @property
    def n_dof(self) -> int:
        return self.robot.n_dof

    @property
    def p_start(self) -> np.ndarray:
        return self.robot.tool_position(self.q_start)

    @property
    def v0(self) -> np.ndarray:
        return np.zeros(3) if self.initial_velocity is None else np.asarray(self.initial_velocity)

    @property
    def n_phases(self) -> int:
        return 2 if self.law == "accel_decel" else 1

    @property
    def effort_limit(self) -> np.ndarray:
        return self.robot.limits.effort * self.effort_scale

    @property
    def velocity_limit(self) -> np.ndarray:
        return self.robot.limits.velocity * self.velocity_scale

    @property
    def torque_speed_slope(self) -> np.ndarray:
        """k_i of |tau_i| <= tau_max_i - k_i |qd_i| (0 where no torque-speed limit is set)."""
        lim = self.robot.limits
        tv = lim.effort_at_max_velocity * self.effort_scale
        k = (self.effort_limit - tv) / self.velocity_limit
        return np.where(np.isnan(k), 0.0, k)

    @property
    def jerk_mask(self) -> np.ndarray:
        """Joints whose jerk limit the OCP keeps: those with a finite jerk limit, for the laws
        that start and end at rest with a free timing (free, path) and ``limit_jerk``. The
        constant-acceleration laws step the gripper's acceleration at t = 0 by definition, so a
        jerk limit would contradict them; their executable profile is made jerk-limited later."""
        jerk = self.robot.limits.jerk
        if not self.limit_jerk or self.law not in ("free", "path"):
            return np.zeros(self.n_dof, dtype=bool)
        return np.isfinite(jerk) & (jerk > 0)

    @property
    def jerk_limited(self) -> bool:
        return bool(np.any(self.jerk_mask))

    def structure_key(self) -> tuple:
        """Everything the transcribed NLP's expressions depend on (numbers excluded)."""
        return (self.robot.geometry, self.law, self.q_target is not None, self.keep_orientation,
                bool(np.any(self.v0 != 0)), tuple(self.torque_speed_slope > 0),
                tuple(self.jerk_mask), self.start_moving, self.end_moving,
                self.end_tolerance > 0)

    def check_not_empty(self, source: str | None = None, tol: float = 1e-9) -> None:
        """Reject a move that goes nowhere: the target is the start (gripper within ``tol``
        [m] per metre of reach, the target joints if given equal, at rest). README: a zero-length
        move is bad input, not a table."""
        src = source or self.source
        gap = float(np.linalg.norm(self.p_target - self.p_start))
        same_q = self.q_target is None or bool(np.all(np.abs(self.q_target - self.q_start)
                                                      <= tol))
        if not beyond(gap, tol, self.robot) and same_q and not np.any(self.v0 != 0):
            raise ConfigError(f"{src}: target = start: the move is empty (the gripper is "
                              f"already at {np.round(self.p_target, 6).tolist()}); nothing to "
                              "optimise", src)

    def check_feasible(self, source: str | None = None) -> None:
        """Reject, before solving, a job whose start or target pose the drives cannot hold."""
        src = source or self.source
        lim = self.effort_limit
        problems = []
        for label, q in (("start", self.q_start), ("target", self.q_target)):
            if q is None:
                continue
            g = self.robot.gravity_torque(q)
            for i in np.flatnonzero(np.abs(g) > lim):
                problems.append(
                    f"{src}: {label}: joint {self.robot.joint_names[i]} needs "
                    f"{abs(g[i]):.1f} {self.robot.effort_unit(i)} to hold the pose against "
                    f"gravity, its effort limit (x torque_scale) is {lim[i]:.1f}")
        if problems:
            raise ConfigError(problems, src)
        self.check_not_empty(src)
        self.check_initial_velocity(src)
        self.check_law_path(src)
        self.check_orientation(src)

    def check_initial_velocity(self, source: str | None = None, tol: float = 1e-6) -> None:
        """Reject an initial gripper velocity the arm cannot have at its start pose (not in the
        span of the tool Jacobian there: e.g. off the circle of a one-joint arm)."""
        if self.law != "constant_acceleration" or not np.any(self.v0 != 0):
            return
        src = source or self.source
        jac = np.reshape(self.robot.tool_jacobian(self.q_start), (3, self.n_dof))
        qd, *_ = np.linalg.lstsq(jac, self.v0, rcond=None)
        gap = float(np.linalg.norm(jac @ qd - self.v0))
        if gap > tol * max(1.0, float(np.linalg.norm(self.v0))):
            raise ConfigError(
                f"{src}: law.initial_velocity = {np.round(self.v0, 6).tolist()} m/s: the gripper "
                f"cannot move that way at the start pose (the nearest velocity the joints can "
                f"give is {gap:.4g} m/s off); give a velocity along the directions the tool can "
                f"move in there", src)

    def check_orientation(self, source: str | None = None, samples: int = 21,
                          pos_tol: float = 1e-5, rot_tol: float = 1e-4) -> None:
        """``orientation: keep``: reject a target (and, for the straight-line laws, a point of
        the segment) that the tool cannot reach with its start orientation; the nearest
        reachable pose is reported. Sets ``q_target_hint`` (the target joints with that
        orientation) for the initial guess."""
        if not self.keep_orientation:
            return
        src = source or self.source
        r0 = self.robot.forward_kinematics(self.q_start)[0:3, 0:3]

        def angle(q):
            r = self.robot.forward_kinematics(q)[0:3, 0:3]
            return float(np.arccos(np.clip((np.trace(r0.T @ r) - 1.0) / 2.0, -1.0, 1.0)))

        if self.q_target is not None:
            a = angle(self.q_target)
            if a > rot_tol:
                raise ConfigError(
                    f"{src}: law.orientation = keep, but target.joints turn the tool by "
                    f"{a:.4g} rad from its start orientation; give a target with the start "
                    f"orientation or drop orientation: keep", src)
            self.q_target_hint = self.q_target
            return
        line = self.law in ("path", "accel_decel") or (
            self.law == "constant_acceleration" and not np.any(self.v0 != 0))
        fractions = np.linspace(0.0, 1.0, samples)[1:] if line else np.array([1.0])
        p0, p1 = self.p_start, self.p_target
        q = self.q_start
        for f in fractions:
            point = p0 + f * (p1 - p0)
            q_new, dist = inverse_kinematics(self.robot, point, seed=q, rotation=r0)
            a = angle(q_new)
            if beyond(dist, pos_tol, self.robot) or a > rot_tol:
                where = ("the target" if f == 1.0 else
                         f"{100 * f:.0f} % of the way along the straight line, "
                         f"{np.round(point, 4).tolist()},")
                raise ConfigError(
                    f"{src}: law.orientation = keep: {where} cannot be reached with the tool's "
                    f"start orientation within the joint limits (nearest: {dist * 1e3:.1f} mm "
                    f"and {a:.3g} rad off); move the target or drop orientation: keep", src)
            q = q_new
        self.q_target_hint = q

    def check_law_path(self, source: str | None = None, samples: int = 41,
                       tol: float = 1e-3) -> None:
        """Reject a straight-line law whose segment leaves the workspace (a point of it farther
        than ``tol`` [m] from every reachable point, within the joint limits).

        Cheap first: damped least squares along the segment from the start pose; only points it
        does not reach are checked by the full IK (with restarts), so a singular or
        branch-switching stretch is not mistaken for an unreachable one."""
        if self.law not in ("path", "accel_decel") and not (
                self.law == "constant_acceleration" and not np.any(self.v0 != 0)):
            return
        src = source or self.source
        p0, p1 = self.p_start, self.p_target
        s = np.linspace(0.0, 1.0, samples)
        pts = p0 + np.outer(s, p1 - p0)
        qs = follow_path(self.robot, self.q_start, pts, iterations=20, hold_at_limits=True)
        gaps = np.linalg.norm(self.robot.tool_position(qs) - pts, axis=1)
        worst = (0.0, None)
        if not beyond(float(gaps.max()), tol, self.robot):
            return
        tol = tol * length_scale(self.robot)  # [m] per metre of reach (at least 1 m)
        for k in np.flatnonzero(gaps > tol):
            _, dist = inverse_kinematics(self.robot, pts[k], seed=qs[k])
            if dist > worst[0]:
                worst = (dist, k)
        if worst[0] > tol:
            k = worst[1]
            raise ConfigError(
                f"{src}: law.type = {self.law}: the straight line from the start to the target "
                f"leaves the workspace of {self.robot.name}: at {100 * s[k]:.0f} % of the way, "
                f"{np.round(pts[k], 4).tolist()} is {worst[0] * 1000:.1f} mm from the nearest "
                f"reachable point (within the joint limits); use law free or move the target",
                src)


def length_scale(robot: Robot) -> float:
    """The robot's size for length tolerances: its reach [m], at least 1 (so a tolerance given
    for a metre-sized arm holds as is there, and grows with an arm given in millimetres).
    ``robot.reach()`` is remembered per geometry and joint range (a job asks three times)."""
    return max(1.0, float(robot.reach()))


def beyond(distance: float, tol: float, robot: Robot) -> bool:
    """``distance > tol * length_scale(robot)``, with the reach sampled only where the answer
    is open: the scale lies between 1 and ``robot.reach_bound()``. The sample is 20000 forward
    kinematics, ~30-40 ms of a job's set-up that most jobs do not need (issue 13)."""
    if distance <= tol:
        return False
    if distance > tol * max(1.0, robot.reach_bound()):
        return True
    return distance > tol * length_scale(robot)


def nearest_turns(robot: Robot, q: np.ndarray, seed) -> np.ndarray:
    """``q`` with each revolute joint turned by the whole turns (2 pi k) that bring it nearest
    to ``seed`` inside its limits: the same pose (the transforms are 2 pi periodic), the
    shortest way there. IK minimises |q - seed| only locally: on a UR5 (joints +-2 pi) it
    returned a shoulder pan 7.17 rad from the seed where the same pose was 0.89 rad away."""
    q = np.asarray(q, float).copy()
    seed = np.asarray(seed, float)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    two_pi = 2.0 * np.pi
    for j in np.flatnonzero(robot.is_revolute):
        k = np.round((seed[j] - q[j]) / two_pi)
        turned = [c for c in q[j] + two_pi * np.array([k - 1, k, k + 1])
                  if lo[j] <= c <= hi[j]]
        best = min(turned, key=lambda c: abs(c - seed[j]), default=q[j])
        if abs(best - seed[j]) < abs(q[j] - seed[j]):
            q[j] = best
    return q


def resolve_endpoint(robot: Robot, endpoint, label: str, source: str, seed=None,
                     tol: float = 1e-6):
    """(q, p) of a job endpoint; IK for a position. Unreachable -> ConfigError with the gap.

    ``tol`` [m] is per metre of the robot's reach (``length_scale``): IK ends at a relative
    precision, so an arm a thousand times larger misses by a thousand times more."""
    if endpoint.joints is not None:
        q = np.asarray(endpoint.joints, dtype=float)
        return q, robot.tool_position(q)
    p = np.asarray(endpoint.position, dtype=float)
    q, dist = inverse_kinematics(robot, p, seed=seed)
    if seed is not None:
        q = nearest_turns(robot, q, seed)
    if beyond(dist, tol, robot):
        # digits enough to show the gap (a point 29 um outside read "0.0000 m outside" and
        # named itself as the nearest reachable point)
        digits = max(4, int(np.ceil(-np.log10(dist))) + 2)
        gap = f"{dist:.4f} m" if dist >= 1e-3 else f"{dist * 1e3:.4f} mm"
        raise ConfigError(
            f"{source}: {label}.position = {p.tolist()} is unreachable: it lies {gap} "
            f"outside the workspace of {robot.name} (within the joint limits); the nearest "
            f"reachable point is {np.round(robot.tool_position(q), digits).tolist()}", source)
    return q, p
