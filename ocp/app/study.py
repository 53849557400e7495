"""Studies (``configs/studies/*.yaml``): a base job plus sweep axes, run case by case.

A study file (README, "Studies"; DESIGN.md, "Study file")::

    name: payload-sweep
    base: paper_6dof.yaml              # a job file, relative to the study file
    mode: grid                         # grid (every combination) | zip (element-wise)
    set: {transcription.intervals: 20} # optional: overrides of the base job, by key path
    axes:
      - key: robot.joints[5].link.mass # key path into the resolved job (robot file in `robot`)
        values: [10, 20, 30]
      - key: target.position           # a workspace grid: points of a box or of a plane
        workspace: {box: {min: [0.3, -0.3, 0.7], max: [0.4, -0.2, 0.7]}, spacing: 0.05}
    line:                              # optional line sizing
      takt_time: 6.0                   # s per part
      operations:                      # the moves one part needs (each a job override)
        - {name: pick, target: [0.35, -0.25, 0.75]}
        - {name: place, set: {target.position: [0.2, -0.4, 0.6]}, count: 2}
    plots: true
    warm_start: auto                   # true | false | auto (on when every solver.tol <= 1e-10)

Key paths are dotted names with ``[i]`` list indices. Every segment but the last must exist in the
base job (the job sections ``law``, ``limits``, ``transcription``, ``solver``, ``postprocess``,
``payload`` may be absent); the last may be a key the job schema allows but the base leaves out.
Setting ``start``/``target`` ``.position`` or ``.joints`` replaces the whole endpoint; a string value of the
key ``robot`` is a robot file relative to the study file. Every case job is validated up front
(``ocp.app.job.job_from_dict``): schema errors stop the study before anything runs. Reachability and
gravity feasibility are per-case outcomes (status ``infeasible``).

A case is identified by ``Job.digest`` (a hash of its resolved job). ``run_study`` stores each
finished case as ``<out>/cases/<digest>.json`` (atomically, as it finishes), skips cases whose file
exists, and writes ``study.csv``, ``study.json``, ``line.csv`` (with ``line``) and ``plots/``.

Execution: local worker processes (one ``concurrent.futures.ProcessPoolExecutor`` of one spawned
process each, one per usable core by default, each working through a contiguous run of the cases)
or a Dask cluster (``scheduler=ADDRESS``). Workers are long-lived: the NLP of a problem structure
is built once per worker process (``ocp.problem.build``'s cache) and the numbers that vary
(payload, limits, targets) are NLP parameters and bounds. Cases are dispatched grouped by
structure. A case runs lean (``run_job(lean=True)``: what its table and verification need) and,
with ``warm_start`` (``auto``: when every case solves to ``WARM_TOL``), its OCP starts from the
nearest case of its structure finished in the same worker (``ocp.problem.solve.WarmStart``; the
distance between the cases' ``features``), or cold from the IK guess if that fails. A case that fails, is infeasible or raises is recorded with its reason; a
lost worker leaves its case unrecorded (it runs again next time). Ctrl-C cancels what has not
started, stops the local workers, writes the tables of the finished cases and raises
``StudyInterrupted``.
"""

from __future__ import annotations

import copy
import csv
import datetime as _dt
import io
import itertools
import json
import logging
import math
import os
import platform
import re
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from models.errors import ConfigError, CycleoptError, reraise_interrupt
from models.loader import read_robot_file
from models.validate import Checker, read_yaml, short
from ocp.app.job import job_from_dict, read_job_dict
from ocp.app.threads import THREAD_ENV, single_threaded

log = logging.getLogger(__name__)

STUDY_KEYS = ("name", "base", "mode", "set", "axes", "line", "plots", "warm_start",
              "description")
MODES = ("grid", "zip")
AXIS_KEYS = ("key", "values", "workspace", "name")
WORKSPACE_KEYS = ("box", "plane", "spacing")
BOX_KEYS = ("min", "max")
PLANE_KEYS = ("origin", "u", "v")
LINE_KEYS = ("takt_time", "operations")
OPERATION_KEYS = ("name", "set", "target", "count")
JOB_SECTIONS = ("law", "limits", "transcription", "solver", "postprocess", "payload")
MOVE_SECTIONS = ("payload", "law")  # a move may leave these out too
ENDPOINTS = ("start", "target")
MAX_CASES = 100_000
ROUND = 9  # workspace points are rounded to 1e-9 m, so their labels and digests are stable
CASES_DIR = "cases"
CONNECT_TIMEOUT = "10s"  # to the Dask scheduler
STATUSES = ("solved", "failed", "infeasible", "error")
VERIFICATION_COLUMNS = ("max_torque_ratio", "max_velocity_ratio", "max_acceleration_ratio",
                        "max_jerk_ratio", "law_residual_m")
RESULT_COLUMNS = ("status", "reason", "cycle_time_s", "ocp_cycle_time_s", "solve_time_s",
                  "setup_time_s", "iterations", *VERIFICATION_COLUMNS, "case_wall_s",
                  "finished_at")
#: study.csv columns after RESULT_COLUMNS (issue 13): how the case's OCP was started. Not
#: required in a case record (records written before them stay valid).
WARM_COLUMNS = ("warm_start", "warm_start_from")
WARM_STATES = ("cold", "warm", "fallback", "off")
WARM_MODES = (True, False, "auto")
#: ``warm_start: auto`` (the default) warm-starts a study whose cases all solve to this IPOPT
#: tolerance or tighter. At the default solver.tol 1e-8 IPOPT stops once T is converged, but the
#: joints the law leaves free (fixed only by a 1e-6 regulariser) are not: two cold solves of the
#: paper workspace study at tol 1e-8 and 1e-10 give the same cycle_time_s in 50 of 100 cases,
#: and so does a warm start (49); at 1e-10 warm and cold agree in 96 (the 4 others: another
#: local optimum of the OCP). results/bench/study.md.
WARM_TOL = 1e-10
#: local workers: cases handed to a worker at a time (its next one waits there, not here)
DISPATCH_DEPTH = 2
#: local workers run with one BLAS/OpenMP thread each (``ocp.app.threads``, unless the user
#: set a count): one worker per core is the design, and the libraries' own threads only
#: compete with the other workers. Measured on the workspace study, 2 workers on 2 cores:
#: 273 -> 317 cases/min (results/bench/study.md); 1 worker is no slower with one thread.
_KEY_RE = re.compile(r"^([A-Za-z_][A-Za-z0-9_]*)((?:\[\d+\])*)$")


class StudyInterrupted(KeyboardInterrupt):
    """Ctrl-C during a study; ``summary`` is what was written for the finished cases."""

    def __init__(self, summary: dict):
        super().__init__("study interrupted")
        self.summary = summary


# ------------------------------------------------------------------------------------------------
# key paths
# ------------------------------------------------------------------------------------------------
class _PathError(Exception):
    pass


class _ValueError(Exception):
    """A study value that cannot be used (a robot file that cannot be read): one line."""


