"""Smoothing: a jerk-limited setpoint table at the controller cycle, made by Ruckig.

Stage "smooth" of the pipeline (DESIGN.md). Input: a rest-to-rest ``Trajectory`` (normally the
TOPP-RA result, whose accelerations jump: infinite jerk). Output: a ``Trajectory`` sampled at
t_k = k * cycle (``np.arange(K + 1) * cycle``), k = 0..K, that starts at rest at the first
position, ends at rest exactly at the last one, and keeps |velocity|, |acceleration| and
|jerk| within the limits given to Ruckig.

How (``mode="online"``, the only mode): Ruckig in online mode (``Ruckig(n, cycle)``, one
``update`` per cycle, state passed on with ``pass_to_input``). At every cycle the target is the
state of a *reference* at the next cycle time; once the reference has ended, the target is the
final position at rest and Ruckig finishes with that state-to-state move. Ruckig's own limits
(max_velocity, max_acceleration, max_jerk, and the joint position range) are kept at every
cycle, so the table is jerk-limited by construction whatever the reference does. Ruckig's
intermediate waypoints (cloud service) are not used.

The reference (``prefilter``):

- ``"fir"`` (default): the input trajectory passed through a moving-average (FIR) filter of
  width w, q_w(t) = (1/w) * integral of q over [t - w, t] (q held at its end values outside the
  motion). Then q_w' = (q(t) - q(t-w)) / w, q_w'' = (qd(t) - qd(t-w)) / w and
  q_w''' = (qdd(t) - qdd(t-w)) / w, so |q_w'| <= max |qd| and |q_w''| <= max |qdd| (velocity
  and acceleration bounds are kept), q_w stays in the convex hull of a stretch of the path (the
  position limits are kept), it starts and ends at rest, lasts exactly w longer, and its jerk is
  bounded by max_t |qdd(t) - qdd(t - w)| / w. ``smooth`` picks the smallest w (bisection on a
  dense grid with both one-sided values at the input's sample times) that brings this below
  JERK_MARGIN * max_jerk for every joint, so the reference is jerk-feasible and Ruckig tracks it
  to round-off (``tracking_error``). The filter integral is exact for the TOPP-RA output
  (5-point Gauss-Legendre per interval of a degree-6 polynomial in t).
- ``"none"``: Ruckig chases the input itself. It lags at every jump of acceleration and must
  catch up. Measured on the synthetic test paths of tests/profile (paper arm, PUMA 560, 4 ms):
  overhead 0.35-0.45 s against 0.12-0.21 s with "fir", gripper path deviation 20-48 mm against
  1.3-11 mm, and efforts up to 28 % over the limit where the reference was torque-limited
  (with "fir" within 1 % before any margin).

The overhead of "fir" is the window w (plus < 2 cycles): about 2 a_max / J_max where the
TOPP-RA profile switches from full acceleration to full deceleration, i.e. about twice what a
time-optimal jerk-limited profile of one joint would need (a_max / J_max). That is the price of
keeping the path (the filter moves every joint with the same window).

Torque is not one of Ruckig's limits. The reference is torque-feasible, but the smoothed motion
is not exactly the reference, so its efforts (robot.inverse_dynamics at the samples) can exceed
the limits slightly; ``verify_table`` finds that. ``executable_profile`` retimes with a torque
margin (effort_scale * m, m < 1) and smooths again until the table verifies.

Deviation figures compare the table with the input's *path* (not its timing): for every row the
distance to the nearest point of the input's path, joint-wise (nearest in the velocity-weighted
joint metric) and at the gripper (robot.tool_position, in mm).
"""

from __future__ import annotations

import logging
import sys
import time as _time
from dataclasses import dataclass, field

import numpy as np
import ruckig

from models.errors import ConfigError, SolveError
from models.robot import Robot

from ocp.profile.retime import DENSE_TOL, RetimeResult, retime
from ocp.profile.position_limits import lift_off_limits
from ocp.profile.tables import jerk_limits, verify_table
from ocp.profile.trajectory import Trajectory

log = logging.getLogger(__name__)

JERK_MARGIN = 0.98                 # the FIR reference's jerk is kept below this x max_jerk
UNLIMITED_ACCELERATION = 1e6
START_REST_TOL = 1e-6              # input must start/end with |qd| <= this x velocity limit
DEFAULT_MARGINS = (1.0, 0.99, 0.97, 0.95, 0.92, 0.9, 0.85, 0.8, 0.7, 0.6)
_GL_NODES, _GL_WEIGHTS = np.polynomial.legendre.leggauss(5)


