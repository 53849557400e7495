"""URDF chains as robots of the paper's matrices (``xml.etree``; no xacro, no ROS, no Pinocchio).

A URDF joint moves its child link by ``Origin_J . Rot(u, q)`` (or ``Trans(u q)``) about the unit
axis ``u`` of the joint frame. With a fixed rotation ``R_u`` that takes z onto u,
``Rot(u, q) = R_u Rz(q) R_u^T``, so the joint is exactly the paper's ``revolute_z`` (or
``prismatic_z``) with all four parameters zero, after the fixed origin ``P Origin_J R_u`` (P: the
URDF parent link as seen from our previous link frame), and our link frame is the URDF child
frame turned by ``R_u``: its inertia and the next origin are expressed through ``R_u^T``.

The rules follow Pinocchio's URDF parser where the standard leaves room:

* fixed joints merge the child link into the parent (mass, centre of mass, inertia combined);
* links and movable joints off the base-to-tip chain (fingers, mimic fingers) are held at
  q = 0 and lumped into the chain link they hang from; so is everything beyond the tip;
* ``continuous`` joints have no position limit (+-inf);
* the inertial ``origin`` (xyz and rpy) is honoured; a link without ``<inertial>`` is massless;
* ``<limit effort velocity lower upper>`` are the joint's limits; effort 0 is no limit.

Bad input is a ``ConfigError``, one line per problem naming the file, the element, the
attribute and the value.
"""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .dynamics import pose_matrix
from .errors import ConfigError
from .robot import combine_bodies, transform_body
from .validate import MAX_MAGNITUDE, Checker, inertia_problem, read_yaml

MOVABLE = ("revolute", "continuous", "prismatic")
KNOWN_TYPES = (*MOVABLE, "fixed", "floating", "planar")
ROBOT_KEYS = ("name", "urdf", "base_link", "tip_link", "joint_limits", "joints", "tool",
              "gravity", "mount", "description", "source")
OVERRIDE_KEYS = ("limits", "armature")
OVERRIDE_LIMIT_KEYS = ("position", "velocity", "acceleration", "jerk", "effort",
                       "effort_at_max_velocity")
XACRO_NS = ("ros.org/wiki/xacro", "wiki.ros.org/xacro")  # ROS 1 docs and ROS 2 packages use both


def _is_xacro_tag(tag) -> bool:
    """An element in a xacro namespace (``{http://wiki.ros.org/xacro}include``); comments and
    processing instructions have no string tag."""
    return isinstance(tag, str) and tag.startswith("{") and any(ns in tag.split("}")[0]
                                                                for ns in XACRO_NS)


# ------------------------------------------------------------------------------------------------
# parsing
# ------------------------------------------------------------------------------------------------
@dataclass
class UrdfLink:
    name: str
    mass: float = 0.0
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    inertia: np.ndarray = field(default_factory=lambda: np.zeros(6))  # about the COM, link axes
    has_inertial: bool = False
    #: what is physically wrong with its inertial (a negative mass, an impossible tensor): an
    #: error where the chain uses the link, nothing where it does not (another arm's hand)
    problems: list[str] = field(default_factory=list)


@dataclass
class UrdfJoint:
    name: str
    type: str
    parent: str
    child: str
    origin: np.ndarray  # (4, 4) parent link -> joint frame
    axis: np.ndarray  # unit axis in the joint frame
    limit: dict  # effort, velocity, lower, upper (those present)
    mimic: bool = False


@dataclass
class Urdf:
    name: str
    path: str
    links: dict[str, UrdfLink]
    joints: dict[str, UrdfJoint]

    def children(self, link: str) -> list[UrdfJoint]:
        return [j for j in self.joints.values() if j.parent == link]

    def parent_joint(self, link: str) -> UrdfJoint | None:
        return next((j for j in self.joints.values() if j.child == link), None)


def _where(tag: str, name: str | None) -> str:
    return f"<{tag} name={name!r}>" if name is not None else f"<{tag}>"