def parse_key(key) -> tuple:
    """``'robot.joints[5].link.mass'`` -> ``('robot', 'joints', 5, 'link', 'mass')``."""
    if not isinstance(key, str) or not key:
        raise _PathError("expected a key path such as robot.joints[5].link.mass")
    tokens: list = []
    for part in key.split("."):
        m = _KEY_RE.match(part)
        if m is None:
            raise _PathError("expected a key path such as robot.joints[5].link.mass "
                             "(dotted names, [i] list indices)")
        tokens.append(m.group(1))
        tokens.extend(int(i) for i in re.findall(r"\[(\d+)\]", m.group(2)))
    return tuple(tokens)


def format_key(tokens) -> str:
    out = ""
    for t in tokens:
        out += f"[{t}]" if isinstance(t, int) else (f".{t}" if out else t)
    return out


def _optional_section(tokens: tuple, i: int) -> bool:
    """Whether tokens[i] is a section a job (or one of its moves) may leave out, so that a key
    path may go through it (``payload.mass``, ``moves[2].payload.mass``, ``moves[1].law.type``)."""
    if i == 0:
        return tokens[0] in JOB_SECTIONS
    return i == 2 and tokens[0] == "moves" and isinstance(tokens[1], int) \
        and tokens[2] in MOVE_SECTIONS


def assign(doc: dict, tokens: tuple, value, base_dir: Path | None = None) -> None:
    """Set ``doc[tokens] = value`` in a resolved job dict; _PathError if the path names nothing."""
    if tokens[0] in ENDPOINTS and len(tokens) == 2 and tokens[1] in ("position", "joints"):
        doc[tokens[0]] = {tokens[1]: copy.deepcopy(value)}  # the endpoint is one or the other
        return
    if tokens == ("robot",) and isinstance(value, str):
        path = (Path(base_dir or ".") / value).resolve()
        doc["robot"] = read_robot_file(path)  # a robot file naming a URDF, or a .urdf
        return
    node = doc
    for i, tok in enumerate(tokens):
        where = format_key(tokens[:i]) or "the job"
        last = i == len(tokens) - 1
        if isinstance(tok, int):
            if not isinstance(node, list):
                raise _PathError(f"{where} = {short(node)} is not a list")
            if not 0 <= tok < len(node):
                raise _PathError(f"{where} has {len(node)} entries (index 0..{len(node) - 1})")
        else:
            if not isinstance(node, dict):
                raise _PathError(f"{where} = {short(node)} is not a mapping")
            if tok not in node and not last:
                if _optional_section(tokens, i):
                    node[tok] = {}
                else:
                    # the mapping's own keys (not the loader's _robot_source), whole names
                    keys = ", ".join(str(k) for k in node if not str(k).startswith("_"))
                    keys = (keys if len(keys) <= 200 else keys[:197] + "...") or "none"
                    raise _PathError(f"{where} has no key {short(tok)} (its keys: {keys})")
            if _optional_section(tokens, i) and node.get(tok) is None:
                node[tok] = {}
        if last:
            node[tok] = copy.deepcopy(value)
        else:
            node = node[tok]


def lookup(doc, tokens):
    node = doc
    for tok in tokens:
        node = node[tok]
    return node


# ------------------------------------------------------------------------------------------------
# the study
# ------------------------------------------------------------------------------------------------
@dataclass
class Axis:
    """One sweep axis: ``values`` (one per point) at key path ``key``, column ``name``."""

    key: str
    tokens: tuple
    values: list
    name: str
    workspace: str | None = None  # "box" | "plane" | None
    coords: list[dict] | None = None  # per value: extra columns (target_x, ..., target_u, ...)


@dataclass
class Operation:
    name: str
    overrides: list  # [(key, tokens, value)]
    count: int = 1


@dataclass
class Line:
    takt_time: float
    operations: list[Operation]


@dataclass
class Case:
    index: int
    variant: int
    operation: str | None
    values: dict  # column -> value (axis names, "operation")
    extra: dict  # workspace coordinate columns
    job: dict  # the resolved job (plain data, as a job file with the robot read in)
    digest: str
    group: str  # problem-structure key: cases of one group reuse one NLP
    #: the case's swept values as numbers (``_case_features``): warm starts take the nearest
    features: list = field(default_factory=list)

    @property
    def label(self) -> str:
        parts = [f"{k}={_text(v)}" for k, v in self.values.items()]
        return f"{self.index:4d}  {self.digest}  " + "  ".join(parts)


@dataclass
class Study:
    name: str
    source: str
    base: str
    mode: str
    axes: list[Axis]
    line: Line | None
    plots: bool
    cases: list[Case] = field(default_factory=list)
    variants: list[dict] = field(default_factory=list)  # axis name -> value, per variant
    warm_start: bool = False  # start each case's OCP from the nearest finished case
    warm_start_mode: object = "auto"  # as in the study file: true, false or "auto"

    @property
    def columns(self) -> list[str]:
        cols = (["operation"] if self.line else []) + [a.name for a in self.axes]
        for a in self.axes:
            if a.coords:
                cols += [c for c in a.coords[0] if c not in cols]
        return cols

    @property
    def plot_axes(self) -> list[str]:
        """Columns to plot cycle time against: plain axes, and each varying workspace coordinate."""
        out = ["operation"] if self.line and len(self.line.operations) > 1 else []
        for a in self.axes:
            if a.coords is None:
                out.append(a.name)
                continue
            # a plane is swept along its edges (u, v); a box along x, y, z
            keep = ("_u", "_v") if a.workspace == "plane" else ("_x", "_y", "_z")
            for col in a.coords[0]:
                if col.endswith(keep) and len({c[col] for c in a.coords}) > 1:
                    out.append(col)
        return out

    @property
    def heatmap(self) -> tuple[str, str] | None:
        for a in self.axes:
            if a.workspace == "plane":
                end = a.tokens[0]
                return f"{end}_u", f"{end}_v"
            if a.workspace == "box":
                end = a.tokens[0]
                return f"{end}_x", f"{end}_y"
        return None


def _text(v) -> str:
    if isinstance(v, str):
        return v
    return json.dumps(v, separators=(", ", ": "))


