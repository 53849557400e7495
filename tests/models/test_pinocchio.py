"""Our kinematics and dynamics against Pinocchio (RNEA, CRBA, ABA, frame placements).

The Pinocchio model is built here, in the test, from the parsed YAML (or the random robot's
dict); none of the project's matrices or functions is used to build it. Mapping of the paper's
A = Tz(a) Rz(alpha) Tx(b) Rx(beta), one parameter driven by q:

* revolute_z:  A = Rz(q) F,  F = Tz(a) Rz(alpha0) Tx(b) Rx(beta)   (Tz and Rz commute)
               -> JointModelRZ at the previous body frame; the link frame is F after the joint
* revolute_x:  A = F Rx(q),  F = Tz(a) Rz(alpha) Tx(b) Rx(beta0)
               -> joint placement F, JointModelRX; the link frame is the joint frame
* prismatic_z: A = Tz(q) F   -> JointModelPZ, then F
* prismatic_x: A = Tz(a) Rz(alpha) Tx(b0) Tx(q) Rx(beta)
               -> placement Tz(a) Rz(alpha) Tx(b0), JointModelPX, then Rx(beta)

A joint's ``origin: {xyz, rpy}`` is one more fixed placement before all of the above (URDF
convention, Pinocchio's own ``rpyToMatrix``); the tool frame is Trans(offset) Rot(rpy).

The link inertia (mass, COM, tensor about the COM in the link frame) is attached through the
fixed transform from the Pinocchio joint frame to the link frame; armature goes into
``model.armature``; gravity and the tool offset come from the file.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin  # a dev dependency: a missing Pinocchio must fail, not skip
import pytest
import yaml

from models import load_robot, robot_from_dict
from tests.conftest import ROBOT_FILES
from tests.tolerances import (
    LAGRANGE_VS_RNEA_REL,
    PINOCCHIO_FLOOR,
    PINOCCHIO_REL,
)

N_STATES = 200
RANDOM_SEEDS = list(range(12))
JOINT_TYPES = ("revolute_z", "revolute_x", "prismatic_z", "prismatic_x")


# ---------------------------------------------------------------------------------------------
# Pinocchio reference model
# ---------------------------------------------------------------------------------------------
def _tz(a):
    return pin.SE3(np.eye(3), np.array([0.0, 0.0, a]))


def _tx(b):
    return pin.SE3(np.eye(3), np.array([b, 0.0, 0.0]))


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return pin.SE3(np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]), np.zeros(3))


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return pin.SE3(np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]), np.zeros(3))


@dataclass
class PinRef:
    model: object
    data: object
    tool: int  # frame id of the gripper point

    def rnea(self, q, qd, qdd):
        return pin.rnea(self.model, self.data, q, qd, qdd).copy()

    def crba(self, q):
        m = pin.crba(self.model, self.data, q).copy()
        return np.triu(m) + np.triu(m, 1).T  # Pinocchio fills the upper triangle

    def aba(self, q, qd, tau):
        return pin.aba(self.model, self.data, q, qd, tau).copy()

    def gravity(self, q):
        return pin.computeGeneralizedGravity(self.model, self.data, q).copy()

    def nle(self, q, qd):
        return pin.nonLinearEffects(self.model, self.data, q, qd).copy()

    def tool_pose(self, q):
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[self.tool].homogeneous.copy()

    def tool_jacobian(self, q):
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        jac = pin.getFrameJacobian(self.model, self.data, self.tool,
                                   pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return jac[:3].copy()

    def tool_acceleration(self, q, qd, qdd):
        pin.forwardKinematics(self.model, self.data, q, qd, qdd)
        pin.updateFramePlacements(self.model, self.data)
        acc = pin.getFrameClassicalAcceleration(self.model, self.data, self.tool,
                                                pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)
        return acc.linear.copy()


def pinocchio_from_dict(data: dict) -> PinRef:
    """Build the chain of a robot file's mapping in Pinocchio (see the module docstring)."""
    model = pin.Model()
    model.gravity = pin.Motion(np.array(data.get("gravity", [0.0, 0.0, -9.81]), dtype=float),
                               np.zeros(3))
    parent = 0
    parent_to_link = pin.SE3.Identity()  # previous Pinocchio joint frame -> previous link frame
    for jd in data["joints"]:
        alpha, beta, a, b = (float(jd.get(k, 0.0)) for k in ("alpha", "beta", "a", "b"))
        kind = jd["type"]
        if kind == "revolute_z":
            before, joint, after = pin.SE3.Identity(), pin.JointModelRZ(), \
                _tz(a) * _rz(alpha) * _tx(b) * _rx(beta)
        elif kind == "revolute_x":
            before, joint, after = _tz(a) * _rz(alpha) * _tx(b) * _rx(beta), pin.JointModelRX(), \
                pin.SE3.Identity()
        elif kind == "prismatic_z":
            before, joint, after = pin.SE3.Identity(), pin.JointModelPZ(), \
                _tz(a) * _rz(alpha) * _tx(b) * _rx(beta)
        elif kind == "prismatic_x":
            before, joint, after = _tz(a) * _rz(alpha) * _tx(b), pin.JointModelPX(), _rx(beta)
        else:
            raise AssertionError(f"test does not know joint type {kind!r}")
        org = jd.get("origin") or {}
        origin = pin.SE3(pin.rpy.rpyToMatrix(np.array(org.get("rpy", [0.0] * 3), dtype=float)),
                         np.array(org.get("xyz", [0.0] * 3), dtype=float))
        jid = model.addJoint(parent, joint, parent_to_link * origin * before, str(jd["name"]))
        link = jd["link"]
        ixx, iyy, izz, ixy, ixz, iyz = (float(v) for v in link.get("inertia", [0.0] * 6))
        tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        inertia = pin.Inertia(float(link["mass"]),
                              np.array(link.get("com", [0.0, 0.0, 0.0]), dtype=float), tensor)
        model.appendBodyToJoint(jid, after.act(inertia), pin.SE3.Identity())
        model.armature[model.joints[jid].idx_v] = float(jd.get("armature", 0.0))
        parent, parent_to_link = jid, after
    offset = np.array((data.get("tool") or {}).get("offset", [0.0, 0.0, 0.0]), dtype=float)
    rpy = np.array((data.get("tool") or {}).get("rpy", [0.0, 0.0, 0.0]), dtype=float)
    tool = model.addFrame(pin.Frame("tool", parent, 0,
                                    parent_to_link * pin.SE3(pin.rpy.rpyToMatrix(rpy), offset),
                                    pin.FrameType.OP_FRAME))
    return PinRef(model, model.createData(), tool)


