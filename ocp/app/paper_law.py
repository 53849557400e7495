"""The paper's closed-form solution of its uniformly variable gripper law (Figs. 6 and 7).

The last part of the paper's section III substitutes the gripper coordinates x06, y06, z06 into
the law x = v_x0 t + w_x t^2 (and y, z alike) and prints q1(t) = 1/2 ArcCos[..], q2(t), q3(t)
(ArcTan expressions in a6 = a4 + a5 + q5(t), P_za, P_xy, P_xa) and q4, q5, q6 from the Lagrange
rows. This module evaluates those forms **as printed** (``printed_*``), each correction on its
own (``stages``), and the corrected closed form (``closed_form``), and compares them with the
project's inverse kinematics of the same law. ``run(out)`` writes ``fig6_gripper_coordinates.png``
and ``fig7_spatial_trajectory.png`` and returns the report and table fragments that
``ocp.app.paper.reproduce`` appends to ``reproduction.md`` and ``table.md``.

Geometry (from x06, y06, z06, any length unit): with a6 = a4 + a5 + q5 and
rho = a3 S2 + a6 S23 (signed horizontal reach), x = rho S1, y = -rho C1,
z = a1 + a2 + a3 C2 + a6 C23. Lengths: the paper's cm for the printed forms (the misprinted
a3^2 term makes them unit dependent), SI for the project's robot file.
"""

from __future__ import annotations

import dataclasses
import logging
from functools import lru_cache
from pathlib import Path

import numpy as np

from ocp.app.paper_data import J4, J6, LENGTHS_CM, MASSES, Q0, Q_PAPER

log = logging.getLogger(__name__)

# ----- the law of this reproduction (our choice: the paper states no numbers for v0, w, t_k) -----
V0 = np.array([-0.2, 0.0, 0.0])      # m/s; x starts negative, so q1 changes sign at t = 0.36 s
W = np.array([1.1, 0.3, 0.5])        # m/s^2; p(1 s) ~ the README job's target (0.35, -0.25, 0.75)
T_LAW = 1.0                          # s
N_CHECK = 100                        # times of the comparison with the IK
ROBOT_FILE = "configs/robots/paper_6dof.yaml"
OCP_INTERVALS = 50                   # as the example job configs/paper_6dof_constant_acceleration
LEN_CM = tuple(LENGTHS_CM[k] for k in ("a1", "a2", "a3", "a4", "a5"))
LEN_M = tuple(v / 100.0 for v in LEN_CM)
# The paper's q5 = t^2 Q5 / (i5^2 m5 + i6^2 m6) needs i5, which it does not give. i6^2 m6 = 2 J6
# follows from its printed q6 (see ocp.app.paper); we assume i5 = i6, so i5^2 m5 = 2 J6 m5 / m6.
Q5_COEF_CM = Q_PAPER[4] / (2.0 * J6 * (MASSES[4] + MASSES[5]) / MASSES[5])   # cm/s^2 (1.79)


def law_points(t, p0, v0=V0, w=W, half: bool = True) -> np.ndarray:
    """Gripper positions (N, 3): p0 + v0 t + 1/2 w t^2 (``half=False``: w t^2 as printed)."""
    t = np.asarray(t, dtype=float)[:, None]
    return p0 + v0 * t + (0.5 if half else 1.0) * w * t**2


def paper_q456(t) -> np.ndarray:
    """q4, q5 [cm], q6 of the paper's Lagrange closed forms, (N, 3); q6 from q6(0) = 3.14
    (the printed q6 = 0.239 t^2 is the increment, see reproduction.md)."""
    t = np.asarray(t, dtype=float)
    return np.stack([Q_PAPER[3] / (2.0 * J4) * t**2, Q5_COEF_CM * t**2,
                     Q0[5] + Q_PAPER[5] / (2.0 * J6) * t**2], axis=1)