def _workspace(chk: Checker, spec, path: str, endpoint: str) -> tuple[str, list, list] | None:
    """(kind, points, coordinate columns per point) of a workspace spec, or None after chk.fail."""
    if chk.mapping(spec, path, WORKSPACE_KEYS, required=("spacing",)) is None:
        return None
    kinds = [k for k in ("box", "plane") if k in spec]
    if len(kinds) != 1:
        chk.fail(path, spec, "expected exactly one of box: {min, max} or plane: {origin, u, v}")
        return None
    kind = kinds[0]
    dims = 3 if kind == "box" else 2
    sp = spec.get("spacing")
    if isinstance(sp, (list, tuple)):
        spacing = chk.vector(sp, f"{path}.spacing", dims, positive=True)
    else:
        s = chk.number(sp, f"{path}.spacing", positive=True)
        spacing = None if s is None else [s] * dims
    if spacing is None:
        return None
    body = spec[kind]
    e = endpoint
    if kind == "box":
        if chk.mapping(body, f"{path}.box", BOX_KEYS, required=BOX_KEYS) is None:
            return None
        lo = chk.vector(body.get("min"), f"{path}.box.min", 3)
        hi = chk.vector(body.get("max"), f"{path}.box.max", 3)
        if lo is None or hi is None:
            return None
        lo, hi = np.array(lo), np.array(hi)
        if np.any(hi < lo):
            chk.fail(f"{path}.box.max", hi.tolist(), f"must be >= box.min {lo.tolist()} "
                     "in every coordinate")
            return None
        counts = [int(math.floor((hi[k] - lo[k]) / spacing[k] + 1e-9)) + 1 for k in range(3)]
        if math.prod(counts) > MAX_CASES:
            chk.fail(f"{path}.spacing", sp, f"gives {math.prod(counts)} points, more than "
                     f"{MAX_CASES}")
            return None
        axes = [lo[k] + spacing[k] * np.arange(counts[k]) for k in range(3)]
        pts = [[round(float(x), ROUND), round(float(y), ROUND), round(float(z), ROUND)]
               for z in axes[2] for y in axes[1] for x in axes[0]]
        coords = [{f"{e}_x": p[0], f"{e}_y": p[1], f"{e}_z": p[2]} for p in pts]
        return kind, pts, coords
    if chk.mapping(body, f"{path}.plane", PLANE_KEYS, required=PLANE_KEYS) is None:
        return None
    o = chk.vector(body.get("origin"), f"{path}.plane.origin", 3)
    u = chk.vector(body.get("u"), f"{path}.plane.u", 3)
    v = chk.vector(body.get("v"), f"{path}.plane.v", 3)
    if o is None or u is None or v is None:
        return None
    o, u, v = np.array(o), np.array(u), np.array(v)
    lu, lv = float(np.linalg.norm(u)), float(np.linalg.norm(v))
    if lu == 0.0 or lv == 0.0:
        chk.fail(f"{path}.plane.{'u' if lu == 0.0 else 'v'}", [0.0, 0.0, 0.0],
                 "expected a non-zero edge vector")
        return None
    if np.linalg.norm(np.cross(u, v)) < 1e-9 * lu * lv:
        chk.fail(f"{path}.plane.v", v.tolist(), f"is parallel to plane.u {u.tolist()}, "
                 "expected two independent edge vectors")
        return None
    nu = int(math.floor(lu / spacing[0] + 1e-9)) + 1
    nv = int(math.floor(lv / spacing[1] + 1e-9)) + 1
    if nu * nv > MAX_CASES:
        chk.fail(f"{path}.spacing", sp, f"gives {nu * nv} points, more than {MAX_CASES}")
        return None
    pts, coords = [], []
    for j in range(nv):
        for i in range(nu):
            su, sv = i * spacing[0], j * spacing[1]
            p = o + u / lu * su + v / lv * sv
            p = [round(float(c), ROUND) for c in p]
            pts.append(p)
            coords.append({f"{e}_x": p[0], f"{e}_y": p[1], f"{e}_z": p[2],
                           f"{e}_u": round(su, ROUND), f"{e}_v": round(sv, ROUND)})
    return kind, pts, coords


def _axis(chk: Checker, spec, i: int) -> Axis | None:
    path = f"axes[{i}]"
    if chk.mapping(spec, path, AXIS_KEYS, required=("key",)) is None:
        return None
    try:
        tokens = parse_key(spec.get("key"))
    except _PathError as exc:
        chk.fail(f"{path}.key", spec.get("key"), str(exc))
        return None
    key = spec["key"]
    name = chk.string(spec.get("name"), f"{path}.name", default=key)
    if ("values" in spec) == ("workspace" in spec):
        chk.fail(path, spec, "expected exactly one of values: [...] or workspace: {box|plane, "
                 "spacing}")
        return None
    if "values" in spec:
        values = spec["values"]
        if not isinstance(values, list) or not values:
            chk.fail(f"{path}.values", values, "expected a non-empty list")
            return None
        return Axis(key, tokens, list(values), name)
    if not (len(tokens) == 2 and tokens[0] in ENDPOINTS and tokens[1] == "position"):
        chk.fail(f"{path}.key", key, "a workspace axis sets a gripper point: expected "
                 "target.position or start.position")
        return None
    ws = _workspace(chk, spec["workspace"], f"{path}.workspace", tokens[0])
    if ws is None:
        return None
    kind, pts, coords = ws
    return Axis(key, tokens, pts, name, workspace=kind, coords=coords)


def _overrides(chk: Checker, spec, path: str) -> list:
    if spec is None:
        return []
    if not isinstance(spec, dict):
        chk.fail(path, spec, "expected a mapping of key path: value")
        return []
    out = []
    for key, value in spec.items():
        try:
            out.append((key, parse_key(key), value))
        except _PathError as exc:
            chk.fail(f"{path}.{key}", value, str(exc))
    return out


def _line(chk: Checker, spec, axis_tokens: list) -> Line | None:
    if chk.mapping(spec, "line", LINE_KEYS, required=LINE_KEYS) is None:
        return None
    takt = chk.number(spec.get("takt_time"), "line.takt_time", positive=True)
    ops_spec = spec.get("operations")
    if not isinstance(ops_spec, list) or not ops_spec:
        chk.fail("line.operations", ops_spec, "expected a non-empty list of moves "
                 "({name, set: {key path: value}} or {name, target: [x, y, z]})")
        return None
    ops, names = [], set()
    for k, op in enumerate(ops_spec):
        path = f"line.operations[{k}]"
        if chk.mapping(op, path, OPERATION_KEYS, required=("name",)) is None:
            continue
        name = chk.string(op.get("name"), f"{path}.name")
        if name in names:
            chk.fail(f"{path}.name", name, "duplicate operation name")
        names.add(name)
        over = _overrides(chk, op.get("set"), f"{path}.set")
        if "target" in op:
            t = chk.vector(op["target"], f"{path}.target", 3)
            if t is not None:
                over.append(("target.position", ("target", "position"), t))
        # no set and no target: the variant's job as it is (a whole work cycle per part)
        for key, tokens, _ in over:
            for ax in axis_tokens:
                same_endpoint = (tokens[0] in ENDPOINTS and ax[0] == tokens[0]
                                 and len(ax) == 2 and len(tokens) == 2)
                if tokens == ax or same_endpoint:
                    chk.fail(f"{path}.set.{key}", op.get("set", {}).get(key, key),
                             f"{format_key(ax)} is also swept by an axis: an operation and an "
                             "axis must not set the same value")
        count = chk.number(op.get("count"), f"{path}.count", positive=True, integer=True,
                           default=1)
        ops.append(Operation(name or f"op{k}", over, count or 1))
    if takt is None:
        return None
    return Line(takt, ops)


