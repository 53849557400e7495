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


def time_scaled(traj: Trajectory, s: float) -> Trajectory:
    """The same path ``s`` (>= 1) times slower: q(t / s), qd(t / s) / s, qdd(t / s) / s^2."""
    s = float(s)
    base = traj

    def interp(t):
        q, qd, qdd = base.sample(np.asarray(t, dtype=float) / s)
        return q, qd / s, qdd / s**2

    return Trajectory(traj.time * s, traj.position, traj.velocity / s,
                      traj.acceleration / s**2, None, label=f"{traj.label} x{s:.6g}",
                      interpolant=interp)
