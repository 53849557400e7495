"""Issue 15 §7: extreme but valid robots and moves.

Before the fix: the paper arm with velocity/acceleration/jerk limits x 0.001 (a ~570 s motion)
did not finish in 150 s (smooth._nearest_on_polyline cost rows x path points; now ~34 s in all,
the search 0.5 s for 137 500 rows x 8000 points); the arm in millimetres refused a reachable
target as "0.0000 m outside the workspace"; a move whose target is its start "solved" as a
12 ms table.
"""

from __future__ import annotations

import numpy as np
import pytest

from models.errors import ConfigError
from models.loader import robot_from_dict
from models.validate import read_yaml
from ocp.app.job import Endpoint
from ocp.problem.min_time import resolve_endpoint
from ocp.profile.smooth import _nearest_every_segment, _nearest_on_polyline

from .conftest import JOB, ROBOT

Q_START = np.array([0.0, 3.14, 4.71, 0.0, 0.0, 3.14])


def _brute(X, Y):
    """Nearest point on the polyline by projecting onto every segment (the reference)."""
    a, b = Y[:-1], Y[1:]
    ab = b - a
    ab2 = np.maximum((ab * ab).sum(1), 1e-300)
    out = np.empty_like(X)
    for i, x in enumerate(X):
        t = np.clip(((x - a) * ab).sum(1) / ab2, 0, 1)
        p = a + t[:, None] * ab
        out[i] = p[np.argmin(((x - p) ** 2).sum(1))]
    return out


def _every_segment(X, Y):
    """smooth's numpy branch (used while scipy.spatial is not imported), called directly."""
    a, ab = Y[:-1], np.diff(Y, axis=0)
    return _nearest_every_segment(X, a, ab, np.maximum((ab * ab).sum(1), 1e-300))


