"""The ``cycleopt`` command line.

Exit codes: 0 success; 1 the job ran but failed (infeasible, solver failure, verification);
2 bad input (file, schema, values). Errors print one line, no traceback unless ``--debug``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from models.errors import ConfigError, CycleoptError

log = logging.getLogger("cycleopt")


def _cmd_model(args) -> int:
    from models import load_robot

    robot = load_robot(args.robot)
    lim = robot.limits
    print(f"robot {robot.name}  ({robot.n_dof} joints, file {args.robot})")
    header = (f"{'#':>2} {'name':<8} {'type':<12} {'alpha':>8} {'beta':>8} {'a [m]':>8} "
              f"{'b [m]':>8} {'mass[kg]':>9} {'position range':>20} {'vel':>7} {'effort':>8}")
    print(header)
    print("-" * len(header))
    for i in range(robot.n_dof):
        unit = robot.unit(i)
        print(f"{i:>2} {robot.joint_names[i]:<8} {robot.joint_types[i]:<12} {robot.alpha[i]:8.4f} "
              f"{robot.beta[i]:8.4f} {robot.a[i]:8.4f} {robot.b[i]:8.4f} {robot.links[i].mass:9.3f} "
              f"{f'[{lim.position_lower[i]:.3f}, {lim.position_upper[i]:.3f}] {unit}':>20} "
              f"{lim.velocity[i]:7.3f} {lim.effort[i]:8.1f}")
    print(f"total mass: {robot.total_mass:.3f} kg")
    print(f"reach (max gripper distance from the base origin, sampled): {robot.reach():.4f} m")
    print(f"tool offset: {robot.tool_offset.tolist()} m; gravity: {robot.gravity.tolist()} m/s^2")
    return 0


def _cmd_solve(args) -> int:
    from .job import load_job
    from .pipeline import run_job

    job = load_job(args.job)
    out = Path(args.out) if args.out else Path("results") / job.name
    summary = run_job(job, out)
    def fmt(v):
        return "n/a" if v is None else f"{v:.4f}"

    print(f"{job.name}: {summary['status']}  cycle {fmt(summary.get('cycle_time_s'))} s "
          f"(OCP {fmt(summary.get('ocp_cycle_time_s'))} s)  -> {out}")
    if summary["status"] != "solved":
        print(f"{job.name}: failed: {summary.get('reason', '')}", file=sys.stderr)
        return 1
    return 0


def _cmd_study(args) -> int:
    try:
        from .study import load_study, run_study
    except ImportError:
        print("error: studies are not implemented yet (issue 5)", file=sys.stderr)
        return 1

    study = load_study(args.study)
    if args.dry_run:
        for case in study.cases:
            print(case.label)
        print(f"{len(study.cases)} cases")
        return 0
    out = Path(args.out) if args.out else Path("results") / study.name
    summary = run_study(study, out, workers=args.workers, scheduler=args.scheduler)
    print(f"{study.name}: {summary['solved']} solved, {summary['failed']} failed, "
          f"{summary['skipped']} reused -> {out}")
    return 0


def _cmd_paper(args) -> int:
    from .paper import reproduce

    out = Path(args.out) if args.out else Path("results") / "paper"
    reproduce(out)
    print(f"paper reproduction written to {out}")
    return 0


def _cmd_export(args) -> int:
    from .export import reexport

    path = reexport(Path(args.dir), cycle=args.cycle, fmt=args.format)
    print(f"wrote {path}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="cycleopt", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks and debug logging")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("model", help="validate a robot file and print its joint table")
    s.add_argument("robot")
    s.set_defaults(func=_cmd_model)
    s = sub.add_parser("solve", help="run one job")
    s.add_argument("job")
    s.add_argument("--out", default=None)
    s.set_defaults(func=_cmd_solve)
    s = sub.add_parser("study", help="run a study (sweep of jobs)")
    s.add_argument("study")
    s.add_argument("--out", default=None)
    s.add_argument("--workers", type=int, default=None)
    s.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    s.add_argument("--dry-run", action="store_true", help="list the cases and stop")
    s.set_defaults(func=_cmd_study)
    s = sub.add_parser("paper", help="reproduce the paper's Cauchy problem")
    s.add_argument("--out", default=None)
    s.set_defaults(func=_cmd_paper)
    s = sub.add_parser("export", help="re-export a solved job at another cycle or format")
    s.add_argument("dir")
    s.add_argument("--cycle", type=float, default=None)
    s.add_argument("--format", choices=("csv", "json", "npz"), default="csv")
    s.set_defaults(func=_cmd_export)
    return p


def main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.debug:
        for name in ("models", "ocp", "cycleopt"):
            logging.getLogger(name).setLevel(logging.DEBUG)
    try:
        return int(args.func(args) or 0)
    except ConfigError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 2
    except CycleoptError as exc:
        if args.debug:
            raise
        print(f"error: {exc}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
