"""The paper's printed closed forms (shared/paper/, section III) against our symbolic model.

Every reference below is typed in by hand from the paper, with C_i = cos q_i, S_i = sin q_i and
the paper's lengths converted from cm to m (a1..a5 = 30, 50, 30, 20, 20 cm) and its masses
m1..m6 = 200, 100, 30, 20, 10, 30 kg. Nothing is computed with the project's matrices except
the quantity under test.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from hypothesis import given, settings
from hypothesis import strategies as st

from models import load_robot, robot_from_dict, transition_matrix, transition_matrix_np
from tests.conftest import ROBOT_FILES, ROOT
from tests.tolerances import (
    ENERGY_FORMS_REL,
    KINETIC_FD_REL,
    PAPER_ENERGY_REL,
    PAPER_FORMULA_ABS,
)

PAPER_FILE = ROOT / "configs" / "robots" / "paper_6dof.yaml"

# The paper's data (section III), SI.
A1, A2, A3, A4, A5 = 0.30, 0.50, 0.30, 0.20, 0.20
M = (200.0, 100.0, 30.0, 20.0, 10.0, 30.0)  # m1..m6
G = 9.81
N_STATES = 200


def msum(i: int, j: int = 6) -> float:
    """sum_{k=i..j} m_k (1-based, as printed)."""
    return sum(M[i - 1 : j])


@pytest.fixture(scope="module")
def robot():
    return load_robot(PAPER_FILE)


@pytest.fixture(scope="module")
def states():
    """Random joint values well beyond one turn (the formulas hold for every q), q5 in metres."""
    rng = np.random.default_rng(20240601)
    q = rng.uniform(-2 * np.pi, 2 * np.pi, size=(N_STATES, 6))
    q[:, 4] = rng.uniform(-0.5, 0.8, size=N_STATES)
    return q


def _cs(q):
    c = np.cos(q)
    s = np.sin(q)
    return c, s


# ---------------------------------------------------------------------------------------------
# The printed matrices, typed in from the paper
# ---------------------------------------------------------------------------------------------
def paper_a01(q):
    (C1, _, _, _, _, _), (S1, _, _, _, _, _) = _cs(q)
    return np.array([[C1, -S1, 0, 0], [S1, C1, 0, 0], [0, 0, 1, A1], [0, 0, 0, 1]])


def paper_a02(q):
    (C1, C2, *_), (S1, S2, *_) = _cs(q)
    return np.array(
        [
            [C1, -C2 * S1, S1 * S2, 0],
            [S1, C1 * C2, -C1 * S2, 0],
            [0, S2, C2, A1 + A2],
            [0, 0, 0, 1],
        ]
    )


def paper_a03(q):
    (C1, C2, C3, *_), (S1, S2, S3, *_) = _cs(q)
    return np.array(
        [
            [C1, -C2 * C3 * S1 + S1 * S2 * S3, C3 * S1 * S2 + C2 * S1 * S3, A3 * S1 * S2],
            [S1, C1 * C2 * C3 - C1 * S2 * S3, -C1 * C3 * S2 - C1 * C2 * S3, -A3 * C1 * S2],
            [0, C3 * S2 + C2 * S3, C2 * C3 - S2 * S3, A1 + A2 + A3 * C2],
            [0, 0, 0, 1],
        ]
    )


def _a04_rotation(q):
    (C1, C2, C3, C4, *_), (S1, S2, S3, S4, *_) = _cs(q)
    return np.array(
        [
            [C1 * C4 + (-C2 * C3 * S1 + S1 * S2 * S3) * S4,
             C4 * (-C2 * C3 * S1 + S1 * S2 * S3) - C1 * S4,
             C3 * S1 * S2 + C2 * S1 * S3],
            [C4 * S1 + (C1 * C2 * C3 - C1 * S2 * S3) * S4,
             C4 * (C1 * C2 * C3 - C1 * S2 * S3) - S1 * S4,
             -C1 * C3 * S2 - C1 * C2 * S3],
            [(C3 * S2 + C2 * S3) * S4, C4 * (C3 * S2 + C2 * S3), C2 * C3 - S2 * S3],
        ]
    )


def _homogeneous(rot, pos):
    out = np.eye(4)
    out[:3, :3] = rot
    out[:3, 3] = pos
    return out


def paper_a04(q):
    (C1, C2, C3, *_), (S1, S2, S3, *_) = _cs(q)
    pos = [
        A3 * S1 * S2 + A4 * (C3 * S1 * S2 + C2 * S1 * S3),
        -A3 * C1 * S2 + A4 * (-C1 * C3 * S2 - C1 * C2 * S3),
        A1 + A2 + A3 * C2 + A4 * (C2 * C3 - S2 * S3),
    ]
    return _homogeneous(_a04_rotation(q), pos)


def paper_a05(q):
    (C1, C2, C3, *_), (S1, S2, S3, *_) = _cs(q)
    q5 = q[4]
    pos = [
        A3 * S1 * S2 + A4 * (C3 * S1 * S2 + C2 * S1 * S3) + q5 * (C3 * S1 * S2 + C2 * S1 * S3),
        -A3 * C1 * S2 + A4 * (-C1 * C3 * S2 - C1 * C2 * S3)
        + q5 * (-C1 * C3 * S2 - C1 * C2 * S3),
        A1 + A2 + A3 * C2 + A4 * (C2 * C3 - S2 * S3) + q5 * (C2 * C3 - S2 * S3),
    ]
    return _homogeneous(_a04_rotation(q), pos)


def paper_x06_y06_z06(q):
    (C1, C2, C3, *_), (S1, S2, S3, *_) = _cs(q)
    q5 = q[4]
    x06 = (A3 * S1 * S2 + A4 * (C3 * S1 * S2 + C2 * S1 * S3) + A5 * (C3 * S1 * S2 + C2 * S1 * S3)
           + q5 * (C3 * S1 * S2 + C2 * S1 * S3))
    y06 = (-A3 * C1 * S2 + A4 * (-C1 * C3 * S2 - C1 * C2 * S3)
           + A5 * (-C1 * C3 * S2 - C1 * C2 * S3) + q5 * (-C1 * C3 * S2 - C1 * C2 * S3))
    z06 = (A1 + A2 + A3 * C2 + A4 * (C2 * C3 - S2 * S3) + A5 * (C2 * C3 - S2 * S3)
           + q5 * (C2 * C3 - S2 * S3))
    return np.array([x06, y06, z06])


def paper_gripper_simplified(q):
    """The paper's simplified gripper form (section III, law of uniformly variable motion)."""
    q1, q2, q3, _, q5, _ = q
    arm = np.sin(q2) * A3 + np.sin(q2 + q3) * (A4 + A5 + q5)
    return np.array([np.sin(q1) * arm, -np.cos(q1) * arm,
                     A1 + A2 + np.cos(q2) * A3 + np.cos(q2 + q3) * (A4 + A5 + q5)])