def load_study(path) -> Study:
    """Read and validate a study file and every case job; ConfigError (all problems) if bad."""
    path = Path(path)
    src = str(path)
    data = read_yaml(path, "study file")
    chk = Checker(src)
    chk.mapping(data, "", STUDY_KEYS, required=("name", "base"))
    name = chk.string(data.get("name"), "name")
    if name is not None and ("/" in name or name.startswith(".")):
        chk.fail("name", name, "must not contain '/' or start with '.' (used as a folder name)")
    mode = chk.string(data.get("mode"), "mode", MODES, default="grid")
    plots = data.get("plots", True)
    if not isinstance(plots, bool):
        chk.fail("plots", plots, "expected true or false")
    warm_start = data.get("warm_start", "auto")
    if warm_start not in WARM_MODES or isinstance(warm_start, (int, float)) and \
            not isinstance(warm_start, bool):
        chk.fail("warm_start", warm_start, "expected true, false or auto")
    base_rel = data.get("base")
    base_doc = None
    if isinstance(base_rel, str) and base_rel.strip():
        try:
            base_doc = read_job_dict(path.parent / base_rel)
        except ConfigError as exc:
            chk.fail("base", base_rel, f"cannot be read: {exc}")
    elif "base" in data:
        chk.fail("base", base_rel, "expected a job file path (relative to the study file)")
    sets = _overrides(chk, data.get("set"), "set")
    axes = _study_axes(chk, data, mode)
    line = _line(chk, data["line"], [a.tokens for a in axes]) if "line" in data else None
    chk.raise_if()
    base = _based(chk, base_doc, sets, axes, line, path.parent, base_rel)
    chk.raise_if()
    study = Study(name=name, source=src, base=str(base_rel), mode=mode, axes=axes, line=line,
                  plots=plots, warm_start_mode=warm_start)
    tols = _expand_cases(study, base, path.parent, src)
    _case_features(study)
    study.warm_start = warm_start is True or (
        warm_start == "auto" and bool(tols) and all(t <= WARM_TOL for t in tols))
    return study


def _study_axes(chk: Checker, data: dict, mode) -> list:
    """The validated ``axes`` (distinct keys and names; equal lengths in mode zip)."""
    axes_spec = data.get("axes", [])
    axes: list[Axis] = []
    if axes_spec is None:
        axes_spec = []
    if not isinstance(axes_spec, list):
        chk.fail("axes", axes_spec, "expected a list of {key, values} or {key, workspace}")
        axes_spec = []
    for i, spec in enumerate(axes_spec):
        ax = _axis(chk, spec, i)
        if ax is not None:
            if any(a.key == ax.key for a in axes):
                chk.fail(f"axes[{i}].key", ax.key, "is swept by an earlier axis too")
            elif any(a.name == ax.name for a in axes):
                chk.fail(f"axes[{i}].name", ax.name, "is the name of an earlier axis too")
            axes.append(ax)
    if not axes_spec and "line" not in data:
        chk.fail("axes", axes_spec, "expected at least one axis (or a line: with operations)")
    if mode == "zip" and axes:
        n0 = len(axes[0].values)
        for i, a in enumerate(axes[1:], 1):
            if len(a.values) != n0:
                chk.fail(f"axes[{i}]", a.key, f"has {len(a.values)} values but axes[0] "
                         f"({axes[0].key}) has {n0}: mode zip needs axes of equal length")
    return axes


def _based(chk: Checker, base_doc: dict, sets, axes, line, folder: Path, base_rel) -> dict:
    """The base job with the study's overrides; every key path must name something in it."""
    base = copy.deepcopy(base_doc)
    # (a ConfigError of assign is a robot file value that cannot be read: the value's problem)
    for key, tokens, value in sets:
        try:
            assign(base, tokens, value, folder)
        except _PathError as exc:
            chk.fail(f"set.{key}", value, f"names nothing in the base job {base_rel}: {exc}")
        except ConfigError as exc:
            chk.fail(f"set.{key}", value, f"cannot be read: {exc}")
    probe = copy.deepcopy(base)
    for i, ax in enumerate(axes):
        try:
            assign(copy.deepcopy(probe), ax.tokens, ax.values[0], folder)
        except _PathError as exc:
            chk.fail(f"axes[{i}].key", ax.key, f"names nothing in the base job {base_rel}: {exc}")
        except ConfigError:
            pass  # a robot file value: _expand_cases names each one that cannot be read
    for op in line.operations if line else []:
        for key, tokens, value in op.overrides:
            where = f"line.operations[{op.name}].set.{key}"
            try:
                assign(copy.deepcopy(probe), tokens, value, folder)
            except _PathError as exc:
                chk.fail(where, value, f"names nothing in the base job {base_rel}: {exc}")
            except ConfigError as exc:
                chk.fail(where, value, f"cannot be read: {exc}")
    return base


def _expand_cases(study: Study, base: dict, folder: Path, src: str) -> list[float]:
    """study.variants and study.cases: every combination (grid) or pairing (zip) of the axes,
    times the line's operations, each validated as a job; ConfigError listing the problems
    with the cases they occur in. Returns every case's solver.tol."""
    axes, line = study.axes, study.line
    if study.mode == "grid":
        n_var = math.prod(len(a.values) for a in axes) if axes else 1
        combos = itertools.product(*[range(len(a.values)) for a in axes])
    else:
        n_var = len(axes[0].values) if axes else 1
        combos = ((k,) * len(axes) for k in range(n_var))
    ops = line.operations if line else [None]
    n_cases = n_var * len(ops)
    if n_cases > MAX_CASES:
        raise ConfigError(f"{src}: axes = {n_cases} cases, more than {MAX_CASES}", src)
    problems: dict[str, list[int]] = {}
    robot_files: dict = {}
    tols: list[float] = []  # every case's solver.tol, inf for a cycle (``warm_start: auto``)
    for v, combo in enumerate(combos):
        values = {a.name: a.values[k] for a, k in zip(axes, combo)}
        extra = {}
        for a, k in zip(axes, combo):
            if a.coords:
                extra.update(a.coords[k])
        study.variants.append(values)
        for oi, op in enumerate(ops):
            index = v * len(ops) + oi
            try:
                doc = _case_doc(base, axes, combo, op, folder, robot_files)
                job = job_from_dict(doc, src)
            except _ValueError as exc:  # an axis value that is a robot file it cannot read
                problems.setdefault(f"{src}: {exc}", []).append(index)
                continue
            except _PathError as exc:  # an earlier value changed the shape (e.g. a robot file)
                problems.setdefault(f"{src}: a key path names nothing in this case: {exc}",
                                    []).append(index)
                continue
            except ConfigError as exc:  # the value may come from the base job or an axis
                for p in exc.problems:
                    p = p.replace(f"{src}: ", f"{src}: the case's job (base job {study.base} "
                                  "with the study's values): ", 1)
                    problems.setdefault(p, []).append(index)
                continue
            cv = ({"operation": op.name} if op else {}) | values
            # a cycle of several moves warm-starts with `true` only (a primal start: fewer
            # iterations along a payload axis, more along a target axis; README)
            tols.append(math.inf if len(job.moves) > 1 else float(job.solver.get("tol") or 1e-8))
            study.cases.append(Case(index=index, variant=v, operation=op.name if op else None,
                                    values=cv, extra=extra, job=job.raw, digest=job.digest,
                                    group=_group(job)))
    if problems:
        lines = []
        for p, idx in problems.items():
            which = ", ".join(map(str, idx[:5])) + (", ..." if len(idx) > 5 else "")
            lines.append(f"{p} (case{'s' if len(idx) > 1 else ''} {which})")
        raise ConfigError(lines, src)
    return tols