class _Reader:
    """Collects one line per problem: ``file: <element name=...> attr = value, expected``."""

    def __init__(self, src: str):
        self.src = src
        self.problems: list[str] = []

    def line(self, where: str, attr: str | None, value, expected: str) -> str:
        what = f" {attr} = {value!r}" if attr else ""
        return f"{self.src}: {where}{what}, {expected}"

    def fail(self, where: str, attr: str | None, value, expected: str) -> None:
        self.problems.append(self.line(where, attr, value, expected))

    def floats(self, elem, attr: str, n: int, where: str, default=None):
        text = elem.get(attr) if elem is not None else None
        if text is None:
            if default is None:
                self.fail(where, attr, None, f"expected {n} number{'s' if n > 1 else ''}")
            return default
        try:
            vals = [float(v) for v in text.split()]
        except ValueError:
            vals = []
        if len(vals) != n or not all(math.isfinite(v) for v in vals):
            self.fail(where, attr, text, f"expected {n} finite number{'s' if n > 1 else ''}")
            return default
        if any(abs(v) > MAX_MAGNITUDE for v in vals):  # the robot files' cap (README)
            self.fail(where, attr, text, f"expected magnitudes of at most {MAX_MAGNITUDE:g} "
                      "(SI units)")
            return default
        return vals


def _check_not_xacro(root, src: str) -> None:
    for elem in root.iter():
        if _is_xacro_tag(elem.tag) or any("${" in v or "$(" in v for v in elem.attrib.values()):
            raise ConfigError(f"{src}: {elem.tag.split('}')[-1]} uses xacro, expected a plain "
                              "URDF: run xacro first (xacro FILE.urdf.xacro > FILE.urdf)")


def _read_xml(p: Path, src: str):
    """The parsed XML of a URDF file, or one line saying why not."""
    try:
        data = p.read_bytes()
    except OSError as exc:
        raise ConfigError(f"{src}: cannot read URDF ({exc.__class__.__name__}: {exc})") from exc
    try:  # (bytes: the parser decodes them as the XML declaration says, UTF-8 by default)
        root = ET.fromstring(data)
    except ET.ParseError as exc:
        if "unbound prefix" in str(exc) and b"xacro" in data:
            raise ConfigError(f"{src}: uses xacro, expected a plain URDF: run xacro first") \
                from exc
        hint = ""
        if "encoding" not in data[:200].decode("ascii", "replace"):
            try:
                data.decode("utf-8")
            except UnicodeDecodeError:  # (a Latin-1 export without its declaration)
                hint = ": the file is not UTF-8, declare its encoding (<?xml version=\"1.0\" " \
                       "encoding=\"ISO-8859-1\"?>)"
        raise ConfigError(f"{src}: not well-formed XML ({exc}){hint}") from exc
    return root


def parse_urdf(path) -> Urdf:
    """Read a URDF file; ``ConfigError`` for anything that is not a usable plain URDF."""
    p = Path(path)
    src = str(path)
    if p.name.endswith(".xacro"):
        stem = p.name[:-6].removesuffix(".urdf") or "robot"
        raise ConfigError(f"{src}: is a xacro file, expected a plain URDF: run xacro first "
                          f"(xacro {p.name} > {stem}.urdf)")
    if not p.is_file():
        raise ConfigError(f"{src}: URDF file not found")
    root = _read_xml(p, src)
    _check_not_xacro(root, src)
    if root.tag != "robot":
        raise ConfigError(f"{src}: root element <{root.tag}>, expected <robot>")
    rd = _Reader(src)
    links = {}
    for el in root.findall("link"):
        lk = _parse_link(rd, el)
        if lk is not None:
            if lk.name in links:
                rd.fail(_where("link", lk.name), None, None, "defined twice")
            links[lk.name] = lk
    joints = {}
    for el in root.findall("joint"):
        jt = _parse_joint(rd, el, links)
        if jt is not None:
            if jt.name in joints:
                rd.fail(_where("joint", jt.name), None, None, "defined twice")
            joints[jt.name] = jt
    seen: dict[str, str] = {}
    for jt in joints.values():
        if jt.child in seen:
            rd.fail(_where("joint", jt.name), "child link", jt.child,
                    f"is already the child of joint {seen[jt.child]!r} (a URDF is a tree)")
        seen[jt.child] = jt.name
    if not rd.problems:  # every link has at most one parent: a loop is a walk up that returns
        parent = {jt.child: jt for jt in joints.values()}
        reported: set[str] = set()
        for start in links:
            walk, link = [], start
            while link in parent and link not in walk and link not in reported:
                walk.append(link)
                link = parent[link].parent
            if link in walk:
                loop = walk[walk.index(link):]
                reported.update(loop)
                names = ", ".join(parent[lk].name for lk in reversed(loop))
                rd.fail(_where("joint", parent[link].name), "parent link", parent[link].parent,
                        f"closes a loop of joints ({names}), expected a tree (a URDF has no "
                        "closed chains)")
            reported.update(walk)
    if rd.problems:
        raise ConfigError(rd.problems, src)
    return Urdf(root.get("name") or p.stem, src, links, joints)


