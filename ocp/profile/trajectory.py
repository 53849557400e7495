"""One type for every trajectory-like result: OCP solution, TOPP-RA output, Ruckig output.

``Trajectory(time, position, velocity, acceleration, effort)`` with arrays shaped
(samples, n_dof) (``time`` (samples,)), SI units. ``sample(times)`` interpolates: by piecewise
cubic Hermite on (position, velocity) when accelerations are not exact at the samples, or by
the stored ``interpolant`` callable (t -> (q, qd, qdd)) when a stage provides an exact one.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np


@dataclass
class Trajectory:
    time: np.ndarray  # (N,) [s], increasing, time[0] == 0
    position: np.ndarray  # (N, n) [rad or m]
    velocity: np.ndarray  # (N, n)
    acceleration: np.ndarray  # (N, n)
    effort: np.ndarray | None = None  # (N, n) [N m or N]
    label: str = ""
    interpolant: Callable | None = field(default=None, repr=False)  # t (M,) -> (q, qd, qdd)

    def __post_init__(self):
        self.time = np.asarray(self.time, dtype=float)
        for name in ("position", "velocity", "acceleration"):
            arr = np.atleast_2d(np.asarray(getattr(self, name), dtype=float))
            if arr.shape[0] != self.time.size:
                raise ValueError(f"{name} has {arr.shape[0]} rows, time has {self.time.size}")
            setattr(self, name, arr)
        if self.effort is not None:
            self.effort = np.asarray(self.effort, dtype=float)

    @property
    def duration(self) -> float:
        return float(self.time[-1] - self.time[0])

    @property
    def n_dof(self) -> int:
        return self.position.shape[1]

    def sample(self, times) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(q, qd, qdd) at ``times`` (M,), each (M, n_dof). Clamped to [0, duration]."""
        t = np.clip(np.asarray(times, dtype=float), self.time[0], self.time[-1])
        if self.interpolant is not None:
            return self.interpolant(t)
        return hermite_sample(self.time, self.position, self.velocity, t)

    def sample_acceleration(self, times) -> np.ndarray:
        """qdd at ``times`` (M, n_dof): ``sample(times)[2]``, the same numbers, without the
        positions and velocities where the interpolant can leave them out (an
        ``acceleration`` method: ``QuarticPieces``, ``time_scaled``, TOPP-RA's motion)."""
        t = np.clip(np.asarray(times, dtype=float), self.time[0], self.time[-1])
        if self.interpolant is not None:
            acc = getattr(self.interpolant, "acceleration", None)
            return acc(t) if acc is not None else self.interpolant(t)[2]
        return hermite_sample(self.time, self.position, self.velocity, t)[2]


def hermite_sample(tk, qk, vk, t):
    """Piecewise cubic Hermite through (tk, qk, vk); returns (q, qd, qdd) at t."""
    idx = np.clip(np.searchsorted(tk, t, side="right") - 1, 0, tk.size - 2)
    h = (tk[idx + 1] - tk[idx])[:, None]
    s = ((t - tk[idx])[:, None]) / h
    q0, q1, v0, v1 = qk[idx], qk[idx + 1], vk[idx] * h, vk[idx + 1] * h
    h00, h10, h01, h11 = 2 * s**3 - 3 * s**2 + 1, s**3 - 2 * s**2 + s, -2 * s**3 + 3 * s**2, s**3 - s**2
    q = h00 * q0 + h10 * v0 + h01 * q1 + h11 * v1
    d00, d10, d01, d11 = 6 * s**2 - 6 * s, 3 * s**2 - 4 * s + 1, -6 * s**2 + 6 * s, 3 * s**2 - 2 * s
    qd = (d00 * q0 + d10 * v0 + d01 * q1 + d11 * v1) / h
    e00, e10, e01, e11 = 12 * s - 6, 6 * s - 4, -12 * s + 6, 6 * s - 2
    qdd = (e00 * q0 + e10 * v0 + e01 * q1 + e11 * v1) / h**2
    return q, qd, qdd