def _numbers(v) -> list | None:
    """A value as a flat list of floats, or None if it is not all numbers."""
    if isinstance(v, bool):
        return [float(v)]
    if isinstance(v, (int, float)):
        return [float(v)] if math.isfinite(v) else None
    if isinstance(v, (list, tuple)) and v:
        out = []
        for x in v:
            sub = _numbers(x)
            if sub is None:
                return None
            out += sub
        return out
    return None


def _case_features(study: Study) -> None:
    """Each case's ``features``: its swept values (``Case.values``: the axes, and the
    operation of a line) as one vector, so that the distance between two cases says how alike
    their problems are. A numeric axis (numbers or equal-length vectors, e.g. a target point)
    is divided by its largest span (one factor per axis, so a gripper point keeps its
    geometry); any other axis (strings, mappings, robot files, operations) is one-hot."""
    cases = study.cases
    if not cases:
        return
    parts = []
    for col in cases[0].values:
        vals = [c.values.get(col) for c in cases]
        nums = [_numbers(v) for v in vals]
        if all(x is not None for x in nums) and len({len(x) for x in nums}) == 1:
            arr = np.array(nums, dtype=float)
            span = float(np.max(arr.max(axis=0) - arr.min(axis=0)))
            parts.append((arr - arr.min(axis=0)) / (span if span > 0 else 1.0))
        else:
            labels = [_text(v) for v in vals]
            index = {lab: k for k, lab in enumerate(dict.fromkeys(labels))}
            onehot = np.zeros((len(cases), len(index)))
            onehot[np.arange(len(cases)), [index[lab] for lab in labels]] = 1.0
            parts.append(onehot)
    feats = np.hstack(parts) if parts else np.zeros((len(cases), 0))
    for c, f in zip(cases, feats):
        c.features = [float(x) for x in f]


def _case_doc(base: dict, axes, combo, op, folder: Path, robot_files: dict) -> dict:
    """One case's job mapping: the base with the axes' values and the operation's overrides
    (a robot axis value is a robot file, read once)."""
    doc = copy.deepcopy(base)
    for i, (a, k) in enumerate(zip(axes, combo)):
        if a.tokens == ("robot",) and isinstance(a.values[k], str):
            if a.values[k] not in robot_files:
                try:
                    robot_files[a.values[k]] = read_robot_file(folder / a.values[k])
                except ConfigError as exc:  # named as the study's value (it named only the path)
                    raise _ValueError(f"axes[{i}].values[{k}] = {short(a.values[k])}, expected "
                                      f"a robot file (relative to the study file): {exc}") from exc
            doc["robot"] = copy.deepcopy(robot_files[a.values[k]])
        else:
            assign(doc, a.tokens, a.values[k], folder)
    for key, tokens, value in op.overrides if op else []:
        assign(doc, tokens, value, folder)
    doc.pop("_robot_source", None)
    return doc


def _group(job) -> str:
    """The problem structure of a case (what one cached NLP serves)."""
    if job.is_cycle:  # a cycle: its moves' laws, kinds and meshes
        return repr((job.robot.geometry, tuple((m.law, m.via, m.solved_tolerance > 0, m.intervals,
                                                m.target is None or m.target.joints is not None)
                                               for m in job.moves), job.intervals, job.scheme,
                     tuple(sorted(job.solver.items()))))
    return repr((job.robot.geometry, job.law, job.target.joints is not None,
                 job.keep_orientation, bool(np.any(job.initial_velocity != 0)), job.intervals,
                 job.scheme, job.degree if job.scheme == "radau" else None,
                 tuple(sorted(job.solver.items()))))


# ------------------------------------------------------------------------------------------------
# one case (runs in a worker process)
# ------------------------------------------------------------------------------------------------
_RUN_LOCK = threading.Lock()  # a Dask worker with several threads must not share an NLP at once


def _worker_init(parent_pid: int | None = None) -> None:
    """Local worker processes: Ctrl-C goes to the parent, which stops them; and they end
    with the parent ``parent_pid`` even when it is killed (SIGTERM, SIGKILL: no handler of
    its runs), instead of living on idle."""
    import signal

    from ocp.app.plots import _die_with

    signal.signal(signal.SIGINT, signal.SIG_IGN)
    _die_with(parent_pid)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")


def run_case(job: dict, source: str, warm: dict | None = None) -> dict:
    """Run one case job (a resolved job dict); returns its record (plain JSON data).

    ``warm`` (``{"features": [...], "case": index, "scope": str}``, or None: a cold start as
    ``cycleopt solve``): start the OCP from the nearest case of the same structure finished
    earlier in this process (``ocp.problem.solve.WarmStart``), falling back to the cold IK start
    if that fails; the record says which (``warm_start``, ``warm_start_from``)."""
    with _RUN_LOCK:
        return _run_case(job, source, warm)


def _run_case(job_dict: dict, source: str, warm: dict | None = None) -> dict:
    from ocp.app.export import _jsonable
    from ocp.app.pipeline import run_job
    from ocp.problem.build import _CACHE
    from ocp.problem.cycle import _CACHE as _CYCLE_CACHE

    t0 = time.perf_counter()
    before, cycles_before = set(_CACHE), set(_CYCLE_CACHE)
    rec: dict = {"status": "error", "reason": "", "summary": None}
    ws = None
    if warm is not None:
        from ocp.problem.solve import WarmStart

        ws = WarmStart(features=list(warm.get("features") or []), label=warm.get("case"),
                       scope=warm.get("scope"))
    try:
        job = job_from_dict(job_dict, source)
        # lean: a study table needs the chosen table and its verification only
        summary = run_job(job, Path("."), write=False, warm=ws, lean=True)
        rec["status"] = summary.get("status", "failed")
        rec["reason"] = summary.get("reason", "") or ""
        rec["summary"] = summary
    except ConfigError as exc:  # unreachable target, gravity: this case cannot be run
        rec["status"], rec["reason"] = "infeasible", str(exc)
    except Exception as exc:  # noqa: BLE001 - a case's failure must never stop the study
        reraise_interrupt(exc)  # (but the user's Ctrl-C does)
        log.debug("case raised", exc_info=True)
        rec["status"], rec["reason"] = "error", f"{type(exc).__name__}: {exc}"
    built = [tp for key, tp in _CACHE.items() if key not in before] + \
        [ct for key, ct in _CYCLE_CACHE.items() if key not in cycles_before]
    s = rec["summary"] or {}
    ver = s.get("verification") or {}
    rec.update({
        "cycle_time_s": s.get("cycle_time_s"),
        "ocp_cycle_time_s": s.get("ocp_cycle_time_s"),
        "solve_time_s": s.get("solve_time_s"),
        # NLP set-up paid by this case: 0 when the worker's cached NLP was reused (and the
        # warm-start solver, built by the first case that warm-starts in a worker)
        "setup_time_s": float(sum(getattr(tp, "setup_time", 0.0) for tp in built))
        + (ws.setup_time if ws is not None else 0.0),
        "nlp_built": len(built),
        "iterations": s.get("iterations"),
        **{k: ver.get(k) for k in VERIFICATION_COLUMNS},
        "case_wall_s": time.perf_counter() - t0,
        "worker": f"{platform.node()}:{os.getpid()}",
        "finished_at": _now(),
        # how the OCP started: cold (IK guess: no finished neighbour of its structure here),
        # warm (from case warm_start_from), fallback (that failed: solved from the IK guess),
        # off (warm starts switched off); None when no OCP was solved (infeasible, error)
        "warm_start": (None if s.get("iterations") is None else
                       "off" if ws is None else ws.status),
        "warm_start_from": ws.source if ws is not None and ws.status != "cold" else None,
    })
    return _jsonable(rec)