def paper_a06(q):
    (C1, C2, C3, C4, _, C6), (S1, S2, S3, S4, _, S6) = _cs(q)
    col1 = [C1 * C4 + (-C2 * C3 * S1 + S1 * S2 * S3) * S4,
            C4 * S1 + (C1 * C2 * C3 - C1 * S2 * S3) * S4,
            (C3 * S2 + C2 * S3) * S4]
    col2 = [C6 * (C4 * (-C2 * C3 * S1 + S1 * S2 * S3) - C1 * S4) + (C3 * S1 * S2 + C2 * S1 * S3) * S6,
            C6 * (C4 * (C1 * C2 * C3 - C1 * S2 * S3) - S1 * S4)
            + (-C1 * C3 * S2 - C1 * C2 * S3) * S6,
            C4 * C6 * (C3 * S2 + C2 * S3) + (C2 * C3 - S2 * S3) * S6]
    col3 = [C6 * (C3 * S1 * S2 + C2 * S1 * S3) - (C4 * (-C2 * C3 * S1 + S1 * S2 * S3) - C1 * S4) * S6,
            C6 * (-C1 * C3 * S2 - C1 * C2 * S3) - (C4 * (C1 * C2 * C3 - C1 * S2 * S3) - S1 * S4) * S6,
            C6 * (C2 * C3 - S2 * S3) - C4 * (C3 * S2 + C2 * S3) * S6]
    return _homogeneous(np.array([col1, col2, col3]).T, paper_x06_y06_z06(q))


PRINTED_FRAMES = [paper_a01, paper_a02, paper_a03, paper_a04, paper_a05, paper_a06]


