"""The robot file loader: every problem of a file in one ConfigError, each naming file and key path.

Bad files are variations of the paper robot's file, written under tmp_path only.
"""

from __future__ import annotations

import copy
import re

import numpy as np
import pytest
import yaml

from models import ConfigError, CycleoptError, load_robot
from tests.conftest import ROBOT_FILES, ROOT

PAPER_FILE = ROOT / "configs" / "robots" / "paper_6dof.yaml"
BASE = yaml.safe_load(PAPER_FILE.read_text())


def base() -> dict:
    return copy.deepcopy(BASE)


def write(tmp_path, content, name="robot.yaml"):
    path = tmp_path / name
    path.write_text(content if isinstance(content, str) else yaml.safe_dump(content))
    return path


def load_error(path) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_robot(path)
    err = info.value
    assert isinstance(err, ValueError) and isinstance(err, CycleoptError)
    assert err.problems, "a ConfigError must list its problems"
    for problem in err.problems:
        assert problem.startswith(f"{path}: "), problem
        assert "\n" not in problem
    assert str(err) == "; ".join(err.problems)
    return err


def assert_problem(err: ConfigError, path, key_regex: str, what_regex: str = ""):
    pattern = re.escape(str(path)) + r": " + key_regex + r"(?= = | is missing)" + r".*" + what_regex
    assert any(re.search(pattern, p) for p in err.problems), (
        f"no problem matches {pattern!r} in {err.problems}")


def _set(data, keys, value):
    node = data
    for k in keys[:-1]:
        node = node[k]
    node[keys[-1]] = value


def _del(data, keys):
    node = data
    for k in keys[:-1]:
        node = node[k]
    del node[keys[-1]]