# ---------------------------------------------------------------------------------------------
# Random robots
# ---------------------------------------------------------------------------------------------
def random_rotation(rng) -> np.ndarray:
    qm, r = np.linalg.qr(rng.normal(size=(3, 3)))
    qm = qm @ np.diag(np.sign(np.diag(r)))
    if np.linalg.det(qm) < 0:
        qm[:, 0] *= -1
    return qm


def random_inertia(rng) -> list[float]:
    """R diag(p) R^T with principal moments p obeying the triangle inequality."""
    while True:
        p = rng.uniform(0.005, 1.5, 3)
        if 2 * p.max() <= p.sum():
            break
    rot = random_rotation(rng)
    t = rot @ np.diag(p) @ rot.T
    return [float(v) for v in (t[0, 0], t[1, 1], t[2, 2], t[0, 1], t[0, 2], t[1, 2])]


def random_robot_dict(seed: int, origins: bool = False) -> dict:
    """A robot file mapping with every joint type, nonzero offsets, COMs, armature, tool, gravity;
    with ``origins`` also a random origin (xyz, rpy) per joint and a tool rpy."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(4, 8))
    types = list(JOINT_TYPES) + [str(t) for t in rng.choice(JOINT_TYPES, n - 4)]
    rng.shuffle(types)
    joints = []
    for i, kind in enumerate(types):
        revolute = kind.startswith("revolute")

        def nonzero(lo, hi):
            return float(rng.choice([-1, 1]) * rng.uniform(lo, hi))

        joints.append({
            "name": f"j{i}",
            "type": kind,
            "alpha": nonzero(0.1, np.pi),
            "beta": nonzero(0.1, np.pi),
            "a": nonzero(0.02, 0.5),
            "b": nonzero(0.02, 0.5),
            "armature": float(rng.uniform(0.0, 0.5)),
            "limits": {"position": [-3.0, 3.0] if revolute else [-0.4, 0.4],
                       "velocity": 2.0 if revolute else 0.5, "effort": 100.0},
            "link": {"mass": float(rng.uniform(0.5, 20.0)),
                     "com": rng.uniform(-0.3, 0.3, 3).tolist(),
                     "inertia": random_inertia(rng)},
        })
    gravity = rng.normal(size=3)
    gravity *= rng.uniform(1.0, 20.0) / np.linalg.norm(gravity)
    out = {"name": f"random-{seed}", "gravity": gravity.tolist(), "joints": joints,
           "tool": {"offset": rng.uniform(-0.3, 0.3, 3).tolist()}}
    if origins:
        for jd in joints:
            jd["origin"] = {"xyz": rng.uniform(-0.3, 0.3, 3).tolist(),
                            "rpy": rng.uniform(-np.pi, np.pi, 3).tolist()}
        out["tool"]["rpy"] = rng.uniform(-np.pi, np.pi, 3).tolist()
    return out


# ---------------------------------------------------------------------------------------------
# Fixtures and helpers
# ---------------------------------------------------------------------------------------------
def rel_err(ours, ref) -> float:
    ours, ref = np.asarray(ours, dtype=float), np.asarray(ref, dtype=float)
    return float(np.linalg.norm(ours - ref) / max(np.linalg.norm(ref), PINOCCHIO_FLOOR))


@dataclass
class Case:
    robot: object
    ref: PinRef
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    tau: np.ndarray


def make_case(robot, data, seed) -> Case:
    rng = np.random.default_rng(1000 + seed)
    q = robot.random_configurations(N_STATES, rng)
    qd = rng.uniform(-1, 1, q.shape) * robot.limits.velocity
    qdd = rng.normal(size=q.shape) * np.where(robot.is_revolute, 5.0, 1.0)
    tau = rng.uniform(-1, 1, q.shape) * robot.limits.effort
    return Case(robot, pinocchio_from_dict(data), q, qd, qdd, tau)


ORIGIN_SEEDS = [100, 101, 102, 103]  # random robots whose joints carry origins and a tool rpy
CASES = [("file", p) for p in ROBOT_FILES] + [("random", s) for s in RANDOM_SEEDS] + \
    [("origin", s) for s in ORIGIN_SEEDS]


@pytest.fixture(scope="module", params=CASES,
                ids=lambda c: c[1].stem if c[0] == "file" else f"{c[0]}-seed{c[1]}")
def case(request):
    """One robot (a robot file, or a random robot) with its Pinocchio twin and random states."""
    kind, what = request.param
    if kind == "file":
        data = yaml.safe_load(what.read_text())
        return make_case(load_robot(what), data, 0)
    data = random_robot_dict(what, origins=kind == "origin")
    return make_case(robot_from_dict(data, "random"), data, what)


def worst(pairs) -> float:
    return max(rel_err(a, b) for a, b in pairs)


# ---------------------------------------------------------------------------------------------
# The comparisons (every robot file and every random robot)
# ---------------------------------------------------------------------------------------------
def test_random_robots_cover_every_joint_type_and_offset():
    for seed in RANDOM_SEEDS:
        data = random_robot_dict(seed)
        assert {j["type"] for j in data["joints"]} == set(JOINT_TYPES), seed
        assert all(abs(j[k]) > 0.01 for j in data["joints"] for k in ("alpha", "beta", "a", "b"))


def test_inverse_dynamics_vs_rnea(case):
    ours = case.robot.inverse_dynamics(case.q, case.qd, case.qdd)
    err = worst((ours[k], case.ref.rnea(case.q[k], case.qd[k], case.qdd[k]))
                for k in range(N_STATES))
    assert err <= PINOCCHIO_REL, f"{case.robot.name}: RNEA rel error {err:.3e}"


def test_mass_matrix_vs_crba(case):
    ours = case.robot.mass_matrix(case.q)
    err = worst((ours[k], case.ref.crba(case.q[k])) for k in range(N_STATES))
    assert err <= PINOCCHIO_REL, f"{case.robot.name}: CRBA rel error {err:.3e}"


def test_tool_pose_vs_frame_placement(case):
    ours = case.robot.forward_kinematics(case.q)
    assert ours.shape == (N_STATES, 4, 4)
    err = worst((ours[k], case.ref.tool_pose(case.q[k])) for k in range(N_STATES))
    assert err <= PINOCCHIO_REL, f"{case.robot.name}: tool pose rel error {err:.3e}"
    pos = case.robot.tool_position(case.q)
    err = worst((pos[k], case.ref.tool_pose(case.q[k])[:3, 3]) for k in range(N_STATES))
    assert err <= PINOCCHIO_REL


def test_forward_dynamics_vs_aba(case):
    ours = case.robot.forward_dynamics(case.q, case.qd, case.tau)
    err = worst((ours[k], case.ref.aba(case.q[k], case.qd[k], case.tau[k]))
                for k in range(N_STATES))
    assert err <= PINOCCHIO_REL, f"{case.robot.name}: ABA rel error {err:.3e}"


def test_gravity_and_bias_vs_pinocchio(case):
    grav = case.robot.gravity_torque(case.q)
    err = worst((grav[k], case.ref.gravity(case.q[k])) for k in range(N_STATES))
    assert err <= PINOCCHIO_REL, f"gravity rel error {err:.3e}"
    bias = case.robot.functions["bias"]
    err = worst((np.array(bias(case.q[k], case.qd[k])).ravel(),
                 case.ref.nle(case.q[k], case.qd[k])) for k in range(N_STATES))
    assert err <= PINOCCHIO_REL, f"bias rel error {err:.3e}"


def test_tool_jacobian_and_acceleration_vs_pinocchio(case):
    fns = case.robot.functions
    n = 50
    err_j = worst((np.array(fns["tool_jacobian"](case.q[k])), case.ref.tool_jacobian(case.q[k]))
                  for k in range(n))
    err_a = worst((np.array(fns["tool_acceleration"](case.q[k], case.qd[k], case.qdd[k])).ravel(),
                   case.ref.tool_acceleration(case.q[k], case.qd[k], case.qdd[k]))
                  for k in range(n))
    assert err_j <= PINOCCHIO_REL, f"jacobian rel error {err_j:.3e}"
    assert err_a <= PINOCCHIO_REL, f"tool acceleration rel error {err_a:.3e}"


def test_lagrange_reference_vs_rnea(case):
    """The paper's matrix-Lagrange form (inputs q, qd, qdd) against Pinocchio's RNEA."""
    lagrange = case.robot.functions["inverse_dynamics_lagrange"]
    assert lagrange.name_in() == ["q", "qd", "qdd"]
    n = 60
    err = worst((np.array(lagrange(case.q[k], case.qd[k], case.qdd[k])).ravel(),
                 case.ref.rnea(case.q[k], case.qd[k], case.qdd[k])) for k in range(n))
    assert err <= max(PINOCCHIO_REL, LAGRANGE_VS_RNEA_REL), f"Lagrange rel error {err:.3e}"


# ---------------------------------------------------------------------------------------------
# The comparison discriminates
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("perturb", [
    "mass", "com", "inertia_product", "armature", "gravity", "tool", "beta", "b",
    "origin_xyz", "origin_rpy", "tool_rpy",
])
def test_comparison_detects_a_wrong_parameter(perturb):
    """A Pinocchio model of a slightly different robot must fail the tolerance by far: the
    reference builder is sensitive to every parameter it maps."""
    data = random_robot_dict(3, origins=True)
    robot = robot_from_dict(data, "random")
    other = yaml.safe_load(yaml.safe_dump(data))
    j = other["joints"][2]
    if perturb == "mass":
        j["link"]["mass"] *= 1.01
    elif perturb == "com":
        j["link"]["com"][1] += 0.01
    elif perturb == "inertia_product":
        j["link"]["inertia"][3] += 0.01
    elif perturb == "armature":
        j["armature"] += 0.01
    elif perturb == "gravity":
        other["gravity"][0] += 0.01
    elif perturb == "tool":
        other["tool"]["offset"][2] += 0.01
    elif perturb == "beta":
        j["beta"] += 0.01
    elif perturb == "b":
        j["b"] += 0.01
    elif perturb == "origin_xyz":
        j["origin"]["xyz"][1] += 0.01
    elif perturb == "origin_rpy":
        j["origin"]["rpy"][0] += 0.01
    elif perturb == "tool_rpy":
        other["tool"]["rpy"][2] += 0.01
    c = make_case(robot, other, 5)
    n = 20
    errs = [worst((c.robot.inverse_dynamics(c.q[k], c.qd[k], c.qdd[k]),
                   c.ref.rnea(c.q[k], c.qd[k], c.qdd[k])) for k in range(n))]
    pose = c.robot.forward_kinematics(c.q[:n])
    errs.append(worst((pose[k], c.ref.tool_pose(c.q[k])) for k in range(n)))
    assert max(errs) > 1e3 * PINOCCHIO_REL