# ---------------------------------------------------------------------------------------------
# The robot file is the paper's robot
# ---------------------------------------------------------------------------------------------
def test_robot_file_holds_the_paper_data():
    """Joint types, lengths (cm -> m) and masses of the file are the paper's (read with yaml)."""
    data = yaml.safe_load(PAPER_FILE.read_text())
    joints = data["joints"]
    assert [j["type"] for j in joints] == [
        "revolute_z", "revolute_x", "revolute_x", "revolute_z", "prismatic_z", "revolute_x"]
    assert [j.get("a", 0.0) for j in joints] == [A1, A2, A3, A4, 0.0, A5]
    assert all(j.get(k, 0.0) == 0.0 for j in joints for k in ("alpha", "beta", "b"))
    assert [j["link"]["mass"] for j in joints] == list(M)
    assert all(j["link"].get("com", [0, 0, 0]) == [0, 0, 0] for j in joints)
    assert data["gravity"] == [0.0, 0.0, -G]
    assert data["tool"]["offset"] == [0.0, 0.0, 0.0]


# ---------------------------------------------------------------------------------------------
# The transition matrix
# ---------------------------------------------------------------------------------------------
def _tz(a):
    t = np.eye(4)
    t[2, 3] = a
    return t


def _tx(b):
    t = np.eye(4)
    t[0, 3] = b
    return t


def _rz(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[c, -s, 0, 0], [s, c, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1.0]])


def _rx(t):
    c, s = np.cos(t), np.sin(t)
    return np.array([[1, 0, 0, 0], [0, c, -s, 0], [0, s, c, 0], [0, 0, 0, 1.0]])


def paper_transition(alpha, beta, a, b):
    """A_{i,i+1} exactly as printed in section II."""
    ca_, sa, cb, sb = np.cos(alpha), np.sin(alpha), np.cos(beta), np.sin(beta)
    return np.array([
        [ca_, -cb * sa, sa * sb, b * ca_],
        [sa, ca_ * cb, -ca_ * sb, b * sa],
        [0, sb, cb, a],
        [0, 0, 0, 1],
    ])


angles = st.floats(-20.0, 20.0, allow_nan=False)
lengths = st.floats(-5.0, 5.0, allow_nan=False)


@settings(max_examples=200, deadline=None, database=None)
@given(alpha=angles, beta=angles, a=lengths, b=lengths)
def test_transition_matrix_equals_printed_form_and_product(alpha, beta, a, b):
    """A(alpha, beta, a, b) = printed matrix = Tz(a) Rz(alpha) Tx(b) Rx(beta), numpy and casadi."""
    product = _tz(a) @ _rz(alpha) @ _tx(b) @ _rx(beta)
    printed = paper_transition(alpha, beta, a, b)
    np.testing.assert_allclose(printed, product, rtol=0, atol=PAPER_FORMULA_ABS)
    np.testing.assert_allclose(transition_matrix_np(alpha, beta, a, b), printed,
                               rtol=0, atol=PAPER_FORMULA_ABS)
    casadi_value = np.array(transition_matrix(alpha, beta, a, b), dtype=float)
    np.testing.assert_allclose(casadi_value, printed, rtol=0, atol=PAPER_FORMULA_ABS)


def test_transition_matrix_is_rigid_and_composes_as_rows_of_the_paper():
    """R_i = A R_{i+1}: a point at the child origin lands at (b cos a, b sin a, a)."""
    rng = np.random.default_rng(3)
    for alpha, beta, a, b in rng.uniform(-4, 4, size=(50, 4)):
        m = transition_matrix_np(alpha, beta, a, b)
        rot = m[:3, :3]
        np.testing.assert_allclose(rot @ rot.T, np.eye(3), atol=1e-14)
        assert np.linalg.det(rot) == pytest.approx(1.0, abs=1e-14)
        np.testing.assert_allclose(m @ [0, 0, 0, 1], [b * np.cos(alpha), b * np.sin(alpha), a, 1],
                                   atol=1e-14)


# ---------------------------------------------------------------------------------------------
# Frames and gripper of the 6-DOF arm
# ---------------------------------------------------------------------------------------------
@pytest.mark.parametrize("index", range(6), ids=[f"A0{i + 1}" for i in range(6)])
def test_frames_equal_printed_matrices(robot, states, index):
    frames = robot.functions["frames"]
    printed = PRINTED_FRAMES[index]
    worst = 0.0
    for q in states:
        ours = np.array(frames(q)[index], dtype=float)
        worst = max(worst, float(np.max(np.abs(ours - printed(q)))))
    assert worst <= PAPER_FORMULA_ABS, f"A0{index + 1}: max abs error {worst:.3e}"


