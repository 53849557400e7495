"""Export: the files of a job's output directory (DESIGN.md, "Outputs of solve").

- ``setpoints.csv``: one row per controller cycle; columns ``time``, then per joint J (base to
  tip) ``J_position``, ``J_velocity``, ``J_acceleration``, ``J_effort``, then ``tool_x``,
  ``tool_y``, ``tool_z``. SI units. Every number is written with ``repr`` (the shortest string
  that reads back to the same double), so a table read back is bit-identical.
- ``setpoints.json``: the same table as a ROS-style JointTrajectory:
  ``{"header": {...}, "joint_names": [...], "cycle_s": c, "points": [{"positions", "velocities",
  "accelerations", "effort", "time_from_start": {"sec", "nanosec"}, "time_from_start_s"}]}``;
  ``time_from_start_s`` is the exact float time (``sec``/``nanosec`` are rounded to 1 ns).
- ``summary.json``: the caller's summary; numpy values become JSON numbers, non-finite numbers
  become ``null``.
- ``ocp.npz``: the OCP solution sampled (``ocp_npz``: dense samples and the mesh nodes), and
  ``report.html``: written by the report hook (``ocp.app.report``) after the data files; both
  removed by every write (success or failure) before new data files appear.
- ``retimed.npz``: the TOPP-RA motion (``RetimedMotion.to_arrays``) and, when the table is the
  OCP's own motion sampled at the cycle, that motion (``QuarticPieces.to_arrays``, ``ocp_*``),
  the robot (as a robot-file mapping, JSON), the start/target joints and the smoothing
  settings, so that ``reexport`` can make the table again at another cycle.

Atomicity: every file is written to a temporary name in the same directory, flushed and
fsync'ed, then renamed with ``os.replace``. A successful write first removes the old
``summary.json``, then renames the data files, then renames the new ``summary.json`` last; a
failure (``write_failure``) removes ``summary.json``, every ``setpoints*`` table and
``retimed.npz`` of earlier runs, then writes its summary. A reader that trusts only
``summary.json`` with ``"status": "solved"`` never sees half a result or a stale table.
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
import math
import os
import secrets
import zipfile
from pathlib import Path

import numpy as np

from models.errors import ConfigError, VerificationError
from models.loader import robot_from_dict
from models.robot import Robot

from ocp.profile.retime import RetimedMotion, RetimeResult, retimed_trajectory
from ocp.profile.tables import jerk_limits, table_rows_problem, verify_table
from ocp.profile.trajectory import QuarticPieces, Trajectory

log = logging.getLogger(__name__)

SETPOINT_FIELDS = ("position", "velocity", "acceleration", "effort")
TOOL_COLUMNS = ("tool_x", "tool_y", "tool_z")
MOVE_COLUMN = "move"  # a work cycle's tables: the move each row belongs to
RETIMED_FILE = "retimed.npz"
#: in summary.json (under "files") and in retimed.npz: which job and which table they belong to
DIGEST_KEYS = ("job_digest", "table_digest")
_DAMAGED = (KeyError, ValueError, EOFError, TypeError, IndexError, AttributeError,
            zipfile.BadZipFile)
SUMMARY_FILE = "summary.json"
OCP_FILE = "ocp.npz"          # the OCP solution's samples (``ocp_npz``), for the report
REPORT_FILE = "report.html"   # the interactive report (ocp.app.report)
#: files of a solved run other than the tables, written after summary.json (report hook):
#: removed by every new run first, so none of them can describe an earlier run
CYCLE_FILE = "cycle.npz"      # a work cycle's OCP motions and job, for reexport (ocp.app.cycle)
DERIVED_FILES = (OCP_FILE, REPORT_FILE, CYCLE_FILE)
FORMATS = ("csv", "json", "npz")


# ------------------------------------------------------------------------------------------------
# atomic writes
# ------------------------------------------------------------------------------------------------
def _temp_write(directory: Path, name: str, data: bytes) -> Path:
    """Write ``data`` to a fresh temporary file next to ``name``; returns its path.

    The file is created with ``open(..., "xb")`` (not mkstemp) so that it gets the usual
    permissions (0666 minus umask), which the renamed file keeps.
    """
    tmp = directory / f".{name}.{os.getpid()}.{secrets.token_hex(6)}.tmp"
    try:
        with open(tmp, "xb") as fh:
            fh.write(data)
            fh.flush()
            os.fsync(fh.fileno())
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return tmp


def _commit(pairs: list[tuple[Path, Path]]) -> None:
    """Rename every (temporary, final) pair; on an error remove the temporaries left."""
    try:
        for tmp, final in pairs:
            os.replace(tmp, final)
    except BaseException:
        for tmp, _ in pairs:
            tmp.unlink(missing_ok=True)
        raise


def atomic_write(path, data: bytes | str) -> Path:
    """Write one file atomically (temporary name in the same directory, then os.replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    if isinstance(data, str):
        data = data.encode("utf-8")
    tmp = _temp_write(path.parent, path.name, data)
    try:
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise
    return path


# ------------------------------------------------------------------------------------------------
# formats
# ------------------------------------------------------------------------------------------------
def _jsonable(obj):
    """numpy -> Python; non-finite floats -> None (JSON has no inf/nan)."""
    if isinstance(obj, dict):
        return {str(k): _jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return [_jsonable(v) for v in obj]
    if isinstance(obj, np.ndarray):
        return _jsonable(obj.tolist())
    if isinstance(obj, (np.bool_, bool)):
        return bool(obj)
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (float, np.floating)):
        v = float(obj)
        return v if math.isfinite(v) else None
    if isinstance(obj, Path):
        return str(obj)
    return obj


def summary_json(summary: dict) -> str:
    return json.dumps(_jsonable(summary), indent=2, allow_nan=False) + "\n"


def _table_arrays(robot: Robot, traj: Trajectory):
    q = np.asarray(traj.position, float)
    qd = np.asarray(traj.velocity, float)
    qdd = np.asarray(traj.acceleration, float)
    eff = np.asarray(traj.effort, float) if traj.effort is not None else \
        np.reshape(robot.inverse_dynamics(q, qd, qdd), q.shape)
    tool = np.reshape(robot.tool_position(q), (q.shape[0], 3))
    return np.asarray(traj.time, float), q, qd, qdd, eff, tool


def csv_header(joint_names) -> list[str]:
    cols = ["time"]
    for name in joint_names:
        cols += [f"{name}_{f}" for f in SETPOINT_FIELDS]
    return cols + list(TOOL_COLUMNS)


def setpoints_csv(robot: Robot, traj: Trajectory, move_index=None) -> str:
    """The setpoints.csv text (every value by repr: exact round trip); a work cycle's table
    adds the column ``move`` (0-based index of the move each row belongs to)."""
    t, q, qd, qdd, eff, tool = _table_arrays(robot, traj)
    n = robot.n_dof
    block = np.empty((t.size, 1 + 4 * n + 3))
    block[:, 0] = t
    for j in range(n):
        block[:, 1 + 4 * j:5 + 4 * j] = np.column_stack([q[:, j], qd[:, j], qdd[:, j], eff[:, j]])
    block[:, 1 + 4 * n:] = tool
    header = csv_header(robot.joint_names)
    rows = [",".join(map(repr, row)) for row in block.tolist()]
    if move_index is not None:
        header.append(MOVE_COLUMN)
        rows = [f"{r},{int(m)}" for r, m in zip(rows, move_index)]
    return "\n".join([",".join(header)] + rows) + "\n"


def setpoints_json(robot: Robot, traj: Trajectory, cycle: float | None = None) -> str:
    """The setpoints.json text (ROS JointTrajectory layout plus exact float times)."""
    t, q, qd, qdd, eff, _tool = _table_arrays(robot, traj)
    points = []
    for k in range(t.size):
        ns = round(float(t[k]) * 1e9)
        sec, nanosec = divmod(ns, 1_000_000_000)
        points.append({"positions": q[k].tolist(), "velocities": qd[k].tolist(),
                       "accelerations": qdd[k].tolist(), "effort": eff[k].tolist(),
                       "time_from_start": {"sec": sec, "nanosec": nanosec},
                       "time_from_start_s": float(t[k])})
    doc = {"header": {"stamp": {"sec": 0, "nanosec": 0}, "frame_id": "base"},
           "joint_names": list(robot.joint_names),
           "cycle_s": None if cycle is None else float(cycle),
           "points": points}
    return json.dumps(doc, allow_nan=False) + "\n"


def setpoints_npz(robot: Robot, traj: Trajectory) -> bytes:
    t, q, qd, qdd, eff, tool = _table_arrays(robot, traj)
    buf = io.BytesIO()
    np.savez(buf, time=t, position=q, velocity=qd, acceleration=qdd, effort=eff, tool=tool,
             joint_names=np.array(robot.joint_names))
    return buf.getvalue()


def read_setpoints_csv(path) -> tuple[list[str], Trajectory]:
    """Read a setpoints.csv back: (joint names, Trajectory with effort)."""
    path = Path(path)
    try:
        with path.open(newline="") as fh:
            rows = list(csv.reader(fh))
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from exc
    if not rows:
        raise ConfigError(f"{path}: empty file, expected a setpoints.csv header")
    header = rows[0]
    if header[-1:] == [MOVE_COLUMN]:  # a work cycle's table: the move index is not motion
        header = header[:-1]
        rows = [header] + [r[:-1] for r in rows[1:]]
    if header[:1] != ["time"] or len(header) < 5 + 3 or (len(header) - 4) % 4 != 0 \
            or tuple(header[-3:]) != TOOL_COLUMNS:
        raise ConfigError(f"{path}: header {header[:6]}... is not 'time, J_position, "
                          "J_velocity, J_acceleration, J_effort, ..., tool_x, tool_y, tool_z'")
    n = (len(header) - 4) // 4
    names = []
    for j in range(n):
        cols = header[1 + 4 * j:5 + 4 * j]
        name = cols[0][: -len("_position")] if cols[0].endswith("_position") else None
        if name is None or cols != [f"{name}_{f}" for f in SETPOINT_FIELDS]:
            raise ConfigError(f"{path}: columns {cols} are not J_position, J_velocity, "
                              "J_acceleration, J_effort of one joint")
        names.append(name)
    try:
        data = np.array([[float(x) for x in r] for r in rows[1:] if r], dtype=float)
    except ValueError as exc:
        raise ConfigError(f"{path}: {exc}") from exc
    if data.ndim != 2 or data.shape[0] == 0 or data.shape[1] != len(header):
        raise ConfigError(f"{path}: expected rows of {len(header)} numbers")
    cols = data[:, 1:1 + 4 * n].reshape(-1, n, 4)
    traj = Trajectory(data[:, 0], cols[:, :, 0], cols[:, :, 1], cols[:, :, 2], cols[:, :, 3],
                      label=str(path))
    return names, traj


def read_setpoints_json(path) -> tuple[list[str], Trajectory]:
    """Read a setpoints.json back: (joint names, Trajectory with effort)."""
    path = Path(path)
    try:
        doc = json.loads(path.read_text())
        names = [str(x) for x in doc["joint_names"]]
        pts = doc["points"]
        t = np.array([p["time_from_start_s"] if "time_from_start_s" in p else
                      p["time_from_start"]["sec"] + 1e-9 * p["time_from_start"]["nanosec"]
                      for p in pts], float)
        arr = {key: np.array([p[key] for p in pts], float)
               for key in ("positions", "velocities", "accelerations", "effort")}
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc.strerror})") from exc
    except (ValueError, KeyError, TypeError) as exc:
        raise ConfigError(f"{path}: not a setpoints.json JointTrajectory ({exc!r})") from exc
    return names, Trajectory(t, arr["positions"], arr["velocities"], arr["accelerations"],
                             arr["effort"], label=str(path))