def _parse_link(rd: _Reader, el) -> UrdfLink | None:
    name = el.get("name")
    if not name:
        rd.fail("<link>", "name", name, "expected a link name")
        return None
    lk = UrdfLink(name)
    inertial = el.find("inertial")
    if inertial is None:
        return lk  # massless (noted by the chain that uses it)
    where = _where("link", name)
    mass_el = inertial.find("mass")
    mass = rd.floats(mass_el, "value", 1, f"{where} <inertial><mass>", default=[0.0])[0] \
        if mass_el is not None else None
    if mass is None:
        rd.fail(f"{where} <inertial>", None, None, "has no <mass value=...>")
        mass = 0.0
    elif mass < 0:
        lk.problems.append(rd.line(f"{where} <inertial><mass>", "value", mass_el.get("value"),
                                   "must be >= 0"))
    org = inertial.find("origin")
    xyz = rd.floats(org, "xyz", 3, f"{where} <inertial><origin>", default=[0.0] * 3)
    rpy = rd.floats(org, "rpy", 3, f"{where} <inertial><origin>", default=[0.0] * 3)
    in_el = inertial.find("inertia")
    six = [0.0] * 6
    if in_el is None:
        rd.fail(f"{where} <inertial>", None, None, "has no <inertia .../>")
    else:
        known = len(rd.problems)
        for k, key in enumerate(("ixx", "iyy", "izz", "ixy", "ixz", "iyz")):
            six[k] = rd.floats(in_el, key, 1, f"{where} <inertial><inertia>", default=[0.0])[0]
        # (a moment already refused stands in as 0: no tensor to judge)
        why = inertia_problem(six) if len(rd.problems) == known else None
        if why:
            attrs = " ".join(f"{k}={in_el.get(k)}" for k in ("ixx", "iyy", "izz", "ixy", "ixz",
                                                             "iyz"))
            lk.problems.append(rd.line(f"{where} <inertial><inertia>", None, None,
                                       f"{attrs}: {why}"))
    # inertia about the COM in the inertial frame -> link frame (the body's own COM stays)
    _, com, inertia = transform_body(mass, [0.0, 0.0, 0.0], six, pose_matrix(xyz, rpy))
    lk.mass, lk.com, lk.inertia, lk.has_inertial = max(mass, 0.0), com, inertia, True
    return lk


def _parse_joint(rd: _Reader, el, links) -> UrdfJoint | None:
    name = el.get("name")
    if not name:
        rd.fail("<joint>", "name", name, "expected a joint name")
        return None
    where = _where("joint", name)
    kind = el.get("type")
    if kind not in KNOWN_TYPES:
        rd.fail(where, "type", kind, f"unknown joint type, expected one of {', '.join(KNOWN_TYPES)}")
        return None
    par, chi = el.find("parent"), el.find("child")
    parent = par.get("link") if par is not None else None
    child = chi.get("link") if chi is not None else None
    for tag, val in (("parent", parent), ("child", child)):
        if val is None:
            rd.fail(f"{where} <{tag}>", "link", val, "expected a link name")
        elif val not in links:
            rd.fail(f"{where} <{tag}>", "link", val, "names no <link> of this URDF")
    if parent is None or child is None:
        return None
    org = el.find("origin")
    xyz = rd.floats(org, "xyz", 3, f"{where} <origin>", default=[0.0] * 3)
    rpy = rd.floats(org, "rpy", 3, f"{where} <origin>", default=[0.0] * 3)
    ax_el = el.find("axis")
    axis = np.array(rd.floats(ax_el, "xyz", 3, f"{where} <axis>", default=[1.0, 0.0, 0.0]))
    norm = float(np.linalg.norm(axis))
    if kind in MOVABLE and norm < 1e-12:
        rd.fail(f"{where} <axis>", "xyz", ax_el.get("xyz"), "is a zero vector, expected the "
                "joint axis")
        axis = np.array([1.0, 0.0, 0.0])
    elif norm >= 1e-12:
        axis = axis / norm
    limit = {}
    lim_el = el.find("limit")
    if lim_el is not None:
        for key in ("effort", "velocity", "lower", "upper"):
            if lim_el.get(key) is not None:
                v = rd.floats(lim_el, key, 1, f"{where} <limit>", default=[None])[0]
                if v is not None:
                    limit[key] = v
    return UrdfJoint(name, kind, parent, child, pose_matrix(xyz, rpy), axis, limit,
                     mimic=el.find("mimic") is not None)


