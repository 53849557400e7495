"""Setpoint tables: seeded random moves, impossible limits, TOPP-RA bound (issue 4, section 7).

* Seeded random moves on both robot files (numpy Generator, seed in every message): every
  exported ``setpoints.csv`` is read back with the csv module and checked row by row here, not
  by ``ocp.profile.tables.verify_table``: time = k * cycle exactly, positions and velocities within the
  limits, accelerations and jerks by finite differences of the columns within the limits,
  efforts recomputed by ``robot.inverse_dynamics`` within the limits and equal to the column,
  rest at both ends, start and target within 0.1 mm at the gripper (torque_scale drawn in
  [0.3, 1] so that efforts bind in some moves). Tolerances are the
  verifier's documented ones (relative 1e-6 on every ratio). A job that fails must leave no
  table. The default run does a handful of moves; ``-m slow`` a larger seeded set.
* A deliberately impossible cycle or jerk limit is reported (exit 2 or 1 with a message, no
  table), not ignored.
* The paper job's table is no faster than TOPP-RA allows along its own path: toppra called here
  directly (JointTorqueConstraint with robot.inverse_dynamics, velocity and acceleration
  constraints, ParametrizeConstAccel, 2000 grid intervals) on a spline through the table's rows.
  TOPP-RA holds the constraints at grid points only, so its time is, if anything, optimistic:
  the inequality is the safe direction.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import toppra
import toppra.algorithm
import toppra.constraint

from models import load_robot
from models.errors import ConfigError
from models.validate import read_yaml
import ocp.app.cli as cli
from ocp.app.job import job_from_dict, read_job_dict
from ocp.app.pipeline import build_problem, run_job
from ocp.profile.tables import verify_table
from ocp.profile.trajectory import Trajectory

ROOT = Path(__file__).resolve().parents[2]
ROBOTS = ROOT / "configs" / "robots"
PAPER_JOB = ROOT / "configs" / "paper_6dof.yaml"

REL_TOL = 1e-6            # the verifier's relative tolerance on every ratio (ocp.profile.tables)
REST_TOL = 1e-9           # first/last row velocity and acceleration, relative to the limit
ENDPOINT_M = 1e-4         # start/target at the gripper (0.1 mm)
TOPPRA_SLACK = 1e-3       # table duration >= TOPP-RA duration * (1 - this)
INTERVALS = 16
TORQUE_SCALES = (0.3, 1.0)  # drawn uniformly per move, so that efforts bind in some moves
CYCLE = 0.004
SEED = 20240613

# (robot file, law, number of moves) of the default run and of the slow run
DEFAULT_MOVES = [("paper_6dof", "free", 3), ("puma560", "free", 3),
                 ("paper_6dof", "path", 1), ("puma560", "path", 1)]
SLOW_MOVES = [("paper_6dof", "free", 10), ("puma560", "free", 10),
              ("paper_6dof", "path", 6), ("puma560", "path", 6)]


# ------------------------------------------------------------------------------------------------
# an independent row checker (csv module, numpy, the model)
# ------------------------------------------------------------------------------------------------
def read_table(path: Path, joint_names):
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        header = next(reader)
        rows = np.array([[float(x) for x in r] for r in reader if r])
    expected = ["time"] + [f"{j}_{f}" for j in joint_names
                           for f in ("position", "velocity", "acceleration", "effort")]
    assert header == expected + ["tool_x", "tool_y", "tool_z"], header
    n = len(joint_names)
    t = rows[:, 0]
    block = rows[:, 1:1 + 4 * n].reshape(-1, n, 4)
    return t, block[..., 0], block[..., 1], block[..., 2], block[..., 3], rows[:, -3:]


def check_rows(robot, path: Path, cycle: float, q_start, q_target, effort_scale=1.0,
               msg: str = "") -> dict:
    """Every row of an exported table against the robot's limits; returns a few figures."""
    lim = robot.limits
    assert np.all(np.isnan(lim.effort_at_max_velocity)), "premise: no torque-speed line"
    t, q, qd, qdd, eff, tool = read_table(path, robot.joint_names)
    K = t.size - 1
    assert K >= 2, msg
    assert np.array_equal(t, np.arange(K + 1) * cycle), msg + ": time != k * cycle"
    assert np.all(np.isfinite(np.c_[q, qd, qdd, eff, tool])), msg
    span = lim.position_upper - lim.position_lower
    assert np.all(q <= lim.position_upper + REL_TOL * span), msg + ": position above limit"
    assert np.all(q >= lim.position_lower - REL_TOL * span), msg + ": position below limit"
    v_ratio = np.abs(qd) / lim.velocity
    assert v_ratio.max() <= 1 + REL_TOL, f"{msg}: velocity ratio {v_ratio.max()}"
    a_ratio = np.abs(qdd) / lim.acceleration
    assert a_ratio.max() <= 1 + REL_TOL, f"{msg}: acceleration ratio {a_ratio.max()}"
    # finite differences: the mean velocity / acceleration over a cycle is within the limit if
    # the motion is; the jerk of the table is the difference of accelerations over the cycle
    v_fd = np.diff(q, axis=0) / cycle
    a_fd = np.diff(qd, axis=0) / cycle
    j_fd = np.diff(qdd, axis=0) / cycle
    assert (np.abs(v_fd) / lim.velocity).max() <= 1 + REL_TOL, msg + ": dq / cycle"
    assert (np.abs(a_fd) / lim.acceleration).max() <= 1 + REL_TOL, msg + ": dv / cycle"
    j_ratio = np.abs(j_fd) / lim.jerk
    assert j_ratio.max() <= 1 + REL_TOL, f"{msg}: jerk ratio {j_ratio.max()}"
    # efforts recomputed by the model, and the column equal to them
    tau = robot.inverse_dynamics(q, qd, qdd)
    tau_lim = lim.effort * effort_scale
    t_ratio = np.abs(tau) / tau_lim
    assert t_ratio.max() <= 1 + REL_TOL, f"{msg}: effort ratio {t_ratio.max()}"
    assert (np.abs(eff - tau) / tau_lim).max() <= REL_TOL, msg + ": effort column"
    # at rest at both ends
    for r in (0, -1):
        assert np.all(np.abs(qd[r]) <= REST_TOL * lim.velocity), msg + f": row {r} moving"
        assert np.all(np.abs(qdd[r]) <= REST_TOL * lim.acceleration), msg + f": row {r} accel"
    # start and target at the gripper, and the tool columns
    ends = robot.tool_position(np.vstack([q_start, q_target]))
    assert np.linalg.norm(robot.tool_position(q[0]) - ends[0]) <= ENDPOINT_M, msg
    assert np.linalg.norm(robot.tool_position(q[-1]) - ends[1]) <= ENDPOINT_M, msg
    assert np.linalg.norm(tool[0] - ends[0]) <= ENDPOINT_M, msg
    assert np.linalg.norm(tool[-1] - ends[1]) <= ENDPOINT_M, msg
    assert np.abs(tool - robot.tool_position(q)).max() <= 1e-9, msg + ": tool columns"
    return {"duration": float(t[-1]), "max_torque_ratio": float(t_ratio.max()),
            "max_jerk_ratio": float(j_ratio.max())}


# ------------------------------------------------------------------------------------------------
# seeded random moves
# ------------------------------------------------------------------------------------------------
def random_job(rng, robot_name: str, law: str, label: str):
    """A job between random joint configurations inside the limits (10 % margin) that the
    drives can hold against gravity (``problem.check_feasible``; else drawn again)."""
    rpath = ROBOTS / f"{robot_name}.yaml"
    rdict = read_yaml(rpath, "robot file")
    robot = load_robot(rpath)
    lo, hi = robot.limits.position_lower, robot.limits.position_upper
    margin = 0.1 * (hi - lo)
    for _ in range(50):
        q0 = rng.uniform(lo + margin, hi - margin)
        q1 = np.clip(q0 + rng.uniform(-0.6, 0.6, robot.n_dof) * np.minimum(1.0, hi - lo),
                     lo + margin, hi - margin)
        if np.linalg.norm(robot.tool_position(q1) - robot.tool_position(q0)) < 0.02:
            continue  # too short to say anything
        torque_scale = float(rng.uniform(*TORQUE_SCALES))
        data = {"name": label, "robot": rdict, "start": {"joints": q0.tolist()},
                "target": {"joints": q1.tolist()}, "law": {"type": law},
                "limits": {"torque_scale": torque_scale},
                "transcription": {"intervals": INTERVALS}, "postprocess": {"cycle": CYCLE},
                "plots": False}
        job = job_from_dict(data, label)
        try:
            build_problem(job)
        except ConfigError:
            continue
        return job, robot, q0, q1
    raise AssertionError(f"{label}: no feasible random move in 50 draws")


def run_random_moves(moves, seed, tmp_path):
    results = []
    for index, (robot_name, law, count) in enumerate(moves):
        rng = np.random.default_rng([seed, index])
        for k in range(count):
            label = f"{robot_name}-{law}-seed{seed}-move{k}"
            job, robot, q0, q1 = random_job(rng, robot_name, law, label)
            out = tmp_path / label
            summary = run_job(job, out)
            msg = (f"{label} (q0 {np.round(q0, 4).tolist()}, q1 {np.round(q1, 4).tolist()}, "
                   f"torque_scale {job.torque_scale:.4f})")
            table = out / "setpoints.csv"
            disk = json.loads((out / "summary.json").read_text())
            assert disk["status"] == summary["status"], msg
            if summary["status"] != "solved":
                # a failure is reported and leaves no table
                assert not table.exists(), msg
                assert summary.get("reason"), msg
                results.append((label, "failed", summary["reason"]))
                continue
            fig = check_rows(robot, table, CYCLE, q0, q1, job.torque_scale, msg=msg)
            assert fig["duration"] == pytest.approx(summary["cycle_time_s"], abs=1e-12), msg
            results.append((label, "solved", fig))
    return results


def test_random_moves_every_table_verifies(tmp_path):
    results = run_random_moves(DEFAULT_MOVES, SEED, tmp_path)
    free = [r for r in results if "-free-" in r[0]]
    assert all(r[1] == "solved" for r in free), [r for r in free if r[1] != "solved"]


@pytest.mark.slow
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_random_moves_every_table_verifies_slow(tmp_path, seed):
    results = run_random_moves(SLOW_MOVES, seed, tmp_path)
    free = [r for r in results if "-free-" in r[0]]
    assert all(r[1] == "solved" for r in free), [r for r in free if r[1] != "solved"]


# ------------------------------------------------------------------------------------------------
# the paper job: its table against TOPP-RA along its own path
# ------------------------------------------------------------------------------------------------
def toppra_duration(robot, q_rows, effort_scale=1.0, intervals=2000) -> float:
    """Minimum time along the joint path through ``q_rows`` (TOPP-RA, this test's own set-up)."""
    w = 1.0 / robot.limits.velocity
    keep = [0]
    for i in range(1, len(q_rows)):
        if np.linalg.norm((q_rows[i] - q_rows[keep[-1]]) * w) > 1e-7:
            keep.append(i)
    keep[-1] = len(q_rows) - 1
    pts = q_rows[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0) * w, axis=1))])
    s /= s[-1]
    path = toppra.SplineInterpolator(s, pts)
    lim = robot.limits
    tau = lim.effort * effort_scale
    cons = [toppra.constraint.JointVelocityConstraint(np.c_[-lim.velocity, lim.velocity]),
            toppra.constraint.JointAccelerationConstraint(np.c_[-lim.acceleration,
                                                                lim.acceleration]),
            toppra.constraint.JointTorqueConstraint(
                lambda q, qd, qdd: robot.inverse_dynamics(q, qd, qdd), np.c_[-tau, tau],
                np.zeros(robot.n_dof))]
    algo = toppra.algorithm.TOPPRA(cons, path, gridpoints=np.linspace(0.0, 1.0, intervals + 1),
                                   parametrizer="ParametrizeConstAccel")
    traj = algo.compute_trajectory(0.0, 0.0)
    assert traj is not None, "TOPP-RA found no parametrisation of the table's path"
    return float(traj.duration)