def read_setpoints_npz(path) -> tuple[list[str], Trajectory]:
    with np.load(path) as z:
        return [str(x) for x in z["joint_names"]], Trajectory(
            z["time"], z["position"], z["velocity"], z["acceleration"], z["effort"],
            label=str(path))


def ocp_npz(robot: Robot, traj: Trajectory, samples: int = 400,
            settings: dict | None = None) -> bytes:
    """ocp.npz: the OCP solution at ``samples`` evenly spaced times (its interpolant: between
    the nodes too) with efforts by inverse dynamics (``time``, ``position``, ``velocity``,
    ``acceleration``, ``effort``), its mesh nodes (``node_time``, ``node_position``), the robot
    (``robot_json``, the job's scaled limits) and ``settings_json`` (``effort_scale``,
    ``default_jerk``): what the report needs where there is no retimed.npz (a work cycle)."""
    t = np.linspace(float(traj.time[0]), float(traj.time[-1]), max(int(samples), 2))
    q, qd, qdd = traj.sample(t)
    eff = np.reshape(robot.inverse_dynamics(q, qd, qdd), q.shape)
    buf = io.BytesIO()
    np.savez(buf, time=t, position=q, velocity=qd, acceleration=qdd, effort=eff,
             node_time=np.asarray(traj.time, float),
             node_position=np.asarray(traj.position, float),
             joint_names=np.array(robot.joint_names),
             robot_json=np.array(json.dumps(robot_to_dict(robot))),
             settings_json=np.array(json.dumps(_jsonable(settings or {}))))
    return buf.getvalue()