def printed_q1(x, y):
    """q1 = 1/2 ArcCos[(y^2 - x^2) / (y^2 + x^2)] as printed (NaN at x = y = 0)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return 0.5 * np.arccos((y**2 - x**2) / (y**2 + x**2))


def printed_args(x, y, z, a6, lengths=LEN_CM, pxy_is_length=False, a3_cubed=False):
    """The arguments of the printed ArcTan of q2 and of -ArcTan of q3 (NaN where the radicand
    is negative). As printed: P_xy = x^2 + y^2 (``pxy_is_length``: sqrt(x^2 + y^2)) and the
    first term a3^2 P_za (``a3_cubed``: a3^3 P_za, the dimensionally consistent one)."""
    a1, a2, a3 = lengths[:3]
    pxy = np.hypot(x, y) if pxy_is_length else x**2 + y**2
    pza = z - a1 - a2
    s = pxy**2 + pza**2
    pxa = a3**2 * s
    radicand = -a3**2 * pxy**2 * (a3**4 + (s - a6**2)**2 - 2.0 * a3**2 * (a6**2 + s))
    with np.errstate(invalid="ignore", divide="ignore"):
        root = np.sqrt(radicand)
        arg2 = ((a3**3 if a3_cubed else a3**2) * pza + a3 * pza * (s - a6**2)) / pxa - root / pxa
        u = pxy**2 - pza**2
        num3 = (a3**5 * u + a3 * a6**2 * (a6**2 - s) * u - a3**3 * u * (2.0 * a6**2 + s)
                + 2.0 * (a3**2 - a6**2) * pza * root)
        arg3 = num3 / (a3**2 * a6 * s**2)
    return arg2, arg3


def printed_q123(p, a6, lengths=LEN_CM, **flags) -> np.ndarray:
    """q1, q2, q3 (N, 3) of the printed forms at gripper points p (N, 3)."""
    x, y, z = p.T
    arg2, arg3 = printed_args(x, y, z, a6, lengths, **flags)
    return np.stack([printed_q1(x, y), np.arctan(arg2), -np.arctan(arg3)], axis=1)


def closed_form(p, a6, lengths=LEN_M) -> np.ndarray:
    """Corrected q1, q2, q3 (N, 3) reaching p (N, 3) with reach a6 = a4 + a5 + q5 (N,).

    Branch of the paper's start pose: rho = +sqrt(x^2 + y^2) (q1 = atan2(x, -y) keeps the sign
    that 1/2 ArcCos loses) and the printed "- sqrt" elbow. K = (d^2 + a3^2 - a6^2) / (2 a3) is
    the projection of O3 on the target direction; C2, S2 are the two components of the unit
    vector to O3 (the printed q2 argument is 2 C2). q2, q3 in [0, 2 pi) like the joint limits."""
    a1, a2, a3 = lengths[:3]
    x, y, z = p.T
    rho = np.hypot(x, y)
    h = z - a1 - a2
    d2 = rho**2 + h**2
    k = (d2 + a3**2 - a6**2) / (2.0 * a3)
    root = np.sqrt(d2 - k**2)
    c2 = (h * k - rho * root) / d2
    s2 = (rho * k + h * root) / d2
    q2 = np.arctan2(s2, c2)
    q23 = np.arctan2(rho - a3 * s2, h - a3 * c2)     # direction of the forearm O3 -> gripper
    two_pi = 2.0 * np.pi
    return np.stack([np.arctan2(x, -y), np.mod(q2, two_pi), np.mod(q23 - q2, two_pi)], axis=1)


def ik_along(robot, points, pinned, seed) -> tuple[np.ndarray, float]:
    """The project's IK (models.kinematics) at each point (N, 3), with q4, q5, q6 pinned to
    ``pinned`` (N, 3) through the bounds (q5 makes the arm redundant; q4, q6 do not move the
    gripper); continuation from ``seed``. Returns q (N, 6) and the largest miss [m]."""
    from models.kinematics import inverse_kinematics

    lim = robot.limits
    out, miss = [], 0.0
    for p, fixed in zip(points, pinned):
        lo, hi = lim.position_lower.copy(), lim.position_upper.copy()
        lo[3:], hi[3:] = fixed, fixed
        pinned_robot = dataclasses.replace(
            robot, limits=dataclasses.replace(lim, position_lower=lo, position_upper=hi))
        pinned_robot._wrapped = robot._wrapped      # share the compiled functions
        seed, dist = inverse_kinematics(pinned_robot, p, seed=seed)
        out.append(seed)
        miss = max(miss, dist)
    return np.array(out), miss


def _repo_file(rel: str) -> Path:
    """``rel`` under the first ancestor folder of this module that has it (the checkout root;
    found by search so that moving this module into a subpackage does not break it)."""
    for parent in Path(__file__).resolve().parents:
        if (parent / rel).is_file():
            return parent / rel
    raise FileNotFoundError(rel)


def arm_points(q, lengths=LEN_M) -> np.ndarray:
    """O0, O2, O3, O6 (4, 3) of one configuration q (6,) (from the printed A01..A06), for Fig. 7."""
    a1, a2, a3, a4, a5 = lengths
    s1, c1, s2, c2 = np.sin(q[0]), np.cos(q[0]), np.sin(q[1]), np.cos(q[1])
    s23, c23 = np.sin(q[1] + q[2]), np.cos(q[1] + q[2])
    o2 = np.array([0.0, 0.0, a1 + a2])
    o3 = o2 + a3 * np.array([s1 * s2, -c1 * s2, c2])
    o6 = o3 + (a4 + a5 + q[4]) * np.array([s1 * s23, -c1 * s23, c23])
    return np.array([np.zeros(3), o2, o3, o6])


def law_joints(t, p0, v0=V0, w=W) -> np.ndarray:
    """The corrected closed form along the law with the paper's q4, q5, q6 (N, 6), SI."""
    q456 = paper_q456(t)
    q456[:, 1] /= 100.0                                   # q5: cm -> m
    q123 = closed_form(law_points(t, p0, v0, w), LEN_M[3] + LEN_M[4] + q456[:, 1])
    return np.hstack([q123, q456])


