"""URDF chains against Pinocchio's own URDF parser (RNEA, CRBA, ABA, tip pose), conversion to the
paper's form, mounting, and every bad input of a URDF robot file.

The reference is ``pin.buildModelFromUrdf`` on the same file, with every joint that is not on our
chain locked at its neutral (zero) configuration by ``pin.buildReducedModel``; nothing of the
project's model is used to build it. Continuous joints are (cos, sin) pairs in Pinocchio.
"""

from __future__ import annotations

import math
import re
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pinocchio as pin
import pytest
import yaml

from models import ConfigError, load_robot
from models.convert import convert
from tests.conftest import ROOT, URDF_ROBOT_FILES
from tests.tolerances import PINOCCHIO_FLOOR, PINOCCHIO_REL

N_STATES = 100
N_RANDOM = 30
URDF_DIR = ROOT / "configs" / "robots" / "urdf"


# ---------------------------------------------------------------------------------------------
# the Pinocchio reference
# ---------------------------------------------------------------------------------------------
def _se3(xyz, rpy) -> pin.SE3:
    return pin.SE3(pin.rpy.rpyToMatrix(np.array(rpy, float)), np.array(xyz, float))


@dataclass
class Ref:
    model: object
    data: object
    tip: int  # frame id
    joints: list  # Pinocchio joint ids in our joint order
    tool: pin.SE3  # tip frame -> tool frame
    mount: pin.SE3  # world -> base (the URDF root)

    def q(self, q):
        out = np.zeros(self.model.nq)
        for jid, v in zip(self.joints, q):
            jm = self.model.joints[jid]
            if jm.nq == 2:  # continuous: (cos, sin)
                out[jm.idx_q:jm.idx_q + 2] = [math.cos(v), math.sin(v)]
            else:
                out[jm.idx_q] = v
        return out

    def v(self, v):
        out = np.zeros(self.model.nv)
        for jid, x in zip(self.joints, v):
            out[self.model.joints[jid].idx_v] = x
        return out

    def ours(self, vec):
        return np.array([vec[self.model.joints[j].idx_v] for j in self.joints])

    def rnea(self, q, qd, qdd):
        return self.ours(pin.rnea(self.model, self.data, self.q(q), self.v(qd), self.v(qdd)))

    def crba(self, q):
        m = pin.crba(self.model, self.data, self.q(q))
        m = np.triu(m) + np.triu(m, 1).T
        idx = [self.model.joints[j].idx_v for j in self.joints]
        return m[np.ix_(idx, idx)]

    def aba(self, q, qd, tau):
        return self.ours(pin.aba(self.model, self.data, self.q(q), self.v(qd), self.v(tau)))

    def pose(self, q):
        pin.framesForwardKinematics(self.model, self.data, self.q(q))
        return (self.mount * self.data.oMf[self.tip] * self.tool).homogeneous


def pinocchio_reference(urdf: Path, robot, tip_link: str, tool=None, mount=None,
                        gravity=(0.0, 0.0, -9.81)) -> Ref:
    """Pinocchio's model of ``urdf`` with the joints off ``robot``'s chain locked at zero;
    ``tool``: tip frame -> tool frame, ``mount``: world -> URDF root (SE3, default identity)."""
    tool = pin.SE3.Identity() if tool is None else tool
    mount = pin.SE3.Identity() if mount is None else mount
    full = pin.buildModelFromUrdf(str(urdf))
    lock = [full.getJointId(nm) for nm in full.names[1:] if nm not in robot.joint_names]
    model = pin.buildReducedModel(full, lock, pin.neutral(full)) if lock else full
    # gravity is given in the world; Pinocchio's model lives in the (mounted) base frame
    model.gravity = pin.Motion(mount.rotation.T @ np.array(gravity, float), np.zeros(3))
    joints = [model.getJointId(nm) for nm in robot.joint_names]
    assert all(j < model.njoints for j in joints)
    return Ref(model, model.createData(), model.getFrameId(tip_link), joints, tool, mount)


def rel_err(ours, ref) -> float:
    ours, ref = np.asarray(ours, float), np.asarray(ref, float)
    return float(np.linalg.norm(ours - ref) / max(np.linalg.norm(ref), PINOCCHIO_FLOOR))


def compare(robot, ref: Ref, seed: int, n: int = N_STATES) -> dict:
    """Worst relative errors over n random states: RNEA, CRBA, ABA, tip pose."""
    rng = np.random.default_rng(seed)
    q = robot.random_configurations(n, rng)
    qd = rng.uniform(-1, 1, q.shape) * np.minimum(robot.limits.velocity, 3.0)
    qdd = rng.normal(size=q.shape) * 3.0
    tau = robot.inverse_dynamics(q, qd, qdd) + rng.normal(size=q.shape)
    ours = {"rnea": robot.inverse_dynamics(q, qd, qdd), "crba": robot.mass_matrix(q),
            "aba": robot.forward_dynamics(q, qd, tau), "pose": robot.forward_kinematics(q)}
    refs = {"rnea": lambda k: ref.rnea(q[k], qd[k], qdd[k]), "crba": lambda k: ref.crba(q[k]),
            "aba": lambda k: ref.aba(q[k], qd[k], tau[k]), "pose": lambda k: ref.pose(q[k])}
    return {key: max(rel_err(ours[key][k], refs[key](k)) for k in range(n)) for key in ours}


def assert_agrees(errs: dict, what: str) -> None:
    bad = {k: f"{v:.2e}" for k, v in errs.items() if not v <= PINOCCHIO_REL}
    assert not bad, f"{what}: relative errors above {PINOCCHIO_REL:g}: {bad}"


# ---------------------------------------------------------------------------------------------
# the shipped arms
# ---------------------------------------------------------------------------------------------
def _shipped_reference(path: Path):
    data = yaml.safe_load(path.read_text())
    robot = load_robot(path)
    tool = data.get("tool") or {}
    mount = data.get("mount") or {}
    ref = pinocchio_reference(path.parent / data["urdf"], robot, data["tip_link"],
                              _se3(tool.get("offset", [0, 0, 0]), tool.get("rpy", [0, 0, 0])),
                              _se3(mount.get("xyz", [0, 0, 0]), mount.get("rpy", [0, 0, 0])),
                              data.get("gravity", [0, 0, -9.81]))
    return robot, ref


@pytest.mark.parametrize("path", URDF_ROBOT_FILES, ids=lambda p: p.stem)
def test_shipped_urdf_arm_matches_pinocchio(path):
    robot, ref = _shipped_reference(path)
    assert_agrees(compare(robot, ref, seed=1), path.name)