J = "joints"
# (id, mutation, key path regex, what-was-expected regex)
BAD_VALUES = [
    # unknown keys at every level
    ("unknown-top", lambda d: _set(d, ["colour"], "red"), r"colour", "unknown key"),
    ("unknown-joint", lambda d: _set(d, [J, 1, "offset"], 0.1), r"joints\[1\]\.offset",
     "unknown key"),
    ("unknown-link", lambda d: _set(d, [J, 0, "link", "colour"], 1), r"joints\[0\]\.link\.colour",
     "unknown key"),
    ("unknown-limits", lambda d: _set(d, [J, 2, "limits", "speed"], 1.0),
     r"joints\[2\]\.limits\.speed", "unknown key"),
    ("unknown-tool", lambda d: _set(d, ["tool", "orientation"], [0, 0, 0]),
     r"tool\.orientation", "unknown key"),
    # wrong types
    ("type-a-string", lambda d: _set(d, [J, 0, "a"], "thirty"), r"joints\[0\]\.a",
     "expected a number"),
    ("type-a-bool", lambda d: _set(d, [J, 0, "a"], True), r"joints\[0\]\.a", "expected a number"),
    ("type-mass-list", lambda d: _set(d, [J, 3, "link", "mass"], [1.0]),
     r"joints\[3\]\.link\.mass", "expected a number"),
    ("type-velocity-string", lambda d: _set(d, [J, 2, "limits", "velocity"], "fast"),
     r"joints\[2\]\.limits\.velocity", "expected a number"),
    ("type-name-number", lambda d: _set(d, ["name"], 5), r"name", "expected a non-empty string"),
    ("type-joint-name-empty", lambda d: _set(d, [J, 4, "name"], " "), r"joints\[4\]\.name",
     "non-empty string"),
    ("type-gravity-string", lambda d: _set(d, ["gravity"], "down"), r"gravity",
     "expected a list of 3 numbers"),
    ("type-com-element", lambda d: _set(d, [J, 1, "link", "com"], [0, "x", 0]),
     r"joints\[1\]\.link\.com\[1\]", "expected a number"),
    ("type-limits-list", lambda d: _set(d, [J, 1, "limits"], [1, 2]), r"joints\[1\]\.limits",
     "expected a mapping"),
    ("type-link-number", lambda d: _set(d, [J, 5, "link"], 3.0), r"joints\[5\]\.link",
     "expected a mapping"),
    ("type-joint-not-mapping", lambda d: _set(d, [J, 2], "q3"), r"joints\[2\]",
     "expected a mapping"),
    ("type-joints-mapping", lambda d: _set(d, [J], {"q1": {}}), r"joints",
     "expected a non-empty list"),
    ("type-joints-empty", lambda d: _set(d, [J], []), r"joints", "expected a non-empty list"),
    ("type-tool-list", lambda d: _set(d, ["tool"], [0.0, 0.0, 0.0]), r"tool", "expected a mapping"),
    ("type-tool-empty-list", lambda d: _set(d, ["tool"], []), r"tool", "expected a mapping"),
    ("type-tool-zero", lambda d: _set(d, ["tool"], 0), r"tool", "expected a mapping"),
    ("type-tool-false", lambda d: _set(d, ["tool"], False), r"tool", "expected a mapping"),
    ("type-armature-string", lambda d: _set(d, [J, 0, "armature"], "none"),
     r"joints\[0\]\.armature", "expected a number"),
    # wrong vector lengths
    ("len-com-2", lambda d: _set(d, [J, 0, "link", "com"], [0.0, 0.0]), r"joints\[0\]\.link\.com",
     "expected 3 numbers, got 2"),
    ("len-inertia-5", lambda d: _set(d, [J, 1, "link", "inertia"], [1, 1, 1, 0, 0]),
     r"joints\[1\]\.link\.inertia", "expected 6 numbers, got 5"),
    ("len-gravity-4", lambda d: _set(d, ["gravity"], [0, 0, -9.81, 0]), r"gravity",
     "expected 3 numbers, got 4"),
    ("len-tool-2", lambda d: _set(d, ["tool", "offset"], [0.0, 0.1]), r"tool\.offset",
     "expected 3 numbers, got 2"),
    ("len-position-1", lambda d: _set(d, [J, 3, "limits", "position"], [1.0]),
     r"joints\[3\]\.limits\.position", "expected 2 numbers, got 1"),
    # non-finite numbers (as written in YAML below: .nan / .inf)
    ("nan-a", lambda d: _set(d, [J, 0, "a"], float("nan")), r"joints\[0\]\.a", "finite"),
    ("inf-velocity", lambda d: _set(d, [J, 2, "limits", "velocity"], float("inf")),
     r"joints\[2\]\.limits\.velocity", "finite"),
    ("ninf-position", lambda d: _set(d, [J, 1, "limits", "position"], [float("-inf"), 1.0]),
     r"joints\[1\]\.limits\.position\[0\]", "finite"),
    ("nan-gravity", lambda d: _set(d, ["gravity"], [0.0, float("nan"), -9.81]), r"gravity\[1\]",
     "finite"),
    ("nan-inertia", lambda d: _set(d, [J, 4, "link", "inertia"], [1, 1, float("nan"), 0, 0, 0]),
     r"joints\[4\]\.link\.inertia\[2\]", "finite"),
    ("inf-mass", lambda d: _set(d, [J, 4, "link", "mass"], float("inf")),
     r"joints\[4\]\.link\.mass", "finite"),
    ("nan-tool", lambda d: _set(d, ["tool", "offset"], [float("nan"), 0, 0]), r"tool\.offset\[0\]",
     "finite"),
    # physically impossible values
    # (mass 0 is a massless link, allowed since URDF chains: see test_massless_link_is_noted)
    ("mass-negative", lambda d: _set(d, [J, 3, "link", "mass"], -5), r"joints\[3\]\.link\.mass",
     "must be >= 0"),
    ("inertia-not-psd", lambda d: _set(d, [J, 0, "link", "inertia"], [1, 1, 1, 2, 0, 0]),
     r"joints\[0\]\.link\.inertia", "positive semi-definite"),
    ("inertia-negative-moment", lambda d: _set(d, [J, 0, "link", "inertia"], [-1, 2, 2, 0, 0, 0]),
     r"joints\[0\]\.link\.inertia", "positive semi-definite"),
    ("inertia-triangle", lambda d: _set(d, [J, 2, "link", "inertia"], [0.1, 0.1, 1.0, 0, 0, 0]),
     r"joints\[2\]\.link\.inertia", "triangle inequality"),
    ("position-reversed", lambda d: _set(d, [J, 1, "limits", "position"], [1.0, -1.0]),
     r"joints\[1\]\.limits\.position", "lower"),
    ("velocity-zero", lambda d: _set(d, [J, 2, "limits", "velocity"], 0.0),
     r"joints\[2\]\.limits\.velocity", "must be > 0"),
    ("velocity-negative", lambda d: _set(d, [J, 2, "limits", "velocity"], -1.0),
     r"joints\[2\]\.limits\.velocity", "must be > 0"),
    ("effort-zero", lambda d: _set(d, [J, 0, "limits", "effort"], 0),
     r"joints\[0\]\.limits\.effort", "must be > 0"),
    ("effort-negative", lambda d: _set(d, [J, 5, "limits", "effort"], -60.0),
     r"joints\[5\]\.limits\.effort", "must be > 0"),
    ("acceleration-negative", lambda d: _set(d, [J, 1, "limits", "acceleration"], -10.0),
     r"joints\[1\]\.limits\.acceleration", "must be > 0"),
    ("jerk-zero", lambda d: _set(d, [J, 1, "limits", "jerk"], 0.0), r"joints\[1\]\.limits\.jerk",
     "must be > 0"),
    ("armature-negative", lambda d: _set(d, [J, 1, "armature"], -0.1), r"joints\[1\]\.armature",
     "must be >= 0"),
    ("joint-type-unknown", lambda d: _set(d, [J, 3, "type"], "helical"), r"joints\[3\]\.type",
     "expected one of revolute_z, revolute_x, prismatic_z, prismatic_x"),
    ("duplicate-name", lambda d: _set(d, [J, 4, "name"], "q2"), r"joints\[4\]\.name",
     r"duplicate.*joints\[1\]"),
    # missing required keys
    ("missing-name", lambda d: _del(d, ["name"]), r"name", "missing"),
    ("missing-joints", lambda d: _del(d, [J]), r"joints", "missing"),
    ("missing-joint-name", lambda d: _del(d, [J, 2, "name"]), r"joints\[2\]\.name", "missing"),
    ("missing-type", lambda d: _del(d, [J, 2, "type"]), r"joints\[2\]\.type", "missing"),
    ("missing-limits", lambda d: _del(d, [J, 1, "limits"]), r"joints\[1\]\.limits", "missing"),
    ("missing-link", lambda d: _del(d, [J, 1, "link"]), r"joints\[1\]\.link", "missing"),
    ("missing-mass", lambda d: _del(d, [J, 5, "link", "mass"]), r"joints\[5\]\.link\.mass",
     "missing"),
    ("missing-position", lambda d: _del(d, [J, 0, "limits", "position"]),
     r"joints\[0\]\.limits\.position", "missing"),
    ("missing-velocity", lambda d: _del(d, [J, 2, "limits", "velocity"]),
     r"joints\[2\]\.limits\.velocity", "missing"),
    ("missing-effort", lambda d: _del(d, [J, 3, "limits", "effort"]),
     r"joints\[3\]\.limits\.effort", "missing"),
]