def limit_usage(robot, t, q, qd, qdd) -> dict:
    """Largest |speed|, |acceleration|, |torque| over the limits, and the joint (1-based)."""
    lim = robot.limits
    tau = robot.inverse_dynamics(q, qd, qdd)
    out = {}
    for key, val, cap in (("velocity", qd, lim.velocity), ("acceleration", qdd, lim.acceleration),
                          ("torque", tau, lim.effort)):
        ratio = np.max(np.abs(val), axis=0) / cap
        out[key] = {"ratio": float(ratio.max()), "joint": int(np.argmax(ratio)) + 1}
    return out


def law_usage(robot, p0, t_end=T_LAW, n=401, h=1e-4) -> dict:
    """limit_usage of the closed-form law motion; rates by central differences of the closed
    form (step h: errors ~1e-7 of the rates, far below the 3 digits reported)."""
    t = np.linspace(0.0, t_end, n)
    q, qp, qm = (law_joints(t + s, p0) for s in (0.0, h, -h))
    qd = (qp - qm) / (2.0 * h)
    qdd = (qp - 2.0 * q + qm) / h**2
    return limit_usage(robot, t, q, qd, qdd)


def solve_ocp(p0, p_end) -> dict:
    """The project's time-optimal ``constant_acceleration`` OCP on the paper's arm: the start
    pose Q0, initial gripper velocity V0, the law's end point as target. Interpreted NLP (no
    codegen: no background compiler from ``cycleopt paper``)."""
    from models.validate import read_yaml

    from ocp.app.job import job_from_dict
    from ocp.app.pipeline import build_problem
    from ocp.problem.solve import solve_problem
    from ocp.problem.transcription import Collocation

    robot_path = _repo_file(ROBOT_FILE)
    data = {"name": "paper-law", "robot": read_yaml(robot_path, "robot file"),
            "_robot_source": str(robot_path), "start": {"joints": Q0.tolist()},
            "target": {"position": [float(v) for v in p_end]},
            "law": {"type": "constant_acceleration", "initial_velocity": V0.tolist()},
            "transcription": {"intervals": OCP_INTERVALS, "scheme": "hermite_simpson"},
            "solver": {"codegen": False}}
    job = job_from_dict(data, "ocp.paper_law")
    problem, _ = build_problem(job)
    res = solve_problem(problem, Collocation(job.intervals, job.scheme, job.degree), job.solver)
    if not res.success:
        raise RuntimeError(f"paper-law OCP failed: {res.status}")
    robot = problem.robot
    w, t_opt = np.asarray(res.law_acceleration, float), float(res.cycle_time)
    # at the nodes the OCP imposes the law; the closed form with the OCP's own q5 must give
    # the OCP's q1..q3 there (to the NLP tolerance)
    nodes = res.node_times
    law_nodes = law_points(nodes, p0, V0, w)
    cf = closed_form(law_nodes, LEN_M[3] + LEN_M[4] + res.q[:, 4])
    dense = np.linspace(0.0, t_opt, 401)
    q, qd, qdd = res.trajectory.sample(dense)
    return {"T": t_opt, "w": w, "status": res.status, "iterations": int(res.iterations),
            "nodes": nodes, "q_nodes": res.q, "dense_t": dense, "dense_q": q, "dense_qd": qd,
            "dense_qdd": qdd,
            "dense_p": robot.tool_position(q),
            "max_fk_miss_m": float(np.max(np.linalg.norm(
                robot.tool_position(res.q) - law_nodes, axis=1))),
            "max_closed_form_dev": float(np.max(np.abs(cf - res.q[:, :3]))),
            "end_miss_m": float(np.linalg.norm(law_nodes[-1] - p_end)),
            "usage": limit_usage(robot, dense, q, qd, qdd)}


def stages(t, p0) -> dict:
    """q1..q3 (N, 3) of the printed forms with one correction after the other, and the
    corrected closed form. Printed forms in cm (the paper's unit), closed form in m."""
    a6_cm = LEN_CM[3] + LEN_CM[4] + paper_q456(t)[:, 1]
    p_cm = 100.0 * law_points(t, p0)
    printed_law = 100.0 * law_points(t, np.zeros(3), V0, W, half=False)
    return {
        "as printed": printed_q123(printed_law, a6_cm),
        "+ start x0 and 1/2 w": printed_q123(p_cm, a6_cm),
        "+ P_xy = sqrt(x^2 + y^2)": printed_q123(p_cm, a6_cm, pxy_is_length=True),
        "(+ P_xy fixed) in m, not cm": printed_q123(p_cm / 100.0, a6_cm / 100.0, LEN_M,
                                                     pxy_is_length=True),
        "+ a3^3 P_za": printed_q123(p_cm, a6_cm, pxy_is_length=True, a3_cubed=True),
        "corrected closed form": closed_form(p_cm / 100.0, a6_cm / 100.0),
    }


