"""Robot file loader (``configs/robots/*.yaml``, format in DESIGN.md) with full validation."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from .robot import JointLimits, Link, Robot
from .transition import JOINT_TYPES
from .validate import Checker, read_yaml

TOP_KEYS = ("name", "gravity", "joints", "tool", "description", "source")
JOINT_KEYS = ("name", "type", "alpha", "beta", "a", "b", "limits", "link", "armature")
LIMIT_KEYS = ("position", "velocity", "acceleration", "jerk", "effort", "effort_at_max_velocity")
LINK_KEYS = ("mass", "com", "inertia")
TOOL_KEYS = ("offset",)
INERTIA_TOL = 1e-9


def load_robot(path_or_data, source: str | None = None) -> Robot:
    """Load and validate a robot file (path) or an already-read mapping.

    Raises ``ConfigError`` listing every problem (file, key path, value, what was expected).
    """
    if isinstance(path_or_data, dict):
        data, src = path_or_data, source or "<robot>"
    else:
        src = source or str(path_or_data)
        data = read_yaml(Path(path_or_data), "robot file")
    return robot_from_dict(data, src)


def _check_inertia(chk: Checker, inertia, path: str, label: str) -> None:
    ixx, iyy, izz, ixy, ixz, iyz = inertia
    tensor = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
    eig = np.linalg.eigvalsh(tensor)
    scale = max(1.0, float(np.max(np.abs(eig))))
    if eig.min() < -INERTIA_TOL * scale:
        chk.fail(path, inertia, f"{label}inertia tensor is not positive semi-definite "
                 f"(principal moments {np.round(eig, 9).tolist()})")
        return
    a, b, c = eig
    if a + b < c - INERTIA_TOL * scale:
        chk.fail(path, inertia, f"{label}principal moments {np.round(eig, 9).tolist()} break the "
                 "triangle inequality (each must be <= the sum of the other two)")


def robot_from_dict(data: dict, src: str) -> Robot:
    chk = Checker(src)
    if chk.mapping(data, "", TOP_KEYS, required=("name", "joints")) is None:
        chk.raise_if()
    name = chk.string(data.get("name"), "name")
    gravity = chk.vector(data.get("gravity"), "gravity", 3, default=[0.0, 0.0, -9.81])
    tool = data.get("tool")
    if tool is None:  # absent or null; any other non-mapping (0, [], "") is an error below
        tool = {}
    offset = [0.0, 0.0, 0.0]
    if chk.mapping(tool, "tool", TOOL_KEYS) is not None:
        offset = chk.vector(tool.get("offset"), "tool.offset", 3, default=[0.0, 0.0, 0.0])
    joints = data.get("joints")
    if not isinstance(joints, list) or not joints:
        if "joints" in data:
            chk.fail("joints", joints, "expected a non-empty list of joints")
        chk.raise_if()

    rows = []
    seen = {}
    for i, jd in enumerate(joints):
        p = f"joints[{i}]"
        if chk.mapping(jd, p, JOINT_KEYS, required=("name", "type", "limits", "link")) is None:
            continue
        jname = chk.string(jd.get("name"), f"{p}.name")
        label = f"(joint {jname}) " if jname else ""
        if jname is not None:
            if jname in seen:
                chk.fail(f"{p}.name", jname, f"duplicate joint name (also joints[{seen[jname]}])")
            seen[jname] = i
        jtype = chk.string(jd.get("type"), f"{p}.type", JOINT_TYPES) if "type" in jd else None
        geo = {k: chk.number(jd.get(k), f"{p}.{k}", default=0.0) for k in ("alpha", "beta", "a", "b")}
        armature = chk.number(jd.get("armature"), f"{p}.armature", nonneg=True, default=0.0)

        lim = jd.get("limits")
        lims = {}
        if "limits" in jd and chk.mapping(lim, f"{p}.limits", LIMIT_KEYS,
                                          required=("position", "velocity", "effort")) is not None:
            pos = chk.vector(lim.get("position"), f"{p}.limits.position", 2)
            if pos is not None and not pos[0] < pos[1]:
                chk.fail(f"{p}.limits.position", lim.get("position"),
                         f"{label}expected [lower, upper] with lower < upper")
                pos = None
            lims["position"] = pos
            for key in ("velocity", "effort"):
                lims[key] = chk.number(lim.get(key), f"{p}.limits.{key}", positive=True)
            for key in ("acceleration", "jerk", "effort_at_max_velocity"):
                lims[key] = chk.number(lim.get(key), f"{p}.limits.{key}", positive=True,
                                       default=None)
            if (lims.get("effort_at_max_velocity") is not None and lims.get("effort") is not None
                    and lims["effort_at_max_velocity"] > lims["effort"]):
                chk.fail(f"{p}.limits.effort_at_max_velocity", lim.get("effort_at_max_velocity"),
                         f"{label}must be <= limits.effort ({lims['effort']})")

        link = jd.get("link")
        lk = None
        if "link" in jd and chk.mapping(link, f"{p}.link", LINK_KEYS, required=("mass",)) is not None:
            mass = chk.number(link.get("mass"), f"{p}.link.mass", positive=True) \
                if "mass" in link else None
            com = chk.vector(link.get("com"), f"{p}.link.com", 3, default=[0.0, 0.0, 0.0])
            inertia = chk.vector(link.get("inertia"), f"{p}.link.inertia", 6,
                                 default=[0.0] * 6)
            if inertia is not None:
                _check_inertia(chk, inertia, f"{p}.link.inertia", label)
            if mass is not None and com is not None and inertia is not None:
                lk = Link(mass, np.array(com), np.array(inertia))
        rows.append((jname, jtype, geo, armature, lims, lk))

    chk.raise_if()
    n = len(rows)

    def arr(key, default=np.inf):
        return np.array([r[4][key] if r[4].get(key) is not None else default for r in rows])

    limits = JointLimits(
        position_lower=np.array([r[4]["position"][0] for r in rows]),
        position_upper=np.array([r[4]["position"][1] for r in rows]),
        velocity=arr("velocity"),
        acceleration=arr("acceleration"),
        jerk=arr("jerk"),
        effort=arr("effort"),
        effort_at_max_velocity=arr("effort_at_max_velocity", default=np.nan),
    )
    robot = Robot(
        name=name,
        joint_names=[r[0] for r in rows],
        joint_types=[r[1] for r in rows],
        alpha=np.array([r[2]["alpha"] for r in rows]),
        beta=np.array([r[2]["beta"] for r in rows]),
        a=np.array([r[2]["a"] for r in rows]),
        b=np.array([r[2]["b"] for r in rows]),
        links=[r[5] for r in rows],
        armature=np.array([r[3] for r in rows]),
        limits=limits,
        gravity=np.array(gravity, dtype=float),
        tool_offset=np.array(offset, dtype=float),
        source=src,
    )
    assert robot.n_dof == n
    return robot