def test_tool_position_equals_printed_x06_y06_z06(robot, states):
    ours = robot.tool_position(states)  # batch (N, 3)
    ref = np.array([paper_x06_y06_z06(q) for q in states])
    simplified = np.array([paper_gripper_simplified(q) for q in states])
    assert ours.shape == (N_STATES, 3)
    assert np.max(np.abs(ours - ref)) <= PAPER_FORMULA_ABS
    assert np.max(np.abs(ours - simplified)) <= PAPER_FORMULA_ABS
    # single-state call and the 4x4 pose agree with the same printed numbers
    for q in states[:20]:
        np.testing.assert_allclose(robot.tool_position(q), paper_x06_y06_z06(q),
                                   rtol=0, atol=PAPER_FORMULA_ABS)
        np.testing.assert_allclose(robot.forward_kinematics(q), paper_a06(q),
                                   rtol=0, atol=PAPER_FORMULA_ABS)


# ---------------------------------------------------------------------------------------------
# Potential energy
# ---------------------------------------------------------------------------------------------
def _lever(q5):
    """X = a5 m6 + a4 sum_{4..6} m + q5 sum_{5..6} m (mass moment along frame 3's z axis)."""
    return A5 * M[5] + A4 * msum(4) + q5 * msum(5)


def corrected_potential(q, g=G):
    """P = g sum m_i z_i, masses at the frame origins (O1: a1, O2: +a2, O3: +a3 C2, O4: +a4 C23,
    O5: +q5 C23, O6: +a5 C23, C23 = C2 C3 - S2 S3)."""
    _, q2, q3, _, q5, _ = q
    c2, c3, s2, s3 = np.cos(q2), np.cos(q3), np.sin(q2), np.sin(q3)
    return g * (A1 * msum(1) + A2 * msum(2) + A3 * c2 * msum(3) + (c2 * c3 - s2 * s3) * _lever(q5))


def printed_potential_literal(q, g=G):
    """The paper's P exactly as the brackets are printed: the S2 S3 term stands outside g(...)."""
    _, q2, q3, _, q5, _ = q
    c2, c3, s2, s3 = np.cos(q2), np.cos(q3), np.sin(q2), np.sin(q3)
    x = _lever(q5)
    return g * (A2 * msum(2) + A1 * msum(1) + c2 * (A3 * msum(3) + c3 * x)) - x * s2 * s3


def corrected_gravity_torque(q, g=G):
    """dP/dq of ``corrected_potential`` by hand."""
    _, q2, q3, _, q5, _ = q
    s2, s23, c23 = np.sin(q2), np.sin(q2 + q3), np.cos(q2 + q3)
    x = _lever(q5)
    return g * np.array([0.0, -A3 * s2 * msum(3) - s23 * x, -s23 * x, 0.0, c23 * msum(5), 0.0])


def _energy_scale():
    return G * msum(1) * (A1 + A2 + A3 + A4 + A5 + 1.0)


def test_potential_energy_equals_corrected_paper_formula(robot, states):
    energy = robot.functions["energy"]
    worst = 0.0
    for q in states:
        _, p = energy(q, np.zeros(6))
        worst = max(worst, abs(float(p) - corrected_potential(q)))
    assert worst <= PAPER_ENERGY_REL * _energy_scale(), f"max abs error {worst:.3e} J"


def test_gravity_torque_is_gradient_of_corrected_paper_potential(robot, states):
    ours = robot.gravity_torque(states)
    ref = np.array([corrected_gravity_torque(q) for q in states])
    assert np.max(np.abs(ours - ref)) <= PAPER_ENERGY_REL * _energy_scale()