def read_ocp_npz(path) -> tuple[Trajectory, np.ndarray, np.ndarray, Robot, dict]:
    """(dense Trajectory with effort, node times (M,), node positions (M, n), robot, settings)
    of an ocp.npz."""
    try:
        with np.load(Path(path)) as z:
            traj = Trajectory(z["time"], z["position"], z["velocity"], z["acceleration"],
                              z["effort"], label="ocp")
            robot = robot_from_dict(json.loads(str(z["robot_json"])), f"{path}:robot_json")
            return (traj, np.array(z["node_time"]), np.array(z["node_position"]), robot,
                    json.loads(str(z["settings_json"])))
    except (OSError, KeyError, ValueError) as exc:
        raise ConfigError(f"{path}: not a cycleopt ocp.npz ({exc!r})") from exc


# ------------------------------------------------------------------------------------------------
# robot <-> mapping (for retimed.npz)
# ------------------------------------------------------------------------------------------------
def robot_to_dict(robot: Robot) -> dict:
    """The robot as a robot-file mapping (DESIGN.md); ``robot_from_dict`` rebuilds it."""
    lim = robot.limits
    joints = []
    for j in range(robot.n_dof):
        limits = {"position": [float(lim.position_lower[j]), float(lim.position_upper[j])],
                  "velocity": float(lim.velocity[j]), "effort": float(lim.effort[j])}
        for key in ("acceleration", "jerk", "effort_at_max_velocity"):
            v = float(getattr(lim, key)[j])
            if math.isfinite(v):
                limits[key] = v
        lk = robot.links[j]
        origin = {}
        if robot.origin is not None and np.any(robot.origin[j]):  # URDF chains, mounted bases
            origin = {"origin": {"xyz": robot.origin[j][0:3].tolist(),
                                 "rpy": robot.origin[j][3:6].tolist()}}
        joints.append({"name": robot.joint_names[j], "type": robot.joint_types[j], **origin,
                       "alpha": float(robot.alpha[j]), "beta": float(robot.beta[j]),
                       "a": float(robot.a[j]), "b": float(robot.b[j]),
                       "armature": float(robot.armature[j]), "limits": limits,
                       "link": {"mass": float(lk.mass), "com": np.asarray(lk.com, float).tolist(),
                                "inertia": np.asarray(lk.inertia, float).tolist()}})
    return {"name": robot.name, "gravity": np.asarray(robot.gravity, float).tolist(),
            "joints": joints, "tool": {"offset": np.asarray(robot.tool_offset, float).tolist(),
                                       "rpy": np.asarray(robot.tool_rpy, float).tolist()}}


