"""Job files (``configs/*.yaml``): loading, validation, the ``Job`` they describe.

A job names a robot (a path relative to the job file, or an inline mapping), a start and a target
(``{joints: [...]}`` or ``{position: [x, y, z]}``), a gripper law, limits, the transcription, the
solver and post-processing. Every problem in a file is collected and raised as one ConfigError.
The resolved job (robot file read into ``robot``) is a plain dict, so studies can override any
value by key path and validate again.
"""

from __future__ import annotations

import copy
import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from models import load_robot
from models.errors import ConfigError
from models.loader import read_robot_file
from models.robot import Robot
from models.urdf import resolve_paths
from models.validate import Checker, inertia_problem, read_yaml, short

from ocp.profile.tables import table_rows_problem

LAWS = ("constant_acceleration", "accel_decel", "free", "path")
SCHEMES = ("radau", "hermite_simpson")
SOLVERS = ("ipopt", "fatrop")
COMPARE = ("ptp", "path", "law", "free", "stops")
CYCLE_COMPARE = ("ptp", "free", "stops")  # the strategies that make sense for a cycle
TOP_KEYS = ("name", "robot", "start", "target", "law", "limits", "transcription", "solver",
            "postprocess", "compare", "plots", "description", "payload", "moves", "verify")
LAW_KEYS = ("type", "initial_velocity", "orientation")
LIMIT_KEYS = ("torque_scale", "velocity_scale", "acceleration_scale", "jerk_scale")
TRANSCRIPTION_KEYS = ("intervals", "scheme", "degree", "jerk")
SOLVER_KEYS = ("name", "max_iter", "tol", "print_level", "max_cpu_time", "codegen")
POST_KEYS = ("cycle", "timing", "path_tolerance", "orientation_tolerance")
PAYLOAD_KEYS = ("mass", "com", "inertia")
VERIFY_KEYS = ("simulate",)
MIN_CYCLE = 1e-5  # s: the finest controller cycle accepted (100 kHz)
# transcription.intervals: the NLP grows linearly with the mesh (millions of intervals reached
# 24 GB before the kernel killed it); the examples use 50. README "Input limits".
MAX_INTERVALS = 5000
TIMINGS = ("law", "fastest")


@dataclass
class Endpoint:
    """A start or target: exactly one of ``joints`` (n,) or ``position`` (3,) is set."""

    joints: np.ndarray | None = None
    position: np.ndarray | None = None


@dataclass
class Job:
    name: str
    source: str
    robot: Robot
    start: Endpoint
    target: Endpoint
    law: str
    initial_velocity: np.ndarray
    keep_orientation: bool
    torque_scale: float
    velocity_scale: float
    acceleration_scale: float
    jerk_scale: float
    intervals: int
    scheme: str
    degree: int
    solver: dict
    cycle: float
    compare: list[str]
    plots: bool
    raw: dict = field(repr=False, default_factory=dict)
    ocp_jerk: bool = True  # transcription.jerk: the robot's jerk limits in the OCP
    timing: str = "law"  # postprocess.timing: keep accel_decel's timing (law) or the fastest table
    path_tolerance: float = 0.005  # m: how far the OCP and the table may leave the law's path
    orientation_tolerance: float = 0.01  # rad: the same for orientation: keep
    simulate: bool = False  # verify.simulate: forward-simulate the OCP's efforts (CVODES drift)
    payload: dict | None = None  # {mass, com, inertia} in the tool frame, folded into robot
    moves: list = field(default_factory=list)  # a work cycle (ocp.app.moves.Move); [] = target + law

    @property
    def is_cycle(self) -> bool:
        """A job with ``moves`` (ocp.app.cycle); else one move from start to target."""
        return bool(self.moves)

    @property
    def digest(self) -> str:
        """Hash of the resolved job (robot included) and of the code that solves it
        (``code_version``): the identity of a study case, so that a finished case is reused
        only by the same job on the same code."""
        text = json.dumps({"job": self.raw, "code": code_version(),
                           "files": _robot_files_digest(self.raw.get("robot"))},
                          sort_keys=True, default=str)
        return hashlib.sha256(text.encode()).hexdigest()[:16]


