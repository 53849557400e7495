"""Reproduction of the paper's Cauchy problem (``cycleopt paper``).

The paper (``shared/paper/``, section III) integrates the equations of motion of its 6-DOF arm
under constant generalized forces ``Q`` from rest and prints the solution as quadratic polynomials
``q1(t) .. q6(t)`` and as Figs. 3-5. This module integrates the same Cauchy problem with the
project's own model (``models.robot_from_dict``) and a CasADi CVODES integrator, in the **paper's
units** (cm, kg, s; ``g = 981 cm/s^2``; torques in kg cm^2/s^2, the slider force in kg cm/s^2)
so that the printed numbers can be compared directly. This is the one place of the project that
is not in SI (see DESIGN.md, Units); nothing here is written to a robot file.

The model (``paper_robot_dict``):

* geometry of the printed A01..A56 (revolute_z, revolute_x, revolute_x, revolute_z, prismatic_z,
  revolute_x) with ``a = [a1, a2, a3, a4, 0, a5] = [30, 50, 30, 20, 0, 20] cm``;
* point masses ``m1..m6`` at the frame origins O1..O6 (what the printed potential energy implies),
  no link inertia tensors (the paper gives no values);
* joints 4 and 6 carry only a rotor-like diagonal inertia (``armature``)
  ``J4 = 0.5 (i4^2 m4 + i5^2 m5 + i6^2 m6)`` and ``J6 = 0.5 i6^2 m6``, the coefficients of the
  printed rows 4 and 6. The paper gives no ``i_k``; J4 and J6 are inferred from its printed
  ``q4 = 0.167 t^2`` and ``q6 = 0.239 t^2`` (``J = Q / (2 c)``), so rows 4 and 6 are a consistency
  check of the decoupling in the full coupled simulation, not an independent prediction.

``reproduce(out)`` writes ``table.md``, ``reproduction.md``, ``data.csv``, ``summary.json`` and the
figures ``fig3_rotation_angles.png``, ``fig4_arm_extension.png``, ``fig5_speeds.png``; the
paper's closed-form gripper law and Figs. 6, 7 come from ``ocp.app.paper_law``.
"""

from __future__ import annotations

import json
import logging
import os
from pathlib import Path

import casadi as ca
import numpy as np

from models import robot_from_dict
from models.robot import Robot

from ocp.app.paper_data import (  # noqa: F401  (the paper's data, also paper.X)
    G_CM,
    LENGTHS_CM,
    MASSES,
    Q_PAPER,
    Q0,
    QD0,
    T_END,
    JOINT_TYPES,
    A_CM,
    NAMES,
    UNITS,
    PRINTED,
    J4,
    J6,
)

log = logging.getLogger(__name__)

TABLE_TIMES = (0.0, 0.25, 0.5, 0.75, 1.0)
INTEGRATOR_TOL = 1e-12
N_SAMPLES = 501                                                # data.csv: every 2 ms


def printed(t) -> np.ndarray:
    """The printed polynomials at times ``t`` (shape (N,)), shape (N, 6) [rad, q5 cm]."""
    t = np.asarray(t, dtype=float)[:, None]
    return PRINTED[:, 0] + PRINTED[:, 1] * t + PRINTED[:, 2] * t**2


def printed_rate(t) -> np.ndarray:
    t = np.asarray(t, dtype=float)[:, None]
    return PRINTED[:, 1] + 2.0 * PRINTED[:, 2] * t


def paper_robot_dict(armature=None, gravity: float = G_CM, link_inertia=None) -> dict:
    """The paper's arm as a robot-file mapping, **in paper units** (cm, kg, s).

    armature : (6,) rotor-like diagonal inertia [kg cm^2, q5: kg]; default ``[0, 0, 0, J4, 0, J6]``.
    link_inertia : optional list of 6 inertia lists (kg cm^2 about the frame origin); default none
        (point masses).
    The limits are required by the robot-file format and unused here (the paper states none).
    """
    arm = np.array([0.0, 0.0, 0.0, J4, 0.0, J6] if armature is None else armature, dtype=float)
    joints = []
    for i in range(6):
        link = {"mass": float(MASSES[i])}
        if link_inertia is not None:
            link["inertia"] = [float(v) for v in link_inertia[i]]
        joints.append({
            "name": NAMES[i],
            "type": JOINT_TYPES[i],
            "a": float(A_CM[i]),
            "armature": float(arm[i]),
            "limits": {"position": [-1e6, 1e6], "velocity": 1e9, "effort": 1e12},
            "link": link,
        })
    return {"name": "paper-6dof-cm", "gravity": [0.0, 0.0, -float(gravity)], "joints": joints,
            "description": "paper units: cm, kg, s (ocp.app.paper only)"}


def paper_robot(**kw) -> Robot:
    return robot_from_dict(paper_robot_dict(**kw), "ocp.app.paper (paper units: cm, kg, s)")