# ------------------------------------------------------------------------------------------------
# the chain in the paper's form
# ------------------------------------------------------------------------------------------------
def axis_rotation(u) -> np.ndarray:
    """A rotation R (3, 3) with R e_z = u (unit): exact (integer entries) for +-x, +-y, +-z,
    else the shortest rotation (Rodrigues)."""
    u = np.asarray(u, float)
    exact = {(0, 0, 1): np.eye(3), (0, 0, -1): np.diag([1.0, -1.0, -1.0]),
             (1, 0, 0): np.array([[0.0, 0, 1], [0, 1, 0], [-1, 0, 0]]),
             (-1, 0, 0): np.array([[0.0, 0, -1], [0, 1, 0], [1, 0, 0]]),
             (0, 1, 0): np.array([[1.0, 0, 0], [0, 0, 1], [0, -1, 0]]),
             (0, -1, 0): np.array([[1.0, 0, 0], [0, 0, -1], [0, 1, 0]])}
    key = tuple(int(v) for v in np.round(u))
    if key in exact and np.allclose(u, key, rtol=0, atol=1e-15):
        return exact[key].copy()
    z = np.array([0.0, 0.0, 1.0])
    k = np.cross(z, u)
    s, c = float(np.linalg.norm(k)), float(u[2])
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]]) / s
    return np.eye(3) + s * kx + (1 - c) * (kx @ kx)


def rpy_of(rot: np.ndarray) -> list[float]:
    """URDF roll-pitch-yaw of a rotation matrix (R = Rz(y) Ry(p) Rx(r)); atan2 throughout, so
    that pitch = +-pi/2 (common in URDFs) is as precise as any other angle."""
    pitch = math.atan2(-rot[2, 0], math.hypot(rot[0, 0], rot[1, 0]))
    if math.hypot(rot[0, 0], rot[1, 0]) < 1e-12:  # gimbal lock: only roll -+ yaw is defined
        return [0.0, pitch, math.atan2(-rot[0, 1], rot[1, 1])]
    return [math.atan2(rot[2, 1], rot[2, 2]), pitch, math.atan2(rot[1, 0], rot[0, 0])]


def xyz_rpy(pose: np.ndarray) -> tuple[list[float], list[float]]:
    return [float(v) for v in pose[0:3, 3]], rpy_of(pose[0:3, 0:3])


@dataclass
class ChainJoint:
    """One movable URDF joint as the paper's joint after a fixed origin, with its lumped body."""

    name: str
    urdf_type: str
    origin: np.ndarray  # (4, 4) previous link frame -> this joint's z-frame
    limit: dict
    bodies: list = field(default_factory=list)  # (mass, com, inertia) in this link frame
    links: list = field(default_factory=list)  # URDF links lumped into this link

    @property
    def kind(self) -> str:
        return "prismatic_z" if self.urdf_type == "prismatic" else "revolute_z"


@dataclass
class Chain:
    urdf: Urdf
    base_link: str
    tip_link: str
    joints: list[ChainJoint]
    tip: np.ndarray  # (4, 4) last link frame -> tip_link frame
    massless: list[str]  # moving URDF links without <inertial>


def _moves(joint) -> bool:  # floating and planar joints count: on the chain they are an error
    return joint.type != "fixed"


def _branches(urdf: Urdf, link: str, counts=_moves) -> list[UrdfJoint]:
    """The joints below ``link`` that ``counts`` or that lead to one it counts."""
    def below(name):
        return any(counts(j) or below(j.child) for j in urdf.children(name))

    return [j for j in urdf.children(link) if counts(j) or below(j.child)]


