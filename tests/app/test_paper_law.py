"""The paper's closed-form gripper law (``ocp.app.paper_law``), against independent references.

The reference here is the paper's printed gripper coordinates x06, y06, z06 in numpy (cm) and a
Newton inverse kinematics on them (complex-step Jacobian, continuation from the start pose), so
"the IK" of these tests uses none of the project's functions. The printed q1, q2, q3 are
transcribed again from the paper below (not imported), and every number that the generated
report and table state is recomputed here and compared at its printed precision.
"""

from __future__ import annotations

import re

import numpy as np
import pytest
import yaml

from models import load_robot
import ocp.app.paper_law as paper_law

# the paper's data and our law, restated (not imported) so that a typo in ocp.paper_law shows
A1, A2, A3, A4, A5 = 30.0, 50.0, 30.0, 20.0, 20.0            # cm
Q_START = np.array([0.0, 3.14, 4.71, 0.0, 0.0, 3.14])
V0_CM = np.array([-20.0, 0.0, 0.0])                           # cm/s
W_CM = np.array([110.0, 30.0, 50.0])                          # cm/s^2
T_END = 1.0
N = 100
# q5 = t^2 Q5 / (i5^2 m5 + i6^2 m6) with i6^2 m6 = Q6 / 0.239 (the printed q6) and i5 = i6
Q5_COEF = 0.1 / ((10.0 + 30.0) * (0.01 / 0.239) / 30.0)      # cm/s^2
CLOSED_FORM_TOL = 1e-9        # rad, and m for positions (the brief's check)
IDENTITY_TOL = 1e-12          # the printed arguments against 2 cos(..) of the reference IK
ROBOT_FILE = "configs/robots/paper_6dof.yaml"


def gripper(q1, q2, q3, q5):
    """x06, y06, z06 [cm] as printed (q5 in cm); works on arrays and complex numbers."""
    reach = A3 * np.sin(q2) + (A4 + A5 + q5) * np.sin(q2 + q3)
    z = A1 + A2 + A3 * np.cos(q2) + (A4 + A5 + q5) * np.cos(q2 + q3)
    return np.array([np.sin(q1) * reach, -np.cos(q1) * reach, z])


def newton_ik(points, q5, seed):
    """q1, q2, q3 (N, 3) with gripper(q, q5) = points (N, 3) [cm], continuation from seed."""
    out, q = [], np.array(seed, dtype=float)
    for p, s5 in zip(points, q5):
        for _ in range(50):
            res = gripper(*q, s5) - p
            if np.max(np.abs(res)) < 1e-12:
                break
            jac = np.empty((3, 3))
            for j in range(3):
                qc = q.astype(complex)
                qc[j] += 1e-30j
                jac[:, j] = gripper(*qc, s5).imag / 1e-30
            q = q - np.linalg.solve(jac, res)
        out.append(q.copy())
    return np.array(out)


def law(t, p0):
    t = np.asarray(t)[:, None]
    return p0 + V0_CM * t + 0.5 * W_CM * t**2


def printed_q123(x, y, z, a6, pxy_is_length=False, a3_cubed=False, unit=1.0):
    """The paper's q1, q2, q3 transcribed from its text, NaN where not real; lengths in cm
    (``unit=0.01``: in m)."""
    a1, a2, a3 = A1 * unit, A2 * unit, A3 * unit
    with np.errstate(invalid="ignore", divide="ignore"):
        q1 = 0.5 * np.arccos(((y)**2 - (x)**2) / ((y)**2 + (x)**2))
        pza = z - a1 - a2
        pxy = np.sqrt(x**2 + y**2) if pxy_is_length else y**2 + x**2
        pxa = a3**2 * (pxy**2 + pza**2)
        sq = np.sqrt(-a3**2 * pxy**2 * (a3**4 + (-a6**2 + pxy**2 + pza**2)**2
                                        - 2 * a3**2 * (a6**2 + pxy**2 + pza**2)))
        lead = a3**3 if a3_cubed else a3**2
        arg2 = (lead * pza + a3 * pza * (-a6**2 + pxy**2 + pza**2)) / pxa - sq / pxa
        arg3 = (1 / (a3**2 * a6 * (pxy**2 + pza**2)**2)) * (
            a3**5 * (pxy**2 - pza**2)
            + a3 * a6**2 * (a6**2 - pxy**2 - pza**2) * (pxy**2 - pza**2)
            - a3**3 * (pxy**2 - pza**2) * (2 * a6**2 + pxy**2 + pza**2)
            + 2 * (a3**2 - a6**2) * pza * sq)
    return q1, arg2, arg3