@pytest.mark.parametrize("mutate,key,what", [c[1:] for c in BAD_VALUES],
                         ids=[c[0] for c in BAD_VALUES])
def test_bad_value_is_reported_with_file_and_key_path(tmp_path, mutate, key, what):
    data = base()
    mutate(data)
    path = write(tmp_path, data)
    err = load_error(path)
    assert_problem(err, path, key, what)
    assert len(err.problems) == 1, err.problems  # and nothing else is blamed


def test_problem_message_matches_the_documented_form(tmp_path):
    data = base()
    data["joints"][2]["limits"]["velocity"] = -1.0
    path = write(tmp_path, data)
    with pytest.raises(ConfigError, match=r"joints\[2\]\.limits\.velocity = -1\.0, must be > 0"):
        load_robot(path)


@pytest.mark.parametrize("text,key,what", [
    ("a: .nan", r"joints\[0\]\.a", "finite"),
    ("a: .inf", r"joints\[0\]\.a", "finite"),
    ("a: -.inf", r"joints\[0\]\.a", "finite"),
    ("a: .NaN", r"joints\[0\]\.a", "finite"),
])
def test_yaml_non_finite_literals(tmp_path, text, key, what):
    src = PAPER_FILE.read_text().replace("    a: 0.30\n", f"    {text}\n", 1)
    assert src != PAPER_FILE.read_text()
    path = write(tmp_path, src)
    assert_problem(load_error(path), path, key, what)