def cycle_problem(robot, cycle: float, acceleration_scale: float = 1.0,
                  jerk_scale: float = 1.0) -> str | None:
    """Why ``cycle`` cannot be the controller cycle of a jerk-limited table of ``robot``, or
    None: it must be at least MIN_CYCLE and at most the shortest acceleration ramp a_j / J_j
    (limits x scales), else a table cannot show a jerk-limited motion."""
    from ocp.profile.smooth import UNLIMITED_ACCELERATION
    from ocp.profile.tables import jerk_limits

    if cycle < MIN_CYCLE:
        return (f"expected at least {MIN_CYCLE:g} s (a controller cycle; a finer table is "
                "millions of rows)")
    rlim = robot.limits
    jerk = jerk_limits(robot)[0] * jerk_scale
    acc = np.where(np.isfinite(rlim.acceleration), rlim.acceleration * acceleration_scale,
                   UNLIMITED_ACCELERATION)
    ramp = acc / jerk
    j = int(np.argmin(ramp))
    if cycle > ramp[j]:
        return (f"expected at most {ramp[j]:.6g} s: joint {robot.joint_names[j]} ramps its "
                f"acceleration from 0 to its limit {acc[j]:.6g} in {ramp[j]:.6g} s at its "
                f"jerk limit {jerk[j]:.6g} (limits x scales); a coarser table cannot show "
                f"a jerk-limited motion")
    return None


def _robot_files_digest(robot) -> dict:
    """Hashes of the files a robot mapping names (``urdf``, ``joint_limits``): the job holds
    only their paths, and an edited URDF must not let a study reuse a case of the old one."""
    out = {}
    if isinstance(robot, dict):
        for key in ("urdf", "joint_limits"):
            path = robot.get(key)
            if isinstance(path, str) and Path(path).is_file():
                out[key] = hashlib.sha256(Path(path).read_bytes()).hexdigest()[:16]
    return out


_CODE_VERSION: list[str] = []


def code_version() -> str:
    """Hash of cycleopt's own source (models/, ocp/) and of the versions of the libraries that
    shape a result (casadi, numpy, toppra, ruckig); computed once per process."""
    if not _CODE_VERSION:
        from ocp.profile.versions import dist_version

        h = hashlib.sha256()
        root = Path(__file__).resolve().parents[2]
        for pkg in ("models", "ocp"):
            for f in sorted((root / pkg).rglob("*.py")):
                rel = f.relative_to(root).as_posix()
                h.update(rel.encode() + b"\0" + f.read_bytes() + b"\1")
        for dist in ("casadi", "numpy", "toppra", "ruckig"):
            h.update(f"{dist}={dist_version(dist)}".encode())
        _CODE_VERSION.append(h.hexdigest()[:16])
    return _CODE_VERSION[0]


def read_job_dict(path) -> dict:
    """Read a job file and resolve its robot file into the ``robot`` key (a mapping)."""
    path = Path(path)
    data = read_yaml(path, "job file")
    robot = data.get("robot")
    if isinstance(robot, str):
        rpath = (path.parent / robot).resolve()
        if not rpath.is_file():
            what = "is a directory" if rpath.is_dir() else "not found"
            raise ConfigError(f"{path}: robot: {short(robot)}: robot file {rpath} {what} (the path "
                              f"is relative to the job file's folder)")
        # a robot file may name a URDF (or be one): its paths are made absolute here
        data["robot"] = read_robot_file(rpath)
        data["_robot_source"] = str(Path(path.parent, robot))
    elif isinstance(robot, dict):  # an inline robot naming a URDF: relative to the job file
        data["robot"] = resolve_paths(robot, path.parent)
    return data


def load_job(path) -> Job:
    return job_from_dict(read_job_dict(path), str(path))


def _endpoint(chk: Checker, value, path: str, n: int, robot: Robot | None) -> Endpoint | None:
    if chk.mapping(value, path, ("joints", "position")) is None:
        return None
    if ("joints" in value) == ("position" in value):
        chk.fail(path, value, "expected exactly one of {joints: [...]} or {position: [x, y, z]}")
        return None
    if "joints" in value:
        q = chk.vector(value["joints"], f"{path}.joints", n)
        if q is None:
            return None
        q = np.array(q)
        if robot is not None:
            lo, hi = robot.limits.position_lower, robot.limits.position_upper
            for i in range(n):
                if not lo[i] <= q[i] <= hi[i]:
                    chk.fail(f"{path}.joints[{i}]", float(q[i]),
                             f"(joint {robot.joint_names[i]}) outside its position limits "
                             f"[{lo[i]}, {hi[i]}]")
        return Endpoint(joints=q)
    p = chk.vector(value["position"], f"{path}.position", 3)
    return None if p is None else Endpoint(position=np.array(p))


def job_from_dict(data: dict, source: str) -> Job:
    """Validate a resolved job mapping (robot file read into ``robot``); every problem in it
    is collected and raised as one ConfigError. The sections are read in file order."""
    raw = copy.deepcopy(data)
    robot_src = raw.pop("_robot_source", None)
    chk = Checker(source)
    is_cycle = isinstance(raw, dict) and "moves" in raw
    required = ("name", "robot", "start") + (() if is_cycle else ("target", "law"))
    if chk.mapping(raw, "", TOP_KEYS, required=required) is None:
        chk.raise_if()
    for key in ("target", "law") if is_cycle else ():
        if key in raw:
            chk.fail(key, raw[key], "a job with moves has no top-level target or law (each "
                     "move has its own)")
    name = chk.string(raw.get("name"), "name")
    if name is not None and (("/" in name) or name.startswith(".")):
        chk.fail("name", name, "must not contain '/' or start with '.' (used as a folder name)")
    robot = _job_robot(chk, raw, robot_src or f"{source}: robot")
    n = robot.n_dof if robot is not None else None
    start = target = None
    if n is not None:
        start = _endpoint(chk, raw.get("start"), "start", n, robot) if "start" in raw else None
        target = _endpoint(chk, raw.get("target"), "target", n, robot) if "target" in raw else None
    moves = []
    if is_cycle:
        from ocp.app.moves import parse_moves

        moves = parse_moves(chk, raw.get("moves"), _endpoint, _payload, n, robot,
                            MAX_INTERVALS)
    law, v0, keep = _law_section(chk, raw)
    lim = _section(chk, raw, "limits", LIMIT_KEYS)
    scales = {k: chk.number(lim.get(k), f"limits.{k}", positive=True, default=1.0)
              for k in LIMIT_KEYS}
    tr = _transcription_section(chk, raw, law, moves)
    solver = _solver_section(chk, raw, is_cycle)
    post = _postprocess_section(chk, raw, robot, scales)
    _check_dwell_rows(chk, moves, post["cycle"])
    compare = _compare_section(chk, raw, is_cycle)
    plots = raw.get("plots", True)
    if not isinstance(plots, bool):
        chk.fail("plots", plots, "expected true or false")
    simulate = _section(chk, raw, "verify", VERIFY_KEYS).get("simulate", False)
    if not isinstance(simulate, bool):
        chk.fail("verify.simulate", simulate, "expected true or false")
    payload = _payload(chk, raw.get("payload"))
    chk.raise_if()
    if payload is not None and robot is not None:
        # payload: numbers of the last link (theta), never the geometry: no NLP is rebuilt
        robot = robot.with_payload(payload["mass"], payload["com"], payload["inertia"])
    return Job(
        name=name, source=source, robot=robot, start=start, target=target, law=law,
        initial_velocity=v0, keep_orientation=keep,
        torque_scale=scales["torque_scale"], velocity_scale=scales["velocity_scale"],
        acceleration_scale=scales["acceleration_scale"], jerk_scale=scales["jerk_scale"],
        solver=solver, compare=list(compare), plots=bool(plots), simulate=simulate is True,
        raw=raw, payload=payload, moves=moves, **tr, **post)


def _section(chk: Checker, raw: dict, key: str, allowed) -> dict:
    """An optional mapping section ({} if absent, null or not a mapping)."""
    d = raw.get(key, {})
    if d is None:
        return {}
    return d if chk.mapping(d, key, allowed) is not None else {}


def _job_robot(chk: Checker, raw: dict, source: str):
    rdata = raw.get("robot")
    if isinstance(rdata, dict):
        try:
            return load_robot(rdata, source=source)
        except ConfigError as exc:
            chk.problems.extend(exc.problems)
    elif "robot" in raw:
        chk.fail("robot", rdata, "expected a robot file path or a robot mapping")
    return None


def _law_section(chk: Checker, raw: dict):
    """(law type, initial velocity (3,), keep orientation) of a one-move job's ``law``."""
    law_d = raw.get("law")
    law, v0, keep = None, np.zeros(3), False
    if "law" in raw and chk.mapping(law_d, "law", LAW_KEYS, required=("type",)) is not None:
        law = chk.string(law_d.get("type"), "law.type", LAWS) if "type" in law_d else None
        if "initial_velocity" in law_d:
            v = chk.vector(law_d["initial_velocity"], "law.initial_velocity", 3)
            if v is not None:
                v0 = np.array(v)
                if law is not None and law != "constant_acceleration" and np.any(v0 != 0):
                    chk.fail("law.initial_velocity", law_d["initial_velocity"],
                             f"only constant_acceleration takes an initial velocity, law is {law}")
        orient = chk.string(law_d.get("orientation"), "law.orientation", ("keep", "free"),
                            default="free")
        keep = orient == "keep"
    return law, v0, keep


def _transcription_section(chk: Checker, raw: dict, law, moves) -> dict:
    tr = _section(chk, raw, "transcription", TRANSCRIPTION_KEYS)
    intervals = chk.number(tr.get("intervals"), "transcription.intervals", positive=True,
                           integer=True, default=50, maximum=MAX_INTERVALS,
                           why_max=" (the NLP grows with the mesh; README: Input limits)")
    scheme = chk.string(tr.get("scheme"), "transcription.scheme", SCHEMES, default="hermite_simpson")
    ocp_jerk = tr.get("jerk", True)
    if not isinstance(ocp_jerk, bool):
        chk.fail("transcription.jerk", ocp_jerk, "expected true or false")
    degree = chk.number(tr.get("degree"), "transcription.degree", positive=True, integer=True,
                        default=3)
    if degree is not None and not 1 <= degree <= 9:
        chk.fail("transcription.degree", degree, "expected an integer in 1..9")
    if intervals is not None and law == "accel_decel" and intervals < 2:
        chk.fail("transcription.intervals", intervals, "accel_decel needs at least 2 intervals")
    for i, mv in enumerate(moves):
        if mv.law == "accel_decel" and (mv.intervals or intervals or 2) < 2:
            chk.fail(f"moves[{i}].intervals", mv.intervals or intervals,
                     "accel_decel needs at least 2 intervals")
    _cap_cycle_intervals(chk, moves, intervals)
    return {"intervals": intervals, "scheme": scheme, "degree": degree,
            "ocp_jerk": bool(ocp_jerk)}


def _cap_cycle_intervals(chk: Checker, moves, intervals) -> None:
    """A cycle is one NLP: its moves' meshes together are capped like one move's."""
    if len(moves) < 2 or intervals is None or any(
            not isinstance(mv.intervals or intervals, int) for mv in moves):
        return
    total = sum(mv.intervals or intervals for mv in moves)
    if total > MAX_INTERVALS:
        chk.fail("moves", f"{len(moves)} moves of {total} intervals in all",
                 f"at most {MAX_INTERVALS} intervals in all (a cycle is one NLP, which grows "
                 "with its mesh; README: Input limits): fewer intervals per move "
                 "(transcription.intervals, moves[i].intervals)")


def _solver_section(chk: Checker, raw: dict, is_cycle: bool) -> dict:
    sv = _section(chk, raw, "solver", SOLVER_KEYS)
    solver = {
        "name": chk.string(sv.get("name"), "solver.name", SOLVERS, default="ipopt"),
        "max_iter": chk.number(sv.get("max_iter"), "solver.max_iter", positive=True,
                               integer=True, default=3000),
        "tol": chk.number(sv.get("tol"), "solver.tol", positive=True, default=1e-8,
                          tiny_ok=True),
        "print_level": chk.number(sv.get("print_level"), "solver.print_level", nonneg=True,
                                  integer=True, default=0),
        "max_cpu_time": chk.number(sv.get("max_cpu_time"), "solver.max_cpu_time",
                                   positive=True, default=300.0),
        "codegen": sv.get("codegen"),  # None: $CYCLEOPT_CODEGEN, else auto (transcription)
    }
    if isinstance(solver["print_level"], int) and solver["print_level"] > 12:
        chk.fail("solver.print_level", solver["print_level"], "expected 0 to 12 (IPOPT's range)")
    if not (solver["codegen"] is None or isinstance(solver["codegen"], bool)
            or solver["codegen"] in ("auto", "on", "off")):
        chk.fail("solver.codegen", solver["codegen"], "expected auto, true (on) or false (off)")
    if is_cycle and solver["name"] == "fatrop":
        chk.fail("solver.name", "fatrop", "a work cycle (moves) is solved by ipopt; fatrop "
                 "takes a job of one move")
    return solver