def _motion_of(retimed) -> RetimedMotion | None:
    if retimed is None:
        return None
    if isinstance(retimed, RetimedMotion):
        return retimed
    if isinstance(retimed, RetimeResult):
        return retimed.motion
    if isinstance(retimed, Trajectory) and isinstance(retimed.interpolant, RetimedMotion):
        return retimed.interpolant
    raise TypeError(f"retimed must be a RetimeResult, RetimedMotion or a retimed Trajectory, "
                    f"not {type(retimed).__name__}")


def retimed_npz(robot: Robot, motion: RetimedMotion | None, settings: dict,
                ocp_pieces: QuarticPieces | None = None, digests: dict | None = None) -> bytes:
    """retimed.npz: the TOPP-RA motion and/or the OCP's own motion (when the table is the OCP
    sampled at the cycle), the robot, the smoothing settings and the start/target joints."""
    if motion is None and ocp_pieces is None:
        raise ValueError("retimed_npz needs a TOPP-RA motion or the OCP's pieces")
    arrays = dict(motion.to_arrays()) if motion is not None else {}
    if ocp_pieces is not None:
        arrays.update(ocp_pieces.to_arrays())
        end = ocp_pieces(np.array([ocp_pieces.t_starts[-1] + ocp_pieces.h[-1]]))[0][0]
        start_q, target_q = ocp_pieces.q0[0], end
    if motion is not None:
        start_q, target_q = motion.q_knots[0], motion.q_knots[-1]
    buf = io.BytesIO()
    np.savez(buf, **arrays,
             robot_json=np.array(json.dumps(robot_to_dict(robot))),
             settings_json=np.array(json.dumps(_jsonable(settings))),
             start_q=start_q, target_q=target_q,
             **{k: np.array(str(v)) for k, v in (digests or {}).items()})
    return buf.getvalue()


