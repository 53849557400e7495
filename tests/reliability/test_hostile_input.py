"""Issue 15 §5: hostile and extreme YAML input ends quickly, exit 2, one line naming the key.

Before the fix: 1e308 in a target / link length gave an IndexError deep in the model (exit 1),
velocity 1e-308 an IPOPT NaN-bounds assertion, intervals 1e308 ran past 60 s, 20 000 levels a
RecursionError, a 50 MB file was parsed (25 s), a 1 kB alias bomb took 58 s to reject, merge keys
were refused ("could not determine a constructor for the tag merge").
"""

from __future__ import annotations

import pytest

from models import load_robot
from models.validate import short

from .conftest import JOB, ROBOT

FAST_S = 5.0  # s: "reject quickly" (a rejected file costs ~0.1 s; the budget is for slow CI)


def _robot_text(**subs) -> str:
    text = ROBOT.read_text()
    for old, new in subs.values():
        assert old in text, old
        text = text.replace(old, new, 1)
    return text


def _job(tmp_path, robot_text=None, **subs) -> str:
    text = JOB.read_text()
    if robot_text is not None:
        (tmp_path / "robot.yaml").write_text(robot_text)
        text = text.replace("robots/paper_6dof.yaml", "robot.yaml")
    else:
        text = text.replace("robots/paper_6dof.yaml", str(ROBOT))
    for old, new in subs.values():
        assert old in text, old
        text = text.replace(old, new, 1)
    path = tmp_path / "job.yaml"
    path.write_text(text)
    return path


def _one_line_exit_2(cli, tmp_path, job, key):
    rc, lines, seconds = cli("solve", job, "--out", tmp_path / "out")
    assert rc == 2, lines
    assert len(lines) == 1, lines
    assert key in lines[0], lines[0]
    assert seconds < FAST_S, seconds
    return lines[0]


@pytest.mark.parametrize("key, old, new", [
    ("target.position[0]", "[0.35, -0.25, 0.75]", "[1.0e+308, -0.25, 0.75]"),
    ("target.position[1]", "[0.35, -0.25, 0.75]", "[0.35, -1.0e+300, 0.75]"),
    ("transcription.intervals", "intervals: 50", "intervals: 5000000"),
    ("transcription.intervals", "intervals: 50", "intervals: 1.0e+308"),
    ("limits.torque_scale", "torque_scale: 1.0", "torque_scale: 1.0e-308"),
])
def test_extreme_job_numbers(cli, tmp_path, key, old, new):
    _one_line_exit_2(cli, tmp_path, _job(tmp_path, x=(old, new)), key)


@pytest.mark.parametrize("key, old, new", [
    ("joints[0].a", "a: 0.30", "a: 1.0e+308"),
    ("tool.offset[0]", "offset: [0.0, 0.0, 0.0]", "offset: [1.0e+308, 0.0, 0.0]"),
    ("joints[0].limits.velocity", "velocity: 2.0", "velocity: 1.0e-308"),
    ("joints[1].link.mass", "mass: 100.0", "mass: 1.0e+300"),
])
def test_extreme_robot_numbers(cli, tmp_path, key, old, new):
    line = _one_line_exit_2(cli, tmp_path, _job(tmp_path, _robot_text(x=(old, new))), key)
    assert "robot.yaml" in line


def test_deep_nesting(cli, tmp_path):
    job = tmp_path / "job.yaml"
    job.write_text("name: x\nrobot: " + "[" * 20000 + "]" * 20000 + "\n")
    line = _one_line_exit_2(cli, tmp_path, job, "job.yaml")
    assert "nested" in line


def test_huge_file(cli, tmp_path):
    job = tmp_path / "job.yaml"
    job.write_text(JOB.read_text() + "#" + "x" * (50 << 20) + "\n")
    line = _one_line_exit_2(cli, tmp_path, job, "job.yaml")
    assert "larger than" in line


@pytest.mark.parametrize("levels", [5, 9])
def test_alias_bomb(cli, tmp_path, levels):
    """9 levels: 9**9 strings; 5 levels: below the expansion cap, rejected by the schema, whose
    message must not repr the expanded value (that took 48-93 s)."""
    text = f"name: x\nrobot: {ROBOT}\n" + 'a0: &a0 ["lol", "lol", "lol", "lol", "lol", "lol", ' \
        '"lol", "lol", "lol"]\n'
    for i in range(1, levels):
        text += f"a{i}: &a{i} [" + ", ".join([f"*a{i - 1}"] * 9) + "]\n"
    job = tmp_path / "job.yaml"
    job.write_text(text)
    from models.validate import MAX_NODES

    assert (9 ** levels > MAX_NODES) == (levels == 9)
    rc, lines, seconds = cli("solve", job, "--out", tmp_path / "out")
    assert rc == 2 and seconds < FAST_S, (rc, seconds)
    assert len(lines) == 1 and len(lines[0]) < 3000, lines


def test_recursive_alias(cli, tmp_path):
    job = tmp_path / "job.yaml"
    job.write_text(f"name: x\nrobot: {ROBOT}\nstart: &s [*s]\n")
    _one_line_exit_2(cli, tmp_path, job, "job.yaml")


def test_short_is_bounded():
    nested = ["lol"] * 9
    for _ in range(12):  # 9**13 leaves if expanded
        nested = [nested] * 9
    assert len(short(nested)) <= 60
    assert len(short(10 ** 100000)) <= 60
    assert short(1.5) == "1.5"


def test_merge_keys(tmp_path):
    """A merge key (<<: *anchor) is valid YAML: q4 takes q1's limits, overriding some."""
    text = _robot_text(
        a=("limits: {position: [-3.1416, 3.1416], velocity: 2.0,",
           "limits: &lim {position: [-3.1416, 3.1416], velocity: 2.0,"),
        b=("limits: {position: [-3.1416, 3.1416], velocity: 3.0, acceleration: 15.0, "
           "jerk: 150.0, effort: 60.0}",
           "limits: {<<: *lim, velocity: 3.0, effort: 60.0}"))
    path = tmp_path / "robot.yaml"
    path.write_text(text)
    robot = load_robot(path)
    lim = robot.limits
    assert (lim.position_lower[3], lim.position_upper[3]) == (-3.1416, 3.1416)
    assert (lim.velocity[3], lim.effort[3]) == (3.0, 60.0)  # own keys override
    assert (lim.acceleration[3], lim.jerk[3]) == (10.0, 100.0)  # merged from q1


def test_duplicate_keys_still_refused(tmp_path):
    from models.errors import ConfigError

    path = tmp_path / "robot.yaml"
    path.write_text(ROBOT.read_text().replace("name: paper-6dof", "name: a\nname: b"))
    with pytest.raises(ConfigError, match="duplicate key 'name'"):
        load_robot(path)