def _postprocess_section(chk: Checker, raw: dict, robot, scales: dict) -> dict:
    pp = _section(chk, raw, "postprocess", POST_KEYS)
    cycle = chk.number(pp.get("cycle"), "postprocess.cycle", positive=True, default=0.004)
    if robot is not None and cycle is not None and all(
            isinstance(scales.get(k), (int, float)) and scales[k] > 0
            for k in ("acceleration_scale", "jerk_scale")):
        why = cycle_problem(robot, cycle, scales["acceleration_scale"], scales["jerk_scale"])
        if why:
            chk.fail("postprocess.cycle", cycle, why)
    timing = chk.string(pp.get("timing"), "postprocess.timing", TIMINGS, default="law")
    path_tol = chk.number(pp.get("path_tolerance"), "postprocess.path_tolerance", positive=True,
                          default=0.005, tiny_ok=True)
    ori_tol = chk.number(pp.get("orientation_tolerance"), "postprocess.orientation_tolerance",
                         positive=True, default=0.01, tiny_ok=True)
    return {"cycle": cycle, "timing": timing or "law", "path_tolerance": path_tol or 0.005,
            "orientation_tolerance": ori_tol or 0.01}


def _compare_section(chk: Checker, raw: dict, is_cycle: bool) -> list:
    compare = raw.get("compare")
    if compare is None or compare is False:  # absent, null or false: no comparison (0, '',
        compare = []                          # {} are no list: reported below)
    if not isinstance(compare, list):
        chk.fail("compare", compare, f"expected a list of strategies ({', '.join(COMPARE)})")
        return []
    for i, c in enumerate(compare):
        if c not in COMPARE:
            chk.fail(f"compare[{i}]", c, f"expected one of {', '.join(COMPARE)}")
    if len(set(map(str, compare))) != len(compare):
        chk.fail("compare", compare, "lists a strategy twice")
    compare = [c for c in compare if c in COMPARE]
    allowed = CYCLE_COMPARE if is_cycle else tuple(s for s in COMPARE if s != "stops")
    for i, c in enumerate(compare):
        if c not in allowed:
            chk.fail(f"compare[{i}]", c, f"expected one of {', '.join(allowed)} for "
                     f"{'a cycle (moves)' if is_cycle else 'a job of one move'}")
    return compare


def _check_dwell_rows(chk: Checker, moves, cycle) -> None:
    """The dwells alone must fit a setpoint table (``table_rows_problem``): a dwell of 1e9 s
    asked numpy for 1.8 TiB of rows after the whole solve."""
    if not moves or cycle is None:
        return
    for k, mv in enumerate(moves):
        why = table_rows_problem(mv.dwell, cycle)
        if why:
            chk.fail(f"moves[{k}].dwell", mv.dwell, why)
            return
    total = sum(mv.dwell for mv in moves)
    why = table_rows_problem(total, cycle)
    if why:
        chk.fail("moves", f"dwells of {total:.6g} s in all", why)


def _payload(chk: Checker, value, path: str = "payload") -> dict | None:
    """A ``payload: {mass, com, inertia}`` (tool frame; inertia about the COM) at ``path`` (the
    job's, or a move's), or None when absent (or null)."""
    if value is None:
        return None
    if chk.mapping(value, path, PAYLOAD_KEYS, required=("mass",)) is None:
        return None
    mass = chk.number(value.get("mass"), f"{path}.mass", nonneg=True) if "mass" in value \
        else None
    com = chk.vector(value.get("com"), f"{path}.com", 3, default=[0.0, 0.0, 0.0])
    inertia = chk.vector(value.get("inertia"), f"{path}.inertia", 6, default=[0.0] * 6)
    if inertia is not None:
        why = inertia_problem(inertia)
        if why:
            chk.fail(f"{path}.inertia", value.get("inertia"), why)
            inertia = None
    if mass is None or com is None or inertia is None:
        return None
    return {"mass": mass, "com": [float(v) for v in com], "inertia": [float(v) for v in inertia]}