@dataclass
class SmoothResult:
    """What ``smooth`` returns.

    trajectory : the table, time = np.arange(K + 1) * cycle, effort = robot.inverse_dynamics
    cycle, duration (= K * cycle), reference_duration (the input's), overhead_s (difference) [s]
    window_s : width of the FIR reference filter (0 without prefilter) [s]
    max_joint_deviation : (n,) largest distance of a row from the input's path, per joint
    max_joint_deviation_max : its maximum [rad or m, mixed]
    max_gripper_deviation_mm : largest distance of the gripper from the input's gripper path
    tracking_error : largest |row - reference state at the same time| (joints) [rad or m]
    verification : ``verify_table`` figures of the table
    status : "ok" (the table verifies) or "verification_failed"
    jerk_limit : (n,) the jerk limits given to Ruckig; default_jerk_joints names the joints
        without a jerk limit in the robot file that got a default
    """

    trajectory: Trajectory
    cycle: float
    duration: float
    reference_duration: float
    overhead_s: float
    window_s: float
    max_joint_deviation: np.ndarray
    max_joint_deviation_max: float
    max_gripper_deviation_mm: float
    tracking_error: float
    verification: dict
    status: str
    message: str = ""
    prefilter: str = "fir"
    limit_scale: float = 1.0
    jerk_limit: np.ndarray | None = field(default=None, repr=False)
    default_jerk_joints: list[str] = field(default_factory=list)
    solve_time_s: float = 0.0
    #: joints lifted off a position limit they dipped past (``position_limits``): name -> lift
    position_lift: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    def figures(self) -> dict:
        """JSON-ready summary figures."""
        return {"status": self.status, "cycle_s": self.cycle, "duration_s": self.duration,
                "reference_duration_s": self.reference_duration, "overhead_s": self.overhead_s,
                "window_s": self.window_s, "prefilter": self.prefilter,
                "limit_scale": self.limit_scale,
                "max_joint_deviation": self.max_joint_deviation.tolist(),
                "max_joint_deviation_max": self.max_joint_deviation_max,
                "max_gripper_deviation_mm": self.max_gripper_deviation_mm,
                "tracking_error": self.tracking_error,
                "default_jerk_joints": list(self.default_jerk_joints),
                "solve_time_s": self.solve_time_s, "message": self.message,
                "position_lift": dict(self.position_lift)}


# ------------------------------------------------------------------------------------------------
# the reference
# ------------------------------------------------------------------------------------------------
class _Reference:
    """The input trajectory held at rest outside [0, T], with its exact position integral."""

    def __init__(self, traj: Trajectory):
        self.traj = traj
        self.T = traj.duration
        self.q_start = traj.position[0].copy()
        self.q_end = traj.position[-1].copy()
        self.breaks = np.asarray(traj.time, float) - traj.time[0]
        self._cum = None

    def state(self, t):
        t = np.asarray(t, float)
        if self.T <= 0.0:
            zero = np.zeros((t.size, self.q_start.size))
            return zero + self.q_start, zero, zero.copy()
        q, qd, qdd = self.traj.sample(self.traj.time[0] + np.clip(t, 0.0, self.T))
        outside = (t < 0.0) | (t > self.T)
        qd = np.where(outside[:, None], 0.0, qd)
        qdd = np.where(outside[:, None], 0.0, qdd)
        q = np.where((t <= 0.0)[:, None], self.q_start, q)
        q = np.where((t >= self.T)[:, None], self.q_end, q)
        return q, qd, qdd

    def acceleration(self, t):
        """``state(t)[2]`` (the same numbers) without the positions and velocities."""
        t = np.asarray(t, float)
        if self.T <= 0.0:
            return np.zeros((t.size, self.q_start.size))
        qdd = self.traj.sample_acceleration(self.traj.time[0] + np.clip(t, 0.0, self.T))
        return np.where(((t < 0.0) | (t > self.T))[:, None], 0.0, qdd)

    def _gl(self, a, b):
        half = 0.5 * (b - a)
        tt = (0.5 * (a + b))[:, None] + half[:, None] * _GL_NODES[None, :]
        q = self.state(tt.ravel())[0].reshape(tt.shape[0], tt.shape[1], -1)
        return half[:, None] * np.einsum("k,ikn->in", _GL_WEIGHTS, q)

    def integral(self, t):
        """integral of q from 0 to t, (T', n); exact for piecewise polynomials of degree <= 9
        between the input's sample times."""
        t = np.asarray(t, float)
        if self._cum is None:
            parts = self._gl(self.breaks[:-1], self.breaks[1:])
            self._cum = np.vstack([np.zeros((1, parts.shape[1])), np.cumsum(parts, axis=0)])
        tc = np.clip(t, 0.0, self.T)
        idx = np.clip(np.searchsorted(self.breaks, tc, side="right") - 1, 0,
                      self.breaks.size - 2)
        out = self._cum[idx] + self._gl(self.breaks[idx], tc)
        out += np.minimum(t, 0.0)[:, None] * self.q_start
        out += np.maximum(t - self.T, 0.0)[:, None] * self.q_end
        return out


class _FirReference:
    """Moving average of width w of a _Reference; state(t) exact."""

    def __init__(self, ref: _Reference, w: float):
        self.ref, self.w = ref, float(w)
        self.T = ref.T + self.w

    def state(self, t):
        t = np.asarray(t, float)
        w = self.w
        q = (self.ref.integral(t) - self.ref.integral(t - w)) / w
        q1, qd1, _ = self.ref.state(t)
        q0, qd0, _ = self.ref.state(t - w)
        q = np.where((t >= self.T)[:, None], self.ref.q_end, q)
        q = np.where((t <= 0.0)[:, None], self.ref.q_start, q)
        return q, (q1 - q0) / w, (qd1 - qd0) / w


def _dense_times(ref: _Reference, cycle: float) -> np.ndarray:
    """Dense times with both one-sided values at the input's sample times."""
    T = ref.T
    count = int(min(max(4000, 8 * T / cycle), 200000))
    eps = 1e-9 * max(T, 1e-9)
    b = ref.breaks
    return np.unique(np.concatenate([np.linspace(0.0, T, count + 1), b, b - eps,
                                     b + eps]).clip(0.0, T))