def read_retimed(path) -> tuple[Robot, RetimedMotion | None, dict, np.ndarray, np.ndarray]:
    """(robot, motion, settings, start_q, target_q) from a retimed.npz; ``motion`` is None when
    only the OCP's motion is stored (``read_ocp_pieces``)."""
    path = Path(path)
    try:
        with np.load(path) as z:
            motion = RetimedMotion.from_arrays(z) if "s_knots" in z else None
            robot = robot_from_dict(json.loads(str(z["robot_json"])), f"{path}:robot_json")
            settings = json.loads(str(z["settings_json"]))
            start_q, target_q = np.array(z["start_q"]), np.array(z["target_q"])
    except OSError as exc:
        raise ConfigError(f"{path}: cannot read ({exc})") from exc
    except ConfigError:
        raise
    except _DAMAGED as exc:  # truncated, empty, not a zip, wrong arrays
        raise ConfigError(f"{path}: damaged or not a cycleopt retimed.npz "
                          f"({type(exc).__name__}: {str(exc)[:120]})") from exc
    if not isinstance(settings, dict):
        raise ConfigError(f"{path}: damaged (settings_json is not a mapping)")
    return robot, motion, settings, start_q, target_q


def read_ocp_pieces(path) -> QuarticPieces | None:
    """The OCP's own motion stored in a retimed.npz (None if the table was not OCP-sampled)."""
    try:
        with np.load(Path(path)) as z:
            return QuarticPieces.from_arrays(z)
    except (OSError, *_DAMAGED) as exc:
        raise ConfigError(f"{path}: damaged or not a cycleopt retimed.npz "
                          f"({type(exc).__name__}: {str(exc)[:120]})") from exc


def read_digests(path) -> dict:
    """``job_digest`` and ``table_digest`` stored in a retimed.npz ({} if none: an older
    version's file)."""
    try:
        with np.load(Path(path)) as z:
            return {k: str(z[k]) for k in DIGEST_KEYS if k in z}
    except (OSError, *_DAMAGED) as exc:
        raise ConfigError(f"{path}: damaged or not a cycleopt retimed.npz "
                          f"({type(exc).__name__}: {str(exc)[:120]})") from exc


def table_digest(csv_bytes: bytes) -> str:
    """sha256 (hex, 32 characters) of a setpoints.csv's bytes."""
    return hashlib.sha256(csv_bytes).hexdigest()[:32]


def job_digest(summary: dict) -> str:
    """``summary["job_digest"]`` if the caller set it (the job's ``Job.digest``), else a hash
    of the summary fields that name the job and its move."""
    if summary.get("job_digest"):
        return str(summary["job_digest"])
    keys = ("job", "source", "robot", "law", "intervals", "scheme", "degree", "torque_scale",
            "cycle_s", "start_joints", "target_position")
    text = json.dumps({k: _jsonable(summary.get(k)) for k in keys}, sort_keys=True)
    return hashlib.sha256(text.encode()).hexdigest()[:32]


# ------------------------------------------------------------------------------------------------
# job outputs
# ------------------------------------------------------------------------------------------------
def _stale_tables(out_dir: Path) -> list[Path]:
    return sorted(p for p in out_dir.glob("setpoints*") if p.suffix in (".csv", ".json", ".npz"))


def remove_plots(out_dir) -> list[Path]:
    """Remove an earlier run's job plots (``plots/*.png`` and figures left half-written,
    ``plots/.*.tmp``; the folder too if that empties it): plots of another run next to this
    run's summary would be a wrong picture of it."""
    plots = Path(out_dir) / "plots"
    gone = []
    if plots.is_dir():
        for p in sorted([*plots.glob("*.png"), *plots.glob(".*.tmp")]):
            p.unlink(missing_ok=True)
            gone.append(p)
        try:
            plots.rmdir()
        except OSError:
            pass  # something else lives there: keep it
    return gone