def compare_with_ik(robot, p0) -> dict:
    """Every stage against the project's IK of the same law at N_CHECK times (q4..q6 pinned to
    the paper's forms), plus the identities that explain the printed q2, q3 arguments."""
    t = np.linspace(0.0, T_LAW, N_CHECK)
    pts = law_points(t, p0)
    pinned = paper_q456(t)
    pinned[:, 1] /= 100.0
    ik, miss = ik_along(robot, pts, pinned, Q0)
    rows = {}
    all_stages = stages(t, p0)
    for label, q in all_stages.items():
        dev = np.abs(q - ik[:, :3])
        rows[label] = {"max_abs_dev": [float(np.max(d[np.isfinite(d)])) if np.isfinite(d).any()
                                       else None for d in dev.T],
                       "not_real": [int(n) for n in np.sum(~np.isfinite(q), axis=0)]}
    x = pts[:, 0]
    q1_half_arccos = all_stages["+ start x0 and 1/2 w"][:, 0]
    a6_cm = LEN_CM[3] + LEN_CM[4] + pinned[:, 1] * 100.0
    arg2, arg3 = printed_args(*(100.0 * pts).T, a6_cm, pxy_is_length=True, a3_cubed=True)
    arg2_sq, _ = printed_args(*(100.0 * pts).T, a6_cm, pxy_is_length=True)
    fk = robot.tool_position(np.hstack([closed_form(pts, a6_cm / 100.0), pinned]))
    return {
        "t": t, "points": pts, "ik": ik, "ik_miss_m": miss,
        "rows": rows, "q1_half": q1_half_arccos, "arg2": arg2, "arg3": arg3,
        "sample_idx": [0, N_CHECK // 4, N_CHECK // 2, 3 * N_CHECK // 4, N_CHECK - 1],
        "q1_where_x_pos": float(np.max(np.abs(q1_half_arccos - ik[:, 0])[x >= 0])),
        "q1_where_x_neg_vs_minus": float(np.max(np.abs(q1_half_arccos + ik[:, 0])[x < 0])),
        "q1_where_x_neg_max_abs": float(np.max(np.abs(ik[:, 0])[x < 0])),
        "n_x_neg": int(np.sum(x < 0)),
        "t_x_zero": float(-2.0 * V0[0] / W[0]),
        "arg2_minus_2cos_q2": float(np.max(np.abs(arg2 - 2.0 * np.cos(ik[:, 1])))),
        "arg2_a3sq_minus_2cos_q2": float(np.max(np.abs(arg2_sq - 2.0 * np.cos(ik[:, 1])))),
        "arg3_minus_2cos_2q2_q3": float(np.max(np.abs(arg3 - 2.0 * np.cos(2 * ik[:, 1]
                                                                          + ik[:, 2])))),
        "fk_of_closed_form_miss_m": float(np.max(np.linalg.norm(fk - pts, axis=1))),
        "q_range": {"min": ik.min(axis=0).tolist(), "max": ik.max(axis=0).tolist()},
        "start_reach_printed_cm": {"distance_O2_to_origin": LEN_CM[0] + LEN_CM[1],
                                   "a3_plus_a6": LEN_CM[2] + LEN_CM[3] + LEN_CM[4]},
    }


# ----- report ---------------------------------------------------------------------------------
ROUNDOFF = 1e-13          # deviations below this are reported as "< 1e-13" (round-off)


def _dev(v) -> str:
    if v is None:
        return "no real value"
    return f"< {ROUNDOFF:.0e}" if v < ROUNDOFF else (f"{v:#.3g}" if v >= 0.01 else f"{v:.2e}")


def _vec(v, fmt="{:.4f}") -> str:
    return "(" + ", ".join(fmt.format(x) for x in v) + ")"


def table_md(cmp: dict, p0) -> str:
    """The table.md rows: every stage's largest deviation from the IK, and five sample times."""
    lines = ["", "## Gripper law: the printed closed forms against the project's IK", "",
             (f"Law p(t) = p0 + v0 t + 1/2 w t^2, p0 = {_vec(p0)} m (the start pose), v0 = "
              f"{_vec(V0, '{:g}')} m/s, w = {_vec(W, '{:g}')} m/s^2, t in [0, {T_LAW:g}] s; "
              "q4, q5, "
              f"q6 the paper's Lagrange forms (q5 = {Q5_COEF_CM:.4f} t^2 cm, see reproduction.md). "
              f"Largest |stage - IK| over {N_CHECK} times [rad]; *not real*: times without a real "
              "value (negative radicand, 0/0)."), "",
             "| stage | q1 | q2 | q3 | not real (q1, q2, q3) |", "|---|---:|---:|---:|---|"]
    for label, row in cmp["rows"].items():
        d = row["max_abs_dev"]
        lines.append(f"| {label} | {_dev(d[0])} | {_dev(d[1])} | {_dev(d[2])} | "
                     f"{', '.join(str(n) for n in row['not_real'])} |")
    lines += ["", ("Sample times. *IK*: the project's IK (models.kinematics); *1/2 ArcCos*: the "
                   "printed q1 at the law's points; *arg2/2*, *arg3/2*: half the printed ArcTan "
                   "arguments with P_xy = sqrt(x^2 + y^2) and a3^3 P_za, against cos q2 and "
                   "cos(2 q2 + q3) of the IK."), "",
              ("| t [s] | x, y, z [cm] | q1 IK | 1/2 ArcCos | q2 IK | arg2/2 | cos q2 | q3 IK | "
              "arg3/2 | cos(2q2+q3) |"), "|---:|---|---:|---:|---:|---:|---:|---:|---:|---:|"]
    for k in cmp["sample_idx"]:
        t, p, q = cmp["t"][k], 100.0 * cmp["points"][k], cmp["ik"][k]
        lines.append(f"| {t:.4f} | {_vec(p, '{:.2f}')} | {q[0]:.5f} | {cmp['q1_half'][k]:.5f} | "
                     f"{q[1]:.5f} | {cmp['arg2'][k] / 2:.5f} | {np.cos(q[1]):.5f} | {q[2]:.5f} | "
                     f"{cmp['arg3'][k] / 2:.5f} | {np.cos(2 * q[1] + q[2]):.5f} |")
    return "\n".join(lines) + "\n"


def _usage(u: dict) -> str:
    return ", ".join(f"{k} {100 * u[k]['ratio']:.1f} % (q{u[k]['joint']})"
                     for k in ("velocity", "acceleration", "torque"))


def _between(u: dict) -> str:
    over = [k for k in ("velocity", "acceleration", "torque") if u[k]["ratio"] > 1.0]
    if not over:
        return "sampled densely: within every limit"
    return ("sampled densely; the OCP imposes the limits at its collocation points, between them "
            + " and ".join(f"the {k} of q{u[k]['joint']}" for k in over) + " slightly exceeds it")


def _verdict(u: dict, t_opt: float) -> str:
    over = [k for k in ("velocity", "acceleration", "torque") if u[k]["ratio"] > 1.0]
    text = ("it is **not executable** on this arm (" + " and ".join(
        f"the {k} limit of q{u[k]['joint']}" for k in over) + " exceeded)") if over else \
        "it is executable on this arm"
    pace = "faster" if t_opt < T_LAW else "no faster"
    return f"{text}, and the OCP below reaches the same end point {pace}"


def reproduction_md(cmp: dict, ocp: dict, usage: dict, p0) -> str:
    """The reproduction.md section; every number comes from this run (cmp, ocp, usage)."""
    rows = cmp["rows"]
    pr, x0h = rows["as printed"], rows["+ start x0 and 1/2 w"]
    pxy, in_m = rows["+ P_xy = sqrt(x^2 + y^2)"], rows["(+ P_xy fixed) in m, not cm"]
    cub, fix = rows["+ a3^3 P_za"], rows["corrected closed form"]
    reach = cmp["start_reach_printed_cm"]
    p_end = law_points(np.array([T_LAW]), p0)[0]
    return f"""
## The gripper law in closed form (Figs. 6 and 7)

The paper's last step substitutes x06, y06, z06 into the law x = v_x0 t + w_x t^2 (y, z alike),
prints q1 = 1/2 ArcCos[((v_y0 t + w_y t^2)^2 - (v_x0 t + w_x t^2)^2) / ((v_y0 t + w_y t^2)^2 +
(v_x0 t + w_x t^2)^2)], q2 = ArcTan[..], q3 = -ArcTan[..] with a6 = a4 + a5 + q5(t),
P_za = v_z0 t + w_z t^2 - a1 - a2, P_xy = (v_y0 t + w_y t^2)^2 + (v_x0 t + w_x t^2)^2,
P_xa = a3^2 (P_xy^2 + P_za^2), and q4, q5, q6 = t^2 Q_k / (..) from the Lagrange rows. It gives no
numbers for v0, w or t_k. **Our law** (`ocp/app/paper_law.py`): the project's form
p(t) = p0 + v0 t + 1/2 w t^2 from the paper's start pose q0, p0 = {_vec(p0)} m,
v0 = {_vec(V0, '{:g}')} m/s, w = {_vec(W, '{:g}')} m/s^2, T = {T_LAW:g} s (end point
{_vec(p_end)} m; x < 0 until t = {cmp['t_x_zero']:.4f} s, so that q1 changes sign).
q4 = 0.167 t^2 and q6 = 3.14 + 0.239 t^2 as in the Cauchy part; q5 = t^2 Q5/(i5^2 m5 + i6^2 m6)
needs i5, which the paper does not give: with i6^2 m6 = 2 J6 (from its q6) and **i5 = i6
(our assumption)**, q5 = {Q5_COEF_CM:.4f} t^2 cm. The gripper O6 lies on the axes of joints 4 and
6, so q4 and q6 do not move it: the law fixes q1, q2, q3 given q5, and the comparison is on those.
Reference: the project's IK (`models.kinematics.inverse_kinematics`, seeded by the previous time,
q4, q5, q6 pinned to the paper's forms) at {N_CHECK} times in [0, {T_LAW:g}] s; it meets the law to
{_dev(cmp['ik_miss_m'])} m. Printed forms are evaluated in the paper's cm. Table: `table.md`.

**As printed, the forms do not describe this motion, for six separate reasons** (each one
removed in turn; largest |form - IK| over the {N_CHECK} times in `table.md`):

1. *The start position x0 is missing* (and y0, z0): the substituted law is x06 = v_x0 t + w_x t^2,
   a motion starting at the base origin. At t = 0 that point is {reach['distance_O2_to_origin']:.0f}
   cm from the shoulder O2 and out of reach (a3 + a6 = {reach['a3_plus_a6']:.0f} cm), and q1 is 0/0.
2. *The 1/2 of the law is missing* (w t^2, see "Gripper law" above). Fully as printed (this and
   every cause below present), q1 is off by up to {pr['max_abs_dev'][0]:#.3g} rad and q2, q3 have
   no real value at {pr['not_real'][1]} of {N_CHECK} times.
3. *P_xy is squared twice*: P_xy is defined as x^2 + y^2 and then enters squared (P_xy^2 + P_za^2
   is meant to be the squared distance d^2 from O2). With x0 and 1/2 restored, the radicand is
   negative at {x0h['not_real'][1]} of {N_CHECK} times: no real q2, q3 anywhere. With
   P_xy = sqrt(x^2 + y^2) (the horizontal reach), the radicand is
   4 a3^4 P_xy^2 (d^2 - K^2) >= 0 exactly when the point is reachable
   (K = (d^2 + a3^2 - a6^2) / (2 a3)).
4. *a3^2 P_za should be a3^3 P_za* (a misprint: every other term of that numerator is a length^4,
   this one a length^3). It also makes the printed q2 depend on the unit: with P_xy fixed, q2 is
   off by {pxy['max_abs_dev'][1]:#.3g} rad in cm and {in_m['max_abs_dev'][1]:#.3g} rad in m; its
   argument is off 2 cos q2 by {cmp['arg2_a3sq_minus_2cos_q2']:#.3g} (cm).
5. *The q2 ArcTan's argument is 2 cos q2, not tan q2*: with fixes 1-4, half the printed
   argument equals cos q2 of the IK to {_dev(cmp['arg2_minus_2cos_q2'])}, the "- sqrt" choosing
   the start pose's elbow; ArcTan of it is off by {cub['max_abs_dev'][1]:#.3g} rad. (Consistent with
   a two-argument ArcTan[x, y] of Mathematica, x ~ cos q2, printed without its y ~ sin q2;
   q2 here runs through pi, from {cmp['q_range']['min'][1]:.4f} to {cmp['q_range']['max'][1]:.4f}
   rad, so ArcCos of the half argument alone cannot give it either: the sign of S2 is needed.)
6. *The q3 ArcTan's argument is 2 cos(2 q2 + q3)* (2 C9 in the paper's notation) to
   {_dev(cmp['arg3_minus_2cos_2q2_q3'])}, independent of fixes 4-5: -ArcTan of it is off q3 by
   {cub['max_abs_dev'][2]:#.3g} rad; even the right inverse of it would give 2 q2 + q3, not q3.

*q1 agrees where x >= 0*: 1/2 ArcCos at the law's points (fixes 1-2) equals the IK's q1 to
{_dev(cmp['q1_where_x_pos'])} rad at the {N_CHECK - cmp['n_x_neg']} times with x >= 0; *at the
{cmp['n_x_neg']} times with x < 0 (t < {cmp['t_x_zero']:.4f} s) it gives -q1* (to
{_dev(cmp['q1_where_x_neg_vs_minus'])} rad; q1 reaches {-cmp['q1_where_x_neg_max_abs']:.4f} rad
there): ArcCos of cos 2 q1 returns |q1| in [0, pi/2] and loses the sign (and any q1 beyond
pi/2). The largest q1 error, {x0h['max_abs_dev'][0]:#.3g} rad, is that lost sign.

**Corrected closed form** (`closed_form`; branch of the start pose), with a6 = a4 + a5 + q5(t),
(x, y, z) = p0 + v0 t + 1/2 w t^2, rho = sqrt(x^2 + y^2), h = z - a1 - a2, d^2 = rho^2 + h^2,
K = (d^2 + a3^2 - a6^2) / (2 a3):

    q1 = atan2(x, -y)
    C2 = (h K - rho sqrt(d^2 - K^2)) / d^2   (the printed q2 argument / 2, fixes 1-4)
    S2 = (rho K + h sqrt(d^2 - K^2)) / d^2
    q2 = atan2(S2, C2)
    q3 = atan2(rho - a3 S2, h - a3 C2) - q2   (q2, q3 taken in [0, 2 pi) like the joint limits)

It equals the IK to {_dev(max(fix['max_abs_dev']))} rad (q1 {_dev(fix['max_abs_dev'][0])}, q2
{_dev(fix['max_abs_dev'][1])}, q3 {_dev(fix['max_abs_dev'][2])}) at all {N_CHECK} times, and the
forward kinematics of its joints reproduces the law's points to
{_dev(cmp['fk_of_closed_form_miss_m'])} m.

**What the paper's law gives, and what the time-optimal OCP gives.** The paper's closed forms
are kinematics only: for any chosen v0, w, t_k they return joint curves, and nothing in them
checks a drive. Our law at T = {T_LAW:g} s with the paper's q5(t) needs, of the robot file's
limits (`{ROBOT_FILE}`): {_usage(usage)}; {_verdict(usage, ocp['T'])}. The project's
`constant_acceleration` OCP
(Hermite-Simpson, {OCP_INTERVALS} intervals; same start pose, v0 and end point; w, T and q5(t)
free) finds **T = {ocp['T']:.4f} s with w = {_vec(ocp['w'])} m/s^2**, using {_usage(ocp['usage'])}
({_between(ocp['usage'])}). Its law differs from ours in w (so in the path, bent by v0) and it
chooses q5(t), which the paper fixes by its Lagrange form. At the OCP's nodes its joints meet the
law to {ocp['max_fk_miss_m']:.1e} m and equal the corrected closed form evaluated with the OCP's own
q5 to {ocp['max_closed_form_dev']:.1e} rad (the NLP tolerance): the closed form is the OCP's
solution for q1, q2, q3, once q5 is known. Figs. 6 and 7 show both motions.
"""


def _gripper_cm(q_rows, lengths=LEN_CM) -> np.ndarray:
    """O6 [cm] of joint rows (N, 6) with q5 in cm; NaN rows stay NaN."""
    return np.array([arm_points(q, lengths)[3] for q in q_rows])


def figure_curves(p0, ocp: dict, n: int = 201) -> dict:
    """The curves of Figs. 6 and 7, gripper positions in cm."""
    t = np.linspace(0.0, T_LAW, n)
    q456 = paper_q456(t)
    closed = law_joints(t, p0)
    fixed123 = stages(t, p0)["+ P_xy = sqrt(x^2 + y^2)"]
    return {
        "t": t,
        "closed": 100.0 * np.array([arm_points(q)[3] for q in closed]),
        "law": 100.0 * law_points(t, p0),
        "printed_law": 100.0 * law_points(t, np.zeros(3), V0, W, half=False),
        "printed_fixed": _gripper_cm(np.hstack([fixed123, q456])),
        "ocp_t": ocp["dense_t"], "ocp": 100.0 * ocp["dense_p"],
        "arm_start": 100.0 * arm_points(Q0), "arm_end": 100.0 * arm_points(closed[-1]),
        "arm_ocp_end": 100.0 * arm_points(ocp["dense_q"][-1]),
        "q5_paper": q456[:, 1], "q5_ocp": 100.0 * ocp["dense_q"][:, 4],
    }


def figures(out: Path, c: dict, ocp: dict) -> list[str]:
    """fig6_gripper_coordinates.png, fig7_spatial_trajectory.png (atomic writes)."""
    import os

    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    law_lab = f"law T = {T_LAW:g} s: corrected closed form (FK)"
    ocp_lab = f"time-optimal OCP, T = {ocp['T']:.3f} s"
    pf_lab = "printed q1-q3 with x0, 1/2, P_xy fixed (FK)"
    pl_lab = "printed law v0 t + w t² (no x0, no 1/2)"

    def save(fig, name):
        FigureCanvasAgg(fig)
        fig.savefig(out / f".{name}.tmp.png", dpi=120)
        os.replace(out / f".{name}.tmp.png", out / name)
        return name

    fig = Figure(figsize=(8.0, 10.0), layout="constrained")
    axs = fig.subplots(4, 1, sharex=True)
    for k, ax in enumerate(axs[:3]):
        ax.plot(c["t"], c["closed"][:, k], color="k", lw=2, label=law_lab)
        ax.plot(c["t"][::10], c["law"][::10, k], "o", color="k", ms=4, mfc="none",
                label="law p0 + v0 t + ½ w t²")
        ax.plot(c["ocp_t"], c["ocp"][:, k], color="tab:blue", lw=1.5, label=ocp_lab)
        ax.plot(c["t"], c["printed_fixed"][:, k], "--", color="tab:red", label=pf_lab)
        ax.plot(c["t"], c["printed_law"][:, k], ":", color="0.5", label=pl_lab)
        ax.set_ylabel(f"{'xyz'[k]} [cm]")
        ax.grid(True, alpha=0.3)
    axs[0].legend(fontsize=7, loc="best")
    axs[3].plot(c["t"], c["q5_paper"], color="k", lw=2, label="paper's q5 = Q5 t²/(..) (i5 = i6)")
    axs[3].plot(c["ocp_t"], c["q5_ocp"], color="tab:blue", lw=1.5, label="OCP's q5 (free)")
    axs[3].set_ylabel("q5 [cm]")
    axs[3].legend(fontsize=7, loc="best")
    axs[3].grid(True, alpha=0.3)
    axs[3].set_xlabel("t [s]")
    fig.suptitle(f"Fig. 6 (reproduction): gripper coordinates; law v0 = {_vec(V0, '{:g}')} m/s, "
                 f"w = {_vec(W, '{:g}')} m/s², T = {T_LAW:g} s;\nOCP (same start, v0, end): w = "
                 f"{_vec(ocp['w'], '{:.3f}')} m/s², T = {ocp['T']:.3f} s", fontsize=9)
    names = [save(fig, "fig6_gripper_coordinates.png")]

    fig = Figure(figsize=(8.0, 7.5), layout="constrained")
    ax = fig.add_subplot(projection="3d")
    ax.plot(*c["closed"].T, color="k", lw=2, label=law_lab)
    ax.plot(*c["ocp"].T, color="tab:blue", lw=1.5, label=ocp_lab)
    ax.plot(*c["printed_fixed"].T, "--", color="tab:red", label=pf_lab)
    ax.plot(*c["printed_law"].T, ":", color="0.5", label=pl_lab)
    for key, col, lab in (("arm_start", "0.3", "arm at t = 0"), ("arm_end", "k", "arm at T (law)"),
                          ("arm_ocp_end", "tab:blue", "arm at T (OCP)")):
        ax.plot(*c[key].T, "-o", color=col, lw=1, ms=3, alpha=0.6, label=lab)
    ax.set_xlabel("x [cm]")
    ax.set_ylabel("y [cm]")
    ax.set_zlabel("z [cm]")
    ax.set_aspect("equal")
    ax.legend(fontsize=7, loc="upper left")
    ax.set_title("Fig. 7 (reproduction): spatial trajectory of the gripper (base frame O0)",
                 fontsize=9)
    names.append(save(fig, "fig7_spatial_trajectory.png"))
    return names


@lru_cache(maxsize=1)
def compute() -> tuple:
    """(p0, IK comparison, limit usage of the law, OCP) of this module's law. Its inputs are
    module constants, so it runs once per process (the OCP takes most of ``cycleopt paper``)."""
    from models import load_robot

    robot = load_robot(_repo_file(ROBOT_FILE))
    p0 = robot.tool_position(Q0)
    p_end = law_points(np.array([T_LAW]), p0)[0]
    return p0, compare_with_ik(robot, p0), law_usage(robot, p0), solve_ocp(p0, p_end)


def run(out: Path) -> dict:
    """Compare, solve the OCP, write Figs. 6 and 7 into ``out``; returns the summary section
    and the markdown fragments for table.md and reproduction.md."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    p0, cmp, usage, ocp = compute()
    p_end = law_points(np.array([T_LAW]), p0)[0]
    names = figures(out, figure_curves(p0, ocp), ocp)
    summary = {
        "law": {"p0_m": p0.tolist(), "v0_m_s": V0.tolist(), "w_m_s2": W.tolist(), "T_s": T_LAW,
                "end_m": p_end.tolist(), "q5_coef_cm_s2": Q5_COEF_CM, "usage": usage},
        "ik_check": {k: v for k, v in cmp.items()
                     if k not in ("t", "points", "ik", "q1_half", "arg2", "arg3")},
        "ocp": {"T_s": ocp["T"], "w_m_s2": ocp["w"].tolist(), "status": ocp["status"],
                "iterations": ocp["iterations"], "usage": ocp["usage"],
                "max_fk_miss_m": ocp["max_fk_miss_m"],
                "max_closed_form_dev_rad": ocp["max_closed_form_dev"]},
        "figures": names,
    }
    return {"summary": summary, "ocp": ocp, "table_md": table_md(cmp, p0),
            "reproduction_md": reproduction_md(cmp, ocp, usage, p0)}
