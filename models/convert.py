"""``cycleopt convert``: a URDF chain written as a robot file in the paper's own form.

The URDF loader gives every joint an ``origin`` and a bare ``revolute_z``/``prismatic_z``. Where
the chain admits it, the origins are absorbed into the paper's A(alpha, beta, a, b) =
Tz(a) Rz(alpha) Tx(b) Rx(beta), which is standard Denavit-Hartenberg Rz(theta) Tz(d) Tx(a_DH)
Rx(alpha_DH) with alpha = theta offset, a = d, b = a_DH, beta = alpha_DH (Tz and Rz commute).
Only the first joint keeps an ``origin`` (the base transform, world -> DH frame 0) and the tool
carries the rest (tip frame in the last DH frame).

DH frames (computed at q = 0 from the joint axis lines L_1..L_n in the world): z_{j} lies on
L_{j+1}, with the joint's own positive direction (so q keeps its sign); x_j is the common normal
of L_j and L_{j+1} (for parallel axes the one through the previous origin, d = 0), its sign
chosen so that the joint offset theta is within +-90 deg (0 where possible, as the makers' DH
tables are); frame 0 sits on L_1 at the foot of the world origin with x_0 = x_1; frame n is
frame n-1 moved along L_n to the foot of the tip origin. The DH form is kept only if it
reproduces the origin form (pose and inverse dynamics at random states, 1e-10 relative) and
no length exceeds ``MAX_DH_LENGTH`` (nearly parallel skew axes); else the origins are written.
"""

from __future__ import annotations

import json
import math
import textwrap
from pathlib import Path

import numpy as np
import yaml

from .dynamics import pose_matrix
from .errors import ConfigError
from .loader import read_robot_file, robot_from_dict
from .robot import transform_body
from .urdf import rpy_of, urdf_robot

MAX_DH_LENGTH = 10.0  # m: beyond this the common normals of nearly parallel axes run away
AGREE_REL = 1e-10  # DH form vs origin form, pose and inverse dynamics
EPS = 1e-9


def _unit(v):
    return v / np.linalg.norm(v)


def _link_frames(robot) -> list[np.ndarray]:
    """World pose at q = 0 of each link frame. (``call`` with a list: a casadi Function of one
    output, a one-joint arm's, returns that output bare, not a tuple of one.)"""
    return [np.array(f) for f in robot.functions["frames"].call([np.zeros(robot.n_dof)])]


def _axis_frames(robot) -> list[np.ndarray]:
    """World pose at q = 0 of each joint's z-frame (its axis is the frame's z through its
    origin): the frame after joint j's origin, before A_j."""
    frames = _link_frames(robot)
    out, prev = [], np.eye(4)
    for j in range(robot.n_dof):
        o = robot.origin[j]
        out.append(prev @ pose_matrix(o[0:3], o[3:6]))
        prev = frames[j]
    return out


def _theta(x_prev, x_new, z) -> float:
    return math.atan2(float(np.cross(x_prev, x_new) @ z), float(x_prev @ x_new))


def _dh_frames(axes: list[np.ndarray], tip: np.ndarray) -> list[np.ndarray]:
    """DH frames D_0..D_n (4x4, world) from the joint z-frames and the tip pose (q = 0)."""
    n = len(axes)
    z = [a[0:3, 2] for a in axes] + [axes[-1][0:3, 2]]
    p = [a[0:3, 3] for a in axes]
    origins = [p[0] + ((np.zeros(3) - p[0]) @ z[0]) * z[0]]  # foot of the world origin on L_1
    xs: list[np.ndarray | None] = [None]
    for j in range(1, n):
        zp, zj, op = z[j - 1], z[j], origins[j - 1]
        cross = np.cross(zp, zj)
        if np.linalg.norm(cross) < EPS:  # parallel: the normal through the previous origin
            oj = p[j] + ((op - p[j]) @ zj) * zj
            x = oj - op
            x = _unit(x) if np.linalg.norm(x) > EPS else (xs[-1] if xs[-1] is not None
                                                          else _perpendicular(zp))
        else:  # skew or intersecting: the unique common normal
            w = p[j] - op
            a_, b_, c_ = zp @ zp, zp @ zj, zj @ zj
            d_, e_ = zp @ w, zj @ w
            den = a_ * c_ - b_ * b_
            t = (b_ * d_ - a_ * e_) / den  # parameter on L_{j+1}
            oj = p[j] + t * zj
            x = _unit(cross)
        if xs[-1] is not None and _theta(xs[-1], x, zp) > math.pi / 2 + 1e-12 or \
                xs[-1] is not None and _theta(xs[-1], x, zp) <= -math.pi / 2 - 1e-12:
            x = -x  # the offset closest to 0 (makers' tables)
        origins.append(oj)
        xs.append(x)
    tip_o = tip[0:3, 3]
    origins.append(p[-1] + ((tip_o - p[-1]) @ z[-1]) * z[-1])
    xs.append(xs[-1] if xs[-1] is not None else _perpendicular(z[-1]))
    if xs[0] is None:
        xs[0] = xs[1]  # theta_1 = 0; the base transform takes the rest
    out = []
    for o, x, zz in zip(origins, xs, z):
        f = np.eye(4)
        f[0:3, 0], f[0:3, 1], f[0:3, 2], f[0:3, 3] = x, np.cross(zz, x), zz, o
        out.append(f)
    return out