@pytest.fixture(scope="module")
def ref():
    """Independent values of the law at N times: points, Newton IK, printed stages."""
    p0 = gripper(*Q_START[[0, 1, 2]], 0.0)
    t = np.linspace(0.0, T_END, N)
    q5 = Q5_COEF * t**2
    pts = law(t, p0)
    ik = newton_ik(pts, q5, Q_START[:3])
    x, y, z = pts.T
    a6 = A4 + A5 + q5
    stages = {}
    xp, yp, zp = (V0_CM[:, None] * t + W_CM[:, None] * t**2)          # the printed law
    for label, (xx, yy, zz), flags in (
            ("as printed", (xp, yp, zp), {}),
            ("+ start x0 and 1/2 w", (x, y, z), {}),
            ("+ P_xy = sqrt(x^2 + y^2)", (x, y, z), {"pxy_is_length": True}),
            ("+ a3^3 P_za", (x, y, z), {"pxy_is_length": True, "a3_cubed": True})):
        q1, arg2, arg3 = printed_q123(xx, yy, zz, a6, **flags)
        stages[label] = (np.stack([q1, np.arctan(arg2), -np.arctan(arg3)], axis=1), arg2, arg3)
    # the same with the a3^2 misprint in m instead of cm (q2 only)
    _, arg2_m, _ = printed_q123(x / 100, y / 100, z / 100, a6 / 100, pxy_is_length=True,
                                unit=0.01)
    stages["(+ P_xy fixed) in m, not cm"] = (
        np.stack([stages["+ P_xy = sqrt(x^2 + y^2)"][0][:, 0], np.arctan(arg2_m),
                  stages["+ P_xy = sqrt(x^2 + y^2)"][0][:, 2]], axis=1), arg2_m, None)
    return {"p0": p0, "t": t, "q5": q5, "points": pts, "ik": ik, "stages": stages}


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper_law")
    return out, paper_law.run(out)


def limits():
    with open(paper_law._repo_file(ROBOT_FILE)) as fh:
        joints = yaml.safe_load(fh)["joints"]
    return {k: np.array([j["limits"][k] for j in joints])
            for k in ("velocity", "acceleration", "effort")}


# ----- the closed form ------------------------------------------------------------------------
def test_corrected_closed_form_reproduces_the_law_and_the_ik(ref):
    """FK of the closed-form joints is the law; the joints are the Newton IK (same branch)."""
    t, pts, ik = ref["t"], ref["points"], ref["ik"]
    q = paper_law.closed_form(pts / 100, (A4 + A5 + ref["q5"]) / 100)
    fk = gripper(q[:, 0], q[:, 1], q[:, 2], ref["q5"]).T
    assert np.max(np.abs(fk - pts)) / 100 < CLOSED_FORM_TOL            # m
    np.testing.assert_allclose(q, ik, rtol=0, atol=CLOSED_FORM_TOL)
    np.testing.assert_allclose(ik[0], Q_START[:3], atol=1e-12)         # continuation from q0
    assert np.ptp(ik[:, 0]) > 0.9 and np.ptp(ik[:, 1]) > 0.4            # not a vacuous check
    assert t.size == N


def test_closed_form_solves_random_reachable_points():
    """Any configuration of the start pose's elbow: FK(closed_form(FK(q))) = FK(q) and q back."""
    rng = np.random.default_rng(5)
    q1 = rng.uniform(-3.0, 3.0, 300)
    q2 = rng.uniform(0.6, 5.7, 300)
    q3 = rng.uniform(3.3, 6.1, 300)           # the start pose's elbow (q3 = 4.71), sin q3 < 0
    q5 = rng.uniform(0.0, 30.0, 300)
    pts = gripper(q1, q2, q3, q5).T
    reach = A3 * np.sin(q2) + (A4 + A5 + q5) * np.sin(q2 + q3)
    keep = reach > 1.0                        # the branch rho >= 0 (q1 + pi otherwise)
    q = paper_law.closed_form(pts[keep] / 100, (A4 + A5 + q5[keep]) / 100)
    fk = gripper(q[:, 0], q[:, 1], q[:, 2], q5[keep]).T
    assert np.max(np.abs(fk - pts[keep])) < CLOSED_FORM_TOL * 100
    np.testing.assert_allclose(q, np.stack([q1, q2, q3], axis=1)[keep], atol=1e-8)
    assert keep.sum() > 100