def test_rotated_inertia_breaking_triangle_inequality_is_rejected(tmp_path):
    """The check is on principal moments, not on the diagonal the file happens to show."""
    rng = np.random.default_rng(0)
    rot, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    t = rot @ np.diag([0.1, 0.2, 0.5]) @ rot.T
    assert t[0, 0] + t[1, 1] >= t[2, 2]  # the diagonal alone looks plausible
    data = base()
    data["joints"][1]["link"]["inertia"] = [float(v) for v in
                                            (t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2])]
    path = write(tmp_path, data)
    assert_problem(load_error(path), path, r"joints\[1\]\.link\.inertia", "triangle inequality")
    # the same tensor with valid principal moments loads
    t = rot @ np.diag([0.3, 0.2, 0.45]) @ rot.T
    data["joints"][1]["link"]["inertia"] = [float(v) for v in
                                            (t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2])]
    load_robot(write(tmp_path, data, "good.yaml"))


def test_every_problem_is_listed_in_one_error(tmp_path):
    data = base()
    data["colour"] = "red"
    data["joints"][0]["link"]["mass"] = -1.0
    data["joints"][2]["limits"]["velocity"] = 0.0
    data["joints"][3]["type"] = "helical"
    data["joints"][4]["link"]["com"] = [0.0, 0.0]
    data["joints"][5]["link"]["inertia"] = [0.1, 0.1, 1.0, 0, 0, 0]
    del data["joints"][1]["limits"]["effort"]
    data["tool"]["offset"] = [0.0, float("inf"), 0.0]
    path = write(tmp_path, data)
    err = load_error(path)
    expected = [
        (r"colour", "unknown key"),
        (r"joints\[0\]\.link\.mass", "must be >= 0"),
        (r"joints\[2\]\.limits\.velocity", "must be > 0"),
        (r"joints\[3\]\.type", "expected one of"),
        (r"joints\[4\]\.link\.com", "expected 3 numbers"),
        (r"joints\[5\]\.link\.inertia", "triangle"),
        (r"joints\[1\]\.limits\.effort", "missing"),
        (r"tool\.offset\[1\]", "finite"),
    ]
    assert len(err.problems) >= 3
    assert len(err.problems) == len(expected), err.problems
    for key, what in expected:
        assert_problem(err, path, key, what)


@pytest.mark.parametrize("content,what", [
    ("", "empty"),
    ("# only a comment\n", "empty"),
    ("a: [1, 2", "not valid YAML"),
    ("name: x\n  joints: [\n", "not valid YAML"),
    ("- name: q1\n- name: q2\n", "top level is a list"),
    ("just a string\n", "top level is a str"),
])
def test_unreadable_files(tmp_path, content, what):
    path = write(tmp_path, content)
    err = load_error(path)
    assert len(err.problems) == 1
    assert what in err.problems[0]


def test_invalid_yaml_names_the_line(tmp_path):
    path = write(tmp_path, "name: x\njoints:\n  - {name: q1, type: [\n")
    err = load_error(path)
    assert re.search(r"line \d+", err.problems[0])