def test_shipped_arms_are_the_three_makers_arms():
    names = {load_robot(p).name for p in URDF_ROBOT_FILES}
    assert {"ur5", "ur10", "panda"} <= names
    panda = load_robot(ROOT / "configs" / "robots" / "panda.yaml")
    assert panda.n_dof == 7  # the fingers (a prismatic joint and its mimic) are off the chain
    np.testing.assert_array_equal(panda.limits.acceleration, [15, 7.5, 10, 12.5, 15, 20, 20])
    np.testing.assert_array_equal(panda.limits.effort, [87, 87, 87, 87, 12, 12, 12])


def test_comparison_detects_a_wrong_model():
    """The reference is sensitive: a 1 % heavier link or a shifted tool fails by far."""
    path = ROOT / "configs" / "robots" / "ur5.yaml"
    robot, ref = _shipped_reference(path)
    heavier = robot.with_payload(0.02)
    errs = compare(heavier, ref, seed=2, n=10)
    assert errs["rnea"] > 1e3 * PINOCCHIO_REL and errs["pose"] <= PINOCCHIO_REL
    ref.tool = _se3([0, 0, 0.01], [0, 0, 0])
    assert compare(robot, ref, seed=2, n=10)["pose"] > 1e3 * PINOCCHIO_REL


# ---------------------------------------------------------------------------------------------
# random URDF chains
# ---------------------------------------------------------------------------------------------
def _f(v) -> str:
    return " ".join(repr(float(x)) for x in v)


def _random_inertia(rng) -> str:
    while True:
        p = rng.uniform(0.005, 0.5, 3)
        if 2 * p.max() <= p.sum():
            break
    qm, r = np.linalg.qr(rng.normal(size=(3, 3)))
    rot = qm @ np.diag(np.sign(np.diag(r)))
    t = (rot @ np.diag(p) @ rot.T).tolist()
    return (f'<inertia ixx="{t[0][0]!r}" iyy="{t[1][1]!r}" izz="{t[2][2]!r}" '
            f'ixy="{t[0][1]!r}" ixz="{t[0][2]!r}" iyz="{t[1][2]!r}"/>')


def _link(rng, name, massless=False) -> str:
    if massless:
        return f'<link name="{name}"/>'
    return (f'<link name="{name}"><inertial><origin xyz="{_f(rng.uniform(-0.2, 0.2, 3))}" '
            f'rpy="{_f(rng.uniform(-np.pi, np.pi, 3))}"/><mass value="{float(rng.uniform(0.3, 6.0))!r}"/>'
            f'{_random_inertia(rng)}</inertial></link>')


def _axis(rng, k) -> np.ndarray:
    if k % 2 == 0:  # along +-x, +-y or +-z
        return np.eye(3)[rng.integers(3)] * rng.choice([-1, 1])
    u = rng.normal(size=3)
    return u / np.linalg.norm(u)


def _joint(rng, name, kind, parent, child, axis=None, mimic=None, limit=True) -> str:
    org = f'<origin xyz="{_f(rng.uniform(-0.3, 0.3, 3))}" rpy="{_f(rng.uniform(-np.pi, np.pi, 3))}"/>'
    body = f'<parent link="{parent}"/><child link="{child}"/>{org}'
    if axis is not None:
        body += f'<axis xyz="{_f(axis)}"/>'
    if limit:
        lo, hi = (-0.3, 0.3) if kind == "prismatic" else (-2.5, 2.5)
        body += f'<limit effort="{float(rng.uniform(10, 100))!r}" velocity="2.0" lower="{lo}" upper="{hi}"/>'
    if mimic:
        body += f'<mimic joint="{mimic}"/>'
    return f'<joint name="{name}" type="{kind}">{body}</joint>'


def random_urdf(seed: int) -> tuple[str, list[str]]:
    """A serial chain with every feature of the loader: random origins and axes (half along
    +-x/y/z), fixed joints (one to a massless link) between movable ones, revolute, continuous
    and prismatic joints, rotated inertial frames, a gripper (fixed) with two fingers
    (prismatic + mimic) off the flange, and a tool link after the flange. Returns the text and
    the movable joints of the chain."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 7))
    kinds = ["revolute", "continuous", "prismatic"] + \
        [str(rng.choice(["revolute", "revolute", "continuous", "prismatic"])) for _ in range(n - 3)]
    rng.shuffle(kinds)
    parts = [_link(rng, "base")]
    parent, movable = "base", []
    for i, kind in enumerate(kinds):
        if rng.random() < 0.4:  # a fixed joint (sometimes to a massless link) before this one
            mid = f"mid{i}"
            parts += [_link(rng, mid, massless=rng.random() < 0.3),
                      _joint(rng, f"fix{i}", "fixed", parent, mid)]
            parent = mid
        child = f"link{i}"
        parts += [_link(rng, child), _joint(rng, f"j{i}", kind, parent, child, _axis(rng, i),
                                            limit=kind != "continuous" or rng.random() < 0.5)]
        movable.append(f"j{i}")
        parent = child
    parts += [_link(rng, "flange", massless=True), _joint(rng, "flange_fix", "fixed", parent, "flange"),
              _link(rng, "gripper"), _joint(rng, "gripper_fix", "fixed", "flange", "gripper"),
              _link(rng, "finger_l"), _link(rng, "finger_r"),
              _joint(rng, "finger_l_joint", "prismatic", "gripper", "finger_l", _axis(rng, 0)),
              _joint(rng, "finger_r_joint", "prismatic", "gripper", "finger_r", _axis(rng, 0),
                     mimic="finger_l_joint"),
              '<link name="tool"/>', _joint(rng, "tool_fix", "fixed", "flange", "tool")]
    return f'<?xml version="1.0"?>\n<robot name="random{seed}">\n' + "\n".join(parts) + \
        "\n</robot>\n", movable


def _random_robot_file(tmp_path: Path, seed: int) -> Path:
    text, _ = random_urdf(seed)
    (tmp_path / f"r{seed}.urdf").write_text(text)
    path = tmp_path / f"r{seed}.yaml"
    # continuous joints may lack <limit>: velocity and effort then come from the overrides
    joints = {f"j{i}": {"limits": {"velocity": 2.0, "effort": 50.0}}
              for i in range(8) if f'name="j{i}" type="continuous"><parent' in text
              and "<limit" not in text.split(f'name="j{i}"')[1].split("</joint>")[0]}
    path.write_text(yaml.safe_dump({"name": f"random{seed}", "urdf": f"r{seed}.urdf",
                                    "base_link": "base", "tip_link": "tool", "joints": joints}))
    return path


def test_random_urdfs_cover_every_feature():
    seen = {"continuous": 0, "prismatic": 0, "fixed": 0, "unaligned": 0, "aligned": 0}
    for seed in range(N_RANDOM):
        text, _ = random_urdf(seed)
        seen["continuous"] += 'type="continuous"' in text
        seen["prismatic"] += text.count('type="prismatic"') > 2
        seen["fixed"] += "fix0" in text or "fix1" in text
        axes = re.findall(r'<axis xyz="([^"]+)"', text)
        vals = [np.array(a.split(), float) for a in axes]
        seen["aligned"] += any(np.count_nonzero(v) == 1 for v in vals)
        seen["unaligned"] += any(np.count_nonzero(v) == 3 for v in vals)
    assert all(v >= 5 for v in seen.values()), seen


@pytest.mark.parametrize("seed", range(N_RANDOM))
def test_random_urdf_chain_matches_pinocchio(seed, tmp_path):
    path = _random_robot_file(tmp_path, seed)
    robot = load_robot(path)
    assert robot.joint_names == random_urdf(seed)[1]
    ref = pinocchio_reference(tmp_path / f"r{seed}.urdf", robot, "tool")
    assert_agrees(compare(robot, ref, seed=seed, n=N_STATES // 2), f"random URDF seed {seed}")
    # continuous joints have no position limit
    text = (tmp_path / f"r{seed}.urdf").read_text()
    for i, name in enumerate(robot.joint_names):
        cont = f'name="{name}" type="continuous"' in text
        assert np.isinf(robot.limits.position_upper[i]) == cont


@pytest.mark.parametrize("seed", range(0, N_RANDOM, 3))
def test_converted_random_chain_matches_pinocchio(seed, tmp_path):
    """`convert` writes the paper's form (DH where it reproduces the chain, else origins); the
    file, loaded again, agrees with Pinocchio's URDF model."""
    path = _random_robot_file(tmp_path, seed)
    text, _ = convert(path)
    out = tmp_path / "converted.yaml"
    out.write_text(text)
    robot = load_robot(out)
    ref = pinocchio_reference(tmp_path / f"r{seed}.urdf", robot, "tool")
    assert_agrees(compare(robot, ref, seed=seed, n=30), f"converted random URDF seed {seed}")


