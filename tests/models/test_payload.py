"""The job's ``payload``: efforts equal Pinocchio's with the payload body appended to the last
link; only ``theta`` changes (same geometry: no NLP rebuild); validation; study sweeps."""

from __future__ import annotations

import numpy as np
import pinocchio as pin
import pytest
import yaml

from models import ConfigError, load_robot
from ocp.app.job import job_from_dict, load_job, read_job_dict
from tests.conftest import ROOT
from tests.models.test_urdf import _se3, _shipped_reference, compare, rel_err
from tests.tolerances import PINOCCHIO_REL

UR5 = ROOT / "configs" / "robots" / "ur5.yaml"
PAYLOAD = {"mass": 3.0, "com": [0.02, -0.01, 0.06], "inertia": [0.004, 0.003, 0.002, 0.0005,
                                                               -0.0002, 0.0001]}


def _with_payload_body(ref, payload):
    """Append the payload to Pinocchio's last joint: a body at the tool frame, its COM and
    inertia (about the COM) in tool-frame axes."""
    ixx, iyy, izz, ixy, ixz, iyz = payload["inertia"]
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    body = pin.Inertia(payload["mass"], np.array(payload["com"], float), tensor)
    frame = ref.model.frames[ref.tip]
    ref.model.appendBodyToJoint(frame.parentJoint, body, frame.placement * ref.tool)
    ref.data = ref.model.createData()
    return ref


def test_payload_efforts_equal_pinocchio_with_the_body_appended():
    robot, ref = _shipped_reference(UR5)
    loaded = robot.with_payload(PAYLOAD["mass"], PAYLOAD["com"], PAYLOAD["inertia"])
    ref = _with_payload_body(ref, PAYLOAD)
    errs = compare(loaded, ref, seed=7, n=100)
    assert max(errs.values()) <= PINOCCHIO_REL, errs
    # and the unloaded arm is far from the loaded reference (the payload matters)
    assert compare(robot, ref, seed=7, n=10)["rnea"] > 1e3 * PINOCCHIO_REL


def test_payload_with_a_tool_frame_rotation_and_offset(tmp_path):
    """The tool frame after the flange is rotated and offset: the payload's COM and inertia
    are given in it and must be carried to the last link frame."""
    data = {"name": "ur5-tool", "urdf": str(ROOT / "configs/robots/urdf/ur5.urdf"),
            "tip_link": "tool0", "tool": {"offset": [0.01, 0.02, 0.15], "rpy": [0.3, -0.5, 1.1]}}
    path = tmp_path / "ur5_tool.yaml"
    path.write_text(yaml.safe_dump(data))
    robot = load_robot(path)
    from tests.models.test_urdf import pinocchio_reference

    ref = pinocchio_reference(ROOT / "configs/robots/urdf/ur5.urdf", robot, "tool0",
                              _se3(data["tool"]["offset"], data["tool"]["rpy"]))
    loaded = robot.with_payload(PAYLOAD["mass"], PAYLOAD["com"], PAYLOAD["inertia"])
    errs = compare(loaded, _with_payload_body(ref, PAYLOAD), seed=8, n=50)
    assert max(errs.values()) <= PINOCCHIO_REL, errs


def _job(**payload_or_none):
    data = read_job_dict(ROOT / "configs" / "ur5_path.yaml")
    data.pop("payload", None)
    data.update(payload_or_none)
    return job_from_dict(data, "ur5_path.yaml")


def test_job_payload_is_numbers_only():
    bare, loaded = _job(), _job(payload=PAYLOAD)
    assert loaded.payload == PAYLOAD and bare.payload is None
    assert loaded.robot.geometry == bare.robot.geometry  # the same NLP structure
    assert loaded.robot.theta.shape == bare.robot.theta.shape
    assert not np.allclose(loaded.robot.theta, bare.robot.theta)
    _, ref = _shipped_reference(UR5)
    ref = _with_payload_body(ref, PAYLOAD)
    q = np.array([0.3, -1.2, 1.4, -1.0, -1.5, 0.4])
    qd, qdd = np.full(6, 0.5), np.full(6, -1.0)
    assert rel_err(loaded.robot.inverse_dynamics(q, qd, qdd), ref.rnea(q, qd, qdd)) <= \
        PINOCCHIO_REL


def test_example_job_carries_its_payload():
    job = load_job(ROOT / "configs" / "ur5_path.yaml")
    assert job.payload["mass"] == 2.0
    assert job.robot.total_mass == pytest.approx(load_robot(UR5).total_mass + 2.0)