def simulate(robot: Robot, times: np.ndarray, q0=Q0, qd0=QD0, tau=Q_PAPER,
             tol: float = INTEGRATOR_TOL) -> tuple[np.ndarray, np.ndarray]:
    """Integrate M(q) q'' + h(q, q') = tau (constant) with CVODES.

    times : (N,) increasing, times[0] is the initial time. Returns q, qd of shape (N, n_dof).
    """
    n = robot.n_dof
    x = ca.SX.sym("x", 2 * n)
    qdd = robot.functions["forward_dynamics"](x[:n], x[n:], ca.DM(tau))
    dae = {"x": x, "ode": ca.vertcat(x[n:], qdd)}
    opts = {"abstol": tol, "reltol": tol, "max_num_steps": 200000}
    integ = ca.integrator("paper_cauchy", "cvodes", dae, float(times[0]),
                          [float(t) for t in times[1:]], opts)
    x0 = np.concatenate([q0, qd0])
    xs = np.array(integ(x0=x0)["xf"]).T
    xs = np.vstack([x0, xs])
    return xs[:, :n], xs[:, n:]


def decoupling_residuals(robot: Robot, states_q: np.ndarray, states_qd: np.ndarray) -> dict:
    """Largest |off-diagonal of M rows 4, 6|, |Coriolis/centrifugal|, |gravity| of rows 4, 6."""
    zero = np.zeros_like(states_qd)
    mass = robot.mass_matrix(states_q)                              # (N, 6, 6)
    bias = robot.inverse_dynamics(states_q, states_qd, zero)       # (N, 6) = C q' + g
    grav = robot.inverse_dynamics(states_q, zero, zero)            # (N, 6)
    out = {"max_abs_bias_all_rows": float(np.max(np.abs(bias)))}
    for j in (3, 5):
        off = np.delete(mass[:, j, :], j, axis=1)
        out[f"q{j + 1}"] = {
            "max_abs_M_offdiag": float(np.max(np.abs(off))),
            "M_diag_min": float(np.min(mass[:, j, j])),
            "M_diag_max": float(np.max(mass[:, j, j])),
            "max_abs_coriolis": float(np.max(np.abs(bias[:, j] - grav[:, j]))),
            "max_abs_gravity": float(np.max(np.abs(grav[:, j]))),
        }
    return out


def potential_checks(robot: Robot, qs: np.ndarray) -> dict:
    """Our P(q) against the printed P (as printed, and with the bracket corrected)."""
    m = MASSES
    a1, a2, a3, a4, a5 = (LENGTHS_CM[k] for k in ("a1", "a2", "a3", "a4", "a5"))
    q2, q3, q5 = qs[:, 1], qs[:, 2], qs[:, 4]
    c2, c3, s2, s3 = np.cos(q2), np.cos(q3), np.sin(q2), np.sin(q3)
    x = a5 * m[5] + a4 * m[3:].sum() + m[4:].sum() * q5
    base = a2 * m[1:].sum() + a1 * m.sum()
    p_printed = G_CM * (base + c2 * (a3 * m[2:].sum() + c3 * x)) - x * s2 * s3
    p_fixed = G_CM * (base + a3 * c2 * m[2:].sum() + (c2 * c3 - s2 * s3) * x)
    ours = np.array([robot.energy(q, np.zeros(6))[1] for q in qs])
    scale = float(np.max(np.abs(ours)))
    return {
        "max_rel_diff_to_corrected_P": float(np.max(np.abs(ours - p_fixed)) / scale),
        "max_rel_diff_to_printed_P": float(np.max(np.abs(ours - p_printed)) / scale),
    }