def _moving_below(urdf: Urdf, link: str) -> list[UrdfJoint]:
    """The first movable joints below ``link``, past fixed joints (none: the chain ends)."""
    down = _branches(urdf, link)
    while len(down) == 1 and not _moves(down[0]):
        down = _branches(urdf, down[0].child)
    return [j for j in down if _moves(j)] or down


def _arm_joint(joint) -> bool:
    return joint.type in MOVABLE


def _arm_branches(urdf: Urdf, down: list[UrdfJoint]) -> list[UrdfJoint]:
    """``down`` without the branches that hold only floating or planar joints (a tracked
    object, a camera on a free joint beside the arm), if that leaves one: those are no arm."""
    arm = [j for j in down if _arm_joint(j) or _branches(urdf, j.child, _arm_joint)]
    return arm if len(down) > 1 and len(arm) == 1 else down


def default_tip(urdf: Urdf, base: str) -> str:
    """The end of the only movable chain below ``base``: walk down while exactly one child
    subtree holds a movable joint; the child link of the last movable joint passed."""
    if base not in urdf.links:
        raise ConfigError(f"{urdf.path}: base_link {base!r} names no <link> of this URDF")
    link, tip = base, None
    while True:
        down = _arm_branches(urdf, _branches(urdf, link))
        if len(down) != 1:
            break
        link = down[0].child
        if _moves(down[0]):
            tip = link
    if tip is None and down:  # (a humanoid's arms, a mobile base's wheels: no single chain)
        raise ConfigError(f"{urdf.path}: the movable joints below link {base!r} branch at link "
                          f"{link!r} (into {', '.join(j.name for j in down)}) before any movable "
                          "joint, expected one chain: name tip_link (and base_link) in a robot "
                          "file to choose one")
    if tip is None:
        raise ConfigError(f"{urdf.path}: no movable joint below link {base!r}")
    return tip


def root_link(urdf: Urdf) -> str:
    if not urdf.links:
        raise ConfigError(f"{urdf.path}: <robot> has no <link>, expected a robot description")
    roots = [n for n in urdf.links if urdf.parent_joint(n) is None]
    if len(roots) != 1:
        raise ConfigError(f"{urdf.path}: {len(roots)} root links ({', '.join(roots)}), expected "
                          "one (name base_link in the robot file)")
    return roots[0]


def chain_path(urdf: Urdf, base: str, tip: str) -> list[UrdfJoint]:
    """The joints from ``base`` down to ``tip`` (ConfigError if there is no such path)."""
    for what, name in (("base_link", base), ("tip_link", tip)):
        if name not in urdf.links:
            raise ConfigError(f"{urdf.path}: {what} {name!r} names no <link> of this URDF")
    path, link = [], tip
    while link != base:
        jt = urdf.parent_joint(link)
        if jt is None:
            raise ConfigError(f"{urdf.path}: no path from base_link {base!r} to tip_link "
                              f"{tip!r} (tip_link must lie below base_link)")
        path.append(jt)
        link = jt.parent
    return path[::-1]


def _lump(urdf: Urdf, link: str, pose: np.ndarray, skip: str | None, out: ChainJoint | None,
          massless: list[str], bad: list[str]) -> None:
    """Add ``link`` and every subtree hanging from it (but the joint ``skip``), at q = 0, to
    ``out`` (None: the fixed base, whose bodies do not matter); ``bad`` collects the inertial
    problems of the links added. ``pose``: our frame <- link."""
    lk = urdf.links[link]
    if out is not None:
        out.links.append(link)
        bad.extend(lk.problems)
        if lk.has_inertial:
            out.bodies.append(transform_body(lk.mass, lk.com, lk.inertia, pose))
        else:
            massless.append(link)
    for jt in urdf.children(link):
        if jt.name != skip:  # off the chain: held at q = 0, so only its origin
            _lump(urdf, jt.child, pose @ jt.origin, None, out, massless, bad)


def build_chain(urdf: Urdf, base: str, tip: str, mount: np.ndarray | None = None) -> Chain:
    """The base-to-tip chain as paper joints after origins (see the module docstring).

    ``mount`` (4, 4): the world frame <- base_link (a ceiling or wall mount); default identity.
    """
    path = chain_path(urdf, base, tip)
    problems = []
    for jt in path:
        where = _where("joint", jt.name)
        if jt.type in ("floating", "planar"):
            problems.append(f"{urdf.path}: {where} type = {jt.type!r}, a {jt.type} joint on the "
                            f"chain {base} -> {tip} is not a serial arm joint (revolute, "
                            "continuous, prismatic or fixed)")
        elif jt.mimic and jt.type in MOVABLE:
            problems.append(f"{urdf.path}: {where} <mimic> on the chain {base} -> {tip}: a joint "
                            "that copies another is not an independent axis (choose a tip_link "
                            "before it)")
    if problems:
        raise ConfigError(problems, urdf.path)
    pose = np.eye(4) if mount is None else np.asarray(mount, float)  # our frame <- link
    current, joints, massless, bad = None, [], [], []
    for jt in path:
        _lump(urdf, jt.parent, pose, jt.name, current, massless, bad)
        if jt.type == "fixed":  # merged: the child link is part of the same body
            pose = pose @ jt.origin
            continue
        ru = np.eye(4)
        ru[0:3, 0:3] = axis_rotation(jt.axis)
        current = ChainJoint(jt.name, jt.type, pose @ jt.origin @ ru, dict(jt.limit))
        joints.append(current)
        pose = ru.T  # our new link frame <- the URDF child link (R_u^T, a pure rotation)
    if not joints:
        raise ConfigError(f"{urdf.path}: no movable joint between base_link {base!r} and "
                          f"tip_link {tip!r}")
    _lump(urdf, tip, pose, None, current, massless, bad)
    if bad:
        raise ConfigError(bad, urdf.path)
    return Chain(urdf, base, tip, joints, pose, massless)


# ------------------------------------------------------------------------------------------------
# robot files that name a URDF
# ------------------------------------------------------------------------------------------------
def resolve_paths(data, base_dir) -> dict:
    """``data`` with a relative ``urdf`` / ``joint_limits`` path made absolute (base_dir)."""
    if not isinstance(data, dict) or "urdf" not in data:
        return data
    out = dict(data)
    for key in ("urdf", "joint_limits"):
        if isinstance(out.get(key), str):
            out[key] = str((Path(base_dir) / out[key]).resolve())
    return out


def moveit_limits(path, src: str, urdf: Urdf) -> dict[str, dict]:
    """Acceleration and jerk per joint from a MoveIt ``joint_limits.yaml``
    (``joint_limits: {J: {has_acceleration_limits, max_acceleration, has_jerk_limits,
    max_jerk, ...}}``); joints of the URDF that are not on the chain are ignored."""
    data = read_yaml(path, "joint_limits file")
    chk = Checker(str(path))
    table = data.get("joint_limits")
    if not isinstance(table, dict):
        chk.fail("joint_limits", table, "expected MoveIt's mapping joint_limits: {JOINT: {...}}")
        chk.raise_if()
    out = {}
    for jname, entry in table.items():
        if jname not in urdf.joints:
            chk.fail(f"joint_limits.{jname}", entry, f"names no joint of {urdf.path}")
            continue
        if not isinstance(entry, dict):
            chk.fail(f"joint_limits.{jname}", entry, "expected a mapping")
            continue
        got = {}
        for flag, key, name in (("has_acceleration_limits", "max_acceleration", "acceleration"),
                                ("has_jerk_limits", "max_jerk", "jerk")):
            if entry.get(flag) is True:
                v = chk.number(entry.get(key), f"joint_limits.{jname}.{key}", positive=True)
                if v is not None:
                    got[name] = v
        out[jname] = got
    chk.raise_if()
    return out


def urdf_robot_dict(data: dict, src: str, base_dir=None) -> tuple[dict, list[str]]:
    """A robot file that names a URDF -> (the robot-file mapping in the paper's form, notes).

    The notes name the description's gaps (massless links, unlimited efforts); the loader adds
    missing acceleration limits.
    """
    out, notes, _ = urdf_robot(data, src, base_dir)
    return out, notes


def urdf_robot(data: dict, src: str, base_dir=None) -> tuple[dict, list[str], Chain]:
    """``urdf_robot_dict`` and the ``Chain`` it came from (source names, for ``convert``)."""
    chk = Checker(src)
    chk.mapping(data, "", ROBOT_KEYS, required=("urdf",))
    chk.raise_if()
    name = chk.string(data["urdf"], "urdf")
    chk.raise_if()
    upath = Path(base_dir or ".") / name  # (an absolute name stays itself)
    direct = Path(src).suffix.lower() in (".urdf", ".xacro")  # a .urdf path given directly
    if not direct and not name.endswith(".xacro") and not upath.is_file():
        what = "is a directory" if upath.is_dir() else "not found"
        chk.fail("urdf", data["urdf"], f"URDF file {upath} {what} (a relative path is "
                 "relative to the folder of the file that names it)")
        chk.raise_if()
    urdf = parse_urdf(upath)
    base = chk.string(data.get("base_link"), "base_link", default=None) or root_link(urdf)
    tip = chk.string(data.get("tip_link"), "tip_link", default=None)
    mount = _mount(chk, data.get("mount"))
    for key, link in (("base_link", data.get("base_link")), ("tip_link", tip)):
        if isinstance(link, str) and link.strip() and link not in urdf.links:
            # the robot file's key (the URDF's own message named only the URDF)
            chk.fail(key, link, f"names no <link> of {upath}")
    chk.raise_if()
    chain = build_chain(urdf, base, tip or default_tip(urdf, base), mount)
    extra = {}
    jl_name = data.get("joint_limits")
    if jl_name is not None:  # (named in the robot file: its problems name that file and key)
        if not isinstance(jl_name, str) or not jl_name.strip():
            chk.fail("joint_limits", jl_name, "expected the path of MoveIt's joint_limits.yaml")
            chk.raise_if()
        jl = Path(base_dir or ".") / jl_name
        if not jl.is_file():
            what = "is a directory" if jl.is_dir() else "not found"
            chk.fail("joint_limits", jl_name, f"MoveIt joint_limits file {jl} {what} (a "
                     "relative path is relative to the folder of the file that names it)")
            chk.raise_if()
        extra = moveit_limits(jl, src, urdf)
    overrides = _overrides(chk, data.get("joints"), chain)
    tool = data.get("tool")
    tool = {} if tool is None else tool  # (not a mapping: the paper-form loader names it)
    joints, notes = [], []
    for cj in chain.joints:
        joints.append(_joint_dict(chk, cj, extra.get(cj.name, {}), overrides.get(cj.name, {}),
                                  notes))
    chk.raise_if()
    if chain.massless:
        notes.insert(0, f"links without <inertial> are massless: {', '.join(chain.massless)} "
                     "(where inertias are missing or placeholders, cycle times are not "
                     "torque-limited)")
    below = _moving_below(urdf, chain.tip_link) if tip is None else []
    if below:  # the default tip stopped where the chain branches (a gripper's fingers, arms)
        notes.insert(0, f"no tip_link: the chain ends at link {chain.tip_link!r}, below which "
                     f"the movable joints branch ({', '.join(j.name for j in below)}: held at "
                     "zero); name tip_link in a robot file to take one branch")
    out = {"name": data.get("name", urdf.name), "joints": joints,
           "gravity": data.get("gravity", [0.0, 0.0, -9.81]),
           "tool": _tool_dict(chain.tip, tool)}
    return out, notes, chain


def _mount(chk: Checker, value) -> np.ndarray | None:
    if value is None:
        return None
    if chk.mapping(value, "mount", ("xyz", "rpy")) is None:
        return None
    xyz = chk.vector(value.get("xyz"), "mount.xyz", 3, default=[0.0, 0.0, 0.0])
    rpy = chk.vector(value.get("rpy"), "mount.rpy", 3, default=[0.0, 0.0, 0.0])
    return None if xyz is None or rpy is None else pose_matrix(xyz, rpy)