def test_project_ik_agrees_with_the_reference(run, ref):
    """The IK the report compares with (models.kinematics, q4..q6 pinned) is the Newton IK."""
    _, law_run = run
    chk = law_run["summary"]["ik_check"]
    assert chk["ik_miss_m"] < 1e-12
    robot_q = paper_law.ik_along(
        load_robot(paper_law._repo_file(ROBOT_FILE)),
        ref["points"][::10] / 100,
        np.stack([0.167 * ref["t"][::10]**2, ref["q5"][::10] / 100,
                  3.14 + 0.239 * ref["t"][::10]**2], axis=1), Q_START)[0]
    np.testing.assert_allclose(robot_q[:, :3], ref["ik"][::10], atol=CLOSED_FORM_TOL)


# ----- the printed forms and the stated causes ------------------------------------------------
def test_printed_forms_fail_for_the_stated_reasons(ref):
    t, pts, ik, st = ref["t"], ref["points"], ref["ik"], ref["stages"]
    x = pts[:, 0]
    # 1: the printed law starts at the origin, 80 cm from O2, beyond a3 + a6 = 70 cm; q1 = 0/0
    assert np.isnan(st["as printed"][0][0, 0])
    assert A1 + A2 > A3 + A4 + A5
    # 3: with P_xy = x^2 + y^2 the radicand is negative at every time
    assert np.all(np.isnan(st["+ start x0 and 1/2 w"][1]))
    assert np.all(np.isfinite(st["+ P_xy = sqrt(x^2 + y^2)"][1]))
    # 3: with P_xy a length the radicand is 4 a3^4 P_xy^2 (d^2 - K^2)
    rho, h = np.hypot(pts[:, 0], pts[:, 1]), pts[:, 2] - A1 - A2
    a6 = A4 + A5 + ref["q5"]
    d2, k = rho**2 + h**2, (rho**2 + h**2 + A3**2 - a6**2) / (2 * A3)
    radicand = -A3**2 * rho**2 * (A3**4 + (d2 - a6**2)**2 - 2 * A3**2 * (a6**2 + d2))
    np.testing.assert_allclose(radicand, 4 * A3**4 * rho**2 * (d2 - k**2), rtol=1e-9)
    # 5, 6: the arguments are 2 cos q2 and 2 cos(2 q2 + q3) of the reference IK
    _, arg2, arg3 = st["+ a3^3 P_za"]
    np.testing.assert_allclose(arg2, 2 * np.cos(ik[:, 1]), atol=IDENTITY_TOL)
    np.testing.assert_allclose(arg3, 2 * np.cos(2 * ik[:, 1] + ik[:, 2]), atol=IDENTITY_TOL)
    assert np.max(np.abs(np.arctan(arg2) - ik[:, 1])) > 1.0           # ArcTan of it is not q2
    # 4: the a3^2 misprint is off 2 cos q2, and differently in m
    assert np.max(np.abs(st["+ P_xy = sqrt(x^2 + y^2)"][1] - 2 * np.cos(ik[:, 1]))) > 0.1
    assert np.max(np.abs(st["(+ P_xy fixed) in m, not cm"][1]
                         - st["+ P_xy = sqrt(x^2 + y^2)"][1])) > 0.1
    # q1: 1/2 ArcCos is q1 where x >= 0 and -q1 where x < 0
    q1 = st["+ start x0 and 1/2 w"][0][:, 0]
    np.testing.assert_allclose(q1[x >= 0], ik[x >= 0, 0], atol=IDENTITY_TOL)
    np.testing.assert_allclose(q1[x < 0], -ik[x < 0, 0], atol=IDENTITY_TOL)
    assert np.sum(x < 0) > 10 and np.min(ik[:, 0]) < -0.01
    # the code's printed forms are the paper's (the stage table is about the printed text)
    code = paper_law.stages(t, pts[0] / 100)
    for label, (q, _, _) in st.items():
        np.testing.assert_allclose(code[label], q, atol=1e-12, equal_nan=True, err_msg=label)


# ----- every number of the generated report and table -----------------------------------------
NUM = r"(?<![\w^.])-?\d+(?:\.\d+)?(?:e[-+]?\d+)?(?![\w.])"
GROUP = r"(<\s1e-\d+|-?\d+(?:\.\d+)?(?:e[-+]?\d+)?)"


def pattern(text: str) -> str:
    """A literal phrase with {} for each stated number; any whitespace matches any whitespace."""
    parts = [re.escape(p) for p in text.split("{}")]
    return GROUP.join(r"\s+".join(q.split(r"\ ")) for q in parts)


def rounding(stated: str) -> float:
    """Half a unit of the last stated digit."""
    mant, _, exp = stated.partition("e")
    decimals = len(mant.partition(".")[2])
    return 0.5 * 10.0 ** ((int(exp) if exp else 0) - decimals)


def check_claims(text: str, claims) -> list[tuple[int, int]]:
    """Each claim (phrase, values[, n]) must occur (its n-th occurrence); a value v means the
    stated number is v rounded, ("<", v) that the stated bound '< 1e-k' holds for v. Returns
    the spans checked."""
    spans = []
    for phrase, values, *nth in claims:
        found = list(re.finditer(pattern(phrase), text))
        assert len(found) > (nth[0] if nth else 0), f"phrase not found: {phrase!r}"
        m = found[nth[0] if nth else 0]
        assert len(m.groups()) == len(values), phrase
        for k, (stated, want) in enumerate(zip(m.groups(), values)):
            spans.append(m.span(k + 1))
            if isinstance(want, tuple):
                bound = float(stated.lstrip("<").strip())
                assert want[1] < bound, (phrase, stated, want)
            else:
                assert want is not None, (phrase, stated)
                tol = rounding(stated) * (1 + 1e-6) + 1e-12 * abs(want)
                assert abs(float(stated) - want) <= tol, (phrase, stated, want)
    return spans


def assert_all_numbers_checked(text: str, spans) -> None:
    """Every number of ``text`` lies in a checked span, or is a one-digit structural integer
    (list items, 'Figs. 6 and 7', 'fixes 1-4')."""
    unchecked = [(m.group(), text[max(m.start() - 30, 0):m.end()]) for m in re.finditer(NUM, text)
                 if not any(a <= m.start() and m.end() <= b for a, b in spans)
                 and not re.fullmatch(r"\d", m.group())]
    assert not unchecked, unchecked


def max_dev(q, ik):
    d = np.abs(q - ik)
    return [float(np.max(c[np.isfinite(c)])) if np.isfinite(c).any() else None for c in d.T]


def usage(q, qd, qdd):
    """Largest ratio to the robot file's limits and its joint (1-based) per kind, in %."""
    lim = limits()
    robot = load_robot(paper_law._repo_file(ROBOT_FILE))
    tau = robot.inverse_dynamics(q, qd, qdd)
    out = []
    for val, cap in ((qd, lim["velocity"]), (qdd, lim["acceleration"]), (tau, lim["effort"])):
        r = np.max(np.abs(val), axis=0) / cap
        out += [100 * r.max(), int(np.argmax(r)) + 1]
    return out


def law_motion_usage(p0):
    """The law's joint motion (Newton IK, paper's q4..q6) by central differences."""
    t, h = np.linspace(0.0, T_END, 401), 1e-4
    qs = []
    for s in (0.0, h, -h):
        ts = t + s
        q123 = newton_ik(law(ts, p0), Q5_COEF * ts**2, Q_START[:3])
        qs.append(np.column_stack([q123, 0.167 * ts**2, Q5_COEF * ts**2 / 100,
                                   3.14 + 0.239 * ts**2]))
    q, qp, qm = qs
    return usage(q, (qp - qm) / (2 * h), (qp - 2 * q + qm) / h**2)


def ocp_checks(law_run, p0):
    """The OCP's numbers from its own trajectory: node law residual, Newton IK with the OCP's
    q5 at the nodes, limit usage by finite differences of the dense samples."""
    ocp = law_run["ocp"]
    w_cm, big_t = 100 * ocp["w"], ocp["T"]
    nodes, qn = ocp["nodes"], ocp["q_nodes"]
    pts = p0 + V0_CM * nodes[:, None] + 0.5 * w_cm * nodes[:, None]**2
    fk = gripper(qn[:, 0], qn[:, 1], qn[:, 2], 100 * qn[:, 4]).T
    miss = float(np.max(np.linalg.norm(fk - pts, axis=1))) / 100
    ik = np.array([newton_ik(p[None], [100 * q[4]], q[:3])[0] for p, q in zip(pts, qn)])
    # the OCP's own rates (its acceleration jumps at the nodes: differences would smear it);
    # checked against differences of its positions where it is smooth
    t, q, qd, qdd = ocp["dense_t"], ocp["dense_q"], ocp["dense_qd"], ocp["dense_qdd"]
    np.testing.assert_allclose(np.gradient(q, t, axis=0)[1:-1], qd[1:-1], rtol=0, atol=1e-3)
    return big_t, ocp["w"], miss, float(np.max(np.abs(ik - qn[:, :3]))), usage(q, qd, qdd)


def test_report_numbers(run, ref):
    _, law_run = run
    text = law_run["reproduction_md"]
    p0, _t, ik, st, pts = ref["p0"], ref["t"], ref["ik"], ref["stages"], ref["points"]
    x = pts[:, 0]
    d = {k: max_dev(v[0], ik) for k, v in st.items()}
    q_closed = paper_law.closed_form(pts / 100, (A4 + A5 + ref["q5"]) / 100)
    fix = max_dev(q_closed, ik)
    fk = gripper(q_closed[:, 0], q_closed[:, 1], q_closed[:, 2], ref["q5"]).T
    arg2, arg3 = st["+ a3^3 P_za"][1:]
    q1h = st["+ start x0 and 1/2 w"][0][:, 0]
    p_end = law(np.array([T_END]), p0)[0] / 100
    big_t, w_opt, miss, dev, ocp_use = ocp_checks(law_run, p0)
    assert np.linalg.norm(p0 / 100 + V0_CM / 100 * big_t + 0.5 * w_opt * big_t**2 - p_end) < 1e-9
    claims = [
        ("p0 = ({}, {}, {}) m,", list(p0 / 100)),
        ("v0 = ({}, {}, {}) m/s, w = ({}, {}, {}) m/s^2, T = {} s",
         list(V0_CM / 100) + list(W_CM / 100) + [T_END]),
        ("(end point ({}, {}, {}) m; x < 0 until t = {} s", list(p_end) + [-2 * V0_CM[0] / W_CM[0]]),
        ("q4 = {} t^2 and q6 = {} + {} t^2", [0.167, 3.14, 0.239]),
        ("q5 = {} t^2 cm", [Q5_COEF]),
        ("at {} times in [{}, {}] s; it meets the law to {} m",
         [N, 0, T_END, ("<", law_run["summary"]["ik_check"]["ik_miss_m"])]),
        ("largest |form - IK| over the {} times", [N]),
        ("that point is {} cm from the shoulder O2 and out of reach (a3 + a6 = {} cm)",
         [A1 + A2, A3 + A4 + A5]),
        ("q1 is off by up to {} rad and q2, q3 have no real value at {} of {} times",
         [d["as printed"][0], int(np.sum(np.isnan(st["as printed"][1]))), N]),
        ("the radicand is negative at {} of {} times",
         [int(np.sum(np.isnan(st["+ start x0 and 1/2 w"][1]))), N]),
        ("q2 is off by {} rad in cm and {} rad in m; its argument is off 2 cos q2 by {} (cm)",
         [d["+ P_xy = sqrt(x^2 + y^2)"][1], d["(+ P_xy fixed) in m, not cm"][1],
          float(np.max(np.abs(st["+ P_xy = sqrt(x^2 + y^2)"][1] - 2 * np.cos(ik[:, 1]))))]),
        ("argument equals cos q2 of the IK to {},",
         [("<", float(np.max(np.abs(arg2 / 2 - np.cos(ik[:, 1])))))]),
        ("ArcTan of it is off by {} rad", [d["+ a3^3 P_za"][1]]),
        ("from {} to {} rad", [ik[:, 1].min(), ik[:, 1].max()]),
        ("(2 C9 in the paper's notation) to {},",
         [("<", float(np.max(np.abs(arg3 / 2 - np.cos(2 * ik[:, 1] + ik[:, 2])))))]),
        ("-ArcTan of it is off q3 by {} rad", [d["+ a3^3 P_za"][2]]),
        ("equals the IK's q1 to {} rad at the {} times with x >= 0",
         [("<", float(np.max(np.abs(q1h - ik[:, 0])[x >= 0]))), int(np.sum(x >= 0))]),
        ("at the {} times with x < 0 (t < {} s) it gives -q1* (to {} rad; q1 reaches {} rad",
         [int(np.sum(x < 0)), -2 * V0_CM[0] / W_CM[0],
          ("<", float(np.max(np.abs(q1h + ik[:, 0])[x < 0]))), ik[:, 0].min()]),
        ("The largest q1 error, {} rad", [d["+ start x0 and 1/2 w"][0]]),
        ("It equals the IK to {} rad (q1 {}, q2 {}, q3 {}) at all {} times",
         [("<", max(fix)), ("<", fix[0]), ("<", fix[1]), ("<", fix[2]), N]),
        ("reproduces the law's points to {} m", [("<", float(np.max(np.abs(fk - pts))) / 100)]),
        ("Our law at T = {} s with the paper's q5(t) needs", [T_END]),
        (("limits (`configs/robots/paper_6dof.yaml`): velocity {} % (q{}), acceleration {} % (q{}), "
         "torque {} % (q{}); it is"), law_motion_usage(p0)),
        ("Hermite-Simpson, {} intervals", [50]),
        (("finds **T = {} s with w = ({}, {}, {}) m/s^2**, using velocity {} % (q{}), "
         "acceleration {} % (q{}), torque {} % (q{})"), [big_t] + list(w_opt) + ocp_use),
        (("its joints meet the law to {} m and equal the corrected closed form evaluated with the "
         "OCP's own q5 to {} rad"), [miss, dev]),
    ]
    spans = check_claims(text, claims)
    assert_all_numbers_checked(text, spans)
    assert "not executable" in text and "slightly exceeds" in text



