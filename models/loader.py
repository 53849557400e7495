"""Robot file loader (``configs/robots/*.yaml``, format in DESIGN.md) with full validation."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from .robot import JointLimits, Link, Robot
from .transition import JOINT_TYPES
from .validate import Checker, inertia_problem, read_yaml

TOP_KEYS = ("name", "gravity", "joints", "tool", "description", "source")
JOINT_KEYS = ("name", "type", "origin", "alpha", "beta", "a", "b", "limits", "link", "armature")
LIMIT_KEYS = ("position", "velocity", "acceleration", "jerk", "effort", "effort_at_max_velocity")
LINK_KEYS = ("mass", "com", "inertia")
TOOL_KEYS = ("offset", "rpy")
ORIGIN_KEYS = ("xyz", "rpy")
INERTIA_TOL = 1e-9


def read_robot_file(path) -> dict:
    """The mapping of a robot file, ready for ``robot_from_dict`` wherever it is used.

    A ``.urdf`` path becomes ``{urdf: PATH}``; a robot file that names a URDF (and a
    ``joint_limits`` file) gets those paths made absolute, so that the mapping means the same
    once it is copied into a job or a study case (which live in other folders).
    """
    from .urdf import resolve_paths  # the URDF reader stays out of the paper-form path

    p = Path(path)
    if p.suffix.lower() in (".urdf", ".xacro"):
        return resolve_paths({"urdf": p.name}, p.parent)
    return resolve_paths(read_yaml(p, "robot file"), p.parent)


def load_robot(path_or_data, source: str | None = None) -> Robot:
    """Load and validate a robot file (path, a ``.yaml`` or a ``.urdf``) or a read mapping.

    Raises ``ConfigError`` listing every problem (file, key path, value, what was expected).
    """
    if isinstance(path_or_data, dict):
        data, src = path_or_data, source or "<robot>"
    else:
        src = source or str(path_or_data)
        data = read_robot_file(path_or_data)
    return robot_from_dict(data, src)


def _check_inertia(chk: Checker, inertia, path: str, label: str) -> None:
    why = inertia_problem(inertia, INERTIA_TOL)
    if why:
        chk.fail(path, inertia, f"{label}{why}")


def _effort(chk: Checker, value, path: str):
    """An effort limit > 0, or .inf: no limit (a URDF's effort 0)."""
    if isinstance(value, float) and math.isinf(value) and value > 0:
        return value
    return chk.number(value, path, positive=True)


def _origin(chk: Checker, value, path: str):
    """[x, y, z, roll, pitch, yaw] of an ``origin: {xyz, rpy}`` mapping (zeros if absent)."""
    if value is None:
        return [0.0] * 6
    if chk.mapping(value, path, ORIGIN_KEYS) is None:
        return None
    xyz = chk.vector(value.get("xyz"), f"{path}.xyz", 3, default=[0.0, 0.0, 0.0])
    rpy = chk.vector(value.get("rpy"), f"{path}.rpy", 3, default=[0.0, 0.0, 0.0])
    return None if xyz is None or rpy is None else [*xyz, *rpy]


def robot_from_dict(data: dict, src: str, base_dir=None) -> Robot:
    """Validate a robot-file mapping and build its Robot.

    A mapping with ``urdf`` is first turned into the paper's form (``models.urdf``; a relative
    URDF path is relative to ``base_dir``, default the working directory); its gaps (massless
    links, unlimited efforts, missing acceleration limits) are in ``Robot.notes``.
    """
    notes: list[str] = []
    if isinstance(data, dict) and "urdf" in data:
        from .urdf import urdf_robot_dict

        data, notes = urdf_robot_dict(data, src, base_dir)
    chk = Checker(src)
    if chk.mapping(data, "", TOP_KEYS, required=("name", "joints")) is None:
        chk.raise_if()
    name = chk.string(data.get("name"), "name")
    gravity = chk.vector(data.get("gravity"), "gravity", 3, default=[0.0, 0.0, -9.81])
    offset, tool_rpy = _tool(chk, data.get("tool"))
    joints = data.get("joints")
    if not isinstance(joints, list) or not joints:
        if "joints" in data:
            chk.fail("joints", joints, "expected a non-empty list of joints")
        chk.raise_if()
    rows, seen = [], {}
    for i, jd in enumerate(joints):
        row = _joint(chk, jd, f"joints[{i}]", i, seen)
        if row is not None:
            rows.append(row)
    chk.raise_if()
    robot = _robot(name, rows, gravity, offset, tool_rpy, src)
    robot.notes = notes + model_gaps(robot, skip=notes)
    return robot


def _tool(chk: Checker, tool):
    """(offset (3,), rpy (3,)) of the ``tool`` mapping (zeros where absent)."""
    if tool is None:  # absent or null; any other non-mapping (0, [], "") is an error below
        tool = {}
    offset, tool_rpy = [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]
    if chk.mapping(tool, "tool", TOOL_KEYS) is not None:
        offset = chk.vector(tool.get("offset"), "tool.offset", 3, default=[0.0, 0.0, 0.0])
        tool_rpy = chk.vector(tool.get("rpy"), "tool.rpy", 3, default=[0.0, 0.0, 0.0])
    return offset, tool_rpy


def _joint(chk: Checker, jd, p: str, i: int, seen: dict):
    """(name, type, geometry, armature, limits, Link) of ``joints[i]``, or None if it is not
    a mapping (problems collected in ``chk``)."""
    if chk.mapping(jd, p, JOINT_KEYS, required=("name", "type", "limits", "link")) is None:
        return None
    jname = chk.string(jd.get("name"), f"{p}.name")
    label = f"(joint {jname}) " if jname else ""
    if jname is not None:
        if jname in seen:
            chk.fail(f"{p}.name", jname, f"duplicate joint name (also joints[{seen[jname]}])")
        seen[jname] = i
    jtype = chk.string(jd.get("type"), f"{p}.type", JOINT_TYPES) if "type" in jd else None
    geo = {k: chk.number(jd.get(k), f"{p}.{k}", default=0.0) for k in ("alpha", "beta", "a", "b")}
    geo["origin"] = _origin(chk, jd.get("origin"), f"{p}.origin")
    armature = chk.number(jd.get("armature"), f"{p}.armature", nonneg=True, default=0.0)
    lims = _joint_limits(chk, jd, p, label) if "limits" in jd else {}
    lk = _link(chk, jd.get("link"), f"{p}.link", label) if "link" in jd else None
    return jname, jtype, geo, armature, lims, lk


def _joint_limits(chk: Checker, jd: dict, p: str, label: str) -> dict:
    lim = jd.get("limits")
    lims = {}
    if chk.mapping(lim, f"{p}.limits", LIMIT_KEYS,
                   required=("position", "velocity", "effort")) is None:
        return lims
    pos = lim.get("position")
    if pos != [-math.inf, math.inf]:  # [-.inf, .inf]: a continuous joint
        pos = chk.vector(pos, f"{p}.limits.position", 2)
    if pos is not None and not pos[0] < pos[1]:
        chk.fail(f"{p}.limits.position", lim.get("position"),
                 f"{label}expected [lower, upper] with lower < upper")
        pos = None
    lims["position"] = pos
    lims["velocity"] = chk.number(lim.get("velocity"), f"{p}.limits.velocity", positive=True)
    # .inf: no effort limit (a URDF's effort 0); 'cycleopt model' warns
    lims["effort"] = _effort(chk, lim.get("effort"), f"{p}.limits.effort")
    for key in ("acceleration", "jerk", "effort_at_max_velocity"):
        lims[key] = chk.number(lim.get(key), f"{p}.limits.{key}", positive=True, default=None)
    if (lims.get("effort_at_max_velocity") is not None and lims.get("effort") is not None
            and lims["effort_at_max_velocity"] > lims["effort"]):
        chk.fail(f"{p}.limits.effort_at_max_velocity", lim.get("effort_at_max_velocity"),
                 f"{label}must be <= limits.effort ({lims['effort']})")
    return lims


def _link(chk: Checker, link, path: str, label: str) -> Link | None:
    if chk.mapping(link, path, LINK_KEYS, required=("mass",)) is None:
        return None
    # 0 is a massless link (a URDF link without <inertial>); 'cycleopt model' warns
    mass = chk.number(link.get("mass"), f"{path}.mass", nonneg=True) if "mass" in link else None
    com = chk.vector(link.get("com"), f"{path}.com", 3, default=[0.0, 0.0, 0.0])
    inertia = chk.vector(link.get("inertia"), f"{path}.inertia", 6, default=[0.0] * 6)
    if inertia is not None:
        _check_inertia(chk, inertia, f"{path}.inertia", label)
    if mass is None or com is None or inertia is None:
        return None
    return Link(mass, np.array(com), np.array(inertia))


def _robot(name, rows, gravity, offset, tool_rpy, src) -> Robot:
    """The Robot of validated joint rows."""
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
    return Robot(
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
        origin=np.array([r[2]["origin"] for r in rows], dtype=float),
        tool_rpy=np.array(tool_rpy, dtype=float),
    )


def model_gaps(robot: Robot, skip=()) -> list[str]:
    """One line per gap that makes cycle times less than torque- or kinematics-limited:
    massless links, joints without an effort limit, joints without an acceleration limit.
    ``skip``: lines already known (a URDF's own, more precise notes) are not repeated."""
    out = []
    text = " ".join(skip)
    massless = [robot.joint_names[i] for i, lk in enumerate(robot.links) if lk.mass <= 0]
    if massless and "massless" not in text:
        out.append(f"massless links (after joints {', '.join(massless)}): cycle times are not "
                   "torque-limited where inertias are missing or placeholders")
    free = [robot.joint_names[i] for i in np.flatnonzero(~np.isfinite(robot.limits.effort))]
    if free and "effort" not in text:
        out.append(f"no effort limit on {', '.join(free)}: cycle times are not torque-limited "
                   "on these joints")
    no_acc = [robot.joint_names[i]
              for i in np.flatnonzero(~np.isfinite(robot.limits.acceleration))]
    if no_acc:
        out.append(f"no acceleration limit on {', '.join(no_acc)} (a URDF has none: set them with "
                   "joint_limits or joints overrides): TOPP-RA then retimes torque-limited only, "
                   "and straight-line laws may fail on postprocess.path_tolerance (README, known "
                   "issues)")
    return out