@dataclass
class QuarticPieces:
    """The Hermite-Simpson OCP motion between its nodes: per interval i (start t_i, length h_i),
    the acceleration is the quadratic through its three controls u_i (3, n) at s = 0, 1/2, 1,
    velocity and position its exact integrals from (q0_i, v0_i). A callable t -> (q, qd, qdd)
    (``Trajectory.interpolant``) that can be stored (``to_arrays`` / ``from_arrays``)."""

    t_starts: np.ndarray  # (I,)
    h: np.ndarray  # (I,)
    q0: np.ndarray  # (I, n)
    v0: np.ndarray  # (I, n)
    u: np.ndarray  # (I, 3, n)

    def _local(self, t):
        t = np.atleast_1d(np.asarray(t, dtype=float))
        which = np.clip(np.searchsorted(self.t_starts, t, side="right") - 1, 0,
                        self.t_starts.size - 1)
        h = self.h[which][:, None]
        ss = np.clip((t - self.t_starts[which])[:, None] / h, 0.0, 1.0)
        uw = self.u[which]  # (M, 3, n): one gather
        u0, um, u1 = uw[:, 0], uw[:, 1], uw[:, 2]
        acc = (2 * ss**2 - 3 * ss + 1) * u0 + (-4 * ss**2 + 4 * ss) * um + (2 * ss**2 - ss) * u1
        return which, h, ss, u0, um, u1, acc

    def acceleration(self, t):
        """The acceleration part of ``self(t)`` (the same numbers)."""
        return self._local(t)[-1]

    def __call__(self, t):
        which, h, ss, u0, um, u1, acc = self._local(t)
        v0 = self.v0[which]
        vel = v0 + h * ((2 * ss**3 / 3 - 1.5 * ss**2 + ss) * u0
                        + (-4 * ss**3 / 3 + 2 * ss**2) * um + (2 * ss**3 / 3 - 0.5 * ss**2) * u1)
        pos = self.q0[which] + v0 * h * ss + h**2 * (
            (ss**4 / 6 - ss**3 / 2 + ss**2 / 2) * u0
            + (-ss**4 / 3 + 2 * ss**3 / 3) * um + (ss**4 / 6 - ss**3 / 6) * u1)
        return pos, vel, acc

    def to_arrays(self, prefix: str = "ocp_") -> dict:
        return {f"{prefix}{k}": np.asarray(getattr(self, k))
                for k in ("t_starts", "h", "q0", "v0", "u")}

    @classmethod
    def from_arrays(cls, z, prefix: str = "ocp_") -> "QuarticPieces | None":
        """The pieces stored by ``to_arrays`` in mapping ``z``, or None if there are none."""
        if f"{prefix}t_starts" not in z:
            return None
        return cls(*(np.array(z[f"{prefix}{k}"], dtype=float)
                     for k in ("t_starts", "h", "q0", "v0", "u")))

    def trajectory(self, robot=None, samples: int = 0) -> "Trajectory":
        """A Trajectory on the interval starts and the end (efforts if ``robot``)."""
        end = self.t_starts[-1] + self.h[-1]
        times = np.append(self.t_starts, end)
        q, qd, qdd = self(times)
        eff = robot.inverse_dynamics(q, qd, qdd) if robot is not None else None
        return Trajectory(times, q, qd, qdd, eff, label="ocp", interpolant=self)


def time_scaled(traj: Trajectory, s: float) -> Trajectory:
    """The same path ``s`` (>= 1) times slower: q(t / s), qd(t / s) / s, qdd(t / s) / s^2."""
    s = float(s)
    return Trajectory(traj.time * s, traj.position, traj.velocity / s,
                      traj.acceleration / s**2, None, label=f"{traj.label} x{s:.6g}",
                      interpolant=_TimeScaled(traj, s))


class _TimeScaled:
    """The interpolant of ``time_scaled``: t -> (q(t / s), qd(t / s) / s, qdd(t / s) / s^2)."""

    def __init__(self, base: Trajectory, s: float):
        self.base, self.s = base, s

    def __call__(self, t):
        s = self.s
        q, qd, qdd = self.base.sample(np.asarray(t, dtype=float) / s)
        return q, qd / s, qdd / s**2

    def acceleration(self, t):
        s = self.s
        return self.base.sample_acceleration(np.asarray(t, dtype=float) / s) / s**2