def write_outputs(out_dir, robot: Robot, traj: Trajectory, summary: dict, *, retimed=None,
                  settings: dict | None = None, ocp_pieces: QuarticPieces | None = None,
                  move_index=None, extra: dict[str, bytes] | None = None,
                  keep_plots: bool = False) -> dict[str, Path]:
    """Write a solved job: setpoints.csv, setpoints.json, retimed.npz (if ``retimed``) and
    summary.json, each atomically, summary last (see the module docstring). An earlier run's
    plots/*.png are removed, unless ``keep_plots``: this run's are being drawn already (the
    caller removed the earlier ones, ``clear_outputs``, before it started them).

    traj : the table, already verified by the caller (``verify_table``; this function writes,
    it does not check). retimed : the RetimeResult (or RetimedMotion)
    the table was smoothed from. settings : how to smooth it again (keys of ``smooth``:
    ``cycle``, ``effort_scale``, ``prefilter``, ``limit_scale``, ``default_jerk``), stored in
    retimed.npz for ``reexport``. ocp_pieces : the OCP's own motion when the table is that
    motion sampled at the cycle (``settings["timing"] == "ocp"``), stored too so that
    ``reexport`` samples it again. Returns the written paths by name.
    """
    if summary.get("status") != "solved":
        raise ValueError(f"write_outputs writes solved jobs; summary status is "
                         f"{summary.get('status')!r} (use write_failure)")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    cycle = None
    if settings and settings.get("cycle") is not None:
        cycle = float(settings["cycle"])
    elif traj.time.size > 1:
        cycle = float(traj.time[1] - traj.time[0])
    contents = {"setpoints.csv": setpoints_csv(robot, traj, move_index).encode(),
                "setpoints.json": setpoints_json(robot, traj, cycle).encode(),
                **(extra or {})}  # a work cycle's cycle.npz
    # which job and table these files are: reexport refuses a folder whose files disagree
    digests = {"job_digest": job_digest(summary),
               "table_digest": table_digest(contents["setpoints.csv"])}
    summary = {**summary, "files": {**(summary.get("files") or {}), **digests}}
    motion = _motion_of(retimed)
    if motion is not None or ocp_pieces is not None:
        st = dict(settings or {})
        st.setdefault("cycle", cycle)
        contents[RETIMED_FILE] = retimed_npz(robot, motion, st, ocp_pieces, digests)
    summary_bytes = summary_json(summary).encode()
    pairs = []
    try:
        for name, data in contents.items():
            pairs.append((_temp_write(out, name, data), out / name))
        sum_tmp = _temp_write(out, SUMMARY_FILE, summary_bytes)
    except BaseException:
        for tmp, _ in pairs:
            tmp.unlink(missing_ok=True)
        raise
    (out / SUMMARY_FILE).unlink(missing_ok=True)
    for p in _stale_tables(out):
        if p.name not in contents:
            p.unlink(missing_ok=True)
    if RETIMED_FILE not in contents:
        (out / RETIMED_FILE).unlink(missing_ok=True)
    for name in DERIVED_FILES:  # the report hook writes this run's after the data
        (out / name).unlink(missing_ok=True)
    if not keep_plots:
        remove_plots(out)  # the caller writes this run's plots after the data
    _commit(pairs + [(sum_tmp, out / SUMMARY_FILE)])
    written = {name: out / name for name in contents}
    written[SUMMARY_FILE] = out / SUMMARY_FILE
    return written


