"""`python -m ocp.app.cli model FILE`: the joint table, total mass and reach; bad input exits 2."""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np
import pytest
import yaml

from tests.conftest import ROBOT_FILES, ROOT

PAPER_FILE = ROOT / "configs" / "robots" / "paper_6dof.yaml"


def run_model(path, *extra):
    return subprocess.run([sys.executable, "-m", "ocp.app.cli", *extra, "model", str(path)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120, check=False)


def _number_after(label: str, text: str) -> float:
    match = re.search(label + r"[^:\n]*:\s*([-+0-9.eE]+)", text)
    assert match, f"no {label!r} line in output:\n{text}"
    return float(match.group(1))


def paper_reach() -> float:
    """Max |gripper| of the paper arm over its joint range, from the paper's closed form
    x = S1 (a3 S2 + L S23), y = -C1 (...), z = a1 + a2 + a3 C2 + L C23, L = a4 + a5 + q5: the
    distance depends on q2, q3, q5 only, so a dense grid over those three is the reference."""
    a1, a2, a3, a4, a5 = 0.30, 0.50, 0.30, 0.20, 0.20
    data = yaml.safe_load(PAPER_FILE.read_text())
    (lo2, hi2), (lo3, hi3), (lo5, hi5) = (data["joints"][i]["limits"]["position"]
                                          for i in (1, 2, 4))
    q2 = np.linspace(lo2, hi2, 1001)[:, None]
    q3 = np.linspace(lo3, hi3, 1001)[None, :]
    best = 0.0
    for q5 in np.linspace(lo5, hi5, 7):
        arm = a4 + a5 + q5
        radial = a3 * np.sin(q2) + arm * np.sin(q2 + q3)
        z = a1 + a2 + a3 * np.cos(q2) + arm * np.cos(q2 + q3)
        best = max(best, float(np.sqrt(radial ** 2 + z ** 2).max()))
    return best


@pytest.fixture(scope="module")
def paper_output():
    return run_model(PAPER_FILE)


def test_model_prints_joint_table_total_mass_and_reach(paper_output):
    res = paper_output
    assert res.returncode == 0, res.stderr
    out = res.stdout
    for name in ("q1", "q2", "q3", "q4", "q5", "q6"):
        assert re.search(rf"^\s*\d+\s+{name}\s+(revolute|prismatic)_[xz]\b", out, re.MULTILINE), name
    # m1..m6 = 200 + 100 + 30 + 20 + 10 + 30 kg (the paper's masses)
    assert _number_after("total mass", out) == pytest.approx(390.0, abs=1e-3)
    reach = _number_after("reach", out)
    ref = paper_reach()
    # the CLI samples the range, so it may fall short of the true maximum, never exceed it
    assert reach <= ref + 1e-4
    assert reach >= 0.97 * ref, f"reach {reach} m vs {ref:.4f} m"
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize("path", ROBOT_FILES, ids=lambda p: p.stem)
def test_model_accepts_every_robot_file(path):
    data = yaml.safe_load(path.read_text())
    res = run_model(path)
    assert res.returncode == 0, res.stderr
    for joint in data["joints"]:
        assert re.search(rf"^\s*\d+\s+{re.escape(joint['name'])}\s", res.stdout, re.MULTILINE)
    total = sum(j["link"]["mass"] for j in data["joints"])
    assert _number_after("total mass", res.stdout) == pytest.approx(total, abs=1e-3)
    # the reach is at least the farthest fixed offset chain can go in some pose: positive
    assert _number_after("reach", res.stdout) > 0.1


def _bad_velocity(tmp_path):
    data = yaml.safe_load(PAPER_FILE.read_text())
    data["joints"][2]["limits"]["velocity"] = -2.0
    path = tmp_path / "bad_velocity.yaml"
    path.write_text(yaml.safe_dump(data))
    return path, r"joints\[2\]\.limits\.velocity"


def _many_problems(tmp_path):
    data = yaml.safe_load(PAPER_FILE.read_text())
    data["joints"][0]["link"]["mass"] = -1  # (0 is a massless link: allowed, warned)
    data["joints"][4]["type"] = "screw"
    data["tool"]["offset"] = [0, 0]
    path = tmp_path / "many.yaml"
    path.write_text(yaml.safe_dump(data))
    return path, r"(?=.*joints\[0\]\.link\.mass)(?=.*joints\[4\]\.type)(?=.*tool\.offset)"


def _broken_yaml(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: x\njoints: [1, 2\n")
    return path, r"not valid YAML"


def _missing_file(tmp_path):
    return tmp_path / "missing.yaml", r"not found"


def _directory(tmp_path):
    path = tmp_path / "adir.yaml"
    path.mkdir()
    return path, r"directory"


@pytest.mark.parametrize("make", [_bad_velocity, _many_problems, _broken_yaml, _missing_file,
                                  _directory], ids=lambda f: f.__name__.strip("_"))
def test_model_bad_file_exits_2_with_one_line(tmp_path, make):
    path, key = make(tmp_path)
    res = run_model(path)
    assert res.returncode == 2, (res.returncode, res.stdout, res.stderr)
    lines = res.stderr.strip("\n").split("\n")
    assert len(lines) == 1, res.stderr
    assert str(path) in lines[0]
    assert re.search(key, lines[0]), lines[0]
    assert "Traceback" not in res.stderr
    assert res.stdout == ""
