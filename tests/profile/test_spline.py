"""ocp.profile.spline.CubicSpline against scipy's CubicSpline(bc_type="not-a-knot") (the
independent reference: TOPP-RA's own SplineInterpolator is that class)."""

import numpy as np
import pytest
from scipy.interpolate import CubicSpline as ScipySpline

from ocp.profile.spline import CubicSpline


@pytest.mark.parametrize("m", [2, 3, 4, 5, 9, 60, 1500])
def test_pieces_equal_scipy_not_a_knot(m):
    rng = np.random.default_rng(m)
    steps = rng.uniform(0.05, 1.0, m - 1)  # uneven spacing, within a factor of 20
    x = np.concatenate([[0.0], np.cumsum(steps) / steps.sum()])
    y = rng.normal(size=(x.size, 4)) * rng.uniform(0.01, 10, 4)
    ref, got = ScipySpline(x, y, bc_type="not-a-knot"), CubicSpline(x, y)
    s = np.concatenate([np.linspace(-0.2, 1.2, 501), x])  # extrapolated ends and the knots
    for order in range(4):
        want = ref.derivative(order)(s) if order else ref(s)
        scale = max(1.0, float(np.abs(want).max()))
        assert np.abs(got(s, order) - want).max() <= 1e-11 * scale, f"order {order}"


def test_scalar_and_shape_contract():
    x = np.array([0.0, 0.3, 0.7, 1.0])
    y = np.array([[0.0, 1.0], [1.0, 0.5], [0.2, 0.1], [2.0, 2.0]])
    sp = CubicSpline(x, y)
    assert sp(0.5).shape == (2,) and sp(np.array([0.5])).shape == (1, 2)
    assert sp.dof == 2 and np.array_equal(sp.path_interval, [0.0, 1.0])
    np.testing.assert_allclose(sp(x), y, rtol=0, atol=1e-14)  # through every knot


@pytest.mark.parametrize("x, y", [([0.0], [[1.0]]), ([0.0, 0.0, 1.0], [[0.0], [1.0], [2.0]]),
                                  ([0.0, 1.0], [[0.0], [1.0], [2.0]])])
def test_bad_knots_are_refused(x, y):
    with pytest.raises(ValueError):
        CubicSpline(x, y)


def test_toppra_imports_without_scipy_interpolate():
    """The retiming imports toppra without scipy.interpolate / scipy.sparse / matplotlib (issue
    13: 0.9 s of the whole command), in a fresh interpreter, and still retimes."""
    import subprocess
    import sys

    code = ("import sys\n"
            "from ocp.profile.retime import _toppra\n"
            "tp = _toppra()\n"
            "bad = [m for m in ('scipy.interpolate', 'scipy.sparse', 'matplotlib') "
            "if m in sys.modules]\n"
            "assert not bad, bad\n"
            "import scipy.interpolate, scipy.sparse\n"  # the real packages afterwards
            "assert isinstance(scipy.interpolate.CubicSpline, type)\n"
            "assert isinstance(scipy.sparse.csc_matrix, type)\n")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr
