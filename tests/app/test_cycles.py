"""Work cycles (job key ``moves``): closed forms, fly-by against stops, the table, bad input.

The one-joint references: a horizontal prismatic joint whose acceleration limit a is the only
binding limit moves rest to rest over d in 2 sqrt(d / a) (bang-bang). A cycle 0 -> via 1 -> 0.5
must turn at the via (there the velocity is zero and the acceleration stays -a): 2 sqrt(1 / a)
+ 2 sqrt(0.5 / a). A via on the way (0 -> 0.25 -> 1) is passed by the optimum anyway: the time
of the move without it, 2 sqrt(1 / a).
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np
import pytest

from models.errors import ConfigError
from ocp.app.job import job_from_dict
from ocp.app.pipeline import run_job

CONFIGS = Path(__file__).resolve().parents[2] / "configs"
A_MAX = 5.0
CLOSED_FORM_REL = 2e-3  # OCP T vs the bang-bang closed form at 16 intervals per move


def slider(mass: float = 2.0, velocity: float = 100.0) -> dict:
    """A horizontal prismatic joint (no gravity) whose acceleration limit binds."""
    return {"name": "slider", "gravity": [0.0, 0.0, 0.0], "joints": [{
        "name": "x", "type": "prismatic_x",
        "limits": {"position": [-5.0, 5.0], "velocity": velocity, "acceleration": A_MAX,
                   "jerk": 2000.0, "effort": 1000.0},
        "link": {"mass": mass}}]}


def gantry() -> dict:
    """Two independent horizontal axes (z then x), acceleration-limited: a via off the line."""
    def axis(name, jtype):
        return {"name": name, "type": jtype,
                "limits": {"position": [-5.0, 5.0], "velocity": 100.0, "acceleration": A_MAX,
                           "jerk": 2000.0, "effort": 1000.0}, "link": {"mass": 1.0}}
    return {"name": "gantry", "gravity": [0.0, 0.0, 0.0],
            "joints": [axis("z", "prismatic_z"), axis("x", "prismatic_x")]}


def cycle_job(robot: dict, start, moves, intervals: int = 16, **extra) -> dict:
    """The OCP without jerk limits (``transcription.jerk: false``): its optimum is the
    bang-bang closed form; the tables are made jerk-limited afterwards."""
    return {"name": "cycle", "robot": robot, "start": {"joints": list(start)}, "moves": moves,
            "transcription": {"intervals": intervals, "jerk": False},
            "postprocess": {"cycle": 0.002}, "plots": False, **extra}


def solve(data, tmp_path):
    return run_job(job_from_dict(data, "cycle.yaml"), tmp_path)


def rel(a, b):
    return (a - b) / b


def test_cycle_turning_at_a_via_matches_bang_bang(tmp_path):
    moves = [{"target": {"joints": [1.0]}, "via": True}, {"target": {"joints": [0.5]}}]
    s = solve(cycle_job(slider(), [0.0], moves), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    exact = 2 * math.sqrt(1.0 / A_MAX) + 2 * math.sqrt(0.5 / A_MAX)
    assert abs(rel(s["ocp_cycle_time_s"], exact)) <= CLOSED_FORM_REL, (s["ocp_cycle_time_s"],
                                                                        exact)
    d = s["ocp_durations_s"]
    assert abs(rel(d[0], 2 * math.sqrt(1.0 / A_MAX))) <= CLOSED_FORM_REL


def test_via_on_the_way_costs_nothing(tmp_path):
    moves = [{"target": {"joints": [0.25]}, "via": True}, {"target": {"joints": [1.0]}}]
    s = solve(cycle_job(slider(), [0.0], moves), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    exact = 2 * math.sqrt(1.0 / A_MAX)
    assert abs(rel(s["ocp_cycle_time_s"], exact)) <= CLOSED_FORM_REL
    # the move passes 0.25 at sqrt(2 * 0.25 / a), still accelerating
    assert abs(rel(s["ocp_durations_s"][0], math.sqrt(0.5 / A_MAX))) <= CLOSED_FORM_REL


def test_fly_by_beats_stopping_when_the_via_is_off_the_line(tmp_path):
    """The default OCP (jerk limits kept: the via section's table is the OCP itself, sampled).
    Bounds from the bang-bang closed forms, which the jerk ramps can only lengthen."""
    # z: 0 -> 0.25 -> 1 on the way; x: 0 -> 0.5 -> 0 turns at the via
    moves = [{"target": {"joints": [0.25, 0.5]}, "via": True}, {"target": {"joints": [1.0, 0.0]}}]
    jerk = {"transcription": {"intervals": 16}}
    fly = solve(cycle_job(gantry(), [0.0, 0.0], moves, **jerk), tmp_path / "fly")
    stops = [dict(m, via=False) for m in moves]
    stop = solve(cycle_job(gantry(), [0.0, 0.0], stops, **jerk), tmp_path / "stop")
    assert fly["status"] == stop["status"] == "solved", (fly.get("reason"), stop.get("reason"))
    # stopping: each leg as long as its slower axis: x over 0.5, then z over 0.75
    legs = 2 * math.sqrt(0.5 / A_MAX) + 2 * math.sqrt(0.75 / A_MAX)
    assert stop["ocp_cycle_time_s"] >= legs * (1 - CLOSED_FORM_REL)
    # flying by cannot beat x's own turn at the via: 2 x 2 sqrt(0.5 / a)
    assert fly["ocp_cycle_time_s"] >= 4 * math.sqrt(0.5 / A_MAX) * (1 - CLOSED_FORM_REL)
    assert fly["verification"]["vias"][0]["distance_m"] < 1e-5  # chord between rows
    assert fly["ocp_cycle_time_s"] < stop["ocp_cycle_time_s"] * 0.97
    assert fly["cycle_time_s"] < stop["cycle_time_s"]


def test_straight_lines_through_a_via_on_one_line_cost_nothing(tmp_path):
    """Two path moves along the gantry's diagonal, flying by the via between them: both axes
    bang-bang over 1 m, as if there were no via."""
    moves = [{"target": {"joints": [0.25, 0.25]}, "via": True, "law": {"type": "path"}},
             {"target": {"joints": [1.0, 1.0]}, "law": {"type": "path"}}]
    s = solve(cycle_job(gantry(), [0.0, 0.0], moves), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    assert abs(rel(s["ocp_cycle_time_s"], 2 * math.sqrt(1.0 / A_MAX))) <= CLOSED_FORM_REL


@pytest.mark.parametrize("second", [[1.0, 0.0], [0.0, 0.0]])  # a corner of 45°, a reversal
def test_a_via_where_two_straight_lines_turn_is_bad_input(tmp_path, second):
    """The gripper's velocity at such a via would lie along both lines, so it is zero: a stop
    that IPOPT cannot reach as a via (one line naming the via, before any solve)."""
    moves = [{"target": {"joints": [0.5, 0.5]}, "via": True, "law": {"type": "path"}},
             {"target": {"joints": second}, "law": {"type": "path"}}]
    with pytest.raises(ConfigError, match=r"moves\[0\]\.via: True, expected a stop") as err:
        solve(cycle_job(gantry(), [0.0, 0.0], moves), tmp_path)
    assert "\n" not in str(err.value)
    assert not (tmp_path / "summary.json").exists()


def test_compare_stops_and_chained_ptp_on_a_cycle(tmp_path):
    moves = [{"target": {"joints": [0.25, 0.5]}, "via": True}, {"target": {"joints": [1.0, 0.0]}}]
    s = solve(cycle_job(gantry(), [0.0, 0.0], moves, transcription={"intervals": 12},
                        compare=["stops", "ptp"]), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    by = {e["strategy"]: e for e in s["compare"]}
    assert set(by) == {"job", "stops", "ptp"} and by["stops"]["status"] == "solved"
    assert by["job"]["cycle_time_s"] < by["stops"]["cycle_time_s"]
    # chained point-to-point: two rest-to-rest moves, each at least its slower axis' bang-bang
    legs = 2 * math.sqrt(0.5 / A_MAX) + 2 * math.sqrt(0.75 / A_MAX)
    assert by["ptp"]["status"] == "solved" and by["ptp"]["cycle_time_s"] >= legs
    assert s["compare_best"] == "job"


def test_stops_compare_is_for_cycles_only():
    data = {"name": "one", "robot": slider(), "start": {"joints": [0.0]},
            "target": {"joints": [1.0]}, "law": {"type": "free"}, "compare": ["stops"],
            "postprocess": {"cycle": 0.002}}
    with pytest.raises(ConfigError, match=r"compare\[0\] = 'stops'.*job of one move"):
        job_from_dict(data, "one.yaml")


def read_table(path):
    with open(path) as fh:
        rows = list(csv.DictReader(fh))
    return rows


def test_cycle_table_rows_moves_and_dwell(tmp_path):
    moves = [{"name": "out", "target": {"joints": [1.0]}, "dwell": 0.1},
             {"name": "back", "target": "start"}]
    s = solve(cycle_job(slider(), [0.0], moves), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    rows = read_table(tmp_path / "setpoints.csv")
    t = np.array([float(r["time"]) for r in rows])
    x = np.array([float(r["x_position"]) for r in rows])
    v = np.array([float(r["x_velocity"]) for r in rows])
    move = np.array([int(r["move"]) for r in rows])
    assert np.all(np.diff(move) >= 0) and set(move) == {0, 1}
    assert t[-1] == pytest.approx(s["cycle_time_s"])
    assert x[0] == 0.0 and abs(x[-1]) < 1e-7 and abs(x[move == 0][-1] - 1.0) < 1e-7
    # the dwell: at least 0.1 s at rest at the target, within move 0
    at_rest = (move == 0) & (np.abs(x - 1.0) < 1e-9) & (np.abs(v) < 1e-12)
    assert at_rest.sum() * 0.002 >= 0.1 - 1e-9
    m0, m1 = s["moves"]
    assert m0["dwell_s"] == pytest.approx(0.1) and m1["start_s"] >= m0["end_s"] + 0.1 - 1e-9
    # each move a rest-to-rest bang-bang over 1 m (plus the table's jerk ramps)
    assert m0["duration_s"] >= 2 * math.sqrt(1.0 / A_MAX) - 1e-9


def test_every_row_carries_its_moves_payload(tmp_path):
    """A horizontal slider: effort = (link + payload mass) x acceleration, exactly; checked
    from the CSV with the csv module, per row, against each move's payload."""
    moves = [{"target": {"joints": [1.0]}, "dwell": 0.05},
             {"target": "start", "payload": {"mass": 3.0}}]
    s = solve(cycle_job(slider(mass=2.0), [0.0], moves), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    rows = read_table(tmp_path / "setpoints.csv")
    move = np.array([int(r["move"]) for r in rows])
    acc = np.array([float(r["x_acceleration"]) for r in rows])
    eff = np.array([float(r["x_effort"]) for r in rows])
    mass = np.where(move == 1, 5.0, 2.0)
    assert np.max(np.abs(eff - mass * acc)) <= 1e-9 * np.max(np.abs(mass * acc))
    assert np.max(np.abs(acc[move == 1])) > 0.5 * A_MAX  # the loaded move really moves
    assert [m["payload_kg"] for m in s["moves"]] == [0.0, 3.0]
    # the per-move figures: move 1's effort ratio is its own payload's (5 kg x its acceleration)
    per = s["verification"]["moves"]
    assert per[1]["max_torque_ratio"] == pytest.approx(
        np.max(np.abs(5.0 * acc[move == 1])) / 1000.0, rel=1e-9)


@pytest.mark.parametrize("jerk", [False, True])
def test_rows_of_a_via_section_carry_each_moves_payload(tmp_path, jerk):
    """The same slider check where the payload changes at a via (moves 0 and 1 are one
    section, flown through): each row's effort is (link + its own move's payload) x
    acceleration, from the CSV; sampled (jerk in the OCP) and smoothed (Ruckig) sections."""
    moves = [{"target": {"joints": [0.5]}, "via": True},
             {"target": {"joints": [1.0]}, "payload": {"mass": 3.0}, "dwell": 0.02},
             {"target": "start"}]
    data = cycle_job(slider(mass=2.0), [0.0], moves, payload={"mass": 1.0})
    data["transcription"]["jerk"] = jerk
    s = solve(data, tmp_path)
    assert s["status"] == "solved", s.get("reason")
    rows = read_table(tmp_path / "setpoints.csv")
    move = np.array([int(r["move"]) for r in rows])
    acc = np.array([float(r["x_acceleration"]) for r in rows])
    eff = np.array([float(r["x_effort"]) for r in rows])
    mass = np.where(move == 1, 5.0, 3.0)
    assert np.max(np.abs(acc[move == 1])) > 0.1 * A_MAX  # the loaded move really moves
    assert np.max(np.abs(eff - mass * acc)) <= 1e-9 * np.max(np.abs(mass * acc))
    assert [m["payload_kg"] for m in s["moves"]] == [1.0, 3.0, 1.0]


def test_via_section_of_an_arm_without_acceleration_limits_keeps_its_efforts(tmp_path):
    """No acceleration (nor jerk) limit, as in most URDFs: Ruckig's smoothing of a via
    section overshot the effort limit the OCP rides (11.4 N against 10 N here: the job failed
    its row check, exit 1); the section is made again from its OCP motion slowed just enough.
    From the CSV: every effort within the limit, as m x acceleration, and the table no faster
    than the bang-bang closed form of the two moves (1 m out through the via, 1 m back)."""
    robot = slider(mass=2.0)
    lim = robot["joints"][0]["limits"]
    del lim["acceleration"], lim["jerk"]
    lim["effort"] = 10.0
    moves = [{"target": {"joints": [0.5]}, "via": True},
             {"target": {"joints": [1.0]}, "dwell": 0.02}, {"target": "start"}]
    s = solve(cycle_job(robot, [0.0], moves), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    rows = read_table(tmp_path / "setpoints.csv")
    acc = np.array([float(r["x_acceleration"]) for r in rows])
    eff = np.array([float(r["x_effort"]) for r in rows])
    assert np.max(np.abs(eff - 2.0 * acc)) <= 1e-9 * np.max(np.abs(eff))
    assert np.max(np.abs(eff)) <= 10.0 * (1 + 1e-9)
    exact = 2 * 2 * math.sqrt(1.0 / 5.0)  # F / m = 5 m/s^2
    assert s["cycle_time_s"] >= exact and abs(rel(s["ocp_cycle_time_s"], exact)) <= 2e-3


def test_cycle_reexports_at_another_cycle(tmp_path, capsys):
    """cycleopt export on a cycle's folder: the sections made again from the stored OCP
    motions at 1 ms, checked here from the CSV (rows at k x 1 ms, start and end at rest at the
    cycle's joints, the via still passed, moves in order). A bad --cycle is named as --cycle
    (it was the stored job's postprocess.cycle, in a file the user did not give)."""
    from ocp.app import cli

    moves = [{"target": {"joints": [1.0]}, "via": True}, {"target": {"joints": [0.5]}}]
    jerk = {"transcription": {"intervals": 12}}
    s = solve(cycle_job(slider(), [0.0], moves, **jerk), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    for bad, why in (("nan", "must be a positive number"), ("-0.001", "must be a positive"),
                     ("1", "expected at most")):
        capsys.readouterr()
        assert cli.main(["export", str(tmp_path), "--cycle", bad]) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and err[0].startswith("error: export: ") and why in err[0], err
        assert "postprocess.cycle" not in err[0], err
    assert cli.main(["export", str(tmp_path), "--cycle", "0.001"]) == 0
    rows = read_table(tmp_path / "setpoints_0.001.csv")
    t = np.array([float(r["time"]) for r in rows])
    x = np.array([float(r["x_position"]) for r in rows])
    v = np.array([float(r["x_velocity"]) for r in rows])
    move = np.array([int(r["move"]) for r in rows])
    assert np.allclose(t, np.arange(len(t)) * 0.001, rtol=0, atol=1e-12)
    assert x[0] == 0.0 and abs(x[-1] - 0.5) < 1e-7 and v[0] == 0.0 and v[-1] == 0.0
    assert abs(x.max() - 1.0) < 1e-5 and list(np.unique(move)) == [0, 1]
    # same motion as the solved table: the duration changes by the rounding to the cycle only
    assert abs(t[-1] - s["cycle_time_s"]) <= 0.002 + 1e-9


def test_study_sweeps_a_moves_payload_and_sizes_a_line_by_the_cycle(tmp_path):
    """A study whose base job is a cycle: the key path reaches into a move's payload, each case
    is a whole cycle, and line sizing takes the cycle's cycle_time_s as the cycle per part."""
    import yaml

    from ocp.app.study import load_study, run_study

    moves = [{"target": {"joints": [1.0]}, "dwell": 0.05},
             {"target": "start", "payload": {"mass": 1.0}}]
    base = tmp_path / "cycle.yaml"
    base.write_text(yaml.safe_dump(cycle_job(slider(mass=2.0, velocity=0.5), [0.0], moves)))
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump({
        "name": "cycle-study", "base": "cycle.yaml", "plots": False,
        "axes": [{"key": "moves[1].payload.mass", "name": "payload", "values": [1.0, 40.0]}],
        "line": {"takt_time": 1.0, "operations": [{"name": "cycle"}]}}))
    run_study(load_study(study), tmp_path / "out", workers=1)
    rows = list(csv.DictReader(open(tmp_path / "out" / "study.csv")))
    assert [r["status"] for r in rows] == ["solved", "solved"]
    times = [float(r["cycle_time_s"]) for r in rows]
    # velocity-limited cruise (0.5 m/s over 1 m each way): at least 4 s with the dwell
    assert min(times) >= 2 * 1.0 / 0.5
    line = list(csv.DictReader(open(tmp_path / "out" / "line.csv")))
    per_part = sorted(float(r["cycle_per_part_s"]) for r in line)
    assert per_part == pytest.approx(sorted(times))
    robots = sorted(int(r["robots"]) for r in line)
    assert robots == sorted(math.ceil(c / 1.0) for c in sorted(times))


@pytest.mark.parametrize("moves, extra, key", [
    ([], {}, r"moves = \[\], expected a non-empty list"),
    ([{"target": {"joints": [1.0]}, "via": True, "dwell": 0.2}, {"target": "start"}], {},
     r"moves\[0\]\.dwell"),
    ([{"target": {"joints": [1.0]}, "via": True, "tolerance": 0.01}, {"target": "start"}], {},
     r"moves\[0\]\.tolerance.*position target"),
    ([{"target": {"joints": [1.0]}}, {"target": {"joints": [0.5]}, "via": True}], {},
     r"moves\[1\]\.via.*last move must stop"),
    ([{"target": {"joints": [1.0]}, "via": True, "law": {"type": "accel_decel"}},
      {"target": "start"}], {}, r"moves\[0\]\.law\.type.*accel_decel ends at rest"),
    ([{"target": {"joints": [1.0]}, "law": {"type": "constant_acceleration"}},
      {"target": "start"}], {}, r"moves\[0\]\.law\.type.*constant_acceleration"),
    ([{"target": {"joints": [1.0]}}], {"target": {"joints": [1.0]}},
     r"cycle\.yaml: target = .*no top-level target"),
    ([{"target": "home"}], {}, r"moves\[0\]\.target = 'home'"),
    ([{"target": {"joints": [1.0]}, "pause": 1}], {}, r"moves\[0\]\.pause.*unknown key"),
    ([{"target": {"joints": [1.0]}}], {"solver": {"name": "fatrop"}},
     r"solver\.name = 'fatrop'.*solved by ipopt"),
    # (fuzzing) a move's mesh has the cap of transcription.intervals (a million intervals
    # were accepted: the job was still setting up when the fuzzer's 60 s timeout killed it)
    ([{"target": {"joints": [1.0]}, "intervals": 10**6}, {"target": "start"}], {},
     r"moves\[0\]\.intervals = 1000000, must be at most 5000"),
    # a cycle is one NLP: its moves' meshes together have the cap of one move's (3 x 2000
    # intervals were accepted)
    ([{"target": {"joints": [1.0]}, "intervals": 2000},
      {"target": {"joints": [0.5]}, "intervals": 2000}, {"target": "start"}],
     {"transcription": {"intervals": 1001}},
     r"cycle\.yaml: moves = '3 moves of 5001 intervals in all', at most 5000 intervals"),
    # move names identify the moves (summary.json moves, report, limiting): unique
    ([{"name": "pick", "target": {"joints": [1.0]}}, {"name": "pick", "target": "start"}], {},
     r"cycle\.yaml: moves\[1\]\.name = 'pick', moves\[0\] has this name too"),
    ([{"target": {"joints": [1.0]}}, {"name": "move0", "target": "start"}], {},
     r"moves\[1\]\.name = 'move0', is the default name of moves\[0\]"),
    ([{"name": "move1", "target": {"joints": [1.0]}}, {"target": "start"}], {},
     r"moves\[0\]\.name = 'move1', is the default name of moves\[1\]"),
])
def test_bad_cycles_are_one_line_config_errors(moves, extra, key):
    with pytest.raises(ConfigError, match=key):
        job_from_dict(cycle_job(slider(), [0.0], moves, **extra), "cycle.yaml")


def test_bad_robot_gives_no_follow_on_tolerance_error():
    """(fuzzing) With a bad robot the targets are not read; a via passed within a tolerance of
    its position target was then also reported as "a tolerance needs a position target"."""
    moves = [{"target": {"position": [1.0, 0.0, 0.0]}, "via": True, "tolerance": 0.01},
             {"target": "start"}]
    with pytest.raises(ConfigError) as err:
        job_from_dict(cycle_job(5, [0.0], moves), "cycle.yaml")
    assert err.value.problems == ["cycle.yaml: robot = 5, expected a robot file path or a "
                                  "robot mapping"]


def test_duplicate_move_names_name_each_duplicate_once():
    """Three moves called pick: two problems, each naming the first; a move named as its own
    default (``move1`` at index 1) and distinct names are fine."""
    moves = [{"name": "pick", "target": {"joints": [1.0]}},
             {"name": "pick", "target": {"joints": [0.5]}},
             {"name": "pick", "target": "start"}]
    with pytest.raises(ConfigError) as err:
        job_from_dict(cycle_job(slider(), [0.0], moves), "cycle.yaml")
    lines = err.value.problems
    assert len(lines) == 2, lines
    assert all("moves[0] has this name too" in line for line in lines)
    assert "moves[1].name" in lines[0] and "moves[2].name" in lines[1]
    ok = [{"target": {"joints": [1.0]}}, {"name": "move1", "target": {"joints": [0.5]}},
          {"name": "home", "target": "start"}]
    job = job_from_dict(cycle_job(slider(), [0.0], ok), "cycle.yaml")
    assert [m.name for m in job.moves] == ["move0", "move1", "home"]


def test_cycle_job_file_through_the_cli(tmp_path, root):
    """The example cycle (at a coarse mesh: test_jobs solves it at its own) through the CLI:
    exit 0, five moves, the move column."""
    import json
    import subprocess
    import sys

    import yaml

    from ocp.app.job import read_job_dict

    data = read_job_dict(root / "configs" / "paper_6dof_cycle.yaml")
    data["transcription"] = {"intervals": 8}
    data["plots"] = False
    job = tmp_path / "cycle.yaml"
    job.write_text(yaml.safe_dump(data))
    out = tmp_path / "out"
    cmd = [sys.executable, "-m", "ocp", "solve", str(job), "--out", str(out)]
    proc = subprocess.run(cmd, capture_output=True, text=True, cwd=root, timeout=900)
    assert proc.returncode == 0, proc.stderr[-2000:]
    s = json.loads((out / "summary.json").read_text())
    assert s["status"] == "solved" and len(s["moves"]) == 5
    header = (out / "setpoints.csv").read_text().splitlines()[0].split(",")
    assert header[-1] == "move"


# ------------------------------------------------------------------------------------------------
# one pipeline: a target + law job is a cycle of one stop move
# ------------------------------------------------------------------------------------------------
@pytest.mark.parametrize("law", [{"type": "free"}, {"type": "accel_decel"}])
def test_one_move_cycle_equals_its_target_and_law_job(tmp_path, law):
    """`moves: [one stop move]` and `target` + `law` are the same job (DESIGN.md): the same
    OCP optimum and the same verified table, for the free law (whose table may be the
    point-to-point reference) and a straight-line law. Before the one pipeline, the one-move
    cycle missed the point-to-point candidate (0.780 s against 0.776 s on the paper's free
    move)."""
    from ocp.app.job import read_job_dict

    base = read_job_dict(CONFIGS / "paper_6dof.yaml")
    base.update({"plots": False, "transcription": {"intervals": 20}})
    single = dict(base, law=law)
    cycle = {k: v for k, v in base.items() if k not in ("target", "law")}
    cycle["moves"] = [{"name": "only", "target": base["target"], "law": law}]
    a = run_job(job_from_dict(single, "single.yaml"), tmp_path / "a")
    b = run_job(job_from_dict(cycle, "cycle.yaml"), tmp_path / "b")
    assert a["status"] == b["status"] == "solved", (a.get("reason"), b.get("reason"))
    assert abs(rel(b["ocp_cycle_time_s"], a["ocp_cycle_time_s"])) < 1e-9
    assert b["cycle_time_s"] == pytest.approx(a["cycle_time_s"], abs=1e-12)
    ta, tb = read_table(tmp_path / "a" / "setpoints.csv"), read_table(tmp_path / "b" /
                                                                       "setpoints.csv")
    assert len(ta) == len(tb)
    qa = np.array([[float(v) for k, v in r.items() if k.endswith("_position")] for r in ta])
    qb = np.array([[float(v) for k, v in r.items() if k.endswith("_position")] for r in tb])
    assert np.abs(qa - qb).max() < 1e-9
    assert "move" in tb[0] and "move" not in ta[0]  # the cycle's table names its moves


def test_one_free_move_cycle_reexports_its_own_table(tmp_path):
    """A one-move free cycle whose table is the point-to-point reference: `cycleopt export`
    at the same controller cycle makes that table again (it re-derives the reference)."""
    from ocp.app import cli
    from ocp.app.job import read_job_dict

    base = read_job_dict(CONFIGS / "paper_6dof_free.yaml")
    cycle = {k: v for k, v in base.items() if k not in ("target", "law")}
    cycle.update({"plots": False, "transcription": {"intervals": 20},
                  "moves": [{"name": "only", "target": base["target"]}]})
    s = run_job(job_from_dict(cycle, "cycle.yaml"), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    assert cli.main(["export", str(tmp_path), "--cycle", str(s["cycle_s"])]) == 0
    tag = f"{s['cycle_s']:g}"
    solved, again = read_table(tmp_path / "setpoints.csv"), read_table(
        tmp_path / f"setpoints_{tag}.csv")
    assert len(solved) == len(again)
    for r1, r2 in zip(solved, again):
        for key in r1:
            assert abs(float(r1[key]) - float(r2[key])) < 1e-9, key


def test_move_column_of_a_smoothed_via_section_follows_the_table(tmp_path):
    """A via 5 mm above a stop on the paper arm, OCP without jerk limits (the section is made
    jerk-limited by Ruckig, whose table lags the OCP by ~0.6 s here): the rows of move 0 must
    be the ones that reach its via. The ``move`` column was cut at the OCP's arrival time, so
    move 0 ended 0.26 m from its via and move 1 (its own payload) got the rest of the way.
    Checked from the CSV: the tool of move 0's rows passes the via within its tolerance +
    path_tolerance, and the efforts are each row's move payload's inverse dynamics."""
    from models import load_robot

    via, stop = [0.35, -0.25, 0.80], [0.35, -0.25, 0.795]
    import yaml

    robot = yaml.safe_load((CONFIGS / "robots" / "paper_6dof.yaml").read_text())
    data = {"name": "cycle", "robot": robot,
            "start": {"joints": [0.0, 3.14, 4.71, 0.0, 0.0, 3.14]}, "payload": {"mass": 1.0},
            "moves": [{"name": "a", "target": {"position": via}, "via": True, "tolerance": 0.01},
                      {"name": "b", "target": {"position": stop}, "payload": {"mass": 4.0}},
                      {"name": "home", "target": "start"}],
            "transcription": {"intervals": 12, "jerk": False},
            "postprocess": {"cycle": 0.004}, "plots": False}
    s = solve(data, tmp_path)
    assert s["status"] == "solved", s.get("reason")
    rows = read_table(tmp_path / "setpoints.csv")
    move = np.array([int(r["move"]) for r in rows])
    tool = np.array([[float(r[f"tool_{c}"]) for c in "xyz"] for r in rows])
    assert np.all(np.diff(move) >= 0)
    last0 = np.flatnonzero(move == 0)[-1]
    miss = np.min(np.linalg.norm(tool[:last0 + 2] - np.array(via), axis=1))
    assert miss <= 0.01 + 0.005 + 1e-9
    base = load_robot(CONFIGS / "robots" / "paper_6dof.yaml")
    robots = {0: base.with_payload(1.0), 1: base.with_payload(4.0), 2: base.with_payload(1.0)}
    names = base.joint_names
    for i, r in enumerate(rows):
        q, qd, qdd, tau = (np.array([float(r[f"{j}_{k}"]) for j in names])
                           for k in ("position", "velocity", "acceleration", "effort"))
        ref = np.asarray(robots[move[i]].inverse_dynamics(q, qd, qdd)).ravel()
        assert np.max(np.abs(tau - ref) / base.limits.effort) <= 1e-9


def _polyline_miss(points, p):
    a, d = points[:-1], points[1:] - points[:-1]
    s = np.clip(np.einsum("ij,ij->i", p - a, d) / np.maximum(np.einsum("ij,ij->i", d, d),
                                                              1e-300), 0.0, 1.0)
    return float(np.min(np.linalg.norm(a + s[:, None] * d - p, axis=1)))


def test_smoothed_via_corner_is_checked_on_its_own_move_and_kept(tmp_path):
    """A gantry turning 90 degrees at a via (1, 0) with a low jerk limit, OCP without jerk
    limits: Ruckig's table cuts the corner by centimetres. The via check measured the whole
    table, and a later stop at the same point made it pass (the job 'solved' with the via
    missed); the check is now on the via's own move, and the section is slowed until Ruckig
    keeps the corner. From the CSV (tool = (x, 0, z) = the joints): move 0's rows and the next
    row pass the via within path_tolerance."""
    robot = gantry()
    for j in robot["joints"]:
        j["limits"]["jerk"] = 50.0
    moves = [{"target": {"joints": [0.0, 1.0]}, "via": True},
             {"target": {"joints": [1.0, 1.0]}},
             {"target": {"joints": [0.0, 1.0]}},
             {"target": "start"}]
    s = solve(cycle_job(robot, [0.0, 0.0], moves), tmp_path)
    assert s["status"] == "solved", s.get("reason")
    rows = read_table(tmp_path / "setpoints.csv")
    move = np.array([int(r["move"]) for r in rows])
    q = np.array([[float(r["z_position"]), float(r["x_position"])] for r in rows])
    last0 = np.flatnonzero(move == 0)[-1]
    assert _polyline_miss(q[:last0 + 2], np.array([0.0, 1.0])) <= 0.005 + 1e-9


def _dipping_cycle(intervals: int) -> dict:
    """Found fuzzing: a paper-arm cycle whose via section's OCP motion (13 intervals) dips
    1.1 mm below q5's lower limit 0 between its nodes, 4x what the table's lift may take."""
    import yaml

    robot = yaml.safe_load((CONFIGS / "robots" / "paper_6dof.yaml").read_text())
    pay = lambda m, com=None: {"mass": m, **({"com": com} if com else {})}  # noqa: E731
    return {"name": "dip", "robot": robot,
            "start": {"joints": [-2.3768, 1.262, 5.6942, 1.8261, 0.1621, 5.495]},
            "moves": [{"name": "m0", "target": {"position": [-0.4261, 0.3451, 1.5181]},
                       "law": {"type": "accel_decel"}, "dwell": 0.227,
                       "payload": {"mass": 1.087, "inertia": [0.00168, 0.00168, 0.00084, 0, 0, 0]}},
                      {"name": "m1", "target": {"position": [-0.0209, -0.0242, 0.5381]},
                       "via": True, "payload": pay(1.502, [-0.0004, 0.0291, 0.0297])},
                      {"name": "m2", "target": {"joints": [2.513, 3.6279, 3.9488, -1.9141,
                                                           0.0545, 3.3715]},
                       "via": True, "payload": {"mass": 0.667, "com": [-0.0129, -0.0192, 0.0349],
                                                "inertia": [0.00135, 0.00135, 0.00067, 0, 0, 0]}},
                      {"name": "m3", "target": {"joints": [0.6653, 2.8055, 4.7998, 2.2344,
                                                           0.0777, 4.0921]},
                       "via": True, "intervals": 30},
                      {"name": "m4", "target": "start", "law": {"type": "free"},
                       "payload": pay(1.966, [-0.0081, 0.0231, 0.0454])}],
            "transcription": {"intervals": intervals}, "solver": {"codegen": False},
            "postprocess": {"cycle": 0.004}, "plots": False}


@pytest.mark.slow
def test_a_table_past_a_position_limit_between_the_ocp_nodes_is_refined(tmp_path, monkeypatch):
    """The table (the via section is the OCP sampled) failed row by row on q5's position limit,
    with no hint. Without refinement (``ocp.app.refine``) it names the move whose OCP passes
    the limit between its nodes and the remedy; with it, that move is solved again on a finer
    mesh and every row of the table is inside q5's range [0, 0.3] m (read from the CSV). (The
    coarse cycle is solved from the IK guesses, where it showed this: from its moves solved
    alone, the default start, it ends elsewhere and solves.)"""
    from ocp.app import refine
    from ocp.problem import cycle as cycle_mod

    monkeypatch.setattr(cycle_mod, "_moves_alone", lambda *a: (None, 0, 0.0))
    with monkeypatch.context() as m:
        m.setattr(refine, "MAX_ROUNDS", 0)
        s = solve(_dipping_cycle(13), tmp_path / "coarse")
    assert s["status"] == "failed"
    assert "position of joint q5" in s["reason"], s["reason"]
    assert "intervals" in (s.get("hint") or "") and "moves[1]" in s["hint"], s.get("hint")
    s = solve(_dipping_cycle(13), tmp_path / "refined")
    assert s["status"] == "solved", (s.get("reason"), s.get("mesh_refinement"))
    moved = {m["move"]: m for r in s["mesh_refinement"] for m in r["moves"]}
    assert 1 in moved and moved[1]["joint"] == "q5", moved
    assert s["move_intervals"][1] > 13 and s["move_intervals"][3] == 30
    q5 = np.array([float(r["q5_position"])
                   for r in read_table(tmp_path / "refined" / "setpoints.csv")])
    assert q5.min() >= -0.3e-6 and q5.max() <= 0.3 + 0.3e-6


def test_a_cycle_that_did_not_converge_says_whether_its_moves_solved_alone():
    from ocp.app.cycle import _cycle_failure_hint

    first = {"start": "ik", "status": "Iteration_Budget_Spent", "iterations": 600}
    status = "Maximum_Iterations_Exceeded"
    solved_alone = _cycle_failure_hint(status, [
        first, {"start": "moves alone", "status": "Maximum_Iterations_Exceeded",
                "iterations": 600, "moves_iterations": 90}])
    failed_alone = _cycle_failure_hint(status, [
        first, {"start": "moves alone", "status": "a move alone failed", "iterations": 0}])
    assert "every move solved on its own" in solved_alone and "intervals" in solved_alone
    assert "every move solved" not in failed_alone and "max_iter" in failed_alone
    assert "every move solved" not in _cycle_failure_hint(status, [first])
    # the CPU budget ran out while the moves were solved alone: neither claim, its own hint
    out_of_time = _cycle_failure_hint("Maximum_CpuTime_Exceeded", [
        first, {"start": "moves alone", "status": "not finished: Maximum_CpuTime_Exceeded",
                "iterations": 0}])
    assert "every move solved" not in out_of_time and "raise solver.max_cpu_time" in out_of_time


@pytest.mark.parametrize("tolerance, solved", [(2e-14, 0.0), (9.9e-7, 0.0), (1e-6, 1e-6),
                                               (0.02, 0.02)])
def test_a_via_tolerance_under_a_micrometre_is_an_exact_via(root, tolerance, solved):
    """(fuzzing) A via tolerance of 2e-14 m: a ball of nearly no radius, a degenerate
    constraint (its gradient vanishes at the via) on which IPOPT ran to the 300 s CPU budget.
    Under 1 um (README: below any arm's repeatability) the OCP has an exact via, the NLP of
    tolerance 0 (a study groups them so); the job keeps the user's number for its checks."""
    from ocp.app.cycle import build_cycle
    from ocp.app.job import read_job_dict
    from ocp.app.study import _group

    def job_with(tol):
        data = read_job_dict(root / "configs" / "paper_6dof_cycle.yaml")
        k = next(i for i, m in enumerate(data["moves"]) if m.get("tolerance"))
        data["moves"][k]["tolerance"] = tol
        return job_from_dict(data, "via"), k

    job, k = job_with(tolerance)
    assert job.moves[k].tolerance == tolerance
    assert build_cycle(job).problems[k].end_tolerance == solved
    assert (_group(job) == _group(job_with(0.0)[0])) == (solved == 0.0)


@pytest.mark.slow
def test_a_sub_millimetre_via_tolerance_solves(root, tmp_path):
    """(fuzzing) The UR5 cycle with its via's tolerance 0.1 mm instead of 20 mm: IPOPT took 393
    iterations and 85 s (0, 1 um, 1 mm and 20 mm: 200-220 iterations, ~6-8 s): the row
    |p - via|^2 / tol^2 <= 1 had a gradient ~2 J / tol at the ball's edge. In units of
    max(tol, 1 mm)^2: 264 iterations, 10 s (2-core AMD EPYC), the via passed as the job checks
    it. The bound sits between the two counts."""
    from ocp.app.job import read_job_dict

    data = read_job_dict(root / "configs" / "ur5_cycle.yaml")
    k = next(i for i, m in enumerate(data["moves"]) if m.get("tolerance"))
    data["moves"][k]["tolerance"] = 1e-4
    data["solver"] = {**data.get("solver", {}), "max_cpu_time": 120.0}
    data["plots"] = False
    summary = run_job(job_from_dict(data, "submm"), tmp_path, write=False, plots=False)
    assert summary["status"] == "solved", (summary.get("status"), summary.get("reason"))
    assert summary["moves"][k]["tolerance_m"] == 1e-4
    assert summary["iterations"] < 330, summary["iterations"]