def fir_window(ref: _Reference, jerk: np.ndarray, cycle: float) -> float:
    """Smallest w with max_t |qdd(t) - qdd(t - w)| / w <= JERK_MARGIN * jerk (every joint)."""
    D = _dense_times(ref, cycle)
    qdd_D = ref.acceleration(D)
    rng_ = qdd_D.max(axis=0) - qdd_D.min(axis=0)
    target = JERK_MARGIN * jerk
    hi = float(np.max(np.maximum(rng_, np.abs(qdd_D).max(axis=0)) / target))
    if hi <= 0.0:
        return 0.0

    def ratio(w, where=None):
        # t on D and on D + w, so that both t and t - w hit every sample time: the pairs
        # (D, D - w) and (D + w, D), qdd on D computed once (accelerations only)
        d, a = (D, qdd_D) if where is None else (D[where], qdd_D[where])
        a_minus, a_plus = ref.acceleration(d - w), ref.acceleration(d + w)
        back, ahead = np.abs(a - a_minus), np.abs(a_plus - a)
        jump = np.maximum(back.max(axis=0), ahead.max(axis=0))
        if where is None:  # the samples of the largest jerk: checked first next time
            hot.update(np.argmax(back, axis=0).tolist())
            hot.update(np.argmax(ahead, axis=0).tolist())
        return float(np.max(jump / (w * target)))

    # where the jerk of the moving average is largest for one w it is for the next ones too:
    # those samples first (``hot``: around the largest acceleration steps, and the maxima
    # found so far). A w they already reject is rejected (the max over all samples is not
    # smaller); only one they accept needs every sample. The same decisions, hence the same
    # w, as checking every sample every time.
    hot = set(_near(qdd_D, D).tolist())
    lo = 0.0
    hi *= 1.0 + 1e-9
    for _ in range(40):
        mid = 0.5 * (lo + hi)
        if ratio(mid, np.fromiter(hot, int)) <= 1.0 and ratio(mid) <= 1.0:
            hi = mid
        else:
            lo = mid
        if hi - lo <= 1e-4 * hi:
            break
    return hi