@pytest.mark.parametrize("payload, pattern", [
    ({"mass": -1.0}, r"payload\.mass = -1\.0, must be >= 0"),
    ({"com": [0, 0, 0.1]}, r"payload\.mass is missing"),
    ({"mass": 1.0, "colour": "red"}, r"payload\.colour = 'red', unknown key"),
    ({"mass": 1.0, "com": [0, 0]}, r"payload\.com = \[0, 0\], expected 3 numbers"),
    ({"mass": 1.0, "inertia": [1, 1, 1, 2, 0, 0]},
     r"payload\.inertia = \[1, 1, 1, 2, 0, 0\], inertia tensor is not positive semi-definite"),
    ({"mass": 1.0, "inertia": [0.1, 0.1, 1.0, 0, 0, 0]}, r"payload\.inertia = .*triangle"),
    (5.0, r"payload = 5\.0, expected a mapping"),
])
def test_bad_payload_is_one_line_with_its_key_path(payload, pattern):
    with pytest.raises(ConfigError, match=pattern) as info:
        _job(payload=payload)
    assert len(info.value.problems) == 1


def test_study_sweeps_payload_mass_from_a_base_without_payload(tmp_path):
    from ocp.app.study import _group, load_study

    study = tmp_path / "sweep.yaml"
    study.write_text(yaml.safe_dump({
        "name": "panda-payload", "base": str(ROOT / "configs" / "panda_path.yaml"),
        "axes": [{"key": "payload.mass", "values": [0.0, 1.5, 3.0]}]}))
    st = load_study(study)
    assert [c.job["payload"]["mass"] for c in st.cases] == [0.0, 1.5, 3.0]
    jobs = [job_from_dict(c.job, str(study)) for c in st.cases]
    assert len({_group(j) for j in jobs}) == 1  # one NLP serves every payload
    masses = [j.robot.total_mass for j in jobs]
    np.testing.assert_allclose(np.diff(masses), [1.5, 1.5])


def test_summary_states_the_payload_and_the_robot_gaps(tmp_path):
    """summary.json: the job's payload, and the robot description's gaps said once (a URDF
    arm without acceleration limits, massless frame links)."""
    from ocp.app.pipeline import run_job

    data = read_job_dict(ROOT / "configs" / "ur5_ceiling_free.yaml")
    data["robot"] = {"urdf": str(ROOT / "configs/robots/urdf/ur5.urdf"), "tip_link": "tool0",
                     "mount": {"rpy": [3.141592653589793, 0.0, 0.0]}}
    data["transcription"] = {"intervals": 8}
    data["payload"] = {"mass": 1.0}
    summary = run_job(job_from_dict(data, "ceiling"), tmp_path, write=False, plots=False)
    assert summary["payload"] == {"mass": 1.0, "com": [0.0, 0.0, 0.0], "inertia": [0.0] * 6}
    notes = summary["robot_notes"]
    assert sum("no acceleration limit" in n for n in notes) == 1
    assert any("massless: ee_link, tool0" in n for n in notes)


def test_a_second_payload_replaces_the_first():
    """A move's payload replaces the job's (DESIGN: moves[].payload, default the job's)."""
    robot = load_robot(UR5)
    one = robot.with_payload(2.0, [0, 0, 0.1])
    two = one.with_payload(PAYLOAD["mass"], PAYLOAD["com"], PAYLOAD["inertia"])
    direct = robot.with_payload(PAYLOAD["mass"], PAYLOAD["com"], PAYLOAD["inertia"])
    np.testing.assert_allclose(two.theta, direct.theta, rtol=0, atol=1e-15)
    np.testing.assert_allclose(one.with_payload(0.0).theta, robot.theta, rtol=0, atol=1e-15)
    assert two.payload["mass"] == PAYLOAD["mass"]


def test_job_digest_follows_the_urdf_file(tmp_path):
    """A study case names its URDF by path: editing the file gives the case a new digest."""
    urdf = tmp_path / "ur5.urdf"
    urdf.write_text((ROOT / "configs/robots/urdf/ur5.urdf").read_text())
    data = read_job_dict(ROOT / "configs" / "ur5_path.yaml")
    data["robot"] = {"urdf": str(urdf), "tip_link": "tool0",
                     "joint_limits": str(ROOT / "configs/robots/urdf/ur5_joint_limits.yaml")}
    before = job_from_dict(data, "a").digest
    urdf.write_text(urdf.read_text().replace('<mass value="3.7"/>', '<mass value="3.8"/>'))
    assert job_from_dict(data, "a").digest != before
