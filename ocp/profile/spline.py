"""The C2 cubic spline q(s) through knots with not-a-knot ends, in numpy.

It is the retiming's geometric path (``ocp.profile.retime.geometric_path``) and gives TOPP-RA
what its own ``toppra.SplineInterpolator`` gives (``path(s, order)``, ``dof``,
``path_interval``): the same polynomial pieces as ``scipy.interpolate.CubicSpline(...,
bc_type="not-a-knot")``, the same conditions and the same special cases for 2 and 3 knots, up to
rounding (tests/profile/test_spline.py compares both). It exists because importing
``scipy.interpolate`` costs ~0.4 s, about a quarter of a whole ``cycleopt solve`` (issue 13).
"""

from __future__ import annotations

import numpy as np


class CubicSpline:
    """Not-a-knot cubic spline through (x (M,), y (M, n)) with x strictly increasing, M >= 2;
    ``spline(s, order)`` is the value or a derivative (order 0..3) at s: (n,) for a scalar s,
    (K, n) for s (K,). Outside [x[0], x[-1]] the end pieces are extended (as scipy's default)."""

    def __init__(self, x, y):
        x = np.asarray(x, float)
        y = np.asarray(y, float)
        if y.ndim == 1:
            y = y[:, None]
        if x.ndim != 1 or x.size < 2 or y.shape[0] != x.size:
            raise ValueError(f"CubicSpline: {x.size} knots and {y.shape[0]} values (need >= 2)")
        dx = np.diff(x)
        if np.any(dx <= 0):
            raise ValueError("CubicSpline: knots must be strictly increasing")
        self.x, self.y = x, y
        slope = np.diff(y, axis=0) / dx[:, None]
        s = _knot_slopes(x, dx, slope)
        t = (s[:-1] + s[1:] - 2 * slope) / dx[:, None]
        # per piece i, in powers of (s - x_i): c0 ^3, c1 ^2, c2 ^1, c3 ^0
        self.c = np.stack([t / dx[:, None], (slope - s[:-1]) / dx[:, None] - t, s[:-1], y[:-1]])

    @property
    def dof(self) -> int:
        return self.y.shape[1]

    @property
    def path_interval(self) -> np.ndarray:
        return np.array([self.x[0], self.x[-1]])

    @property
    def duration(self) -> float:
        return float(self.x[-1] - self.x[0])

    # toppra.interpolator.AbstractGeometricPath's other names (its torque constraint uses them)
    def eval(self, s) -> np.ndarray:
        return self(s, 0)

    def evald(self, s) -> np.ndarray:
        return self(s, 1)

    def evaldd(self, s) -> np.ndarray:
        return self(s, 2)

    def __call__(self, s, order: int = 0) -> np.ndarray:
        scalar = np.ndim(s) == 0
        s = np.atleast_1d(np.asarray(s, float))
        i = np.clip(np.searchsorted(self.x, s, side="right") - 1, 0, self.x.size - 2)
        h = (s - self.x[i])[:, None]
        c0, c1, c2, c3 = (c[i] for c in self.c)
        if order == 0:
            out = ((c0 * h + c1) * h + c2) * h + c3
        elif order == 1:
            out = (3 * c0 * h + 2 * c1) * h + c2
        elif order == 2:
            out = 6 * c0 * h + 2 * c1
        elif order == 3:
            out = np.broadcast_to(6 * c0, (s.size, self.dof)).copy()
        else:
            raise ValueError(f"CubicSpline: derivative order {order} (expected 0..3)")
        return out[0] if scalar else out


def _knot_slopes(x, dx, slope) -> np.ndarray:
    """The spline's first derivative at every knot (M, n), as scipy's CubicSpline solves it."""
    m = x.size
    if m == 2:  # a straight line
        return np.vstack([slope[0], slope[0]])
    if m == 3:  # one parabola through the three points
        a = np.array([[1.0, 1.0, 0.0],
                      [dx[1], 2 * (dx[0] + dx[1]), dx[0]],
                      [0.0, 1.0, 1.0]])
        b = np.vstack([2 * slope[0], 3 * (dx[0] * slope[1] + dx[1] * slope[0]), 2 * slope[1]])
        return np.linalg.solve(a, b)
    lower = np.zeros(m)   # lower[k]: the coefficient of s[k-1] in row k
    diag = np.zeros(m)
    upper = np.zeros(m)   # upper[k]: the coefficient of s[k+1] in row k
    b = np.zeros((m, slope.shape[1]))
    diag[1:-1] = 2 * (dx[:-1] + dx[1:])
    upper[1:-1] = dx[:-1]
    lower[1:-1] = dx[1:]
    b[1:-1] = 3 * (dx[1:, None] * slope[:-1] + dx[:-1, None] * slope[1:])
    d = x[2] - x[0]  # not-a-knot: the third derivative is continuous at x[1] and x[-2]
    diag[0], upper[0] = dx[1], d
    b[0] = ((dx[0] + 2 * d) * dx[1] * slope[0] + dx[0] ** 2 * slope[1]) / d
    d = x[-1] - x[-3]
    diag[-1], lower[-1] = dx[-2], d
    b[-1] = (dx[-1] ** 2 * slope[-2] + (2 * d + dx[-1]) * dx[-2] * slope[-1]) / d
    return _tridiagonal(lower, diag, upper, b)


def _tridiagonal(lower, diag, upper, b) -> np.ndarray:
    """Solve the tridiagonal system (Thomas algorithm; every column of b at once). The spline's
    rows are diagonally dominant but the two end rows, whose elimination step leaves the pivot
    dx[0] + dx[1] > 0 (and its mirror), so no pivoting is needed."""
    m = diag.size
    c = np.zeros(m)
    d = np.zeros_like(b)
    c[0] = upper[0] / diag[0]
    d[0] = b[0] / diag[0]
    for k in range(1, m):
        piv = diag[k] - lower[k] * c[k - 1]
        c[k] = upper[k] / piv
        d[k] = (b[k] - lower[k] * d[k - 1]) / piv
    for k in range(m - 2, -1, -1):
        d[k] -= c[k] * d[k + 1]
    return d
