"""What optimal control buys: the job key ``compare:`` (issue 4, section 6).

For the start and target of a job, ``compare_strategies`` computes the cycle time of other ways to
make the same move and tabulates them with the job's own result (``summary.json`` ->
``compare``, bar chart ``plots/compare.png``):

``ptp``
    What a conventional controller runs: one Ruckig state-to-state move in joint space, rest to
    rest, every joint time-synchronised (Ruckig's default ``Synchronization.Time``, no
    intermediate waypoints), with the limits s * (v_max, a_max, j_max) of the robot file (after
    the job's ``limits.*_scale``). s in (0, 1] is the largest common scaling for which every
    effort stays within its limit along the move (``ptp_move``).
``path``
    The same job with ``law: path`` (straight gripper line, timing free) through the whole
    pipeline: OCP, TOPP-RA retiming, Ruckig smoothing, row-by-row verification.
``law``
    The same job with ``law: constant_acceleration`` (the paper's uniformly variable motion).
    The OCP ends at the target with non-zero speed; the pipeline follows its path rest to rest
    (TOPP-RA + Ruckig), and that executable table's time is what is compared.
``free``
    The same job with ``law: free`` (only the end points fixed): the free-path optimum.

Every entry has ``strategy``, ``law``, ``cycle_time_s`` (the executable table, a whole number of
controller cycles), ``ocp_cycle_time_s`` (the OCP's T; None for ptp), ``status`` ("solved" or
"failed"), ``reason`` and ``ratio_to_best`` (cycle time / the smallest solved cycle time; None
for a failed strategy). The job's own result is the entry ``strategy: "job"``. A strategy that
fails is recorded, never fatal.

The ptp move is ``ocp.profile.ptp.ptp_move`` (its docstring says how s is searched and
checked).
"""

from __future__ import annotations

import copy
import logging
import time as _time
from pathlib import Path

import numpy as np

from models.errors import ConfigError, CycleoptError

from ocp.profile.ptp import PtpResult, ptp_move  # noqa: F401  (re-exported: the ptp entry)

log = logging.getLogger(__name__)

STRATEGIES = ("ptp", "path", "law", "free", "stops")
STRATEGY_LAW = {"path": "path", "law": "constant_acceleration", "free": "free"}


# ------------------------------------------------------------------------------------------------
# the comparison
# ------------------------------------------------------------------------------------------------
def _entry(strategy: str, law: str | None, summary: dict | None = None, **extra) -> dict:
    e = {"strategy": strategy, "law": law, "cycle_time_s": None, "ocp_cycle_time_s": None,
         "status": "failed", "reason": "", "ratio_to_best": None}
    if summary is not None:
        e.update(cycle_time_s=summary.get("cycle_time_s"),
                 ocp_cycle_time_s=summary.get("ocp_cycle_time_s"),
                 status=summary.get("status", "failed"), reason=summary.get("reason", ""),
                 retimed_cycle_time_s=summary.get("retimed_cycle_time_s"),
                 solve_time_s=summary.get("solve_time_s"),
                 max_torque_ratio=(summary.get("verification") or {}).get("max_torque_ratio"))
    e.update(extra)
    return e


def strategy_job_dict(job, law: str) -> dict:
    """The resolved job dict of ``job`` with ``law.type = law`` and no ``compare`` key."""
    raw = copy.deepcopy(job.raw)
    raw.pop("compare", None)
    raw["plots"] = False
    law_d = dict(raw.get("law") or {})
    law_d["type"] = law
    if law != "constant_acceleration":
        law_d.pop("initial_velocity", None)
    raw["law"] = law_d
    return raw


def _ptp_entry(job) -> dict:
    from ocp.app.stages import build_problem

    problem, q_hint = build_problem(job)
    q_target = problem.q_target if problem.q_target is not None else q_hint
    res = ptp_move(problem.robot, problem.q_start, q_target, job.cycle,
                   effort_scale=job.torque_scale)
    return {"strategy": "ptp", "law": "joint-space Ruckig", "cycle_time_s": res.duration,
            "ocp_cycle_time_s": None, "status": res.status, "reason": res.reason,
            "ratio_to_best": None, "limit_scale": res.scale,
            "continuous_duration_s": res.continuous_duration,
            "max_torque_ratio": res.max_torque_ratio, "limiting": res.limiting,
            "evaluations": res.evaluations, "defaults": res.defaults,
            "target_joints": np.asarray(q_target).tolist(), "wall_time_s": res.wall_time_s}


def cycle_job_dict(job, strategy: str) -> dict:
    """The resolved job dict of a cycle for a comparison: ``stops`` turns every via into a stop
    (no tolerance), ``free`` gives every move the free law."""
    raw = copy.deepcopy(job.raw)
    raw.pop("compare", None)
    raw["plots"] = False
    for mv in raw["moves"]:
        if strategy == "stops":
            mv["via"] = False
            mv.pop("tolerance", None)
        elif strategy == "free":
            mv["law"] = {"type": "free"}
    return raw