def _now() -> str:
    return _dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%dT%H:%M:%S.%fZ")


# ------------------------------------------------------------------------------------------------
# runners: yield (digest, record) as cases finish; (digest, None) for a case lost by the cluster
# ------------------------------------------------------------------------------------------------
def usable_cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


def _chunks(tasks: list, workers: int) -> list[list]:
    """``tasks`` cut into ``workers`` contiguous runs of (nearly) equal length, in order."""
    size, extra = divmod(len(tasks), workers)
    out, at = [], 0
    for i in range(workers):
        k = size + (1 if i < extra else 0)
        out.append(tasks[at:at + k])
        at += k
    return out


def _local_runner(tasks: list[tuple[str, dict, dict | None]], source: str, workers: int):
    """Run the tasks on ``workers`` local processes (spawn), yielding (digest, record) as they
    finish, (digest, None) for a case whose worker died.

    Each worker has its own one-process pool and works through a contiguous run of the tasks
    (``_chunks``: the cases in study order, grouped by structure), so that a case's neighbours
    tend to finish in the same process before it (warm starts). A worker whose run is done
    takes the last task of the longest run left (so no worker idles while cases wait; it then
    works backwards through that run's end). A worker holds at most ``DISPATCH_DEPTH`` tasks.
    The workers start with one BLAS/OpenMP thread each (``THREAD_ENV``)."""
    import multiprocessing
    import signal
    from collections import deque
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    mp = multiprocessing.get_context("spawn")
    queues = [deque(ch) for ch in _chunks(list(tasks), workers)]
    pools = [ProcessPoolExecutor(max_workers=1, mp_context=mp, initializer=_worker_init,
                                 initargs=(os.getpid(),))
             for _ in range(workers)]
    alive = [True] * workers
    held = [0] * workers
    running: dict = {}  # future -> (worker, digest, submission number)
    submitted = itertools.count()

    def next_task(i):
        if queues[i]:
            return queues[i].popleft()
        j = max(range(workers), key=lambda k: len(queues[k]))
        return queues[j].pop() if queues[j] else None

    def feed(i):
        while alive[i] and held[i] < DISPATCH_DEPTH:
            task = next_task(i)
            if task is None:
                return
            digest, job, warm = task
            fut = pools[i].submit(run_case, job, source, warm)
            running[fut] = (i, digest, next(submitted))
            held[i] += 1

    clean = False
    try:
        # the workers start with SIGINT ignored (inherited through exec): a Ctrl-C while they
        # import goes to this process only, not as a traceback from each of them
        previous = signal.signal(signal.SIGINT, signal.SIG_IGN)
        saved = {k: os.environ.get(k) for k in THREAD_ENV}
        try:
            single_threaded()  # inherited by the workers, which start here
            for i in range(workers):
                feed(i)
        finally:
            for k, v in saved.items():
                if v is None:
                    os.environ.pop(k, None)
                else:
                    os.environ[k] = v
            signal.signal(signal.SIGINT, previous)
        while running:
            done, _ = wait(list(running), return_when=FIRST_COMPLETED)
            for fut in sorted(done, key=lambda f: running[f][2]):
                i, digest, _ = running.pop(fut)
                held[i] -= 1
                try:
                    rec = fut.result()
                except BrokenProcessPool as exc:
                    log.warning("a worker process died (%s): case %s not recorded", exc,
                                digest)
                    alive[i] = False
                    rec = None
                yield digest, rec
                feed(i)
            if not any(alive):  # every worker died: what is left is not recorded either
                for q in queues:
                    while q:
                        yield q.popleft()[0], None
            else:
                for i in range(workers):  # a dead worker's run goes to the others
                    if alive[i] and held[i] < DISPATCH_DEPTH:
                        feed(i)
        clean = True
    finally:
        procs = [p for pool in pools for p in list(getattr(pool, "_processes", {}).values())]
        if clean:
            for pool in pools:
                pool.shutdown(wait=True)
        else:  # Ctrl-C or an error: drop what has not started, stop the running workers
            for pool in pools:
                pool.shutdown(wait=False, cancel_futures=True)
            for p in procs:
                if p.is_alive():
                    p.terminate()
            for p in procs:
                p.join(timeout=10)


def _connect(scheduler: str):
    """A Dask client of the scheduler at ``scheduler``; CycleoptError if Dask or it is missing."""
    try:
        from distributed import Client
    except ImportError as exc:
        raise CycleoptError("--scheduler needs Dask: pip install 'cycleopt[dask]'") from exc
    try:
        return Client(scheduler, timeout=CONNECT_TIMEOUT)
    except (OSError, TimeoutError, ValueError) as exc:
        raise CycleoptError(f"cannot reach the Dask scheduler at {scheduler}: {exc}") from exc


def _dask_runner(tasks: list[tuple[str, dict, dict | None]], source: str, client):
    import uuid

    from distributed import as_completed

    run_id = uuid.uuid4().hex[:8]
    futs = {}
    try:
        for digest, job, warm in tasks:
            f = client.submit(run_case, job, source, warm,
                              key=f"cycleopt-case-{digest}-{run_id}", pure=False)
            futs[f] = digest
        for fut in as_completed(list(futs)):
            try:
                yield futs[fut], fut.result()
            except Exception as exc:  # noqa: BLE001 - KilledWorker, comm errors: not recorded
                log.warning("case %s lost on the cluster (%s: %s)", futs[fut],
                            type(exc).__name__, exc)
                yield futs[fut], None
    finally:
        try:
            client.cancel(list(futs), force=True)
        except Exception:  # noqa: BLE001 - best effort on the way out
            pass
        client.close()


def _cluster_info(client) -> dict:
    try:
        return {"workers": dict(client.nthreads())}
    except Exception as exc:  # noqa: BLE001 - informational only
        return {"error": str(exc)}


# ------------------------------------------------------------------------------------------------
# the study run
# ------------------------------------------------------------------------------------------------
def case_file(out: Path, digest: str) -> Path:
    return Path(out) / CASES_DIR / f"{digest}.json"


def _finite(v, *, positive=False, nonneg=False) -> bool:
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        return False
    return (not positive or v > 0) and (not nonneg or v >= 0)