def _perpendicular(zv):
    trial = np.array([1.0, 0.0, 0.0]) if abs(zv[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    return _unit(trial - (trial @ zv) * zv)


def dh_dict(robot, base: dict) -> dict | None:
    """The DH form (robot-file mapping) of an origin-form robot, or None if it does not
    reproduce it (see the module docstring). ``base``: the origin-form mapping."""
    if any(t not in ("revolute_z", "prismatic_z") for t in robot.joint_types) or \
            np.any(robot.alpha) or np.any(robot.beta) or np.any(robot.a) or np.any(robot.b):
        return None
    axes = _axis_frames(robot)
    frames = _link_frames(robot)
    tip = robot.forward_kinematics(np.zeros(robot.n_dof))
    dh = _dh_frames(axes, tip)
    joints = []
    for j, jd in enumerate(base["joints"]):
        d0, d1 = dh[j], dh[j + 1]
        x0, z0, x1, z1 = d0[0:3, 0], d0[0:3, 2], d1[0:3, 0], d1[0:3, 2]
        delta = d1[0:3, 3] - d0[0:3, 3]
        par = {"alpha": _theta(x0, x1, z0), "a": float(delta @ z0), "b": float(delta @ x1),
               "beta": _theta(z0, z1, x1)}
        if max(abs(par["a"]), abs(par["b"])) > MAX_DH_LENGTH:
            return None
        lk = robot.links[j]
        m, c, i6 = transform_body(lk.mass, lk.com, lk.inertia, np.linalg.inv(d1) @ frames[j])
        out = {"name": jd["name"], "type": jd["type"], **par, "limits": jd["limits"],
               "link": {"mass": m, "com": c.tolist(), "inertia": i6.tolist()}}
        if "armature" in jd:
            out["armature"] = jd["armature"]
        joints.append(out)
    joints[0] = {"name": joints[0]["name"], "type": joints[0]["type"],
                 "origin": _xyz_rpy(dh[0]), **{k: v for k, v in joints[0].items()
                                              if k not in ("name", "type")}}
    tool = np.linalg.inv(dh[-1]) @ tip
    t = _xyz_rpy(tool)
    out = {"name": base["name"], "gravity": base["gravity"], "joints": joints,
           "tool": {"offset": t["xyz"], "rpy": t["rpy"]}}
    return out if _agrees(robot, out) else None


def _xyz_rpy(pose) -> dict:
    return {"xyz": [float(v) for v in pose[0:3, 3]], "rpy": rpy_of(pose[0:3, 0:3])}


def _agrees(robot, data: dict) -> bool:
    other = robot_from_dict(_rounded(data), "<dh form>")
    rng = np.random.default_rng(0)
    q = robot.random_configurations(20, rng)
    qd, qdd = rng.normal(size=q.shape), rng.normal(size=q.shape)
    for f, g in ((robot.forward_kinematics(q), other.forward_kinematics(q)),
                 (robot.inverse_dynamics(q, qd, qdd), other.inverse_dynamics(q, qd, qdd))):
        if np.linalg.norm(f - g) > AGREE_REL * max(np.linalg.norm(f), 1.0):
            return False
    return True


# ------------------------------------------------------------------------------------------------
# writing
# ------------------------------------------------------------------------------------------------
def _num(v) -> float:
    """12 significant digits, -0 and noise below 1e-12 as 0: readable, and exact to ~1e-12."""
    v = float(v)
    if math.isinf(v):
        return v
    return 0.0 if abs(v) < 1e-12 else float(f"{v:.12g}")


ANGLE_KEYS = ("alpha", "beta", "rpy")


def _rounded(data, key=None):
    """Numbers through ``_num``; angles within 1e-10 rad of 0 are 0 (URDFs write pi/2 as
    1.57079632679, whose 5e-12 rad shows up as an offset that means nothing)."""
    if isinstance(data, dict):
        return {k: _rounded(v, k) for k, v in data.items()}
    if isinstance(data, list):
        return [_rounded(v, key) for v in data]
    if isinstance(data, float) and key in ANGLE_KEYS and abs(data) < 1e-10:
        return 0.0
    return _num(data) if isinstance(data, float) else data



def _fmt(v) -> str:
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    if isinstance(v, float):
        if math.isinf(v):
            return ".inf" if v > 0 else "-.inf"
        text = repr(_num(v))
        # YAML 1.1 (PyYAML) reads 1e-06 as a string: its floats need a dot in the mantissa
        return text.replace("e", ".0e") if "e" in text and "." not in text else text
    if isinstance(v, str):  # bare only where YAML reads the same string back (not 0, yes, 0x10)
        bare = v.replace("_", "").isalnum() and yaml.safe_load(v) == v
        return v if bare else json.dumps(v)
    return str(v)


def _deg(v: float) -> str:
    """' # 90 deg' for an angle that is a multiple of 15 deg to 1e-9 rad, else ''."""
    deg = math.degrees(v)
    return f"  # {round(deg):g} deg" if abs(v) > 1e-12 and abs(deg - round(deg / 15) * 15) < 1e-7 \
        else ""


def _flow(d: dict) -> str:
    return "{" + ", ".join(f"{k}: {_fmt(v)}" for k, v in d.items()) + "}"


def write_robot_yaml(data: dict, header: list[str], comments: list[str]) -> str:
    """The robot-file text: one block per joint, the URDF names as comments."""
    lines = [f"# {part}" for h in header for part in textwrap.wrap(h, 94)]
    lines += [f"name: {_fmt(data['name'])}", f"gravity: {_fmt(data['gravity'])}", "joints:"]
    for jd, comment in zip(data["joints"], comments):
        lines.append(f"  - name: {_fmt(jd['name'])}  # {comment}")
        lines.append(f"    type: {jd['type']}")
        if "origin" in jd:
            o = jd["origin"]
            lines.append(f"    origin: {{xyz: {_fmt(o['xyz'])}, rpy: {_fmt(o['rpy'])}}}")
        for key in ("alpha", "beta", "a", "b"):
            if key in jd:
                lines.append(f"    {key}: {_fmt(jd[key])}{_deg(jd[key]) if key in ('alpha', 'beta') else ''}")
        if "armature" in jd:
            lines.append(f"    armature: {_fmt(jd['armature'])}")
        lines.append(f"    limits: {_flow(jd['limits'])}")
        lines.append(f"    link: {_flow(jd['link'])}")
    t = data["tool"]
    lines.append(f"tool: {{offset: {_fmt(t['offset'])}, rpy: {_fmt(t['rpy'])}}}")
    return "\n".join(lines) + "\n"


def convert(path, base_link: str | None = None, tip_link: str | None = None) -> tuple[str, bool]:
    """(robot-file text, True if in DH form) for a ``.urdf`` or a robot file that names one;
    ``base_link``/``tip_link`` replace the file's (or the defaults)."""
    path = Path(path)
    data = read_robot_file(path)
    if "urdf" not in data:
        raise ConfigError(f"{path}: names no URDF (convert takes a .urdf or a robot file with "
                          "a urdf key)")
    data = {**data, **({"base_link": base_link} if base_link else {}),
            **({"tip_link": tip_link} if tip_link else {})}
    base, notes, chain = urdf_robot(data, str(path), path.parent)
    robot = robot_from_dict(base, str(path))
    dh = dh_dict(robot, base)
    comments = []
    for cj in chain.joints:
        jt = chain.urdf.joints[cj.name]
        comments.append(f"URDF {jt.type} joint {cj.name}: {jt.parent} -> {jt.child}; "
                        f"link lumps {', '.join(cj.links)}")
    if dh is not None:
        form = ("standard DH in the paper's A(alpha, beta, a, b) = Tz(a) Rz(alpha) Tx(b) "
                "Rx(beta): a = d, b = a_DH, beta = alpha_DH, alpha = theta offset; only the "
                "first joint's origin (world -> DH frame 0) and the tool (tip in the last DH "
                "frame) remain")
    else:
        form = ("each joint is revolute_z/prismatic_z after its URDF origin (the chain admits "
                "no DH form that reproduces it)")
    gaps = notes + [n for n in robot.notes if n not in notes]
    source = (f"Converted by `cycleopt convert {path}` (URDF {Path(chain.urdf.path).name}, "
              f"robot {chain.urdf.name}), base_link {chain.base_link}, tip_link "
              f"{chain.tip_link}.")
    header = [source, f"Form: {form}.",
              "Units SI; link inertias about the COM in the link frame.",
              *[f"NOTE: {n}" for n in gaps]]
    return write_robot_yaml(_rounded(dh if dh is not None else base), header, comments), \
        dh is not None