# ---------------------------------------------------------------------------------------------
# convert
# ---------------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def ur5_converted(tmp_path_factory):
    out = tmp_path_factory.mktemp("convert") / "ur5_dh.yaml"
    res = subprocess.run([sys.executable, "-m", "ocp.app.cli", "convert",
                          str(ROOT / "configs" / "robots" / "ur5.yaml"), "-o", str(out)],
                         capture_output=True, text=True, cwd=ROOT, timeout=120, check=False)
    assert res.returncode == 0, res.stderr
    return out


def test_converted_ur5_lists_the_published_dh_parameters(ur5_converted):
    """UR's published UR5 DH table (d1, a2, a3, d4, d5, d6; alpha1 = alpha4 = pi/2,
    alpha5 = -pi/2): the paper's a is DH d, b is DH a, beta is DH alpha."""
    data = yaml.safe_load(ur5_converted.read_text())
    joints = data["joints"]
    d = [j.get("a", 0.0) for j in joints]
    a = [j.get("b", 0.0) for j in joints]
    alpha = [j.get("beta", 0.0) for j in joints]
    np.testing.assert_allclose(d, [0.089159, 0, 0, 0.10915, 0.09465, 0.0823], atol=1e-12)
    np.testing.assert_allclose(a, [0, -0.425, -0.39225, 0, 0, 0], atol=1e-12)
    np.testing.assert_allclose(alpha, [np.pi / 2, 0, 0, np.pi / 2, -np.pi / 2, 0], atol=1e-10)
    assert [j.get("alpha", 0.0) for j in joints] == [0.0] * 6  # no joint offsets
    assert "origin" in joints[0] and not any("origin" in j for j in joints[1:])
    text = ur5_converted.read_text()
    for name in ("shoulder_pan_joint", "upper_arm_link", "wrist_3_link", "tool0"):
        assert name in text  # the URDF's names as comments


def test_converted_ur5_has_the_urdf_dynamics(ur5_converted):
    robot = load_robot(ur5_converted)
    _, ref = _shipped_reference(ROOT / "configs" / "robots" / "ur5.yaml")
    assert_agrees(compare(robot, ref, seed=4), "converted UR5")
    np.testing.assert_array_equal(robot.limits.acceleration, [6, 6, 6, 10, 10, 10])


@pytest.mark.parametrize("name", ["ur10.yaml", "panda.yaml", "ur5_ceiling.yaml"])
def test_converted_shipped_arm_has_the_urdf_dynamics(name, tmp_path):
    text, dh = convert(ROOT / "configs" / "robots" / name)
    assert dh  # all three are DH chains
    out = tmp_path / name
    out.write_text(text)
    _, ref = _shipped_reference(ROOT / "configs" / "robots" / name)
    assert_agrees(compare(load_robot(out), ref, seed=5, n=40), f"converted {name}")


# ---------------------------------------------------------------------------------------------
# mounting
# ---------------------------------------------------------------------------------------------
def test_ceiling_mount_reverses_every_gravity_torque():
    """Hung from the ceiling (base rotated by pi about x, gravity unchanged in the world), the
    arm at the same joints feels gravity from the other side: every gravity torque flips."""
    floor = load_robot(ROOT / "configs" / "robots" / "ur5.yaml")
    ceiling = load_robot(ROOT / "configs" / "robots" / "ur5_ceiling.yaml")
    q = floor.random_configurations(50, np.random.default_rng(3))
    g_floor, g_ceiling = floor.gravity_torque(q), ceiling.gravity_torque(q)
    assert np.max(np.abs(g_floor)) > 10.0  # the shoulder holds the arm
    np.testing.assert_allclose(g_ceiling, -g_floor, rtol=0, atol=1e-9 * np.max(np.abs(g_floor)))
    # the tool hangs below the ceiling: z mirrored, positions in the world frame
    p_f, p_c = floor.tool_position(q), ceiling.tool_position(q)
    np.testing.assert_allclose(p_c, p_f * [1, -1, -1], atol=1e-12)


def test_ceiling_job_gravity_torques_flip():
    from ocp.app.job import load_job

    job = load_job(ROOT / "configs" / "ur5_ceiling_free.yaml")
    floor = load_robot(ROOT / "configs" / "robots" / "ur5.yaml")
    q = job.start.joints
    g = job.robot.gravity_torque(q)
    np.testing.assert_allclose(g, -floor.gravity_torque(q), atol=1e-9)
    assert g[1] > 5.0  # at the home pose the shoulder torque has the ceiling's sign