def test_table_numbers(run, ref):
    _, law_run = run
    text = law_run["table_md"]
    p0, t, ik, st, pts = ref["p0"], ref["t"], ref["ik"], ref["stages"], ref["points"]
    claims = [(("p0 = ({}, {}, {}) m (the start pose), v0 = ({}, {}, {}) m/s, w = ({}, {}, {}) "
               "m/s^2, t in [{}, {}] s; q4, q5, q6 the paper's Lagrange forms (q5 = {} t^2 cm, "
               "see reproduction.md). Largest |stage - IK| over {} times"),
               list(p0 / 100) + list(V0_CM / 100) + list(W_CM / 100) + [0, T_END, Q5_COEF, N])]
    for label, (q, _, _) in st.items():
        devs = max_dev(q, ik)
        cells = " | ".join("no real value" if v is None else "{}" for v in devs)
        claims.append((f"| {label} | {cells} | {{}}, {{}}, {{}} |",
                       [v for v in devs if v is not None]
                       + [int(n) for n in np.sum(~np.isfinite(q), axis=0)]))
    fix = max_dev(paper_law.closed_form(pts / 100, (A4 + A5 + ref["q5"]) / 100), ik)
    claims.append(("| corrected closed form | {} | {} | {} | {}, {}, {} |",
                   [("<", v) for v in fix] + [0, 0, 0]))
    q1h = st["+ start x0 and 1/2 w"][0][:, 0]
    _, arg2, arg3 = st["+ a3^3 P_za"]
    for row, k in enumerate((0, N // 4, N // 2, 3 * N // 4, N - 1)):
        q = ik[k]
        claims.append(("| {} | ({}, {}, {}) | {} | {} | {} | {} | {} | {} | {} | {} |",
                       [t[k], *pts[k], q[0], q1h[k], q[1], arg2[k] / 2, np.cos(q[1]), q[2],
                        arg3[k] / 2, np.cos(2 * q[1] + q[2])], row))
    spans = check_claims(text, claims)
    assert_all_numbers_checked(text, spans)