def test_missing_file_and_directory(tmp_path):
    missing = tmp_path / "nope.yaml"
    assert "not found" in load_error(missing).problems[0]
    folder = tmp_path / "folder.yaml"
    folder.mkdir()
    assert "directory" in load_error(folder).problems[0]


def test_binary_file(tmp_path):
    path = tmp_path / "robot.yaml"
    path.write_bytes(b"\xff\xfe\x00\x81name: x")
    assert "cannot read" in load_error(path).problems[0]


def test_defaults_of_optional_geometry_and_inertia(tmp_path):
    """Missing alpha, beta, a, b, com, inertia mean zero (DESIGN.md)."""
    data = {
        "name": "minimal",
        "joints": [
            {"name": "j1", "type": t,
             "limits": {"position": [-1.0, 1.0], "velocity": 1.0, "effort": 10.0},
             "link": {"mass": 2.0 + i}}
            for i, t in enumerate(["revolute_z", "revolute_x", "prismatic_z", "prismatic_x"])
        ],
    }
    for i, j in enumerate(data["joints"]):
        j["name"] = f"j{i + 1}"
    robot = load_robot(write(tmp_path, data))
    for attr in ("alpha", "beta", "a", "b"):
        assert np.array_equal(getattr(robot, attr), np.zeros(4)), attr
    for i, link in enumerate(robot.links):
        assert link.mass == 2.0 + i
        assert np.array_equal(link.com, np.zeros(3))
        assert np.array_equal(link.inertia, np.zeros(6))
    assert np.array_equal(robot.armature, np.zeros(4))
    assert np.array_equal(robot.tool_offset, np.zeros(3))
    # the defaults act as explicit zeros: same pose and torques as the spelled-out file
    explicit = copy.deepcopy(data)
    for j in explicit["joints"]:
        j.update(alpha=0.0, beta=0.0, a=0.0, b=0.0)
        j["link"].update(com=[0.0, 0.0, 0.0], inertia=[0.0] * 6)
    other = load_robot(write(tmp_path, explicit, "explicit.yaml"))
    rng = np.random.default_rng(1)
    q = robot.random_configurations(20, rng)
    qd, qdd = rng.normal(size=q.shape), rng.normal(size=q.shape)
    np.testing.assert_array_equal(robot.forward_kinematics(q), other.forward_kinematics(q))
    np.testing.assert_allclose(robot.inverse_dynamics(q, qd, qdd),
                               other.inverse_dynamics(q, qd, qdd), rtol=1e-14, atol=1e-14)
    # zero geometry: A = Rz(q1) Rx(q2) Tz(q3) Tx(q4), tool at Rz(q1) Rx(q2) [q4, 0, q3]
    q1, q2, q3, q4 = q.T
    closed = np.stack([np.cos(q1) * q4 + np.sin(q1) * np.sin(q2) * q3,
                       np.sin(q1) * q4 - np.cos(q1) * np.sin(q2) * q3,
                       np.cos(q2) * q3], axis=1)
    np.testing.assert_allclose(robot.tool_position(q), closed, rtol=0, atol=1e-15)


@pytest.mark.parametrize("path", ROBOT_FILES, ids=lambda p: p.stem)
def test_shipped_robot_files_load(path):
    data = yaml.safe_load(path.read_text())
    robot = load_robot(path)
    assert robot.name == data["name"]
    assert robot.joint_names == [j["name"] for j in data["joints"]]
    assert robot.joint_types == [j["type"] for j in data["joints"]]
    assert robot.n_dof == len(data["joints"])
    np.testing.assert_array_equal(robot.limits.effort,
                                  [j["limits"]["effort"] for j in data["joints"]])
    np.testing.assert_array_equal(robot.gravity, data["gravity"])


def test_mapping_input_names_its_source():
    data = base()
    data["joints"][0]["limits"]["velocity"] = 0
    with pytest.raises(ConfigError, match=r"^inline robot: joints\[0\]\.limits\.velocity"):
        load_robot(data, source="inline robot")