def test_paper_form_origin_mounts_the_robot():
    """A paper-form file: the first joint's origin rotated by pi about x is the same mount."""
    data = yaml.safe_load((ROOT / "configs" / "robots" / "paper_6dof.yaml").read_text())
    floor = load_robot(data, source="floor")
    data["joints"][0]["origin"] = {"rpy": [math.pi, 0.0, 0.0]}
    ceiling = load_robot(data, source="ceiling")
    q = floor.random_configurations(20, np.random.default_rng(0))
    np.testing.assert_allclose(ceiling.gravity_torque(q), -floor.gravity_torque(q),
                               atol=1e-9 * np.max(np.abs(floor.gravity_torque(q))))
    assert ceiling.geometry != floor.geometry  # another NLP structure


# ---------------------------------------------------------------------------------------------
# gaps are named (cycleopt model)
# ---------------------------------------------------------------------------------------------
GAPPY = """<?xml version="1.0"?>
<robot name="gappy">
  <link name="base"/>
  <link name="l1"><inertial><mass value="2"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"/>
  <link name="l3"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <joint name="a" type="revolute"><parent link="base"/><child link="l1"/><axis xyz="0 0 1"/>
    <limit effort="0" velocity="2" lower="-3" upper="3"/></joint>
  <joint name="b" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit effort="50" velocity="2" lower="-3" upper="3"/></joint>
  <joint name="c" type="continuous"><parent link="l2"/><child link="l3"/><origin xyz="0.3 0 0"/><axis xyz="0 1 0"/>
    <limit effort="20" velocity="3"/></joint>
</robot>
"""


def run_cli(*args):
    return subprocess.run([sys.executable, "-m", "ocp.app.cli", *map(str, args)], capture_output=True,
                          text=True, cwd=ROOT, timeout=120, check=False)


def test_model_of_a_urdf_names_its_gaps(tmp_path):
    path = tmp_path / "gappy.urdf"
    path.write_text(GAPPY)
    res = run_cli("model", path)
    assert res.returncode == 0, res.stderr
    out = res.stdout
    assert re.search(r"^robot gappy\b", out, re.MULTILINE)  # default name: the URDF's
    assert re.search(r"warning: links without <inertial> are massless: l2\b.*not torque-limited",
                     out)
    assert re.search(r"warning: joint a: effort 0 .*no effort limit.*not torque-limited", out)
    assert len(re.findall(r"no acceleration limit", out)) == 1  # said once, naming the joints
    assert re.search(r"no acceleration limit on a, b, c\b", out)
    assert re.search(r"^\s*2\s+c\s+revolute_z.*continuous", out, re.MULTILINE)


def test_model_of_a_urdf_defaults_to_the_end_of_the_movable_chain():
    robot = load_robot(URDF_DIR / "panda.urdf")  # fingers branch off: the chain ends at link 7
    assert robot.name == "panda" and robot.n_dof == 7
    ur5 = load_robot(URDF_DIR / "ur5.urdf")  # tip wrist_3_link: no tool offset
    np.testing.assert_array_equal(ur5.tool_offset, 0.0)


def test_continuous_joint_is_unbounded_but_sampled_within_a_turn(tmp_path):
    path = tmp_path / "gappy.urdf"
    path.write_text(GAPPY)
    robot = load_robot(path)
    assert robot.limits.position_lower[2] == -math.inf and robot.limits.position_upper[2] == math.inf
    q = robot.random_configurations(1000, np.random.default_rng(0))
    assert np.all(np.abs(q[:, 2]) <= math.pi)
    from models.kinematics import inverse_kinematics

    target = robot.tool_position(np.array([0.3, -0.4, 0.8]))
    sol, dist = inverse_kinematics(robot, target)
    assert dist < 1e-8 and np.all(np.isfinite(sol))


# ---------------------------------------------------------------------------------------------
# bad input: one line naming file, element, attribute, value
# ---------------------------------------------------------------------------------------------
GOOD = """<?xml version="1.0"?>
<robot name="two">
  <link name="base"/>
  <link name="l1"><inertial><origin xyz="0 0 0.1"/><mass value="2"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="l2"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>
  <link name="other"/>
  <joint name="j1" type="revolute"><parent link="base"/><child link="l1"/><origin xyz="0 0 0.2"/><axis xyz="0 0 1"/>
    <limit effort="50" velocity="2" lower="-3" upper="3"/></joint>
  <joint name="j2" type="revolute"><parent link="l1"/><child link="l2"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>
    <limit effort="20" velocity="2" lower="-3" upper="3"/></joint>
  <joint name="jo" type="fixed"><parent link="base"/><child link="other"/></joint>
</robot>
"""


def _bad(tmp_path, old, new, name="bad.urdf"):
    assert old in GOOD
    path = tmp_path / name
    path.write_text(GOOD.replace(old, new))
    return path