def _cycle_entry(job, name: str, run) -> dict:
    """A cycle's comparison: the same moves with every via a stop, every move free, or the
    point-to-point moves chained (each stop to stop, rest to rest, dwells included)."""
    from ocp.app.job import job_from_dict

    if name == "ptp":
        return _chained_ptp_entry(job)
    sub = job_from_dict(cycle_job_dict(job, name), f"{job.source} (compare: {name})")
    law = "every via a stop" if name == "stops" else "every move free"
    return _entry(name, law, run(sub, Path("."), write=False, plots=False))


def _chained_ptp_entry(job) -> dict:
    from ocp.app.cycle import build_cycle

    setup = build_cycle(job)
    total, q_from, parts = 0.0, setup.q_start, []
    for k, (prob, q_to) in enumerate(zip(setup.problems, setup.hints)):
        res = ptp_move(prob.robot, q_from, q_to, job.cycle, effort_scale=job.torque_scale)
        if not res.ok:
            return _entry("ptp", "point-to-point moves chained",
                          reason=f"moves[{k}]: {res.reason}")
        parts.append(res.duration)
        total += res.duration + np.ceil(job.moves[k].dwell / job.cycle - 1e-9) * job.cycle
        q_from = q_to
    return {**_entry("ptp", "point-to-point moves chained"), "status": "solved",
            "cycle_time_s": float(total), "move_durations_s": parts}


def compare_strategies(job, base_summary: dict | None = None, strategies=None,
                       run=None) -> dict:
    """Cycle times of the requested strategies for the job's move (module docstring).

    Parameters
    ----------
    job : the ``Job`` (its ``raw`` dict is copied for the OCP strategies).
    base_summary : the job's own summary (``run_job``); None runs the job first (without
        ``compare``).
    strategies : names from STRATEGIES; default ``job.compare``.
    run : ``run_job``-like callable (job, out, write=, plots=) -> summary (the pipeline
        passes ``pipeline.run_job``; this module does not import the pipeline that calls it).

    Returns ``{"entries": [...], "best": strategy or None, "wall_time_s": ...}``; entries in
    the order job, then the requested strategies.
    """
    from ocp.app.job import job_from_dict

    if run is None:
        raise TypeError("compare_strategies: run= (the pipeline's run_job) is required")
    t0 = _time.perf_counter()
    strategies = list(job.compare if strategies is None else strategies)
    for s in strategies:
        if s not in STRATEGIES:
            raise ConfigError(f"{job.source}: compare: {s!r} is not one of "
                              f"{', '.join(STRATEGIES)}")
    if base_summary is None and not job.is_cycle:
        base_job = job_from_dict(strategy_job_dict(job, job.law), job.source)
        try:
            base_summary = run(base_job, Path("."), write=False, plots=False)
        except CycleoptError as exc:
            base_summary = {"status": "failed", "reason": str(exc)}
    entries = [_entry("job", "cycle" if job.is_cycle else job.law, base_summary)]
    for name in strategies:
        t_s = _time.perf_counter()
        try:
            if job.is_cycle:
                entry = _cycle_entry(job, name, run)
            elif name == "ptp":
                entry = _ptp_entry(job)
            elif STRATEGY_LAW[name] == job.law:
                entry = _entry(name, job.law, base_summary, reason=(
                    base_summary.get("reason") or "the job itself (same law)"))
            else:
                sub = job_from_dict(strategy_job_dict(job, STRATEGY_LAW[name]),
                                    f"{job.source} (compare: {name})")
                entry = _entry(name, STRATEGY_LAW[name], run(sub, Path("."), write=False,
                                                            plots=False))
        except CycleoptError as exc:  # ConfigError, SolveError, ...: recorded, not fatal
            entry = _entry(name, STRATEGY_LAW.get(name, "joint-space Ruckig"),
                           reason=f"{type(exc).__name__}: {exc}")
        entry["wall_time_s"] = _time.perf_counter() - t_s
        log.info("compare %s: %s %s", name, entry["status"], entry["cycle_time_s"])
        entries.append(entry)
    times = [e["cycle_time_s"] for e in entries
             if e["status"] == "solved" and e["cycle_time_s"] is not None]
    best = min(times) if times else None
    best_name = None
    for e in entries:
        if best is not None and e["status"] == "solved" and e["cycle_time_s"] is not None:
            e["ratio_to_best"] = float(e["cycle_time_s"]) / best
            if best_name is None and e["cycle_time_s"] == best:
                best_name = e["strategy"]
    return {"entries": entries, "best": best_name, "wall_time_s": _time.perf_counter() - t0}


def write_compare_chart(path, entries: list[dict], title: str) -> Path | None:
    """Bar chart of the entries' cycle times (failed strategies as hatched stubs). A chart that
    cannot be drawn is logged and skipped (None): it must not fail a solved job."""
    labels = [e["strategy"] if e["strategy"] != "job" else f"job ({e['law']})" for e in entries]
    values = [e["cycle_time_s"] if e["status"] == "solved" else None for e in entries]
    try:
        from ocp.app.plots import write_bar_chart

        return write_bar_chart(path, labels, values, title, "cycle time [s]")
    except (ImportError, OSError, ValueError, RuntimeError) as exc:
        log.warning("compare chart %s skipped: %s", path, exc)
        return None