def write_failure(out_dir, summary: dict) -> Path:
    """Write summary.json of a failed job ("status": "failed") and remove every table
    (setpoints*.csv/json/npz), retimed.npz and plot (plots/*.png) an earlier run left."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = dict(summary)
    summary["status"] = "failed"
    tmp = _temp_write(out, SUMMARY_FILE, summary_json(summary).encode())
    (out / SUMMARY_FILE).unlink(missing_ok=True)
    for p in _stale_tables(out) + [out / RETIMED_FILE] + [out / n for n in DERIVED_FILES]:
        p.unlink(missing_ok=True)
    remove_plots(out)
    os.replace(tmp, out / SUMMARY_FILE)
    return out / SUMMARY_FILE


def clear_outputs(out_dir) -> list[Path]:
    """Remove what an earlier run left in ``out_dir`` that would look like this run's result
    (summary.json, setpoints*.csv/json/npz, retimed.npz, plots/*.png); nothing is written. Used when a job is
    rejected as bad input, so that no success-looking output survives a failed run."""
    out = Path(out_dir)
    if not out.is_dir():
        return []
    gone = []
    for p in _stale_tables(out) + [out / RETIMED_FILE, out / SUMMARY_FILE] + \
            [out / n for n in DERIVED_FILES]:
        if p.exists():
            p.unlink()
            gone.append(p)
    return gone + remove_plots(out)


# ------------------------------------------------------------------------------------------------
# re-export
# ------------------------------------------------------------------------------------------------
def _check_belong_together(d: Path, summary: dict, rp: Path) -> None:
    """ConfigError unless summary.json, retimed.npz (and setpoints.csv, if present) carry the
    same job and table digests (written together by ``write_outputs``)."""
    files = summary.get("files") if isinstance(summary.get("files"), dict) else {}
    stored = read_digests(rp)
    if not all(files.get(k) for k in DIGEST_KEYS) or not all(stored.get(k) for k in DIGEST_KEYS):
        raise ConfigError(f"{d}: summary.json or {rp.name} carries no job/table digest (written "
                          "by an older version, or not by cycleopt); solve the job again")
    for k in DIGEST_KEYS:
        if files[k] != stored[k]:
            raise ConfigError(f"{d}: summary.json and {rp.name} belong to different "
                              f"{k.split('_')[0]}s ({k} {files[k][:12]} vs {stored[k][:12]}); "
                              "solve the job again")
    csv_path = d / "setpoints.csv"
    if csv_path.is_file() and table_digest(csv_path.read_bytes()) != files["table_digest"]:
        raise ConfigError(f"{csv_path}: is not the table summary.json describes (its digest "
                          "differs); solve the job again")


def _cycle_tag(cycle: float) -> str:
    return f"{cycle:.12g}"


def check_table_rows(summary: dict, cycle: float) -> None:
    """ConfigError when the solved table (``cycle_time_s``) re-sampled at ``cycle`` would have
    more than MAX_TABLE_ROWS rows."""
    why = table_rows_problem(float(summary.get("cycle_time_s") or 0.0), cycle)
    if why:
        raise ConfigError(f"export: --cycle = {cycle}, the table: {why}")


def reexport(directory, cycle: float | None = None, fmt: str = "csv") -> Path:
    """Write the table of a solved job at another cycle and/or format.

    Reads ``summary.json`` (must say "solved") and ``retimed.npz``. With ``cycle`` None or equal
    to the stored cycle the existing setpoints.csv is converted as is; otherwise a table that
    was the OCP's own motion sampled at the cycle (settings ``timing`` "ocp") is sampled again
    at ``cycle`` (``sampled_profile``, same timing); else, or if that does not verify, the stored
    TOPP-RA motion is smoothed again (``smooth`` with the stored settings) at ``cycle``; if that
    table does not verify, the stored path (the spline knots are the original path samples) is
    retimed with the next smaller torque margins (``executable_profile``). The table is checked with ``verify_table`` (robot, start/target and effort_scale of the job)
    before anything is written; a failed check raises VerificationError. Writes
    ``setpoints_<cycle>.<fmt>`` atomically and returns its path.

    Raises ConfigError for a missing directory, a job that is not solved, missing files, a bad
    format or cycle.
    """
    d = Path(directory)
    if fmt not in FORMATS:
        raise ConfigError(f"export: format = {fmt!r}, expected one of {', '.join(FORMATS)}")
    summary = solved_summary(d)
    rp = d / RETIMED_FILE
    if not rp.is_file():
        raise ConfigError(f"{rp}: missing; solve the job again to export it at another cycle")
    robot, motion, settings, start_q, target_q = read_retimed(rp)
    _check_belong_together(d, summary, rp)
    stored_cycle = settings.get("cycle")
    if cycle is None:
        if stored_cycle is None:
            raise ConfigError(f"{rp}: no stored cycle; give --cycle")
        cycle = float(stored_cycle)
    if not (math.isfinite(cycle) and cycle > 0):
        raise ConfigError(f"export: cycle = {cycle}, must be a positive number of seconds")
    from ocp.app.job import cycle_problem

    why = cycle_problem(robot, float(cycle))  # the stored robot has the job's scaled limits
    if why:
        raise ConfigError(f"export: --cycle = {cycle}, {why}")
    check_table_rows(summary, float(cycle))
    if settings.get("timing") == "ptp":  # the point-to-point table's own end joints
        start_q = np.asarray(settings["ptp_start_q"], float)
        target_q = np.asarray(settings["ptp_target_q"], float)
    same_cycle = stored_cycle is not None and float(cycle) == float(stored_cycle)
    _refuse_lost_law_timing(d, summary, settings, rp, cycle, same_cycle)
    table, jerk_override = _table_again(d, robot, motion, settings, rp, cycle, same_cycle,
                                        start_q, target_q)
    from ocp.profile.tables import clamp_to_limits

    table = clamp_to_limits(robot, table)
    report = verify_table(robot, table, cycle, start_q=start_q, target_q=target_q,
                          effort_scale=float(settings.get("effort_scale") or 1.0),
                          jerk_limit=jerk_override if jerk_override is not None else
                          jerk_limits(robot, settings.get("default_jerk"))[0])
    if not report["ok"]:
        raise VerificationError(f"{d}: the table at cycle {cycle} s fails verification: "
                                + "; ".join(report["violations"][:5]), report=report)
    path = d / f"setpoints_{_cycle_tag(cycle)}.{fmt}"
    if fmt == "csv":
        data = setpoints_csv(robot, table).encode()
    elif fmt == "json":
        data = setpoints_json(robot, table, cycle).encode()
    else:
        data = setpoints_npz(robot, table)
    atomic_write(path, data)
    log.info("export: wrote %s (%d rows)", path, table.time.size)
    return path


def solved_summary(d: Path) -> dict:
    """The summary.json of a solved job's folder; ConfigError (one line) for a missing folder
    or file, bad JSON, a summary that is no mapping, or a job that did not solve."""
    if not d.is_dir():
        raise ConfigError(f"{d}: no such result directory")
    sp = d / SUMMARY_FILE
    if not sp.is_file():
        raise ConfigError(f"{sp}: missing; {d} is not the output of a solved job")
    try:
        summary = json.loads(sp.read_text())
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{sp}: not valid JSON ({str(exc)[:120]})") from exc
    if not isinstance(summary, dict):
        raise ConfigError(f"{sp}: a JSON {type(summary).__name__}, expected the mapping of a "
                          "job's summary")
    if summary.get("status") != "solved":
        raise ConfigError(f"{sp}: status = {summary.get('status')!r}, expected 'solved'; "
                          "only a solved job can be exported")
    return summary


def _refuse_lost_law_timing(d: Path, summary: dict, settings: dict, rp: Path, cycle: float,
                            same_cycle: bool) -> None:
    if summary.get("profile_timing") == "law (OCP)" and settings.get("timing") != "law" \
            and not (same_cycle and (d / "setpoints.csv").is_file()):
        # the table keeps the law's timing (accel_decel, postprocess.timing: law) but only the
        # TOPP-RA motion is stored: a re-made table would have TOPP-RA's timing, not the job's
        raise ConfigError(
            f"{d}: the table keeps the accel_decel law's timing (profile_timing 'law (OCP)', "
            f"{summary.get('cycle_time_s')} s) and {rp.name} holds only the TOPP-RA motion; "
            + ("solve the job again with postprocess.cycle = {cycle}" if not same_cycle else
               "setpoints.csv is missing: solve the job again").format(cycle=cycle))


def _table_again(d: Path, robot, motion, settings: dict, rp: Path, cycle: float,
                 same_cycle: bool, start_q, target_q):
    """(table at ``cycle``, jerk limits to check it against or None), made the way the job's
    table was (module docstring of ``reexport``)."""
    from ocp.profile.smooth import DEFAULT_MARGINS, executable_profile, smooth

    effort_scale = float(settings.get("effort_scale") or 1.0)
    table = None
    if same_cycle and (d / "setpoints.csv").is_file():
        names, table = read_setpoints_csv(d / "setpoints.csv")
        if names != list(robot.joint_names):
            raise ConfigError(f"{d / 'setpoints.csv'}: joints {names}, robot has "
                              f"{robot.joint_names}")
    if table is None and settings.get("timing") == "ptp":
        # the table was the effort-limited point-to-point move: plan it again at this cycle
        from ocp.profile.ptp import ptp_move

        ptp = ptp_move(robot, start_q, target_q, cycle, effort_scale=effort_scale)
        if not ptp.ok:
            raise VerificationError(f"{d}: the point-to-point move at cycle {cycle} s: "
                                    f"{ptp.reason}", report=ptp.verification)
        table = ptp.table
        settings = {**settings, "default_jerk": None}
        jerk_override = ptp.jerk_limit
    else:
        jerk_override = None
    pieces = read_ocp_pieces(rp) if settings.get("timing") == "ocp" else None
    if table is None and pieces is not None:
        # the table was the OCP's own (jerk-limited) motion sampled at the cycle: sample it
        # again at this cycle, so the re-export keeps the OCP's timing
        from ocp.profile.smooth import sampled_profile

        res = sampled_profile(robot, pieces.trajectory(robot), cycle, effort_scale=effort_scale,
                              default_jerk=settings.get("default_jerk"))
        if res.ok:
            table = res.trajectory
        else:
            log.info("export: the OCP motion does not verify at cycle %s (%s); retiming", cycle,
                     res.message)
    if table is None and motion is None:
        raise ConfigError(f"{rp}: holds only the OCP motion, which does not verify at cycle "
                          f"{cycle} s, and no TOPP-RA motion to retime")
    if table is None:
        kwargs = {k: settings[k] for k in ("prefilter", "limit_scale", "default_jerk")
                  if settings.get(k) is not None}
        res = smooth(robot, retimed_trajectory(robot, motion), cycle, effort_scale=effort_scale,
                     **kwargs)
        if not res.ok:
            # the stored timing does not verify at this cycle: retime the stored path (the
            # spline knots are the original path samples) with the next torque margins
            m0 = float(settings.get("margin") or 1.0)
            margins = [m for m in DEFAULT_MARGINS if m < m0]
            if margins:
                path = Trajectory(np.arange(motion.q_knots.shape[0], dtype=float),
                                  motion.q_knots, np.zeros_like(motion.q_knots),
                                  np.zeros_like(motion.q_knots))
                prof = executable_profile(robot, path, cycle, effort_scale=effort_scale,
                                          margins=margins, **kwargs)
                res = prof.smoothed
        table = res.trajectory
    return table, jerk_override