def test_printed_potential_as_literally_parsed_is_not_physical(robot, states):
    """The printed P, read with its brackets as printed, puts -(a5 m6 + a4 sum m + q5 sum m) S2 S3
    outside the factor g. A gravitational potential must be proportional to g (it vanishes
    without gravity and doubles with double gravity); the literal reading is not, and differs from
    P = g sum m_i z_i by exactly (g - 1) X S2 S3, so it is right only in units where g = 1. The
    physically right reading moves that term inside g(...) as part of C2 C3 X - S2 S3 X = C23 X,
    which is what the model computes (tested above)."""
    energy = robot.functions["energy"]
    diffs = []
    for q in states:
        _, p = energy(q, np.zeros(6))
        literal = printed_potential_literal(q)
        _, q2, q3, _, q5, _ = q
        expected_gap = (G - 1.0) * _lever(q5) * np.sin(q2) * np.sin(q3)
        assert literal - float(p) == pytest.approx(expected_gap, abs=1e-9)
        diffs.append(abs(literal - float(p)))
    assert max(diffs) > 10.0  # J: the literal reading is far off, not a rounding matter
    # g-proportionality: the literal reading does not vanish without gravity, ours does
    q = states[0]
    assert abs(printed_potential_literal(q, g=0.0)) > 1.0
    assert corrected_potential(q, g=0.0) == 0.0
    data = yaml.safe_load(PAPER_FILE.read_text())
    data["gravity"] = [0.0, 0.0, 0.0]
    weightless = robot_from_dict(data, "paper-without-gravity")
    for q in states[:20]:
        assert float(weightless.functions["energy"](q, np.zeros(6))[1]) == pytest.approx(0.0, abs=1e-12)
    data["gravity"] = [0.0, 0.0, -2 * G]
    heavy = robot_from_dict(data, "paper-double-gravity")
    for q in states[:20]:
        p1 = float(energy(q, np.zeros(6))[1])
        p2 = float(heavy.functions["energy"](q, np.zeros(6))[1])
        assert p2 == pytest.approx(2 * p1, rel=1e-13, abs=1e-9)
        assert printed_potential_literal(q, g=2 * G) != pytest.approx(
            2 * printed_potential_literal(q), rel=1e-6)


# ---------------------------------------------------------------------------------------------
# Kinetic energy
# ---------------------------------------------------------------------------------------------
def _pseudo_inertia_from_yaml(link):
    """The paper's H_i = [[int r r^T dm, m c], [m c^T, m]] in the link frame, from the file's
    mass, COM and inertia tensor about the COM (int r' r'^T dm = tr(I_c)/2 E - I_c)."""
    m = float(link["mass"])
    c = np.array(link.get("com", [0.0, 0.0, 0.0]), dtype=float)
    ixx, iyy, izz, ixy, ixz, iyz = link.get("inertia", [0.0] * 6)
    ic = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]], dtype=float)
    second_moment = 0.5 * np.trace(ic) * np.eye(3) - ic + m * np.outer(c, c)
    h = np.zeros((4, 4))
    h[:3, :3] = second_moment
    h[:3, 3] = h[3, :3] = m * c
    h[3, 3] = m
    return h


def _frame_rates(frames, q, qd, step=1e-3):
    """dA_0i/dt along q(t) = q + t qd by a 4th-order central difference, as numpy arrays."""
    def at(t):
        return [np.array(a, dtype=float) for a in frames(q + t * qd)]

    fp2, fp1, fm1, fm2 = at(2 * step), at(step), at(-step), at(-2 * step)
    return [(-a + 8 * b - 8 * c + d) / (12 * step) for a, b, c, d in zip(fp2, fp1, fm1, fm2)]


@pytest.mark.parametrize("path", ROBOT_FILES, ids=lambda p: p.stem)
def test_kinetic_energy_trace_form_and_mass_matrix(path):
    """T = 1/2 sum tr(dA_i H_i dA_i^T) (+ 1/2 armature qd^2) = 1/2 qd^T M qd."""
    data = yaml.safe_load(path.read_text())
    robot = load_robot(path)
    hs = [_pseudo_inertia_from_yaml(j["link"]) for j in data["joints"]]
    armature = np.array([float(j.get("armature", 0.0)) for j in data["joints"]])
    rng = np.random.default_rng(11)
    q = robot.random_configurations(100, rng)
    qd = rng.normal(size=q.shape) * robot.limits.velocity
    masses = robot.mass_matrix(q)
    energy, frames = robot.functions["energy"], robot.functions["frames"]
    worst_trace, worst_mass = 0.0, 0.0
    for k in range(len(q)):
        t_ours = float(energy(q[k], qd[k])[0])
        rates = _frame_rates(frames, q[k], qd[k])
        t_ref = 0.5 * sum(np.trace(ad @ h @ ad.T) for ad, h in zip(rates, hs))
        t_ref += 0.5 * float(armature @ qd[k] ** 2)
        t_mass = 0.5 * qd[k] @ masses[k] @ qd[k]
        worst_trace = max(worst_trace, abs(t_ours - t_ref) / t_ref)
        worst_mass = max(worst_mass, abs(t_ours - t_mass) / t_mass)
    assert worst_trace <= KINETIC_FD_REL, f"trace form: rel error {worst_trace:.3e}"
    assert worst_mass <= ENERGY_FORMS_REL, f"mass matrix form: rel error {worst_mass:.3e}"