def record_problem(rec, digest: str) -> str | None:
    """Why a stored case record cannot be trusted (shape, types, ranges), or None.

    A solved record needs a summary mapping and a positive finite ``cycle_time_s``; every
    number is finite (ratios, times >= 0), ``nlp_built`` and ``iterations`` integers >= 0."""
    if not isinstance(rec, dict):
        return f"a {type(rec).__name__}, expected a mapping"
    if rec.get("digest") != digest:
        return "digest differs from the file name"
    status = rec.get("status")
    if status not in STATUSES:
        return f"status = {short(status)}, expected one of {', '.join(STATUSES)}"
    missing = [k for k in RESULT_COLUMNS if k not in rec]
    if missing:
        return f"missing {', '.join(missing[:4])}{', ...' if len(missing) > 4 else ''}"
    if not isinstance(rec.get("reason"), str):
        return f"reason = {short(rec.get('reason'))}, expected a string"
    for k in ("cycle_time_s", "ocp_cycle_time_s"):
        v = rec.get(k)
        if (v is not None or (status == "solved" and k == "cycle_time_s")) \
                and not _finite(v, positive=True):
            return f"{k} = {short(v)}, expected a positive finite number"
    for k in ("solve_time_s", "setup_time_s", "case_wall_s", *VERIFICATION_COLUMNS):
        v = rec.get(k)
        if v is not None and not _finite(v, nonneg=True):
            return f"{k} = {short(v)}, expected a finite number >= 0"
    for k in ("iterations", "nlp_built"):
        v = rec.get(k)
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
            return f"{k} = {short(v)}, expected an integer >= 0"
    if status == "solved" and not isinstance(rec.get("summary"), dict):
        return "solved without a summary mapping"
    if rec.get("summary") is not None and not isinstance(rec.get("summary"), dict):
        return f"summary = {short(rec.get('summary'))}, expected a mapping"
    for k in ("finished_at", "worker"):
        if rec.get(k) is not None and not isinstance(rec.get(k), str):
            return f"{k} = {short(rec.get(k))}, expected a string"
    if rec.get("warm_start") is not None and rec.get("warm_start") not in WARM_STATES:
        return (f"warm_start = {short(rec.get('warm_start'))}, expected one of "
                f"{', '.join(WARM_STATES)}")
    v = rec.get("warm_start_from")
    if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < 0):
        return f"warm_start_from = {short(v)}, expected a case index (an integer >= 0)"
    return None


def read_record(out: Path, digest: str) -> dict | None:
    """The stored record of a finished case, or None (missing, unreadable or not a valid
    record: reported in one line and run again). ConfigError if the case path is a folder."""
    p = case_file(out, digest)
    if p.is_dir():
        raise ConfigError(f"{p}: is a folder, expected a case record (a JSON file); move it "
                          "away to run the case again")
    try:
        rec = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        return None
    except (OSError, ValueError) as exc:
        log.warning("%s: unreadable case record (%s); running the case again", p,
                    type(exc).__name__)
        return None
    why = record_problem(rec, digest)
    if why is not None:
        log.warning("%s: not a valid case record (%s); running the case again", p, why)
        return None
    return rec


def _check_cases_dir(out: Path) -> None:
    """The case folder's own problems: ConfigError, one line."""
    cases = Path(out) / CASES_DIR
    if Path(out).exists() and not Path(out).is_dir():
        raise ConfigError(f"{out}: is a file, expected the study's output folder")
    if cases.exists() and not cases.is_dir():
        raise ConfigError(f"{cases}: is a file, expected the folder of case records; move it "
                          "away")


def finished(study: Study, out) -> dict[str, dict]:
    """digest -> stored record, for the study's cases already finished in ``out``."""
    _check_cases_dir(Path(out))
    got = {}
    for c in study.cases:
        if c.digest not in got:
            rec = read_record(out, c.digest)
            if rec is not None:
                got[c.digest] = rec
    return got


def run_study(study: Study, out, *, workers: int | None = None, scheduler: str | None = None,
              retry_failed: bool = False,
              on_progress: Callable[[dict], None] | None = None) -> dict:
    """Run the cases not finished in ``out``; write the tables; return the study summary.

    ``on_progress`` is called with ``{"phase": "start"|"case"|"end", "total", "done", "failed",
    "running", "skipped", "workers"}`` (``total``/``done`` count the cases to run this time).
    """
    from ocp.app.outdir import staged_outputs_lock

    out = Path(out)
    _check_cases_dir(out)
    with staged_outputs_lock(out):  # a second study on this folder refuses, naming this pid
        return _run_study(study, out, workers=workers, scheduler=scheduler,
                          retry_failed=retry_failed, on_progress=on_progress)


def _run_study(study: Study, out: Path, *, workers, scheduler, retry_failed,
               on_progress) -> dict:
    from ocp.app.export import atomic_write, summary_json

    t0 = time.perf_counter()
    started = _now()
    records = finished(study, out)
    if retry_failed:
        records = {d: r for d, r in records.items() if r["status"] == "solved"}
    skipped = sum(1 for c in study.cases if c.digest in records)
    # one task per distinct digest, dispatched grouped by problem structure
    order: dict[str, int] = {}
    tasks: list[tuple[str, dict, str, dict | None]] = []
    seen = set()
    for c in study.cases:
        if c.digest in records or c.digest in seen:
            continue
        seen.add(c.digest)
        order.setdefault(c.group, len(order))
        warm = ({"features": c.features, "case": c.index, "scope": study.source}
                if study.warm_start else None)
        tasks.append((c.digest, c.job, c.group, warm))
    tasks.sort(key=lambda t: order[t[2]])  # stable: case order within a group
    cluster, n_workers, runner, slots = None, None, None, len(tasks)
    jobs = [(d, j, w) for d, j, _, w in tasks]
    if scheduler:
        cluster = {"scheduler": scheduler}
        if tasks:  # a rerun with nothing left to do does not need the cluster
            client = _connect(scheduler)
            cluster.update(_cluster_info(client))
            slots = sum(cluster.get("workers", {}).values()) or len(tasks)
            runner = _dask_runner(jobs, study.source, client)
    else:
        n_workers = slots = max(1, min(workers or usable_cpus(), len(tasks) or 1))
        runner = _local_runner(jobs, study.source, n_workers) if tasks else None
    (out / CASES_DIR).mkdir(parents=True, exist_ok=True)
    state = {"phase": "start", "total": len(tasks), "done": 0, "failed": 0, "skipped": skipped,
             "running": min(slots, len(tasks)), "workers": n_workers, "cases": len(study.cases)}
    if on_progress:
        on_progress(dict(state))
    lost = 0
    interrupted = False
    try:
        if runner is not None:
            for digest, rec in runner:
                state["done"] += 1
                if rec is None:
                    lost += 1
                    state["failed"] += 1
                else:
                    rec["digest"] = digest
                    atomic_write(case_file(out, digest), summary_json(rec))
                    records[digest] = rec
                    if rec["status"] != "solved":
                        state["failed"] += 1
                left = state["total"] - state["done"]
                state["running"] = min(slots, left)
                state["phase"] = "case"
                if on_progress:
                    on_progress(dict(state))
    except KeyboardInterrupt:
        interrupted = True
        if runner is not None:
            runner.close()
    wall = time.perf_counter() - t0
    summary = write_tables(study, out, records, skipped=skipped, wall=wall, started=started,
                           workers=n_workers, cluster=cluster, lost=lost,
                           complete=not interrupted, plots=study.plots and not interrupted)
    from ocp.app.report import write_study_report  # hook (issue 14): report.html, never raises

    write_study_report(out)
    state["phase"] = "end"
    if on_progress:
        on_progress(dict(state))
    if interrupted:
        raise StudyInterrupted(summary)
    return summary


def _row(case: Case, rec: dict | None) -> dict:
    row = {"case": case.index, "digest": case.digest, **case.values, **case.extra}
    if rec is None:
        row.update({k: None for k in (*RESULT_COLUMNS, *WARM_COLUMNS)})
        row["status"] = "not_run"
        return row
    row.update({k: rec.get(k) for k in (*RESULT_COLUMNS, *WARM_COLUMNS)})
    return row


def _cell(v):
    if v is None:
        return ""
    if isinstance(v, float):
        return repr(v)
    if isinstance(v, (list, dict)):
        return json.dumps(v, separators=(", ", ": "))
    return str(v)


def rows_csv(rows: list[dict], columns: list[str]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(columns)
    for r in rows:
        w.writerow([_cell(r.get(c)) for c in columns])
    return buf.getvalue()


def line_sizing(study: Study, rows: list[dict]) -> dict | None:
    """Per variant: each operation's cycle time, the cycle per part and the robots for the takt.

    cycle per part = sum over operations of count x cycle_time_s (one robot does every move of a
    part); robots = ceil(cycle per part / takt time): n robots in parallel finish n parts per
    cycle. A variant with an operation that did not solve has no robot count.
    """
    if study.line is None:
        return None
    takt = study.line.takt_time
    out = []
    for v, values in enumerate(study.variants):
        mine = {r["operation"]: r for r in rows if r["_variant"] == v}
        times, bad = {}, []
        for op in study.line.operations:
            r = mine.get(op.name)
            t = r.get("cycle_time_s") if r else None
            times[op.name] = t
            if r is None or r.get("status") != "solved" or t is None:
                bad.append(f"{op.name}: {r.get('status') if r else 'missing'}"
                           + (f" ({r.get('reason')})" if r and r.get("reason") else ""))
        entry = {"variant": v, "values": values, "operation_cycle_s": times,
                 "operation_status": {op.name: (mine[op.name].get("status") if op.name in mine
                                                else "missing")
                                      for op in study.line.operations}}
        if bad:
            entry.update({"status": "infeasible", "reason": "; ".join(bad),
                          "cycle_per_part_s": None, "robots": None, "utilisation": None})
        else:
            cpp = sum(op.count * times[op.name] for op in study.line.operations)
            robots = max(1, math.ceil(cpp / takt - 1e-9))
            entry.update({"status": "ok", "reason": "", "cycle_per_part_s": cpp,
                          "robots": robots, "utilisation": cpp / (robots * takt)})
        out.append(entry)
    return {"takt_time_s": takt,
            "operations": [{"name": op.name, "count": op.count} for op in study.line.operations],
            "variants": out}


def variant_label(values: dict) -> str:
    return ", ".join(f"{k}={_text(v)}" for k, v in values.items()) or "base"


def write_tables(study: Study, out: Path, records: dict, *, skipped: int, wall: float,
                 started: str, workers, cluster: dict | None = None, lost: int = 0,
                 complete: bool = True,
                 plots: bool = True) -> dict:
    """study.csv, study.json, line.csv and plots/ from the records (digest -> record)."""
    from ocp.app.export import atomic_write, summary_json
    from ocp.app.stages import versions as _versions

    rows = []
    for c in study.cases:
        r = _row(c, records.get(c.digest))
        r["_variant"] = c.variant
        rows.append(r)
    columns = ["case", "digest", *study.columns, *RESULT_COLUMNS, *WARM_COLUMNS]
    atomic_write(out / "study.csv", rows_csv(rows, columns))
    counts = {s: sum(1 for r in rows if r["status"] == s) for s in (*STATUSES, "not_run")}
    ran = sum(1 for c in study.cases if c.digest in records) - skipped
    line = line_sizing(study, rows)
    if line is not None:
        lcols = ["variant", *[a.name for a in study.axes],
                 *[f"{op.name}_cycle_s" for op in study.line.operations],
                 "cycle_per_part_s", "takt_time_s", "robots", "utilisation", "status", "reason"]
        lrows = [{"variant": e["variant"], **e["values"],
                  **{f"{k}_cycle_s": t for k, t in e["operation_cycle_s"].items()},
                  "takt_time_s": line["takt_time_s"],
                  **{k: e[k] for k in ("cycle_per_part_s", "robots", "utilisation", "status",
                                       "reason")}} for e in line["variants"]]
        atomic_write(out / "line.csv", rows_csv(lrows, lcols))
    versions = _versions()
    try:
        import distributed

        versions["distributed"] = distributed.__version__
    except ImportError:
        pass
    summary = {
        "name": study.name, "source": study.source, "base": study.base, "mode": study.mode,
        "axes": [{"key": a.key, "name": a.name, "points": len(a.values),
                  "workspace": a.workspace} for a in study.axes],
        "complete": complete, "cases": len(rows), **counts,
        "failed_total": counts["failed"] + counts["infeasible"] + counts["error"],
        "skipped": skipped, "ran": ran, "lost": lost,
        "started_at": started, "finished_at": _now(), "wall_time_s": wall,
        "cases_per_minute": (60.0 * ran / wall) if ran and wall > 0 else None,
        "execution": cluster if cluster else {"local_workers": workers},
        "nlp_builds": sum(int(records[d].get("nlp_built", 0)) for d in
                          {c.digest for c in study.cases} if d in records),
        # how the cases' OCPs started (issue 13): counts of warm_start over the rows
        "warm_start": {"enabled": study.warm_start, "mode": study.warm_start_mode,
                       **{k: sum(1 for r in rows if r.get("warm_start") == k)
                          for k in WARM_STATES}},
        "versions": versions, "machine": _machine(), "line": line,
    }
    if plots:
        try:
            from ocp.app.plots import write_bar_chart, write_study_plots

            write_study_plots(out, rows, study.plot_axes, heatmap=study.heatmap)
            if line is not None:
                labels = [variant_label(e["values"]) for e in line["variants"]]
                write_bar_chart(out / "plots" / "line_robots.png", labels,
                                [e["robots"] for e in line["variants"]],
                                f"robots needed for a takt of {line['takt_time_s']:g} s",
                                "robots")
                write_bar_chart(out / "plots" / "line_cycle_per_part.png", labels,
                                [e["cycle_per_part_s"] for e in line["variants"]],
                                "cycle per part (one robot)", "cycle per part [s]")
        except ImportError:
            log.warning("matplotlib not available: study plots skipped")
    atomic_write(out / "study.json", summary_json(summary))
    return summary


def _machine() -> dict:
    cpu = platform.processor() or platform.machine()
    try:
        with open("/proc/cpuinfo", encoding="utf-8") as fh:
            for ln in fh:
                if ln.lower().startswith("model name"):
                    cpu = ln.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    return {"host": platform.node(), "os": platform.platform(), "cpu": cpu,
            "logical_cpus": os.cpu_count(), "usable_cpus": usable_cpus()}


__all__ = ["Study", "Case", "Axis", "Line", "Operation", "StudyInterrupted", "load_study",
           "run_study", "run_case", "line_sizing", "parse_key", "assign", "finished"]