def _overrides(chk: Checker, value, chain: Chain) -> dict:
    if value is None:
        return {}
    if not isinstance(value, dict):
        chk.fail("joints", value, "expected a mapping of URDF joint name: {limits: {...}}")
        return {}
    names = [cj.name for cj in chain.joints]
    out = {}
    for jname, entry in value.items():
        if jname not in names:
            chk.fail(f"joints.{jname}", entry, "unknown joint: expected a movable joint of the "
                     f"chain ({', '.join(names)})")
            continue
        if chk.mapping(entry, f"joints.{jname}", OVERRIDE_KEYS) is None:
            continue
        lim = entry.get("limits")
        lim = {} if lim is None else lim  # (false, 0, [] are no mapping: reported)
        if chk.mapping(lim, f"joints.{jname}.limits", OVERRIDE_LIMIT_KEYS) is None:
            entry = {k: v for k, v in entry.items() if k != "limits"}  # (reported)
        else:
            for key, v in lim.items():  # checked here, so the message names the URDF joint
                if key == "position":
                    chk.vector(v, f"joints.{jname}.limits.position", 2)
                elif key in OVERRIDE_LIMIT_KEYS and not (key == "effort" and v == math.inf):
                    chk.number(v, f"joints.{jname}.limits.{key}", positive=True)
        if "armature" in entry:
            chk.number(entry["armature"], f"joints.{jname}.armature", nonneg=True)
        out[jname] = entry
    return out


def _joint_dict(chk: Checker, cj: ChainJoint, extra: dict, override: dict,
                notes: list[str]) -> dict:
    """One joint of the robot-file mapping: URDF limits < joint_limits file < overrides."""
    lim = cj.limit
    where = f"{chk.source}: URDF {_where('joint', cj.name)}"
    limits: dict = {}
    if cj.urdf_type == "continuous":
        limits["position"] = [-math.inf, math.inf]
    elif "lower" in lim or "upper" in lim:
        limits["position"] = [lim.get("lower", 0.0), lim.get("upper", 0.0)]
    if lim.get("velocity", 0.0) > 0:
        limits["velocity"] = lim["velocity"]
    if lim.get("effort", -1.0) >= 0:  # (a negative effort is reported below)
        limits["effort"] = lim["effort"] if lim["effort"] > 0 else math.inf
        if lim["effort"] == 0 and "effort" not in (override.get("limits") or {}):
            notes.append(f"joint {cj.name}: effort {lim['effort']:g} in the URDF is no effort "
                         "limit (cycle times are not torque-limited on this joint)")
    limits.update(extra)
    limits.update(override.get("limits") or {})
    for key, attr, want in (("position", "lower/upper", "them"), ("velocity", "velocity", "> 0"),
                            ("effort", "effort", ">= 0 (0: no effort limit)")):
        if key in limits:
            continue
        where_else = f"in the URDF or joints.{cj.name}.limits.{key} of the robot file"
        if attr in lim:  # there, but not a limit
            chk.problems.append(f"{where} <limit> {attr} = {lim[attr]!r}, expected {want} "
                                f"{where_else}")
        else:
            chk.problems.append(f"{where} has no <limit> {attr}, expected "
                                f"{'them' if key == 'position' else 'it'} {where_else}")
    pos = limits.get("position")
    if isinstance(pos, list) and len(pos) == 2 and not pos[0] < pos[1]:
        chk.problems.append(f"{where} <limit> lower = {pos[0]!r}, upper = {pos[1]!r}: expected "
                            "lower < upper")
    com_link = combine_bodies(cj.bodies)
    xyz, rpy = xyz_rpy(cj.origin)
    out = {"name": cj.name, "type": cj.kind, "origin": {"xyz": xyz, "rpy": rpy},
           "limits": limits,
           "link": {"mass": float(com_link.mass), "com": [float(v) for v in com_link.com],
                    "inertia": [float(v) for v in com_link.inertia]}}
    if "armature" in override:
        out["armature"] = override["armature"]
    return out


def _tool_dict(tip: np.ndarray, tool) -> dict:
    """The tool frame in the last link: the tip link's frame, then the file's tool offset/rpy."""
    if not isinstance(tool, dict):
        return tool  # the paper-form loader reports it
    off = tool.get("offset", [0.0, 0.0, 0.0])
    rpy = tool.get("rpy", [0.0, 0.0, 0.0])
    try:
        pose = tip @ pose_matrix(off, rpy)
    except (TypeError, ValueError):
        return tool  # malformed: the paper-form loader names it
    xyz, rpy_t = xyz_rpy(pose)
    return {**tool, "offset": xyz, "rpy": rpy_t}  # other keys: the loader names them