BAD_URDFS = {
    "malformed-xml": (lambda t: _bad(t, "</robot>", "</robt>"), r"not well-formed XML"),
    "unknown-joint-type": (lambda t: _bad(t, 'name="j2" type="revolute"', 'name="j2" type="screw"'),
                           r"<joint name='j2'> type = 'screw', unknown joint type"),
    "floating-on-chain": (lambda t: _bad(t, 'name="j2" type="revolute"',
                                         'name="j2" type="floating"'),
                          r"<joint name='j2'> type = 'floating', a floating joint on the chain"),
    "planar-on-chain": (lambda t: _bad(t, 'name="j1" type="revolute"', 'name="j1" type="planar"'),
                        r"<joint name='j1'> type = 'planar', a planar joint on the chain"),
    "mimic-on-chain": (lambda t: _bad(t, '<axis xyz="0 1 0"/>',
                                      '<axis xyz="0 1 0"/><mimic joint="j1"/>'),
                       r"<joint name='j2'> <mimic> on the chain"),
    "zero-axis": (lambda t: _bad(t, '<axis xyz="0 1 0"/>', '<axis xyz="0 0 0"/>'),
                  r"<joint name='j2'> <axis> xyz = '0 0 0', is a zero vector"),
    "negative-mass": (lambda t: _bad(t, '<mass value="1"/>', '<mass value="-1"/>'),
                      r"<link name='l2'> <inertial><mass> value = '-1', must be >= 0"),
    "inertia-not-psd": (lambda t: _bad(t, 'ixx="0.01" iyy="0.01" izz="0.01" ixy="0"',
                                       'ixx="0.01" iyy="0.01" izz="0.01" ixy="0.5"'),
                        (r"<link name='l2'> <inertial><inertia>, ixx=0.01 .*ixy=0.5.*not "
                         r"positive semi-definite")),
    "inertia-triangle": (lambda t: _bad(t, 'ixx="0.01" iyy="0.01" izz="0.01"',
                                        'ixx="0.01" iyy="0.01" izz="0.5"'),
                         (r"<link name='l2'> <inertial><inertia>, ixx=0.01 iyy=0.01 "
                          r"izz=0.5.*triangle inequality")),
    # (fuzzing) ixy=1e308: numpy's overflow warning and a second, wrong message about the
    # tensor came with the first; the robot files' 1e15 cap holds for a URDF's numbers too
    "huge-inertia": (lambda t: _bad(t, 'ixx="0.01" iyy="0.01" izz="0.01" ixy="0"',
                                    'ixx="0.01" iyy="0.01" izz="0.01" ixy="1e308"'),
                     (r"<link name='l2'> <inertial><inertia> ixy = '1e308', expected "
                      r"magnitudes of at most 1e\+15 \(SI units\)$")),
    "huge-origin": (lambda t: _bad(t, '<origin xyz="0 0 0.3"', '<origin xyz="0 0 3e15"'),
                    r"<origin> xyz = '0 0 3e15', expected magnitudes of at most 1e\+15"),
    "negative-effort": (lambda t: _bad(t, 'effort="20"', 'effort="-20"'),
                        r"<joint name='j2'> <limit> effort = -20\.0, expected >= 0 \(0: no effort "
                        r"limit\) in the URDF or joints\.j2\.limits\.effort"),
    "negative-velocity": (lambda t: _bad(t, 'effort="20" velocity="2"', 'effort="20" velocity="-2"'),
                          r"<joint name='j2'> <limit> velocity = -2\.0, expected > 0 in the URDF "
                          r"or joints\.j2\.limits\.velocity"),
    "no-limit": (lambda t: _bad(t, '<limit effort="20" velocity="2" lower="-3" upper="3"/>', ''),
                 r"<joint name='j2'> has no <limit> lower/upper, expected them in the URDF or "
                 r"joints\.j2\.limits\.position"),
    "xacro-file": (lambda t: _bad(t, "<robot", "<robot", name="arm.urdf.xacro"),
                   r"arm\.urdf\.xacro: is a xacro file.*run xacro first \(xacro arm\.urdf\.xacro > arm\.urdf\)"),
    "xacro-content": (lambda t: _bad(t, '<robot name="two">',
                                     '<robot name="two" xmlns:xacro="http://www.ros.org/wiki/xacro">'
                                     '<xacro:property name="l" value="0.3"/>'),
                      r"uses xacro.*run xacro first"),
    # (real files) ROS 2 packages declare xacro as http://wiki.ros.org/xacro; a top-level file
    # of includes and macro calls has no ${...}: it was read as a URDF without links
    "xacro-wiki-namespace": (lambda t: _bad(t, '<robot name="two">',
                                            '<robot name="two" xmlns:xacro="http://wiki.ros.org/xacro">'
                                            '<xacro:include filename="arm.xacro"/><xacro:arm prefix=""/>'),
                             r"include uses xacro.*run xacro first"),
    # (fuzzing real files) a joint without a name was taken, named None: a traceback later
    "joint-without-name": (lambda t: _bad(t, '<joint name="j2" type="revolute">',
                                          '<joint type="revolute">'),
                           r"bad\.urdf: <joint> name = None, expected a joint name$"),
    "no-links": (lambda t: _bad(t, GOOD, '<?xml version="1.0"?>\n<robot name="two">\n</robot>\n'),
                 r"bad\.urdf: <robot> has no <link>, expected a robot description$"),
}


@pytest.mark.parametrize("case", list(BAD_URDFS))
def test_bad_urdf_is_one_line_naming_file_element_attribute_value(case, tmp_path):
    make, pattern = BAD_URDFS[case]
    path = make(tmp_path)
    with pytest.raises(ConfigError) as info:
        load_robot(path)
    msg = str(info.value)
    assert "\n" not in msg
    assert msg.startswith(str(path)), msg
    assert re.search(pattern, msg), msg


def _robot_file(tmp_path, **keys) -> Path:
    (tmp_path / "two.urdf").write_text(GOOD)
    path = tmp_path / "two.yaml"
    path.write_text(yaml.safe_dump({"name": "two", "urdf": "two.urdf", **keys}))
    return path


@pytest.mark.parametrize("keys, pattern", [
    ({"base_link": "l2", "tip_link": "l1"}, r"no path from base_link 'l2' to tip_link 'l1'"),
    ({"tip_link": "other"}, r"no movable joint between base_link 'base' and tip_link 'other'"),
    # the robot file's key, named with that file (it named only the URDF)
    ({"tip_link": "nowhere"}, r"two\.yaml: tip_link = 'nowhere', names no <link> of .*two\.urdf"),
    ({"joints": {"j9": {"limits": {"acceleration": 3}}}},
     r"two\.yaml: joints\.j9 = .*unknown joint: expected a movable joint of the chain \(j1, j2\)"),
    ({"joints": {"j1": {"limits": {"accel": 3}}}}, r"joints\.j1\.limits\.accel = 3, unknown key"),
    ({"joints": {"j2": {"limits": {"jerk": -3}}}}, r"joints\.j2\.limits\.jerk = -3, must be > 0"),
    ({"colour": "red"}, r"two\.yaml: colour = 'red', unknown key"),
    ({"joints": {"j1": {"limits": [3]}}}, r"two\.yaml: joints\.j1\.limits = \[3\], expected a mapping"),
    ({"base_link": "bsae"}, r"two\.yaml: base_link = 'bsae', names no <link> of .*two\.urdf"),
    ({"urdf": None}, r"two\.yaml: urdf is missing, expected a string"),
    ({"urdf": 5}, r"two\.yaml: urdf = 5, expected a non-empty string"),
    ({"urdf": "nowhere.urdf"}, r"two\.yaml: urdf = '.*nowhere\.urdf', URDF file .*nowhere\.urdf not found"),
    # (fuzzing) a joint_limits that is no path, or no file, is the robot file's key; falsy
    # values where a mapping belongs were taken as "none"
    ({"joint_limits": 1.5}, r"two\.yaml: joint_limits = 1\.5, expected the path of MoveIt's"),
    ({"joint_limits": ["a.yaml"]}, r"two\.yaml: joint_limits = \['a\.yaml'\], expected the path"),
    ({"joint_limits": "nope.yaml"},
     r"two\.yaml: joint_limits = '.*nope\.yaml', MoveIt joint_limits file .*nope\.yaml not found"),
    ({"joint_limits": "."}, r"two\.yaml: joint_limits = .*, MoveIt joint_limits file .* is a directory"),
    ({"joints": {"j1": {"limits": []}}}, r"two\.yaml: joints\.j1\.limits = \[\], expected a mapping"),
    ({"joints": {"j1": {"limits": False}}}, r"two\.yaml: joints\.j1\.limits = False, expected a mapping"),
    ({"tool": []}, r"two\.yaml: tool = \[\], expected a mapping"),
    ({"tool": False}, r"two\.yaml: tool = False, expected a mapping"),
])
def test_bad_urdf_robot_file(tmp_path, keys, pattern):
    path = _robot_file(tmp_path, **keys)
    with pytest.raises(ConfigError, match=pattern) as info:
        load_robot(path)
    assert "\n" not in str(info.value)