@pytest.fixture(scope="module")
def paper_job_table(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_job")
    job = job_from_dict(read_job_dict(PAPER_JOB), str(PAPER_JOB))
    summary = run_job(job, out, plots=False)
    assert summary["status"] == "solved", summary.get("reason")
    return job, summary, out


def test_paper_table_no_faster_than_toppra(paper_job_table):
    job, summary, out = paper_job_table
    robot = job.robot
    t, q, *_ = read_table(out / "setpoints.csv", robot.joint_names)
    check_rows(robot, out / "setpoints.csv", job.cycle, summary["start_joints"], q[-1],
               msg="paper job")
    t_topp = toppra_duration(robot, q, job.torque_scale)
    assert t[-1] >= t_topp * (1 - TOPPRA_SLACK), (t[-1], t_topp)
    assert t_topp >= 0.5 * t[-1], (t[-1], t_topp)    # the reference is not vacuous


def test_paper_table_fails_a_halved_jerk_limit(paper_job_table):
    """The verifier sees a jerk limit the table does not keep (and names the quantity)."""
    job, _, out = paper_job_table
    robot = job.robot
    t, q, qd, qdd, eff, _ = read_table(out / "setpoints.csv", robot.joint_names)
    tab = Trajectory(t, q, qd, qdd, eff)
    ok = verify_table(robot, tab, job.cycle, start_q=q[0], target_q=q[-1])
    assert ok["ok"], ok["violations"]
    bad = verify_table(robot, tab, job.cycle, start_q=q[0], target_q=q[-1],
                       jerk_limit=0.5 * robot.limits.jerk)
    assert not bad["ok"] and any("|jerk|" in v for v in bad["violations"])


# ------------------------------------------------------------------------------------------------
# impossible cycle and jerk limits are reported
# ------------------------------------------------------------------------------------------------
def coarse_paper(**over) -> dict:
    data = read_job_dict(PAPER_JOB)
    data["transcription"] = {"intervals": 12}
    data.update(over)
    return data


@pytest.mark.parametrize("cycle", [0.0, -0.004, float("nan")])
def test_zero_or_negative_cycle_is_bad_input(cycle):
    with pytest.raises(ConfigError, match=r"postprocess\.cycle"):
        job_from_dict(coarse_paper(postprocess={"cycle": cycle}), "job.yaml")


def _write(tmp_path, data) -> Path:
    import yaml

    data = dict(data)
    data.pop("_robot_source", None)
    p = tmp_path / "job.yaml"
    p.write_text(yaml.safe_dump(data))
    return p


def test_cycle_longer_than_the_move_exits_2(tmp_path, capsys):
    """A 0.5 s cycle on a move of under 1 s (longer than any acceleration ramp a / J = 0.1 s):
    no jerk-limited table can exist; the CLI says so and exits 2 without a table."""
    out = tmp_path / "out"
    rc = cli.main(["solve", str(_write(tmp_path, coarse_paper(postprocess={"cycle": 0.5}))),
                   "--out", str(out)])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2
    assert len(err) == 1 and "postprocess.cycle = 0.5" in err[0] and "Traceback" not in err[0]
    assert "expected at most 0.1 s" in err[0], err[0]
    assert not (out / "setpoints.csv").exists()


def test_cycle_longer_than_the_move_removes_a_stale_table(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    (out / "setpoints.csv").write_text("stale")
    rc = cli.main(["solve", str(_write(tmp_path, coarse_paper(postprocess={"cycle": 0.5}))),
                   "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "postprocess.cycle" in err
    assert not (out / "setpoints.csv").exists()


@pytest.mark.parametrize("jerk_scale", [1e-3, 1e-6])
def test_impossible_jerk_limit_is_reported(tmp_path, capsys, jerk_scale):
    """jerk_scale 1e-3: the jerk-limited move would need > 100 s for a move that takes 0.9 s
    at the real limits; the job fails (exit 1), says why, and leaves no table."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "setpoints.csv").write_text("stale")
    data = coarse_paper(limits={"jerk_scale": jerk_scale})
    rc = cli.main(["solve", str(_write(tmp_path, data)), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 1
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "failed" and "jerk" in summary["reason"]
    assert "jerk" in err
    assert not (out / "setpoints.csv").exists()