@pytest.mark.parametrize("way", ["kd-tree", "every-segment"])
@pytest.mark.parametrize("seed", range(6))
def test_nearest_on_polyline_equals_brute_force(seed, way):
    rng = np.random.default_rng(seed)
    d = (3, 6)[seed % 2]
    L = (2, 7, 400)[seed % 3]
    steps = rng.normal(size=(L, d)) * rng.uniform(0.001, 3, (L, 1))  # uneven segments
    steps[rng.integers(0, L, L // 5 + 1)] = 0.0  # repeated points
    Y = np.cumsum(steps, axis=0)
    X = np.vstack([Y[rng.integers(0, L, 300)] + rng.normal(size=(300, d)) * 0.3,
                   rng.normal(size=(50, d)) * 30])
    got = _nearest_on_polyline(X, Y, brute_pairs=0) if way == "kd-tree" else _every_segment(X, Y)
    ref = _brute(X, Y)
    dist_got = np.linalg.norm(X - got, axis=1)
    dist_ref = np.linalg.norm(X - ref, axis=1)
    assert np.max(np.abs(dist_got - dist_ref)) < 1e-9, f"seed {seed}"


def test_nearest_on_polyline_a_few_long_segments_among_short_ones():
    """A slow motion with one fast stretch (a 600 s cycle table): the long segments are cut
    for the search (its reach is the longest half-segment); the pieces must be the same
    polyline, and the nearest points the same as projecting onto every original segment."""
    from ocp.profile.smooth import _split_long_segments

    rng = np.random.default_rng(3)
    steps = rng.normal(size=(3000, 3)) * 1e-4
    steps[[500, 1700, 2900]] = rng.normal(size=(3, 3)) * 0.3
    Y = np.cumsum(steps, axis=0)
    a, ab = Y[:-1], np.diff(Y, axis=0)
    pa, pab, pab2 = _split_long_segments(a, ab, (ab * ab).sum(1))
    assert np.allclose(pa[1:], (pa + pab)[:-1], atol=1e-15)  # the pieces chain
    assert np.allclose(pa[0], Y[0]) and np.allclose(pa[-1] + pab[-1], Y[-1])
    assert np.sqrt(pab2).max() < 0.05 and pa.shape[0] < 2 * a.shape[0]
    X = np.vstack([Y[rng.integers(0, 3000, 400)] + rng.normal(size=(400, 3)) * 1e-4,
                   Y[[500, 1700, 2900]] + 0.5 * steps[[500, 1700, 2900]]])
    got, ref = _nearest_on_polyline(X, Y, brute_pairs=0), _brute(X, Y)
    assert np.abs(np.linalg.norm(X - got, axis=1) - np.linalg.norm(X - ref, axis=1)).max() < 1e-12


def test_nearest_on_polyline_at_rest_then_one_jump():
    """A table where the robot is at rest for most of its samples (thousands of coincident
    path points, ~1e-14 apart) and then moves in one step: the search merges the coincident
    points (moving the polyline by at most 1e-10 of its extent) and must still agree with
    projecting onto every segment."""
    rng = np.random.default_rng(5)
    rest = rng.normal(size=(6000, 6)) * 1e-14 + 0.7
    Y = np.vstack([rest, rest[-1] + [0.3, -0.1, 0, 0, 0.2, 0], rest[-1] + [0.31, 0, 0, 0, 0, 0]])
    X = np.vstack([rest[rng.integers(0, 6000, 3000)] + rng.normal(size=(3000, 6)) * 1e-13,
                   Y[-3] + rng.uniform(0, 1, (200, 1)) * (Y[-2] - Y[-3])])
    got, ref = _nearest_on_polyline(X, Y, brute_pairs=0), _brute(X, Y)
    err = np.abs(np.linalg.norm(X - got, axis=1) - np.linalg.norm(X - ref, axis=1)).max()
    assert err <= 1e-10 * 0.31


@pytest.mark.parametrize("offset", [1e3, 1e5])
def test_nearest_every_segment_far_from_the_origin(offset):
    """The numpy branch screens with |x|^2 - 2 x.a + |a|^2 (rounding grows with |x|^2): far
    from the origin (a robot in millimetres, a gantry's long axis) it must still find the
    nearest segment, against the direct projection onto every one."""
    rng = np.random.default_rng(7)
    Y = offset + np.cumsum(rng.normal(size=(800, 3)) * 1e-3 * offset ** 0.5, axis=0)
    X = Y[rng.integers(0, 800, 200)] + rng.normal(size=(200, 3)) * 1e-4
    got, ref = _every_segment(X, Y), _brute(X, Y)
    dist_got = np.linalg.norm(X - got, axis=1)
    dist_ref = np.linalg.norm(X - ref, axis=1)
    assert np.max(np.abs(dist_got - dist_ref)) < 1e-9 * offset


def _mm_robot():
    """The paper arm in millimetres (lengths and prismatic limits x 1000)."""
    d = read_yaml(ROBOT)
    for j in d["joints"]:
        for k in ("a", "b"):
            if k in j:
                j[k] = j[k] * 1000
        if j["type"].startswith("prismatic"):
            lim = j["limits"]
            lim["position"] = [x * 1000 for x in lim["position"]]
            for k in ("velocity", "acceleration", "jerk"):
                lim[k] *= 1000
    return robot_from_dict(d, "paper-mm")


def test_millimetre_arm_reaches_a_reachable_target():
    robot = _mm_robot()
    q_known = np.array([0.3, 2.5, 4.0, 0.2, 100.0, 2.0])
    p = robot.tool_position(q_known)  # reachable by construction
    q, _ = resolve_endpoint(robot, Endpoint(position=p), "target", "mm", seed=Q_START)
    assert np.linalg.norm(robot.tool_position(q) - p) < 1e-6 * robot.reach()
    with pytest.raises(ConfigError, match="unreachable"):  # still refuses what is not
        resolve_endpoint(robot, Endpoint(position=p * 3), "target", "mm", seed=Q_START)


def _empty_job(tmp_path, target):
    text = JOB.read_text().replace("robots/paper_6dof.yaml", str(ROBOT))
    text = text.replace("target: {position: [0.35, -0.25, 0.75]}", f"target: {target}")
    path = tmp_path / "job.yaml"
    path.write_text(text + "plots: false\n")
    return path


def test_zero_length_move_is_bad_input(tmp_path, cli):
    from models import load_robot

    p = load_robot(ROBOT).tool_position(Q_START)
    for target in (f"{{joints: {Q_START.tolist()}}}",
                   f"{{position: [{float(p[0])!r}, {float(p[1])!r}, {float(p[2])!r}]}}"):
        rc, lines, _ = cli("solve", _empty_job(tmp_path, target), "--out", tmp_path / "out")
        assert rc == 2 and len(lines) == 1 and "the move is empty" in lines[0], lines


@pytest.mark.slow
def test_slow_limits_finish(tmp_path, cli):
    """Velocity, acceleration and jerk limits x 0.001: a ~570 s motion (137 000 rows)."""
    import re

    text = ROBOT.read_text()
    text = re.sub(r"\b(velocity|acceleration|jerk): ([0-9.]+)",
                  lambda m: f"{m.group(1)}: {float(m.group(2)) * 0.001!r}", text)
    robot = tmp_path / "slow.yaml"
    robot.write_text(text)
    job = tmp_path / "job.yaml"
    job.write_text(JOB.read_text().replace("robots/paper_6dof.yaml", str(robot))
                   + "plots: false\n")
    rc, lines, seconds = cli("solve", job, "--out", tmp_path / "out")
    assert rc == 0, lines
    print(f"slow-limits job: {seconds:.1f} s")


def test_a_target_just_outside_the_workspace_says_how_far():
    """A point 30 um beyond a 1 m one-joint arm's circle: the message read "0.0000 m outside"
    and named the target itself as the nearest reachable point (found fuzzing work cycles:
    a PUMA point at 29 um inside its shoulder-offset cylinder). Reference: the circle."""
    d = {"name": "arm-1m", "gravity": [0.0, 0.0, 0.0],
         "joints": [{"name": "j1", "type": "revolute_z", "b": 1.0,
                     "limits": {"position": [-3.0, 3.0], "velocity": 1.0, "effort": 10.0},
                     "link": {"mass": 1.0}}]}
    robot = robot_from_dict(d, "arm-1m")
    p = np.array([1.0 + 3e-5, 0.0, 0.0])
    with pytest.raises(ConfigError) as err:
        resolve_endpoint(robot, Endpoint(position=p), "target", "one", seed=np.array([0.1]))
    msg = str(err.value)
    assert "lies 0.0300 mm outside" in msg, msg
    nearest = np.array(eval(msg.split("nearest reachable point is ")[1]))
    assert np.linalg.norm(nearest - [1.0, 0.0, 0.0]) < 1e-6, msg