def test_overrides_and_joint_limits_file(tmp_path):
    (tmp_path / "limits.yaml").write_text(yaml.safe_dump({"joint_limits": {
        "j1": {"has_acceleration_limits": True, "max_acceleration": 4.0,
               "has_jerk_limits": True, "max_jerk": 40.0},
        "j2": {"has_acceleration_limits": False, "max_acceleration": 99.0},
        "jo": {"has_acceleration_limits": True, "max_acceleration": 1.0}}}))
    path = _robot_file(tmp_path, joint_limits="limits.yaml",
                       joints={"j2": {"limits": {"acceleration": 7.0, "velocity": 1.5},
                                      "armature": 0.2}})
    robot = load_robot(path)
    np.testing.assert_array_equal(robot.limits.acceleration, [4.0, 7.0])
    np.testing.assert_array_equal(robot.limits.jerk, [40.0, np.inf])
    np.testing.assert_array_equal(robot.limits.velocity, [2.0, 1.5])
    np.testing.assert_array_equal(robot.armature, [0.0, 0.2])
    assert not any("acceleration" in n for n in robot.notes)


def test_bad_urdf_exits_2_with_one_line(tmp_path):
    path = BAD_URDFS["zero-axis"][0](tmp_path)
    res = run_cli("model", path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "zero vector" in lines[0] and "Traceback" not in res.stderr


def test_chain_without_a_sane_dh_form_keeps_its_origins(tmp_path):
    """Two nearly parallel, offset axes in one plane: they meet 2 km away, so the DH
    form is refused and the converted file keeps the URDF's origins, still exact."""
    text = GOOD.replace('<origin xyz="0 0 0.3"/><axis xyz="0 1 0"/>',
                        '<origin xyz="0.2 0 0.3"/><axis xyz="0.0001 0 1"/>')
    path = tmp_path / "skew.urdf"
    path.write_text(text)
    out, dh = convert(path)
    assert not dh
    data = yaml.safe_load(out)
    assert all("origin" in j for j in data["joints"])
    conv = tmp_path / "skew.yaml"
    conv.write_text(out)
    robot = load_robot(conv)
    assert_agrees(compare(robot, pinocchio_reference(path, robot, "l2"), seed=9, n=30),
                  "converted skew chain")


def test_zero_mass_link_keeps_its_rotational_inertia(tmp_path):
    """A URDF link of mass 0 with a rotational inertia (a rotor, a placeholder): Pinocchio keeps
    the inertia, on a link of its own and merged through a fixed joint into its parent."""
    text = GOOD.replace('<mass value="1"/>', '<mass value="0"/>').replace(
        '<link name="other"/>',
        '<link name="other"/><link name="rotor"><inertial><origin xyz="0.1 0 0" rpy="0.3 0.2 0.1"/>'
        '<mass value="0"/><inertia ixx="0.2" iyy="0.3" izz="0.4" ixy="0.01" ixz="0" iyz="0"/>'
        '</inertial></link>').replace(
        '</robot>', '<joint name="jr" type="fixed"><parent link="l1"/><child link="rotor"/>'
        '<origin xyz="0 0.1 0.1" rpy="0 0.5 0"/></joint>\n</robot>')
    path = tmp_path / "rotor.urdf"
    path.write_text(text)
    robot = load_robot(path)
    assert robot.links[1].mass == 0.0
    assert_agrees(compare(robot, pinocchio_reference(path, robot, "l2"), seed=4, n=30),
                  "zero-mass links with inertia")


@pytest.mark.parametrize("old, new, loop, tip", [
    ('<joint name="jo" type="fixed"><parent link="base"/><child link="other"/></joint>',
     '<link name="a"/><link name="b"/>'
     '<joint name="ja" type="fixed"><parent link="a"/><child link="b"/></joint>'
     '<joint name="jb" type="revolute"><parent link="b"/><child link="a"/></joint>', "ja, jb", "a"),
    ('<joint name="jo" type="fixed"><parent link="base"/><child link="other"/></joint>',
     '<joint name="jo" type="fixed"><parent link="other"/><child link="other"/></joint>', "jo",
     "other"),
])
def test_closed_loop_of_joints_is_one_line_exit_2(tmp_path, old, new, loop, tip):
    """Joints that close a loop (every link with one parent, so the root check passes) are
    bad input, not an endless walk up the tree (run as a command: a hang fails by timeout)."""
    path = _bad(tmp_path, old, new, name="loop.urdf")
    (tmp_path / "loop.yaml").write_text(yaml.safe_dump(
        {"name": "loop", "urdf": "loop.urdf", "base_link": "base", "tip_link": tip}))
    for target in (path, tmp_path / "loop.yaml"):
        res = run_cli("model", target)
        assert res.returncode == 2, res.stdout + res.stderr
        lines = res.stderr.strip().splitlines()
        assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
        assert str(path) in lines[0] and f"loop of joints ({loop})" in lines[0], lines[0]


# ---------------------------------------------------------------------------------------------
# shapes of real-world URDFs (minimal reproductions of files from public robot descriptions)
# ---------------------------------------------------------------------------------------------
def _two_arm_urdf(fixed_mount: bool) -> str:
    """A torso with two one-joint arms (a humanoid's, a hexapod's legs, a mobile base's
    wheels); ``fixed_mount``: the torso hangs from the root by a fixed joint (the branch is
    then one link down)."""
    arm = ('<link name="{s}_link"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" '
           'izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
           '<joint name="{s}_joint" type="revolute"><parent link="torso"/><child link="{s}_link"/>'
           '<origin xyz="0 {y} 0.5"/><axis xyz="0 1 0"/>'
           '<limit effort="10" velocity="2" lower="-1" upper="1"/></joint>')
    mount = ('<link name="base_link"/><joint name="mount" type="fixed"><parent link="base_link"/>'
             '<child link="torso"/><origin xyz="0 0 1"/></joint>') if fixed_mount else ""
    return ('<?xml version="1.0"?>\n<robot name="twoarms"><link name="torso"/>' + mount +
            arm.format(s="left", y=0.2) + arm.format(s="right", y=-0.2) + "</robot>\n")


@pytest.mark.parametrize("fixed_mount, root, branch", [(False, "torso", "torso"),
                                                       (True, "base_link", "torso")])
def test_branching_at_the_root_names_the_branch(tmp_path, fixed_mount, root, branch):
    """Two chains and no tip_link: the movable joints are there, the chain is ambiguous (the
    message said 'no movable joint below' the root for a hexapod, a dual-arm torso, a wheeled
    base). With tip_link the arm is Pinocchio's."""
    path = tmp_path / "twoarms.urdf"
    path.write_text(_two_arm_urdf(fixed_mount))
    res = run_cli("model", path)
    assert res.returncode == 2, res.stdout + res.stderr
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert "no movable joint" not in lines[0]
    assert re.search(rf"{re.escape(str(path))}: .*below link '{root}' branch at link "
                     rf"'{branch}' \(into left_joint, right_joint\).*name tip_link", lines[0])
    (tmp_path / "left.yaml").write_text(yaml.safe_dump({"urdf": "twoarms.urdf",
                                                        "tip_link": "left_link"}))
    robot = load_robot(tmp_path / "left.yaml")
    assert robot.joint_names == ["left_joint"]
    assert_agrees(compare(robot, pinocchio_reference(path, robot, "left_link"), seed=3, n=20),
                  "one arm of two")


def test_plain_urdf_that_declares_the_xacro_namespace_loads(tmp_path):
    """Files xacro wrote keep the xmlns:xacro declaration (ABB, FANUC, KUKA support
    packages): without xacro elements they are plain URDFs, in either namespace spelling."""
    for ns in ("http://ros.org/wiki/xacro", "http://wiki.ros.org/xacro"):
        path = _bad(tmp_path, '<robot name="two">', f'<robot name="two" xmlns:xacro="{ns}">')
        robot = load_robot(path)
        assert_agrees(compare(robot, pinocchio_reference(path, robot, "l2"), seed=5, n=10), ns)


def test_convert_a_one_joint_chain(tmp_path):
    """A one-joint chain (the default tip of a dual arm branching after its first joint, a
    wheel): convert wrote no file (a traceback: the frames of one joint came back bare)."""
    text = GOOD.replace('<limit effort="20" velocity="2" lower="-3" upper="3"/></joint>',
                        '<limit effort="20" velocity="2" lower="-3" upper="3"/></joint>'
                        '<link name="l3"/>'
                        '<joint name="j3" type="revolute"><parent link="l1"/><child link="l3"/>'
                        '<axis xyz="1 0 0"/><limit effort="5" velocity="2" lower="-1" upper="1"/>'
                        '</joint>')
    path = tmp_path / "one.urdf"
    path.write_text(text)
    res = run_cli("convert", path, "-o", tmp_path / "one.yaml")
    assert res.returncode == 0 and "Traceback" not in res.stderr, res.stderr
    robot = load_robot(tmp_path / "one.yaml")
    assert robot.n_dof == 1
    assert_agrees(compare(robot, pinocchio_reference(path, robot, "l1"), seed=6, n=20),
                  "converted one-joint chain")


def test_converted_small_inertias_read_back_as_numbers(tmp_path):
    """URDF inertias such as ixy="-4e-06" (CAD exports): convert wrote them as Python's repr,
    1e-06, which YAML 1.1 reads as a string; loading the converted file failed."""
    from models.convert import _fmt as _fmt_number

    for v in (1e-06, -4e-06, 2.5e-07, 1e20, -3e-10, 0.001):
        assert yaml.safe_load(_fmt_number(v)) == v
    text = GOOD.replace('ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"',
                        'ixx="1e-06" iyy="2e-06" izz="2e-06" ixy="0" ixz="0" iyz="-1e-07"')
    path = tmp_path / "small.urdf"
    path.write_text(text)
    out, _ = convert(path)
    assert re.search(r"[\[ ]-?[1-9]\.0e-0[67]\b", out), out  # the case that was a string
    conv = tmp_path / "small.yaml"
    conv.write_text(out)
    robot = load_robot(conv)
    assert_agrees(compare(robot, pinocchio_reference(path, robot, "l2"), seed=7, n=20),
                  "converted small inertias")


def _with_gripper(text: str) -> str:
    """GOOD with a hand on l2 (a fixed joint) and two prismatic fingers on the hand."""
    finger = ('<link name="{s}"/><joint name="{s}_joint" type="prismatic"><parent link="hand"/>'
              '<child link="{s}"/><axis xyz="0 {y} 0"/>'
              '<limit effort="5" velocity="0.1" lower="0" upper="0.04"/></joint>')
    hand = ('<link name="hand"/><joint name="hand_mount" type="fixed"><parent link="l2"/>'
            '<child link="hand"/><origin xyz="0 0 0.1"/></joint>')
    return text.replace("</robot>", hand + finger.format(s="finger_l", y=1)
                        + finger.format(s="finger_r", y=-1) + "</robot>")


def test_default_tip_at_a_branch_is_noted(tmp_path):
    """No tip_link and a chain that branches below its last joint (a gripper's fingers, the
    arms of a torso): the chain stops there, as before, and the note says where and names the
    joints it holds at zero (it was silent: a dual-arm file became a one-joint robot)."""
    path = tmp_path / "gripper.urdf"
    path.write_text(_with_gripper(GOOD))
    robot = load_robot(path)
    assert robot.joint_names == ["j1", "j2"]
    notes = [n for n in robot.notes if n.startswith("no tip_link")]
    assert len(notes) == 1, robot.notes
    assert "link 'l2'" in notes[0] and "(finger_l_joint, finger_r_joint: held at zero)" in notes[0]
    assert_agrees(compare(robot, pinocchio_reference(path, robot, "l2"), seed=8, n=10),
                  "arm with its fingers held")
    res = run_cli("model", path)
    assert res.returncode == 0 and "no tip_link: the chain ends at link 'l2'" in res.stdout
    (tmp_path / "arm.yaml").write_text(yaml.safe_dump({"urdf": "gripper.urdf",
                                                       "tip_link": "hand"}))
    assert not [n for n in load_robot(tmp_path / "arm.yaml").notes if "tip_link" in n]
    plain = tmp_path / "plain.urdf"  # a chain that simply ends: nothing to note
    plain.write_text(GOOD)
    assert not [n for n in load_robot(plain).notes if "tip_link" in n]


BAD_TENSOR = '<inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" izz="0.5" ixy="0" ixz="0" iyz="0"/></inertial>'


@pytest.mark.parametrize("where", ["beside the base", "on the other arm"])
def test_impossible_inertia_of_a_link_the_chain_does_not_use(tmp_path, where):
    """A link whose inertia breaks the triangle inequality (CAD exports have them) blocked
    every chain of the file: the other arm's, a part bolted to the fixed base. Such a link
    does not move with the chain, so the chain loads (Pinocchio's, which ignores the link);
    in a lumped finger it is still an error (below)."""
    if where == "beside the base":
        text = GOOD.replace('<link name="other"/>', f'<link name="other">{BAD_TENSOR}</link>')
        path, tip, robot_file = tmp_path / "base.urdf", "l2", None
    else:
        text = _two_arm_urdf(fixed_mount=True).replace(
            '<link name="right_link"><inertial><mass value="1"/><inertia ixx="0.01" iyy="0.01" '
            'izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>',
            f'<link name="right_link">{BAD_TENSOR}</link>')
        assert BAD_TENSOR in text
        path, tip = tmp_path / "twoarms.urdf", "left_link"
        robot_file = {"urdf": path.name, "tip_link": tip}
    path.write_text(text)
    if robot_file:
        (tmp_path / "arm.yaml").write_text(yaml.safe_dump(robot_file))
    robot = load_robot(tmp_path / "arm.yaml" if robot_file else path)
    assert_agrees(compare(robot, pinocchio_reference(path, robot, tip), seed=9, n=10), where)


def test_impossible_inertia_of_a_lumped_finger_is_an_error(tmp_path):
    text = _with_gripper(GOOD).replace('<link name="finger_l"/>',
                                       f'<link name="finger_l">{BAD_TENSOR}</link>')
    path = tmp_path / "finger.urdf"
    path.write_text(text)
    with pytest.raises(ConfigError, match=r"<link name='finger_l'> <inertial><inertia>, ixx=0.01 "
                                          r"iyy=0.01 izz=0.5.*triangle inequality"):
        load_robot(path)


@pytest.mark.parametrize("kind", ["floating", "planar"])
def test_free_body_beside_the_arm_is_no_branch_of_it(tmp_path, kind):
    """A camera or a tracked object on a floating (planar) joint beside the arm (urdfdom's
    full robot): with no tip_link the root was a branch point and the file needed one; the
    arm is the only chain of arm joints, so it is the default (Pinocchio, the free joint
    locked)."""
    free = (f'<link name="thing"><inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" '
            f'izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial></link>'
            f'<link name="thing_mount"/>'
            f'<joint name="thing_mount_joint" type="fixed"><parent link="base"/>'
            f'<child link="thing_mount"/><origin xyz="1 0 0"/></joint>'
            f'<joint name="thing_joint" type="{kind}"><parent link="thing_mount"/>'
            f'<child link="thing"/></joint>')
    path = tmp_path / "free.urdf"
    path.write_text(GOOD.replace("</robot>", free + "</robot>"))
    robot = load_robot(path)
    assert robot.joint_names == ["j1", "j2"]
    assert_agrees(compare(robot, pinocchio_reference(path, robot, "l2"), seed=10, n=10), kind)
    two = tmp_path / "two.urdf"  # a second arm beside it is still a branch: tip_link needed
    two.write_text(GOOD.replace("</robot>", free.replace(f'type="{kind}"', 'type="revolute"')
                                .replace('</joint>', '<limit effort="1" velocity="1" lower="-1" '
                                         'upper="1"/></joint>') + "</robot>"))
    with pytest.raises(ConfigError, match=r"branch at link 'base'.*name tip_link"):
        load_robot(two)


@pytest.mark.parametrize("encoding", ["ISO-8859-1", "UTF-8-BOM", "UTF-16"])
def test_urdf_in_the_encoding_its_declaration_names(tmp_path, encoding):
    """XML says which encoding a file is in: a Latin-1 file with accented comments (a European
    maker's export) failed with 'cannot read URDF (UnicodeDecodeError ...)'. The model is
    Pinocchio's of the same robot written in UTF-8."""
    plain = tmp_path / "plain.urdf"
    plain.write_text(GOOD)
    body = GOOD.replace('<?xml version="1.0"?>\n', "").replace(
        "<robot", "<!-- Gelenk für Achse 1, Länge in Metern -->\n<robot", 1)
    path = tmp_path / "encoded.urdf"
    if encoding == "UTF-8-BOM":
        path.write_bytes(b"\xef\xbb\xbf" + ('<?xml version="1.0"?>\n' + body).encode())
    else:
        path.write_bytes((f'<?xml version="1.0" encoding="{encoding}"?>\n' + body)
                         .encode(encoding.lower()))
    assert "für".encode() not in path.read_bytes()[3:] or encoding == "UTF-8-BOM"
    robot = load_robot(path)
    assert_agrees(compare(robot, pinocchio_reference(plain, robot, "l2"), seed=11, n=10),
                  encoding)


def test_latin1_urdf_without_its_declaration_says_so(tmp_path):
    path = tmp_path / "latin1.urdf"
    path.write_bytes(GOOD.replace("<robot", "<!-- Länge -->\n<robot", 1).encode("latin-1"))
    res = run_cli("model", path)
    lines = res.stderr.strip().splitlines()
    assert res.returncode == 2 and len(lines) == 1 and "Traceback" not in res.stderr, res.stderr
    assert lines[0].startswith(f"error: {path}: not well-formed XML")
    assert "not UTF-8, declare its encoding" in lines[0]


def test_converted_names_read_back_as_the_same_strings(tmp_path):
    """Joint names that YAML reads as numbers or booleans (0, 0x10, yes, null; a robot named
    on): convert wrote them bare and the converted file did not load (0x10 came back as 16);
    they are quoted now, and the names are the URDF's."""
    names = {"j1": "0", "j2": "0x10"}
    text = GOOD.replace('<robot name="two">', '<robot name="on">')
    for old, new in names.items():
        text = text.replace(f'name="{old}"', f'name="{new}"')
    text = text.replace('<link name="other"/>', '<link name="other"/><link name="tip">'
                        '<inertial><mass value="0.5"/><inertia ixx="0.01" iyy="0.01" izz="0.01" '
                        'ixy="0" ixz="0" iyz="0"/></inertial></link>'
                        '<joint name="yes" type="revolute"><parent link="l2"/><child link="tip"/>'
                        '<axis xyz="1 0 0"/><limit effort="5" velocity="1" lower="-1" upper="1"/>'
                        '</joint>')
    path = tmp_path / "names.urdf"
    path.write_text(text)
    out, _ = convert(path)
    conv = tmp_path / "names.yaml"
    conv.write_text(out)
    robot = load_robot(conv)
    assert robot.joint_names == ["0", "0x10", "yes"] and robot.name == "on"
    assert_agrees(compare(robot, pinocchio_reference(path, robot, "tip"), seed=12, n=10),
                  "converted odd names")
    from models.convert import _fmt

    for v in ("0", "0x10", "yes", "null", "1e3", "a b", "it's", 'say "hi"', "plain_name", "ü"):
        assert yaml.safe_load(f"k: {_fmt(v)}")["k"] == v
