"""The paper reproduction (``cycleopt paper``), checked against independent references.

The reference dynamics here is written from scratch with numpy from the paper's printed frame
origins (the translation columns of A03..A06, equivalently x06, y06, z06) and point masses,
M = sum_k m_k J_k^T J_k + diag(armature), g = sum_k m_k g0 dz_k/dq, with the point Jacobians J_k by
complex-step differentiation. It uses none of the project's functions. Paper units: cm, kg, s.
"""

from __future__ import annotations

import csv

import numpy as np
import pytest

import ocp.app.paper as paper

# named tolerances of this file (paper units)
CLOSED_FORM_ABS = 1e-9        # rad: q4, q6 against the closed forms (CVODES at 1e-12, csv 12 digits)
QDD0_REL = 1e-9               # model forward dynamics at q0 against the numpy reference
QDD0_SIM_REL = 1e-5           # q'(h)/h of the integration (h = 1e-6 s) against the reference
ENERGY_REL = 1e-8             # drift of T + P - Q.(q - q0) relative to max T
MOMENTUM_REL = 2e-8           # joint-1 momentum against Q1 t, relative to max |Q1 t|
STRUCTURE_ABS = 1e-6          # structural zeros of rows 4, 6 (round-off at |bias| ~ 1e8)

# the paper's data, restated here (not imported) so that a typo in ocp.app.paper shows
A1, A2, A3, A4, A5 = 30.0, 50.0, 30.0, 20.0, 20.0
M_KG = np.array([200.0, 100.0, 30.0, 20.0, 10.0, 30.0])
G0 = 981.0
Q = np.array([100.0, 10.0, 10000.0, 0.1, 0.1, 0.01])
Q_INIT = np.array([0.0, 3.14, 4.71, 0.0, 0.0, 3.14])
J4 = 0.1 / (2 * 0.167)
J6 = 0.01 / (2 * 0.239)
ARMATURE = np.array([0.0, 0.0, 0.0, J4, 0.0, J6])

EXPECTED_FILES = ("table.md", "reproduction.md", "data.csv", "summary.json",
                  "fig3_rotation_angles.png", "fig4_arm_extension.png", "fig5_speeds.png",
                  "fig6_gripper_coordinates.png", "fig7_spatial_trajectory.png")


def origins(q) -> np.ndarray:
    """O1..O6 (6, 3) from the paper's printed A01..A06 (works for complex q)."""
    s1, c1, s2, c2 = np.sin(q[0]), np.cos(q[0]), np.sin(q[1]), np.cos(q[1])
    s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
    zero = 0.0 * q[0]
    o1 = np.array([zero, zero, A1 + zero])
    o2 = np.array([zero, zero, A1 + A2 + zero])
    o3 = np.array([A3 * s1 * s2, -A3 * c1 * s2, A1 + A2 + A3 * c2])
    z3 = np.array([s1 * s23, -c1 * s23, c23])          # third column of A03
    o4 = o3 + A4 * z3
    o5 = o3 + (A4 + q[4]) * z3
    o6 = o3 + (A4 + q[4] + A5) * z3
    return np.array([o1, o2, o3, o4, o5, o6])


def point_jacobians(q) -> np.ndarray:
    """d O_k / d q, shape (6 points, 3, 6 joints), by complex step (exact to round-off)."""
    h = 1e-30
    jac = np.zeros((6, 3, 6))
    for j in range(6):
        qc = np.asarray(q, dtype=complex).copy()
        qc[j] += 1j * h
        jac[:, :, j] = origins(qc).imag / h
    return jac


def reference_mass_and_gravity(q) -> tuple[np.ndarray, np.ndarray]:
    jac = point_jacobians(q)
    mass = np.einsum("k,kai,kaj->ij", M_KG, jac, jac) + np.diag(ARMATURE)
    grav = np.einsum("k,ki->i", M_KG * G0, jac[:, 2, :])     # dP/dq, P = sum m g z
    return mass, grav


def reference_energy(q, qd) -> tuple[float, float]:
    mass, _ = reference_mass_and_gravity(q)
    return 0.5 * qd @ mass @ qd, float(G0 * M_KG @ origins(q)[:, 2])


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    summary = paper.reproduce(out)
    with open(out / "data.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    return out, summary, rows[0], np.array(rows[1:], dtype=float)


def test_writes_all_files(run):
    out, summary, header, data = run
    for name in EXPECTED_FILES:
        assert (out / name).stat().st_size > 0, name
    for name in EXPECTED_FILES:
        if name.endswith(".png"):
            assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    assert not list(out.glob(".*tmp*")), "temporary files left behind"
    assert header == ["t", "q1", "q2", "q3", "q4", "q5", "q6",
                      "q1_dot", "q2_dot", "q3_dot", "q4_dot", "q5_dot", "q6_dot"]
    assert data[0, 0] == 0.0 and data[-1, 0] == pytest.approx(1.0)
    assert data.shape[0] >= 201 and np.all(np.diff(data[:, 0]) > 0)
    np.testing.assert_array_equal(data[0, 1:7], Q_INIT)
    np.testing.assert_array_equal(data[0, 7:], np.zeros(6))
    table = (out / "table.md").read_text()
    for t in ("0.00", "0.25", "0.50", "0.75", "1.00"):
        assert f"| {t} |" in table
    assert "8.3420" in table or "8.342" in table     # printed q5 at t = 1: 2.298-10.948+8.342
    text = (out / "reproduction.md").read_text()
    for phrase in ("consistency check", "initial values", "misprint", "factor 1/2"):
        assert phrase.lower() in text.lower(), phrase
    assert set(summary["figures"]) == {n for n in EXPECTED_FILES if n.endswith(".png")}


def test_q4_q6_equal_the_printed_closed_forms(run):
    """Rows 4 and 6 decouple in the full coupled nonlinear simulation (q4 = Q4 t^2 / (2 J4))."""
    _, summary, _, data = run
    t, q = data[:, 0], data[:, 1:7]
    np.testing.assert_allclose(q[:, 3], Q[3] / (2 * J4) * t**2, rtol=0, atol=CLOSED_FORM_ABS)
    np.testing.assert_allclose(q[:, 5], Q_INIT[5] + Q[5] / (2 * J6) * t**2, rtol=0,
                               atol=CLOSED_FORM_ABS)
    np.testing.assert_allclose(q[:, 3], 0.167 * t**2, atol=CLOSED_FORM_ABS)      # printed
    np.testing.assert_allclose(q[:, 5] - 3.14, 0.239 * t**2, atol=CLOSED_FORM_ABS)
    # ... while the other joints move a lot (the check is not vacuous)
    assert np.ptp(q[:, 2]) > 1.0 and np.ptp(q[:, 4]) > 100.0
    assert summary["closed_forms"]["max_abs_dev_q4"] < CLOSED_FORM_ABS
    assert summary["closed_forms"]["max_abs_dev_q6"] < CLOSED_FORM_ABS


def test_rows_4_6_structurally_decoupled():
    """M's rows 4, 6 off-diagonals, their Coriolis and gravity terms vanish for this model."""
    robot = paper.paper_robot()
    rng = np.random.default_rng(7)
    q = rng.uniform(-np.pi, np.pi, (50, 6))
    q[:, 4] = rng.uniform(-30, 300, 50)
    qd = rng.uniform(-3, 3, (50, 6))
    res = paper.decoupling_residuals(robot, q, qd)
    for row in ("q4", "q6"):
        assert res[row]["max_abs_M_offdiag"] < STRUCTURE_ABS
        assert res[row]["max_abs_coriolis"] < STRUCTURE_ABS
        assert res[row]["max_abs_gravity"] < STRUCTURE_ABS
    assert res["q4"]["M_diag_min"] == pytest.approx(J4)
    assert res["q6"]["M_diag_min"] == pytest.approx(J6)


def test_initial_acceleration_against_numpy_reference(run):
    """q''(0) = M(q0)^-1 (Q - g(q0)) with M, g from the paper's frame origins and point masses."""
    _, summary, _, _ = run
    mass, grav = reference_mass_and_gravity(Q_INIT)
    qdd_ref = np.linalg.solve(mass, Q - grav)
    assert abs(qdd_ref[2]) > 1.0          # the forearm falls: gravity dominates Q3
    np.testing.assert_allclose(summary["qdd0"], qdd_ref, rtol=QDD0_REL,
                               atol=QDD0_REL * np.max(np.abs(qdd_ref)))
    # and the integrated trajectory starts with that acceleration
    h = 1e-6
    _, qd = paper.simulate(paper.paper_robot(), np.array([0.0, h]))
    np.testing.assert_allclose(qd[1] / h, qdd_ref, rtol=QDD0_SIM_REL,
                               atol=QDD0_SIM_REL * np.max(np.abs(qdd_ref)))


def test_reference_matches_model_mass_matrix():
    """The numpy reference M and g equal the model's at random states (same physics)."""
    robot = paper.paper_robot()
    rng = np.random.default_rng(3)
    for _ in range(5):
        q = rng.uniform(-np.pi, np.pi, 6)
        q[4] = rng.uniform(-20, 200)
        mass, grav = reference_mass_and_gravity(q)
        scale = np.max(np.abs(mass))
        np.testing.assert_allclose(robot.mass_matrix(q), mass, rtol=0, atol=1e-11 * scale)
        np.testing.assert_allclose(robot.gravity_torque(q), grav, rtol=0,
                                   atol=1e-11 * np.max(np.abs(grav)))


def test_whole_trajectory_energy_and_joint1_momentum(run):
    """Every coupled row along the whole trajectory: T + P - Q.(q - q0) is constant, and the
    cyclic joint 1 has momentum (M q')_1 = Q1 t (reference M, T, P from numpy)."""
    _, _, _, data = run
    t, q, qd = data[:, 0], data[:, 1:7], data[:, 7:]
    idx = range(0, t.size, 5)
    kin, pot, mom = [], [], []
    for k in idx:
        tk, pk = reference_energy(q[k], qd[k])
        kin.append(tk)
        pot.append(pk)
        mass, _ = reference_mass_and_gravity(q[k])
        mom.append(mass[0] @ qd[k])
    kin, pot, mom = np.array(kin), np.array(pot), np.array(mom)
    balance = kin + pot - (q[list(idx)] - Q_INIT) @ Q
    assert np.max(np.abs(balance - balance[0])) < ENERGY_REL * np.max(kin)
    tt = t[list(idx)]
    assert np.max(np.abs(mom - Q[0] * tt)) < MOMENTUM_REL * Q[0] * tt.max()


def test_point_mass_matrix_is_singular_without_armature():
    robot = paper.paper_robot(armature=np.zeros(6))
    mass = robot.mass_matrix(Q_INIT)
    assert np.linalg.matrix_rank(mass) == 4
    assert np.all(mass[[3, 5], :] == 0.0)