def _near(qdd: np.ndarray, times: np.ndarray, count: int = 64) -> np.ndarray:
    """Indices of the ``count`` samples around the largest acceleration steps (per joint): where
    the moving average's jerk peaks."""
    step = np.abs(np.diff(qdd, axis=0)) / np.maximum(np.abs(qdd).max(axis=0), 1e-300)
    top = np.argsort(step.max(axis=1))[-max(count // 4, 1):]
    around = (top[:, None] + np.arange(-2, 3)[None, :]).ravel()
    return np.unique(np.clip(around, 0, times.size - 1))


# ------------------------------------------------------------------------------------------------
# path deviation
# ------------------------------------------------------------------------------------------------
# Below this many (row, segment) pairs, and while scipy.spatial is not imported, every segment
# is projected onto (numpy only): a typical table (300 rows, 2000 path points) takes ~10 ms
# so, against 3 ms with a KD-tree plus ~0.3 s to import scipy.spatial, once per process, on
# the whole command's critical path (issue 13). A study's worker imports it (many cases).
BRUTE_PAIRS = 4_000_000


def _nearest_on_polyline(X: np.ndarray, Y: np.ndarray, chunk: int = 4096,
                         brute_pairs: int = BRUTE_PAIRS):
    """For each row of X (K, d): nearest point on the polyline Y (L, d); returns (K, d).

    Small problems (K x L <= ``brute_pairs``): every segment, in row blocks. Large ones exact
    in about (K + L) log L: the nearest vertex bounds the distance from above (U), and only
    segments whose midpoint lies within U + (the longest half-segment) can hold a nearer point
    (KD-tree ball query on the midpoints); those candidates are projected onto exactly. A
    table of a long motion (10^5 rows against 10^4 path points) no longer costs rows x points.
    """
    X = np.asarray(X, float)
    Y = np.asarray(Y, float)
    if Y.shape[0] == 1:
        return np.repeat(Y, X.shape[0], axis=0)
    a, b = Y[:-1], Y[1:]
    ab = b - a
    ab2 = np.maximum(np.einsum("ld,ld->l", ab, ab), 1e-300)
    if X.shape[0] * a.shape[0] <= brute_pairs and "scipy.spatial" not in sys.modules:
        return _nearest_every_segment(X, a, ab, ab2)
    from scipy.spatial import cKDTree

    a, ab, ab2 = _split_long_segments(*_merge_close_vertices(Y))
    b = a + ab
    reach = 0.5 * np.sqrt(ab2).max() * (1 + 1e-9) + 1e-12
    upper, _ = cKDTree(np.vstack([a, b[-1:]])).query(X)
    mids = cKDTree(0.5 * (a + b))
    out = np.empty_like(X)
    for i in range(0, X.shape[0], chunk):
        x = X[i:i + chunk]
        cand = mids.query_ball_point(x, upper[i:i + chunk] + reach)
        counts = np.fromiter((len(c) for c in cand), int, len(cand))
        seg = np.fromiter((j for c in cand for j in c), int, int(counts.sum()))
        row = np.repeat(np.arange(x.shape[0]), counts)
        d = x[row] - a[seg]
        tt = np.clip(np.einsum("md,md->m", d, ab[seg]) / ab2[seg], 0.0, 1.0)
        p = a[seg] + tt[:, None] * ab[seg]
        d2 = np.einsum("md,md->m", x[row] - p, x[row] - p)
        # per row, the candidate of least distance (rows are contiguous blocks in `row`)
        order = np.lexsort((d2, row))
        first = np.searchsorted(row[order], np.arange(x.shape[0]))
        out[i:i + chunk] = p[order[first]]
    return out


def _merge_close_vertices(Y, rel: float = 1e-10):
    """(a, ab, |ab|^2) of the polyline Y without the vertices that lie within ``rel`` x its
    extent (along the polyline) of the vertex kept before them: a robot at rest for most of a
    table is thousands of coincident points, each one a candidate for every row near it. The
    polyline moves by at most that distance, both ways."""
    step = np.linalg.norm(np.diff(Y, axis=0), axis=1)
    tol = rel * float(np.ptp(Y, axis=0).max()) + 1e-300
    arc = np.concatenate([[0.0], np.cumsum(step)])
    keep = np.ones(Y.shape[0], bool)
    keep[1:] = np.floor(arc[1:] / tol) != np.floor(arc[:-1] / tol)
    keep[-1] = True
    P = Y[keep]
    if P.shape[0] == 1:
        P = Y[[0, -1]]
    ab = np.diff(P, axis=0)
    return P[:-1], ab, np.maximum(np.einsum("ld,ld->l", ab, ab), 1e-300)


def _split_long_segments(a, ab, ab2, factor: float = 4.0):
    """The segments (a, a + ab) with each one longer than ``factor`` x the median (or than
    twice the mean, if more) cut into equal pieces: the same polyline, so the same nearest
    points, but the ball query's reach (the longest half-segment) is no longer set by a few
    long segments among many short ones. A slow 600 s cycle table with one fast stretch
    searched ~2000 segments per row (minutes); split, about 10. At most ~2 x as many
    segments."""
    length = np.sqrt(ab2)
    cap = max(factor * float(np.median(length)), 0.5 * float(length.sum()) / length.size)
    pieces = np.ceil(length / cap).astype(int) if cap > 0 else np.ones(length.size, int)
    if pieces.max() <= 1:
        return a, ab, ab2
    seg = np.repeat(np.arange(length.size), pieces)
    start = np.repeat(np.cumsum(pieces) - pieces, pieces)
    k = (np.arange(seg.size) - start)[:, None]
    step = ab[seg] / pieces[seg][:, None]
    return a[seg] + k * step, step, ab2[seg] / pieces[seg] ** 2


def _nearest_every_segment(X, a, ab, ab2, block_pairs: int = 1_000_000):
    """``_nearest_on_polyline`` by projecting every row onto every segment (a, a + ab).

    Screened with matrix products: |x - a - t ab|^2 = |x|^2 - 2 x.a + |a|^2 - 2 t (x - a).ab
    + t^2 |ab|^2 for every (row, segment) pair at once (two (K, d) x (d, L) products, then
    elementwise), which is exact up to the rounding of its large terms. Every segment within
    that rounding of a row's least value is projected onto again directly, and the nearest
    of those kept: the same answer as the direct projection onto every segment (to 1e-12
    relative), 4-5x faster than it (issue 13)."""
    out = np.empty_like(X)
    n_seg = a.shape[0]
    aa = np.einsum("ld,ld->l", a, a)
    a_ab = np.einsum("ld,ld->l", a, ab)
    step = max(1, block_pairs // n_seg)
    for i in range(0, X.shape[0], step):
        x = X[i:i + step]
        xx = np.einsum("kd,kd->k", x, x)
        dot = x @ ab.T
        dot -= a_ab  # (x - a).ab
        t = dot / ab2
        np.clip(t, 0.0, 1.0, out=t)
        d2 = x @ a.T  # (in place from here: each pass over (K, L) counts)
        d2 *= -2.0
        d2 += xx[:, None]
        d2 += aa
        dot *= -2.0
        dot += t * ab2
        dot *= t
        d2 += dot
        # the screen's rounding: a few ulps of its largest terms
        slack = 1e-12 * (xx + aa.max() + ab2.max()) + 1e-300
        row, seg = np.nonzero(d2 <= (d2.min(axis=1) + slack)[:, None])
        p = a[seg] + t[row, seg][:, None] * ab[seg]
        exact = np.einsum("md,md->m", x[row] - p, x[row] - p)
        order = np.lexsort((exact, row))
        first = np.searchsorted(row[order], np.arange(x.shape[0]))
        out[i:i + step] = p[order[first]]
    return out


def path_deviation(robot: Robot, ref_traj: Trajectory, q: np.ndarray, cycle: float):
    """(per-joint max deviation (n,), max gripper deviation [m]) of rows q from the path."""
    ref = _Reference(ref_traj)
    count = int(min(max(2000, 2 * ref.T / cycle), 8000))
    t = np.unique(np.concatenate([np.linspace(0.0, ref.T, count + 1), ref.breaks]))
    Y = ref.state(t)[0]
    w = 1.0 / np.asarray(robot.limits.velocity, float)
    near = _nearest_on_polyline(q * w, Y * w) / w
    joint_dev = np.abs(q - near).max(axis=0)
    tool_y = robot.tool_position(Y)
    tool_x = robot.tool_position(q)
    tool_near = _nearest_on_polyline(tool_x, tool_y)
    return joint_dev, float(np.linalg.norm(tool_x - tool_near, axis=1).max())


# ------------------------------------------------------------------------------------------------
# the stage
# ------------------------------------------------------------------------------------------------
def _clip_target(v, a, vmax, amax, jmax):
    """Bring a target (v, a) into Ruckig's valid set: |v| <= vmax, |a| <= amax and the velocity
    'inevitably reached' before it, v - a|a| / (2 j), inside [-vmax, vmax]."""
    v = np.clip(v, -vmax, vmax)
    a = np.clip(a, -amax, amax)
    a_hi = np.sqrt(2.0 * jmax * np.maximum(vmax + v, 0.0)) * (1.0 - 1e-9)
    a_lo = -np.sqrt(2.0 * jmax * np.maximum(vmax - v, 0.0)) * (1.0 - 1e-9)
    return v, np.clip(a, a_lo, a_hi)


def _at_position_limits(q, v, a, lower, upper):
    """A target (q, v, a) inside the joint range. Where the reference is past a limit (an OCP
    whose position bound is active at its nodes dips past it between them: the paper arm's q5
    35 um below 0 on 12 intervals), the target is the limit at rest: the limit reached with
    the reference's velocity pointing back into the range can only be reached from outside it,
    so Ruckig, made to arrive there in one cycle, went 4.5 um past the limit (and the
    law-timed table failed verification for it). On a limit, velocity and acceleration that
    point out of the range are set to zero."""
    past = (q < lower) | (q > upper)
    q = np.clip(q, lower, upper)
    at_lo, at_hi = q <= lower, q >= upper
    v = np.where(past | (at_lo & (v < 0)) | (at_hi & (v > 0)), 0.0, v)
    a = np.where(past | (at_lo & (a < 0)) | (at_hi & (a > 0)), 0.0, a)
    return q, v, a


def smooth(robot: Robot, traj: Trajectory, cycle: float = 0.004, *, mode: str = "online",
           prefilter: str = "fir", limit_scale: float = 1.0, effort_scale: float = 1.0,
           default_jerk=None, max_duration: float | None = None,
           diagnostics: bool = True) -> SmoothResult:
    """Jerk-limited table of ``traj`` at the controller cycle (see the module docstring).

    Parameters
    ----------
    robot : its velocity, acceleration, jerk and position limits go to Ruckig.
    traj : rest-to-rest trajectory (normally ``retime(...).trajectory``).
    cycle : controller cycle [s]; must not exceed the shortest acceleration ramp a_j / J_j (a
        coarser table could not show a jerk-limited motion).
    mode : "online" (Ruckig online mode; the only one).
    prefilter : "fir" or "none" (the reference Ruckig tracks).
    limit_scale : multiplies the velocity and acceleration limits given to Ruckig (not jerk).
    effort_scale : for the verification of the table (effort limits x effort_scale).
    default_jerk : jerk for joints without a jerk limit (scalar or (n,)); default
        ``tables.DEFAULT_JERK_PER_ACCELERATION`` x acceleration limit (or
        ``DEFAULT_JERK_NO_ACCELERATION`` x velocity limit). The joints are listed in the result
        and the table is verified against these jerks.
    max_duration : give up (SolveError) if the table would be longer; default
        10 x the input's duration + 10 s.
    diagnostics : False (study cases): leave out the figures no decision uses, the path
        deviations and the tracking error (NaN in the result); the table and its
        verification are the same.

    Raises
    ------
    ConfigError : bad cycle, limit_scale, mode, prefilter; input not at rest at its ends.
    SolveError : Ruckig reports an error, or the motion does not finish within max_duration.
    """
    t_start = _time.perf_counter()
    jerk, defaulted, vmax, amax = _ruckig_limits(robot, traj, cycle, mode, prefilter,
                                                 limit_scale, default_jerk)
    ref = _Reference(traj)
    if prefilter == "fir" and ref.T > 0:
        window = fir_window(ref, jerk, cycle)
        target_ref = _FirReference(ref, window) if window > 0 else ref
    else:
        window = 0.0
        target_ref = ref
    if max_duration is None:
        max_duration = 10.0 * ref.T + 10.0
    if target_ref.T > max_duration:
        raise SolveError(
            f"smooth: the jerk-limited motion needs at least {target_ref.T:.6g} s (filter window "
            f"{window:.6g} s for jerk limits {jerk.tolist()}), more than max_duration "
            f"{max_duration:.6g} s", status="too_long")
    P, V, A = _track(robot, target_ref, ref.q_start, ref.q_end, cycle, vmax, amax, jerk,
                     max_duration)
    time = np.arange(P.shape[0]) * cycle
    table = Trajectory(time, P, V, A, robot.inverse_dynamics(P, V, A), label="smoothed")
    table, lift = lift_off_limits(robot, table, cycle)
    if diagnostics:
        tq = target_ref.state(np.minimum(time, target_ref.T))[0]
        tracking = float(np.abs(P - tq).max())
        joint_dev, tool_dev = path_deviation(robot, traj, table.position, cycle)
    else:
        tracking, tool_dev, joint_dev = np.nan, np.nan, np.full(robot.n_dof, np.nan)
    ver = verify_table(robot, table, cycle, start_q=ref.q_start, target_q=ref.q_end,
                       effort_scale=effort_scale, jerk_limit=jerk)
    status = "ok" if ver["ok"] else "verification_failed"
    message = "" if ver["ok"] else "; ".join(ver["violations"][:3])
    if defaulted:
        used = jerk[[robot.joint_names.index(j) for j in defaulted]].tolist()
        message = (message + "; " if message else "") + \
            f"joints {defaulted} have no jerk limit: used {used}"
    return SmoothResult(table, float(cycle), float(time[-1]), ref.T, float(time[-1] - ref.T),
                        window, joint_dev, float(joint_dev.max()), tool_dev * 1e3, tracking, ver,
                        status, message, prefilter, float(limit_scale), jerk, defaulted,
                        _time.perf_counter() - t_start, position_lift=lift)


def _ruckig_limits(robot: Robot, traj: Trajectory, cycle: float, mode: str, prefilter: str,
                   limit_scale: float, default_jerk):
    """(jerk (n,), joints given a default jerk, v_max, a_max) for Ruckig; ConfigError for the
    bad inputs of ``smooth``."""
    n = robot.n_dof
    lim = robot.limits
    if mode != "online":
        raise ConfigError(f"smooth: mode = {mode!r}, expected 'online'")
    if prefilter not in ("fir", "none"):
        raise ConfigError(f"smooth: prefilter = {prefilter!r}, expected 'fir' or 'none'")
    if not (np.isfinite(cycle) and cycle > 0):
        raise ConfigError(f"smooth: cycle = {cycle}, must be a positive number of seconds")
    if not (np.isfinite(limit_scale) and 0 < limit_scale <= 1):
        raise ConfigError(f"smooth: limit_scale = {limit_scale}, must be in (0, 1]")
    if traj.n_dof != n:
        raise ConfigError(f"smooth: trajectory has {traj.n_dof} joints, robot {robot.name} {n}")
    jerk, defaulted = jerk_limits(robot, default_jerk)
    if np.any(~(jerk > 0)) or np.any(~np.isfinite(jerk)):
        raise ConfigError(f"smooth: jerk limits {jerk.tolist()} must be positive and finite")
    if defaulted:
        log.info("smooth: joints %s have no jerk limit; using %s", defaulted,
                 jerk[[robot.joint_names.index(j) for j in defaulted]].tolist())
    vmax = np.asarray(lim.velocity, float) * limit_scale
    amax = np.where(np.isfinite(lim.acceleration), lim.acceleration * limit_scale,
                    UNLIMITED_ACCELERATION)
    ramp = amax / jerk
    j_ramp = int(np.argmin(ramp))
    if cycle > ramp[j_ramp]:
        raise ConfigError(
            f"smooth: cycle = {cycle} s is longer than the {ramp[j_ramp]:.6g} s joint "
            f"{robot.joint_names[j_ramp]} needs to ramp its acceleration from 0 to its limit "
            f"{amax[j_ramp]:.6g} at its jerk limit {jerk[j_ramp]:.6g}; a table this coarse "
            "cannot show a jerk-limited motion")
    for label, r in (("first", 0), ("last", -1)):
        bad = np.abs(traj.velocity[r]) > START_REST_TOL * lim.velocity
        if bad.any():
            j = int(np.argmax(bad))
            raise ConfigError(f"smooth: the trajectory must be at rest at its {label} sample; "
                              f"velocity of joint {robot.joint_names[j]} is "
                              f"{traj.velocity[r, j]:.6g}")
    return jerk, defaulted, vmax, amax


def _track(robot: Robot, target_ref, q_start, q_target, cycle: float, vmax, amax, jerk,
           max_duration: float):
    """Ruckig (online) following ``target_ref`` one cycle at a time, then to rest at
    ``q_target``: (P, V, A), each (K + 1, n), the last row snapped onto the target."""
    n, lim = robot.n_dof, robot.limits
    t_ref_end = target_ref.T
    k_max = int(np.ceil(max_duration / cycle)) + 1
    # one batch of reference states at every cycle time of the reference
    k_ref = int(np.floor(t_ref_end / cycle)) + 1
    t_cyc = np.arange(k_ref + 1) * cycle
    rq, rv, ra = target_ref.state(np.minimum(t_cyc, t_ref_end))
    # every cycle's target at once (elementwise: the numbers of one row at a time)
    cv, ca_ = _clip_target(rv, ra, vmax, amax, jerk)
    cp, cv, ca_ = _at_position_limits(rq, cv, ca_, lim.position_lower, lim.position_upper)
    cp, cv, ca_ = cp.tolist(), cv.tolist(), ca_.tolist()
    zero = [0.0] * n
    working, done = ruckig.Result.Working, ruckig.Result.Finished

    otg = ruckig.Ruckig(n, cycle)
    inp = ruckig.InputParameter(n)
    out = ruckig.OutputParameter(n)
    inp.max_velocity = vmax.tolist()
    inp.max_acceleration = amax.tolist()
    inp.max_jerk = jerk.tolist()
    # reach each target in exactly one cycle where possible (without this Ruckig arrives early,
    # extrapolates with constant acceleration to the end of the cycle and drifts off)
    inp.minimum_duration = float(cycle)
    inp.min_position = lim.position_lower.tolist()
    inp.max_position = lim.position_upper.tolist()
    inp.current_position = q_start.tolist()
    inp.current_velocity = [0.0] * n
    inp.current_acceleration = [0.0] * n
    P, V, A = [q_start.tolist()], [zero], [zero]
    q_end = np.asarray(q_target, float).tolist()
    finished = False
    k = 0
    while k < k_max:
        k1 = k + 1
        if k1 * cycle < t_ref_end and k1 < rq.shape[0]:
            inp.target_position = cp[k1]
            inp.target_velocity = cv[k1]
            inp.target_acceleration = ca_[k1]
        else:
            inp.target_position, inp.target_velocity, inp.target_acceleration = \
                q_end, zero, zero
        try:
            res = otg.update(inp, out)
        except ruckig.RuckigError as exc:
            raise SolveError(f"smooth: Ruckig failed at cycle {k1} (t = {k1 * cycle:.6f} s): "
                             f"{str(exc).strip()}", status="ruckig_error") from exc
        if res != working and res != done:
            raise SolveError(f"smooth: Ruckig returned {res} at cycle {k1} "
                             f"(t = {k1 * cycle:.6f} s)", status=str(res))
        P.append(out.new_position)
        V.append(out.new_velocity)
        A.append(out.new_acceleration)
        out.pass_to_input(inp)
        k = k1
        if k1 * cycle >= t_ref_end and res == done:
            finished = True
            break
    if not finished:
        raise SolveError(f"smooth: Ruckig did not reach the target within max_duration "
                         f"{max_duration:.6g} s", status="not_finished")
    P, V, A = np.array(P), np.array(V), np.array(A)
    snap = float(max(np.abs(P[-1] - q_target).max(), np.abs(V[-1]).max(), np.abs(A[-1]).max()))
    if snap > 1e-7:  # Ruckig ends within its own numerical tolerance; snapped below
        raise SolveError(f"smooth: Ruckig finished {snap:.3g} away from the target state",
                         status="not_at_target")
    P[-1], V[-1], A[-1] = q_target, 0.0, 0.0
    return P, V, A


# ------------------------------------------------------------------------------------------------
# retime + smooth with a torque margin, until the table verifies
# ------------------------------------------------------------------------------------------------
@dataclass
class ExecutableProfile:
    """What ``executable_profile`` returns.

    retimed : the RetimeResult of the accepted attempt; smoothed : its SmoothResult (the table)
    margin : the torque margin m of that attempt (TOPP-RA ran with effort_scale * m)
    attempts : one dict per attempt (margin, durations, verification figures, status)
    status : "ok" or "verification_failed" (no margin gave a table that verifies; retimed and
        smoothed are then the last attempt's, for the report; never write them as a result)

    The table is accepted on ``verify_table`` alone (every row). If TOPP-RA's own dense check
    failed (``retimed.status == "dense_check_failed"``) that is stated in ``warnings``.
    """

    retimed: RetimeResult
    smoothed: SmoothResult
    margin: float
    attempts: list[dict]
    status: str
    cycle: float = 0.004
    effort_scale: float = 1.0
    smooth_kwargs: dict = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def warnings(self) -> list[str]:
        out = []
        if self.retimed is not None and not self.retimed.ok:
            out.append(f"retime: {self.retimed.message}")
        if self.smoothed is not None and self.smoothed.default_jerk_joints:
            out.append(f"smooth: joints {self.smoothed.default_jerk_joints} have no jerk limit; "
                       f"used {self.smoothed.jerk_limit.tolist()}")
        return out

    @property
    def settings(self) -> dict:
        """How the table was made; give it to ``export.write_outputs(settings=...)`` so that
        ``reexport`` can make it again at another cycle."""
        return {"cycle": self.cycle, "effort_scale": self.effort_scale, "margin": self.margin,
                **{k: v for k, v in self.smooth_kwargs.items()
                   if k in ("prefilter", "limit_scale", "default_jerk")}}


def executable_profile(robot: Robot, traj: Trajectory, cycle: float = 0.004, *,
                       effort_scale: float = 1.0, margins=DEFAULT_MARGINS, retime_kwargs=None,
                       **smooth_kwargs) -> ExecutableProfile:
    """Retime ``traj`` (TOPP-RA) and smooth it (Ruckig), tightening the torque margin until the
    table passes ``verify_table`` at the full limits (effort_scale).

    TOPP-RA runs with effort_scale * m and with the velocity and acceleration limits reduced by
    2 * DENSE_TOL (so that its dense-check tolerance cannot reach the limits); m runs through
    ``margins`` (largest first). Raises what ``retime``/``smooth`` raise.
    """
    lim = robot.limits
    kin = 1.0 - 2.0 * DENSE_TOL
    attempts = []
    rr = sr = None
    for i, m in enumerate(margins):
        try:
            rr_m = retime(robot, traj, effort_scale=effort_scale * m,
                          velocity_limit=lim.velocity * kin,
                          acceleration_limit=lim.acceleration * kin, **(retime_kwargs or {}))
        except SolveError as exc:
            if i == 0:
                raise
            attempts.append({"margin": m, "status": "retime_failed", "message": str(exc)})
            break
        rr = rr_m
        sr = smooth(robot, rr.trajectory, cycle, effort_scale=effort_scale, **smooth_kwargs)
        v = sr.verification
        attempts.append({"margin": m, "retime_status": rr.status,
                         "retimed_duration_s": rr.duration, "duration_s": sr.duration,
                         "max_torque_ratio": v["max_torque_ratio"],
                         "max_velocity_ratio": v["max_velocity_ratio"],
                         "max_acceleration_ratio": v["max_acceleration_ratio"],
                         "max_jerk_ratio": v["max_jerk_ratio"], "status": sr.status})
        log.debug("executable_profile: margin %.3f -> %s (torque ratio %.6g)", m, sr.status,
                  v["max_torque_ratio"])
        if sr.ok:
            return ExecutableProfile(rr, sr, float(m), attempts, "ok", float(cycle),
                                     float(effort_scale), dict(smooth_kwargs))
    last = next(a["margin"] for a in reversed(attempts) if "duration_s" in a)
    return ExecutableProfile(rr, sr, float(last), attempts, "verification_failed",
                             float(cycle), float(effort_scale), dict(smooth_kwargs))


# ------------------------------------------------------------------------------------------------
# a jerk-limited OCP solution sampled directly
# ------------------------------------------------------------------------------------------------
#: A table is never made more than this many times slower than its OCP motion: a breach that
#: is still there at that speed is no matter of speed (a gravity torque past the limit where
#: the arm rests, a jump), and the factors compound: a UR10 via section reached 7362x in six
#: attempts, a table of millions of rows and 5.6 GB, for 11 minutes (fuzzed). The table then
#: fails its verification with the breach, and the job with it (exit 1).
MAX_TABLE_SLOWDOWN = 3.0


def slowdown_factor(ver: dict, torque_ratio: float | None = None) -> float:
    """By how much a table's motion must run slower for ``verify_table``'s figures ``ver`` to
    hold (1: they hold): max(r_v, sqrt(r_a), cbrt(r_j), sqrt(r_tau)), exact for the kinematic
    limits and the effort's inertial part. ``torque_ratio``: r_tau from efforts made otherwise
    (a work cycle's rows with their own move's payload) instead of ``ver``'s."""
    def ratio(value):  # None when the robot has no such limit
        return max(float(value or 1.0), 1.0)

    r_tau = ver.get("max_torque_ratio") if torque_ratio is None else torque_ratio
    return max(ratio(ver.get("max_velocity_ratio")),
               np.sqrt(ratio(ver.get("max_acceleration_ratio"))),
               np.cbrt(ratio(ver.get("max_jerk_ratio"))), np.sqrt(ratio(r_tau)))


def sampled_profile(robot: Robot, traj: Trajectory, cycle: float = 0.004, *,
                    effort_scale: float = 1.0, default_jerk=None,
                    max_attempts: int = 6) -> SmoothResult:
    """The table of a trajectory that is already jerk-limited and starts and ends at rest with
    zero acceleration (the OCP of the free and path laws with jerk limits): ``traj`` itself,
    slowed by the smallest factor s >= 1 that makes its duration a whole number of cycles,
    sampled at t_k = k * cycle (q(t/s), qd(t/s)/s, qdd(t/s)/s^2, efforts recomputed).

    Between its nodes the OCP holds its limits only to its discretisation error; if the table
    breaks one (velocity ratio r_v, acceleration r_a, jerk r_j, effort r_tau), s is raised by
    max(r_v, sqrt(r_a), cbrt(r_j), sqrt(r_tau)) (exact for the kinematic limits, the effort's
    inertial part) and the table made again, up to ``max_attempts`` times and at most
    ``MAX_TABLE_SLOWDOWN`` times slower than ``traj``. Accepted on
    ``verify_table`` alone; ``status`` says whether it verified. No Ruckig, no filter: the path
    is the OCP's (deviation 0 up to sampling), the overhead only the rounding and the s found.
    """
    t_start = _time.perf_counter()
    if not (np.isfinite(cycle) and cycle > 0):
        raise ConfigError(f"sampled_profile: cycle = {cycle}, must be a positive number of seconds")
    jerk, defaulted = jerk_limits(robot, default_jerk)
    T = traj.duration
    q_start, q_target = traj.position[0].copy(), traj.position[-1].copy()
    scale = 1.0
    ver, table = None, None
    for _ in range(max_attempts):
        K = max(int(np.ceil(T * scale / cycle - 1e-9)), 1)
        s = K * cycle / T
        time = np.arange(K + 1) * cycle
        q, qd, qdd = traj.sample(np.minimum(time / s, traj.time[-1]))
        qd, qdd = qd / s, qdd / s**2
        q[0], q[-1] = q_start, q_target
        qd[0] = qd[-1] = 0.0
        qdd[0] = qdd[-1] = 0.0
        table = Trajectory(time, q, qd, qdd, robot.inverse_dynamics(q, qd, qdd),
                           label="ocp sampled")
        table, lift = lift_off_limits(robot, table, cycle)
        ver = verify_table(robot, table, cycle, start_q=q_start, target_q=q_target,
                           effort_scale=effort_scale, jerk_limit=jerk)
        if ver["ok"]:
            break
        after = s * max(slowdown_factor(ver), 1.0 + 1e-4) * (1.0 + 1e-6)
        if after > MAX_TABLE_SLOWDOWN:
            break
        scale = after
    status = "ok" if ver["ok"] else "verification_failed"
    message = "" if ver["ok"] else "; ".join(ver["violations"][:3])
    joint_dev, tool_dev = path_deviation(robot, traj, table.position, cycle)
    return SmoothResult(table, float(cycle), float(table.time[-1]), T,
                        float(table.time[-1] - T), 0.0, joint_dev, float(joint_dev.max()),
                        tool_dev * 1e3, 0.0, ver, status, message, "none (OCP sampled)", 1.0,
                        jerk, defaulted, _time.perf_counter() - t_start, position_lift=lift)