def _atomic_write(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_text(text)
    os.replace(tmp, path)


def _fmt(v: float) -> str:
    if v != 0.0 and abs(v) < 5e-5:
        return f"{v:.1e}"
    return f"{v:.5f}" if abs(v) < 1e3 else f"{v:.6g}"


def _table_md(t_tab, q_tab, p_tab) -> str:
    lines = [
        "# Paper Cauchy problem: our integration beside the printed solution",
        "",
        ("Paper units: angles in rad, the arm extension q5 in cm, t in s. *ours*: CVODES "
         f"(abstol = reltol = {INTEGRATOR_TOL:g}) on the project's model with point masses at the "
         "frame origins, g = 981 cm/s^2, Q = [100, 10, 10000, 0.1, 0.1, 0.01], q(0) = "
         "[0, 3.14, 4.71, 0, 0, 3.14], q'(0) = 0, rotor-like inertias J4, J6 only on joints 4 and 6 "
         "(inferred from the printed q4, q6; see reproduction.md). *printed*: the paper's polynomials "
         "q1 = -0.005 - 0.003t + 0.007t^2, q2 = 3.1 + 0.128t - 0.011t^2, q3 = 4.507 + 0.588t - "
         "0.049t^2, q4 = 0.167t^2, q5 = 2.298 - 10.948t + 8.342t^2, q6 = 0.239t^2."),
        "",
        "| coordinate | t [s] | ours | printed | ours - printed |",
        "|---|---:|---:|---:|---:|",
    ]
    for j in range(6):
        for k, t in enumerate(t_tab):
            lines.append(f"| {NAMES[j]} [{UNITS[j]}] | {t:.2f} | {_fmt(q_tab[k, j])} | "
                         f"{_fmt(p_tab[k, j])} | {_fmt(q_tab[k, j] - p_tab[k, j])} |")
    lines += [
        "",
        ("The printed q6 = 0.239t^2 omits the stated q6(0) = 3.14 (it is the increment); compared "
         "as an increment:"),
        "",
        "| coordinate | t [s] | ours | printed | ours - printed |",
        "|---|---:|---:|---:|---:|",
    ]
    for k, t in enumerate(t_tab):
        inc = q_tab[k, 5] - Q0[5]
        lines.append(f"| q6 - q6(0) [rad] | {t:.2f} | {inc:.6f} | {p_tab[k, 5]:.6f} | "
                     f"{inc - p_tab[k, 5]:.2e} |")
    return "\n".join(lines) + "\n"


def _csv(times, q, qd) -> str:
    header = "t," + ",".join(NAMES) + "," + ",".join(f"{n}_dot" for n in NAMES)
    rows = [header]
    for k in range(times.size):
        vals = [times[k], *q[k], *qd[k]]
        rows.append(",".join(f"{v:.12g}" for v in vals))
    return "\n".join(rows) + "\n"


def _figures(out: Path, times, q, qd) -> list[str]:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    colors = {"q1": "tab:blue", "q2": "tab:orange", "q3": "tab:green", "q4": "tab:red",
              "q5": "tab:purple", "q6": "tab:brown"}
    pr, prd = printed(times), printed_rate(times)
    written = []

    def save(fig, name):
        FigureCanvasAgg(fig)
        fig.savefig(out / f".{name}.tmp.png", dpi=120)
        os.replace(out / f".{name}.tmp.png", out / name)
        written.append(name)

    # Fig. 3: rotation angles
    fig = Figure(figsize=(8.0, 9.0), layout="constrained")
    axs = fig.subplots(3, 1, sharex=True)
    for j in (1, 2):
        axs[0].plot(times, q[:, j], color=colors[NAMES[j]], label=f"{NAMES[j]} (ours)")
        axs[0].plot(times, pr[:, j], "--", color=colors[NAMES[j]], label=f"{NAMES[j]} (printed)")
    axs[0].set_ylabel("angle [rad]")
    axs[0].set_title("(a) shoulder q2 and elbow q3")
    for j in (3, 5):
        ours = q[:, j] - Q0[j]
        lab = NAMES[j] if Q0[j] == 0 else f"{NAMES[j]} - {Q0[j]:g}"
        axs[1].plot(times, ours, color=colors[NAMES[j]], lw=3, alpha=0.5, label=f"{lab} (ours)")
        axs[1].plot(times, pr[:, j], "--", color="k" if j == 3 else "0.4",
                    label=f"{NAMES[j]} = {PRINTED[j, 2]:g} t² (printed)")
    axs[1].set_ylabel("angle [rad]")
    axs[1].set_title("(b) roll q4 and wrist q6 (q6 as increment; the printed q6 omits q6(0) = 3.14)")
    axs[2].plot(times, q[:, 0], color=colors["q1"], label="q1 (ours)")
    axs[2].plot(times, pr[:, 0], "--", color=colors["q1"], label="q1 (printed)")
    axs[2].set_ylabel("angle [rad]")
    axs[2].set_title("(c) base turn q1")
    axs[2].set_xlabel("t [s]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="best")
    fig.suptitle("Fig. 3 (reproduction): rotation angles of the links, solid = ours, "
                 "dashed = printed polynomials", fontsize=10)
    save(fig, "fig3_rotation_angles.png")

    # Fig. 4: arm extension
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    axs = fig.subplots(2, 1, sharex=True)
    for ax in axs:
        ax.plot(times, q[:, 4], color=colors["q5"], label="q5 (ours)")
        ax.plot(times, pr[:, 4], "--", color="k", label="q5 (printed)")
        ax.plot(times, 0.5 * G_CM * times**2, ":", color="0.5", label="g t²/2 (free fall)")
        ax.set_ylabel("q5 [cm]")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8, loc="upper left")
    axs[0].set_title("(a) full range")
    axs[1].set_ylim(-5.0, 15.0)
    axs[1].set_title("(b) zoom on |q5| < 15 cm (the printed polynomial)")
    axs[1].set_xlabel("t [s]")
    fig.suptitle("Fig. 4 (reproduction): extension of the arm q5 [cm]", fontsize=10)
    save(fig, "fig4_arm_extension.png")

    # Fig. 5: generalized speeds
    fig = Figure(figsize=(8.0, 6.5), layout="constrained")
    axs = fig.subplots(2, 1, sharex=True)
    for j in (0, 1, 2, 3, 5):
        axs[0].plot(times, qd[:, j], color=colors[NAMES[j]], label=f"{NAMES[j]}' (ours)")
        axs[0].plot(times, prd[:, j], "--", color=colors[NAMES[j]], lw=1,
                    label=f"{NAMES[j]}' (printed)")
    axs[0].set_ylabel("speed [rad/s]")
    axs[0].set_title("(a) rotation speeds")
    axs[0].legend(fontsize=7, ncol=2, loc="best")
    axs[1].plot(times, qd[:, 4], color=colors["q5"], label="q5' (ours)")
    axs[1].plot(times, prd[:, 4], "--", color="k", label="q5' (printed)")
    axs[1].plot(times, G_CM * times, ":", color="0.5", label="g t (free fall)")
    axs[1].set_ylabel("speed [cm/s]")
    axs[1].set_title("(b) extension speed")
    axs[1].legend(fontsize=8, loc="upper left")
    axs[1].set_xlabel("t [s]")
    for ax in axs:
        ax.grid(True, alpha=0.3)
    fig.suptitle("Fig. 5 (reproduction): generalized speeds, solid = ours, dashed = derivative "
                 "of the printed polynomials", fontsize=10)
    save(fig, "fig5_speeds.png")
    return written


def reproduce(out: Path) -> dict:
    """Integrate the paper's Cauchy problem, compare with the printed solution, write ``out``.

    Returns a summary dict (also written as ``summary.json``); numbers in paper units.
    """
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    times = np.linspace(0.0, T_END, N_SAMPLES)
    robot = paper_robot()
    q, qd = simulate(robot, times)
    q_loose, qd_loose = simulate(robot, times, tol=1e-10)

    # closed forms of rows 4 and 6
    q4_closed = Q0[3] + Q_PAPER[3] / (2.0 * J4) * times**2
    q6_closed = Q0[5] + Q_PAPER[5] / (2.0 * J6) * times**2
    dev_q4 = float(np.max(np.abs(q[:, 3] - q4_closed)))
    dev_q6 = float(np.max(np.abs(q[:, 5] - q6_closed)))
    dev_q4d = float(np.max(np.abs(qd[:, 3] - Q_PAPER[3] / J4 * times)))
    dev_q6d = float(np.max(np.abs(qd[:, 5] - Q_PAPER[5] / J6 * times)))

    # structure of rows 4 and 6: random states and the simulated trajectory
    rng = np.random.default_rng(0)
    rq = rng.uniform(-np.pi, np.pi, (200, 6))
    rq[:, 4] = rng.uniform(-50.0, 500.0, 200)
    rqd = rng.uniform(-5.0, 5.0, (200, 6))
    rqd[:, 4] = rng.uniform(-1000.0, 1000.0, 200)
    structure = {"random_states": decoupling_residuals(robot, rq, rqd),
                 "trajectory": decoupling_residuals(robot, q, qd)}

    # regularity of M: point masses only, and the block of joints 1, 2, 3, 5
    point_only = paper_robot(armature=np.zeros(6))
    m_point = point_only.mass_matrix(Q0)
    block = [0, 1, 2, 4]
    m_traj = robot.mass_matrix(q[::10])
    eig_block = [np.linalg.eigvalsh(mk[np.ix_(block, block)]).min() for mk in m_traj]
    regularity = {
        "point_masses_only_rank_at_q0": int(np.linalg.matrix_rank(m_point)),
        "point_masses_only_rows_4_6_zero": bool(np.all(m_point[[3, 5], :] == 0.0)),
        "joints_1235_min_eigenvalue_along_trajectory": float(min(eig_block)),
        "joints_1235_max_condition_along_trajectory": float(
            max(np.linalg.cond(mk[np.ix_(block, block)]) for mk in m_traj)),
        "M11_min_along_trajectory": float(np.min(m_traj[:, 0, 0])),
        "extra_armature_joints_1235": 0.0,
    }

    # energy balance: T + P - Q.(q - q0) is constant for constant Q
    energies = np.array([robot.energy(q[k], qd[k]) for k in range(0, times.size, 10)])
    work = (q[::10] - Q0) @ Q_PAPER
    balance = energies[:, 0] + energies[:, 1] - work
    energy_rel = float(np.max(np.abs(balance - balance[0])) / np.max(np.abs(energies[:, 0])))

    # joint 1 is cyclic (T, P independent of q1): its momentum M11 q1' + sum_j M1j qj' = Q1 t
    m_all = robot.mass_matrix(q)
    momentum1 = np.einsum("nj,nj->n", m_all[:, 0, :], qd)
    momentum1_dev = float(np.max(np.abs(momentum1 - Q_PAPER[0] * times)))
    # forearm direction z3 = (.., -sin(q2 + q3), cos(q2 + q3)): angle from hanging straight down
    forearm_from_down = q[:, 1] + q[:, 2] - 3.0 * np.pi

    # sensitivities and variants (same integrator)
    # (a) the link inertias of rows 1-3 that the paper's equations contain but does not quantify;
    #     their known part has the size of J4 (row 3: 0.5(i3^2 m3 + i4^2 m4 + ...) >= J4)
    sens_robot = paper_robot(armature=[J4, J4, J4, J4, 0.0, J6])
    q_sens, _ = simulate(sens_robot, times)
    sens = np.max(np.abs(q_sens - q), axis=0)
    # (b) rigid-body (not rotor-like) inertia of the same size on links 4 and 6: rows 4, 6 couple
    inert = [[0.0] * 6 for _ in range(6)]
    inert[3] = [J4 / 2, J4 / 2, J4, 0.0, 0.0, 0.0]   # axisymmetric about z4 (the joint-4 axis)
    inert[5] = [J6, J6 / 2, J6 / 2, 0.0, 0.0, 0.0]   # axisymmetric about x6 (the joint-6 axis)
    rigid = paper_robot(armature=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0], link_inertia=inert)
    q_rig, qd_rig = simulate(rigid, times)
    rigid_structure = decoupling_residuals(rigid, q_rig, qd_rig)
    rigid_dev = {
        "q4": float(np.max(np.abs(q_rig[:, 3] - q4_closed))),
        "q6": float(np.max(np.abs(q_rig[:, 5] - q6_closed))),
        "max_abs_M41": float(np.max(np.abs(rigid.mass_matrix(q_rig)[:, 3, 0]))),
        "q6_minus_closed_at_1s": float(q_rig[-1, 5] - q6_closed[-1]),
        "delta_q2_plus_q3_at_1s": float(q_rig[-1, 1] + q_rig[-1, 2] - Q0[1] - Q0[2]),
    }
    # (c) gravity variants: none, and g = 9.81 (SI number with cm lengths)
    variants = {}
    for label, g in (("g=0", 0.0), ("g=9.81", 9.81)):
        qv, _ = simulate(paper_robot(gravity=g), times)
        variants[label] = {"q_at_1s": qv[-1].tolist(),
                           "increment_at_1s": (qv[-1] - Q0).tolist(),
                           "max_abs_diff_to_printed": np.max(np.abs(qv - printed(times)),
                                                             axis=0).tolist()}

    t_idx = [round(t / T_END * (N_SAMPLES - 1)) for t in TABLE_TIMES]
    q_tab, p_tab = q[t_idx], printed(np.array(TABLE_TIMES))
    pr_all = printed(times)
    qdd0 = np.asarray(robot.forward_dynamics(Q0, QD0, Q_PAPER)).ravel()
    grav0 = np.asarray(robot.gravity_torque(Q0)).ravel()
    pot = potential_checks(robot, np.vstack([q[::50], rq[:50]]))

    summary = {
        "units": "cm, kg, s; angles rad; torques kg cm^2/s^2; slider force kg cm/s^2",
        "g_cm_s2": G_CM,
        "Q": Q_PAPER.tolist(),
        "q0": Q0.tolist(),
        "J4_kg_cm2": J4,
        "J6_kg_cm2": J6,
        "integrator": {"plugin": "cvodes", "abstol": INTEGRATOR_TOL, "reltol": INTEGRATOR_TOL,
                       "samples": N_SAMPLES,
                       "max_abs_diff_vs_tol_1e-10": np.max(np.abs(q - q_loose), axis=0).tolist(),
                       "max_abs_speed_diff_vs_tol_1e-10": np.max(np.abs(qd - qd_loose),
                                                                 axis=0).tolist()},
        "closed_forms": {"max_abs_dev_q4": dev_q4, "max_abs_dev_q6": dev_q6,
                         "max_abs_dev_q4_dot": dev_q4d, "max_abs_dev_q6_dot": dev_q6d},
        "rows_4_6_structure": structure,
        "regularity": regularity,
        "energy_balance_max_rel": energy_rel,
        "joint1_momentum_max_abs_dev": momentum1_dev,
        "forearm_angle_from_down_rad": {
            "t0": float(forearm_from_down[0]),
            "t0.5": float(forearm_from_down[(N_SAMPLES - 1) // 2]),
            "t1": float(forearm_from_down[-1]),
            "monotonic": bool(np.all(np.diff(forearm_from_down) >= 0.0)),
            "max_rate": float(np.max(qd[:, 1] + qd[:, 2])),
            "t_of_max_rate": float(times[np.argmax(qd[:, 1] + qd[:, 2])])},
        "q3_max": {"value": float(q[:, 2].max()), "t": float(times[np.argmax(q[:, 2])])},
        "q2_min": {"value": float(q[:, 1].min()), "t": float(times[np.argmin(q[:, 1])])},
        "printed_increment_at_1s": (printed(np.array([T_END]))[0] - PRINTED[:, 0]).tolist(),
        "qdd0": qdd0.tolist(),
        "gravity_load_at_q0": grav0.tolist(),
        "q_at_1s": q[-1].tolist(),
        "qd_at_1s": qd[-1].tolist(),
        "q_range": {"min": q.min(axis=0).tolist(), "max": q.max(axis=0).tolist()},
        "printed_at_0": PRINTED[:, 0].tolist(),
        "printed_slope_at_0": PRINTED[:, 1].tolist(),
        "max_abs_diff_to_printed": np.max(np.abs(q - pr_all), axis=0).tolist(),
        "q6_increment_max_abs_diff_to_printed": float(
            np.max(np.abs(q[:, 5] - Q0[5] - pr_all[:, 5]))),
        "sensitivity_armature_J4_on_joints_123": sens.tolist(),
        "rigid_body_inertia_links_4_6": {"closed_form_dev": rigid_dev,
                                         "structure": rigid_structure},
        "gravity_variants": variants,
        "potential_energy": pot,
        "q5_free_fall_reference_cm": 0.5 * G_CM * T_END**2,
    }

    # the paper's closed-form gripper law (Figs. 6, 7): its own module, appended to the reports
    from ocp.app.paper_law import run as run_gripper_law

    law = run_gripper_law(out)
    summary["gripper_law"] = law["summary"]

    _atomic_write(out / "table.md", _table_md(TABLE_TIMES, q_tab, p_tab) + law["table_md"])
    _atomic_write(out / "data.csv", _csv(times, q, qd))
    _atomic_write(out / "reproduction.md",
                  _reproduction_md(summary, q, times) + law["reproduction_md"])
    summary["figures"] = _figures(out, times, q, qd) + law["summary"]["figures"]
    _atomic_write(out / "summary.json", json.dumps(summary, indent=2) + "\n")
    log.info("paper reproduction written to %s", out)
    return summary


def _e(v: float) -> str:
    return f"{v:.1e}"


def _reproduction_md(s: dict, q: np.ndarray, times: np.ndarray) -> str:
    """The reproduction report; every number comes from ``s`` (this run)."""
    cf = s["closed_forms"]
    st_r, st_t = s["rows_4_6_structure"]["random_states"], s["rows_4_6_structure"]["trajectory"]
    reg = s["regularity"]
    q1s, qd1s = s["q_at_1s"], s["qd_at_1s"]
    rng_min, rng_max = s["q_range"]["min"], s["q_range"]["max"]
    g0 = s["gravity_load_at_q0"]
    sens = s["sensitivity_armature_J4_on_joints_123"]
    rig = s["rigid_body_inertia_links_4_6"]["closed_form_dev"]
    var = s["gravity_variants"]
    pinc = s["printed_increment_at_1s"]
    fa = s["forearm_angle_from_down_rad"]
    integ = s["integrator"]
    coriolis = max(st_r["q4"]["max_abs_coriolis"], st_r["q6"]["max_abs_coriolis"],
                   st_t["q4"]["max_abs_coriolis"], st_t["q6"]["max_abs_coriolis"])
    offdiag = max(st_r["q4"]["max_abs_M_offdiag"], st_r["q6"]["max_abs_M_offdiag"],
                  st_t["q4"]["max_abs_M_offdiag"], st_t["q6"]["max_abs_M_offdiag"])
    gravity = max(st_r["q4"]["max_abs_gravity"], st_r["q6"]["max_abs_gravity"],
                  st_t["q4"]["max_abs_gravity"], st_t["q6"]["max_abs_gravity"])
    bias_scale = st_r["max_abs_bias_all_rows"]

    def inc(label, j):
        return f"{var[label]['increment_at_1s'][j]:+.3f}"

    text = f"""# Reproduction of the paper's Cauchy problem

Generated by `cycleopt paper` (`ocp/paper.py`); numbers from this run, also in `summary.json`.
Files: `table.md` (our q1..q6 at t = 0, 0.25, 0.5, 0.75, 1 s beside the printed polynomials),
`data.csv` (t, q1..q6, q1'..q6' every {T_END / (N_SAMPLES - 1) * 1000:g} ms),
`fig3_rotation_angles.png`, `fig4_arm_extension.png`, `fig5_speeds.png` (the paper's Figs. 3-5;
solid = ours, dashed = printed polynomials), `fig6_gripper_coordinates.png`,
`fig7_spatial_trajectory.png` (the paper's Figs. 6, 7: its gripper law in closed form beside the
project's time-optimal OCP; last section).

## Problem and model

The paper's section III, in **its own units** (cm, kg, s): g = 981 cm/s^2; a1..a5 = 30, 50, 30,
20, 20 cm (the printed a6 = 10 cm enters neither A01..A56 nor x06, y06, z06); m1..m6 = 200, 100,
30, 20, 10, 30 kg; constant generalized forces Q = [100, 10, 10000, 0.1, 0.1, 0.01] (torques in
kg cm^2/s^2 = 1e-4 N m, the slider force Q5 in kg cm/s^2 = 1e-2 N; in SI Q = [0.01, 0.001, 1,
1e-5 N m, 0.001 N, 1e-6 N m]); q(0) = [0, 3.14, 4.71, 0, 0, 3.14] (q5 in cm), q'(0) = 0;
t in [0, 1] s. Integrated with CasADi CVODES, abstol = reltol = {integ['abstol']:g}, on the
project's model (`models.robot_from_dict`, the paper's transition matrices and matrix Lagrange
equations) with the paper geometry in cm and **point masses at the frame origins O1..O6** (what
the printed potential energy implies). Accuracy: the run differs from one at tolerance 1e-10 by
at most {_e(max(integ['max_abs_diff_vs_tol_1e-10'][j] for j in (0, 1, 2, 3, 5)))} rad and
{_e(integ['max_abs_diff_vs_tol_1e-10'][4])} cm; the energy balance T + P - Q.(q - q0) (constant
for constant Q) holds to {_e(s['energy_balance_max_rel'])} relative; joint 1 is cyclic, and its
momentum sum_j M1j qj' equals Q1 t to {_e(s['joint1_momentum_max_abs_dev'])} kg cm^2/s.

The paper gives no i_k. Joints 4 and 6 get a rotor-like diagonal inertia (`armature`)
J4 = 0.5(i4^2 m4 + i5^2 m5 + i6^2 m6) and J6 = 0.5 i6^2 m6, the coefficients of q4'' and q6'' in
its printed rows 4 and 6, **inferred from its printed solution**: J4 = Q4/(2 * 0.167) =
{J4:.6f} kg cm^2, J6 = Q6/(2 * 0.239) = {J6:.6f} kg cm^2.

Regularity of M: with point masses only, M is singular (rank {reg['point_masses_only_rank_at_q0']}
of 6 at q0): rows and columns 4 and 6 are identically zero, because q4 and q6 move no mass. J4
and J6 remove that. The block of joints 1, 2, 3, 5 is regular without any added inertia along the
whole trajectory (smallest eigenvalue {reg['joints_1235_min_eigenvalue_along_trajectory']:.1f},
M11 >= {reg['M11_min_along_trajectory']:.0f} kg cm^2, condition number <=
{reg['joints_1235_max_condition_along_trajectory']:.1e}); so **no armature is added on joints 1,
2, 3, 5**. (M11 would vanish only if O3..O6 all lay on the vertical axis, q2 = k pi and
q2 + q3 = k pi, which this motion does not reach.) m1 and m2 sit on the axes of joints 1 and 2
and never move; they drop out of the dynamics.

## Reproduced: the closed forms of rows 4 and 6

Our q4(t) equals 0.167 t^2 to {_e(cf['max_abs_dev_q4'])} rad and q6(t) - 3.14 equals 0.239 t^2 to
{_e(cf['max_abs_dev_q6'])} rad over [0, 1] s (speeds: {_e(cf['max_abs_dev_q4_dot'])} and
{_e(cf['max_abs_dev_q6_dot'])} rad/s), in the full coupled nonlinear simulation while the other
joints swing widely. Since J4 and J6 were taken from these very coefficients, this is a
**consistency check of the decoupling, not an independent prediction** of the paper's numbers.

The rows decouple exactly under these assumptions (sufficient; the counterexample below shows
that the second is not a formality):

1. every link is a point mass at its frame origin. O4 = O3 + a4 z3, O5 = O4 + q5 z3 and
   O6 = O5 + a5 z3 lie on the joint 4 axis (z3 through O3), and O6 lies on the joint 6 axis
   (x6 through O6), so q4 and q6 move no mass: T and P of the masses do not depend on q4, q6,
   q4', q6';
2. the only inertia of joints 4 and 6 is a constant diagonal term 1/2 J q'^2 in the joint rate
   alone (a reflected rotor inertia), not a rigid-body inertia tensor of links 4-6, which would
   enter T through the links' absolute angular velocity;
3. no friction, constant Q4, Q6 (the paper's case) and q4'(0) = q6'(0) = 0.

Then rows 4 and 6 read J4 q4'' = Q4 and J6 q6'' = Q6, whatever the other joints do. Checked on
the model at 200 random states and along the trajectory: the off-diagonal entries of M's rows 4
and 6 are {offdiag:g}, their gravity terms {gravity:g}, their Coriolis/centrifugal terms at most
{_e(coriolis)} (round-off; the bias terms of the other rows reach {bias_scale:.1e}). Assumption 2
matters: the same inertias as rigid-body tensors of links 4 and 6 (axisymmetric about the joint
axes) give M41 up to {rig['max_abs_M41']:.2f} kg cm^2, q4 off the closed form by
{_e(rig['q4'])} rad and q6 off by {rig['q6']:.2f} rad: a wrist body keeps its orientation in
space while the forearm swings, so q6 - (3.14 + 0.239 t^2) = {rig['q6_minus_closed_at_1s']:.3f}
rad ~ -(Delta q2 + Delta q3) = {-rig['delta_q2_plus_q3_at_1s']:.3f} rad at t = 1 s.

## Not reproduced: q1, q2, q3, q5

**The printed polynomials contradict the stated initial values.** q1(0) = -0.005 != 0,
q2(0) = 3.1 != 3.14, q3(0) = 4.507 != 4.71, q5(0) = 2.298 != 0 (and the printed q6 = 0.239 t^2
gives q6(0) = 0 != 3.14: it is the increment), and the printed initial slopes -0.003, 0.128,
0.588, -10.948 are nonzero although q'(0) = 0. No solution of the stated Cauchy problem can be
these polynomials; the paper does not say how they were obtained.

**What actually happens (units).** With lengths in cm and g = 981 cm/s^2, the gravity load at q0
is {-g0[1]:.3e} kg cm^2/s^2 on joint 2 and {-g0[2]:.3e} on joint 3 ({-g0[1] * 1e-4:.0f} N m)
against Q2 = 10 and Q3 = 10000 (0.001 and 1 N m), and the slider carries {(MASSES[4] + MASSES[5]) * G_CM:.0f}
kg cm/s^2 of weight against Q5 = 0.1. The drives are negligible; the arm moves under gravity. At q0
the upper arm hangs down from O2 (q2 = 3.14) and the forearm is horizontal (q2 + q3 = 7.85 ~
5 pi/2). The forearm falls (q3''(0) = {s['qdd0'][2]:.2f} rad/s^2) towards hanging straight down:
its absolute angle q2 + q3 - 3 pi goes from {fa['t0']:.3f} rad to {fa['t0.5']:.3f} rad at
0.5 s and {fa['t1']:.3f} rad at 1 s ({'monotonically' if fa['monotonic'] else 'not monotonically'}),
its rate peaking at {fa['max_rate']:.2f} rad/s (t = {fa['t_of_max_rate']:.2f} s) and then dropping
as the slider runs out (a lengthening pendulum). Relative to it the upper arm swings back and
forth as in a double pendulum: q2 in [{rng_min[1]:.3f}, {rng_max[1]:.3f}] ({s['q2_min']['value']:.3f}
at t = {s['q2_min']['t']:.2f} s, {q1s[1]:.3f} at 1 s), while q3 overshoots from 4.71 to
{s['q3_max']['value']:.3f} (t = {s['q3_max']['t']:.2f} s) and ends at {q1s[2]:.3f}. The unlimited slider slides out
of the falling forearm almost in free fall: q5(1) = {q1s[4]:.1f} cm against g t^2/2 =
{s['q5_free_fall_reference_cm']:.1f} cm (q5'(1) = {qd1s[4]:.0f} cm/s exceeds g t = 981 cm/s
through the centrifugal and coupling terms), where the printed q5 stays within [-1.3, 2.3] cm. q1 turns slowly
under Q1 = 100: q1(1) = {q1s[0]:.4f} rad (printed -0.001). The largest differences to the printed
polynomials over [0, 1] s are {s['max_abs_diff_to_printed'][0]:.4f} rad (q1),
{s['max_abs_diff_to_printed'][1]:.3f} rad (q2), {s['max_abs_diff_to_printed'][2]:.3f} rad (q3) and
{s['max_abs_diff_to_printed'][4]:.1f} cm (q5).

Neither g = 0 nor g = 9.81 makes the printed curves appear either. Increments q(1) - q(0) of q2, q3, q5:
printed {pinc[1]:+.3f}, {pinc[2]:+.3f}, {pinc[4]:+.3f}; ours with g = 0: {inc('g=0', 1)},
{inc('g=0', 2)}, {inc('g=0', 4)}; with g = 9.81 (the SI number with cm lengths):
{inc('g=9.81', 1)}, {inc('g=9.81', 2)}, {inc('g=9.81', 4)}; with g = 981: {q1s[1] - Q0[1]:+.3f},
{q1s[2] - Q0[2]:+.3f}, {q1s[4] - Q0[4]:+.1f}.

**The printed q5 closed form ignores terms of its own row 5.** q5 = t^2 Q5/(i5^2 m5 + i6^2 m6)
(used again in a6 = a4 + a5 + q5) drops the gravity term (m5 + m6) g C11 and the centrifugal
terms -(m5 + m6)(...)(q2'^2, q3'^2, q1'^2) that the printed row 5 contains, and its denominator
does not even match that row: the coefficient of q5'' there is m5 + m6 (a mass), so without
gravity and centrifugal terms row 5 would give q5 = Q5 t^2/(2(m5 + m6)) = {Q_PAPER[4] / (2 * (MASSES[4] + MASSES[5])):.5f} t^2 cm.
The printed polynomial 2.298 - 10.948 t + 8.342 t^2 is neither.

**Omitted inertias.** The printed rows 1-3 contain link-inertia terms (0.5 i_k^2 m_k and the
combinations k15, k25, k36, k45, k46, k5, k6, k56, none of them defined or given numbers); row 3's
coefficient 0.5(i3^2 m3 + i4^2 m4 + i5^2 m5 + i6^2 m6) is at least J4. We omit them (point
masses). Their size, if the i_k are those implied by J4 and J6, is negligible: adding J4 as armature
on joints 1, 2, 3 changes q1 by {_e(sens[0])} rad, q2 and q3 by <= {_e(max(sens[1], sens[2]))} rad,
q5 by {_e(sens[4])} cm (against M22 ~ 1.4e5 kg cm^2). The paper gives no i3.

**Misprinted potential energy.** The printed P = g(a2 sum_2..6 m + a1 sum_1..6 m + C2(a3 sum_3..6 m
+ C3 X)) - X S2 S3, X = a5 m6 + a4(m4 + m5 + m6) + (m5 + m6) q5, leaves -X S2 S3 outside the
factor g (dimensionally inconsistent). The frame origins give P = g(a1 sum_1..6 m + a2 sum_2..6 m +
a3 C2 sum_3..6 m + (C2 C3 - S2 S3) X); our model's P equals that to
{_e(s['potential_energy']['max_rel_diff_to_corrected_P'])} (relative) and differs from the printed
form by up to {100 * s['potential_energy']['max_rel_diff_to_printed_P']:.0f} % of max |P| on the
sampled states.

**Gripper law.** The paper writes x_k = x0 + v_x0 t_k + w_x t_k^2 together with
v_x = v_x0 + w_x t_k; for w the acceleration the position law needs the factor 1/2,
x = x0 + v0 t + w t^2/2 (as printed, w would be half the acceleration and the velocity law would
read v0 + 2 w t).

**Smaller points.** The paper says the printed solution is that of "three differential
equations" although four remain (rows 1, 2, 3, 5). The printed q4, q6 closed forms do agree with
its printed rows 4 and 6: 0.5 (sum i_k^2 m_k) q'' = Q from rest integrates to
q = Q t^2 / (sum i_k^2 m_k).
"""
    return text
