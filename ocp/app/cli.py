"""The ``cycleopt`` command line.

Exit codes: 0 success; 1 the job ran but failed (infeasible, solver failure, verification);
2 bad input (file, schema, values). Errors print one line, no traceback unless ``--debug``.
``study``: 0 when every case has a recorded outcome (failed and infeasible cases included, counted
in the summary line); 1 the Dask scheduler cannot be reached; 130 on Ctrl-C (finished cases kept).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

# no cycleopt/numpy/casadi import at module level: the console script imports this module
# before main() runs, and a Ctrl-C during those imports must still be one line, exit 130
log = logging.getLogger("cycleopt")


def _cmd_model(args) -> int:
    import numpy as np

    from models import load_robot

    robot = load_robot(args.robot)  # a robot file (paper form or naming a URDF) or a .urdf
    lim = robot.limits
    print(f"robot {robot.name}  ({robot.n_dof} joints, file {args.robot})")
    width = max(8, *(len(nm) for nm in robot.joint_names))
    header = (f"{'#':>2} {'name':<{width}} {'type':<12} {'alpha':>8} {'beta':>8} {'a [m]':>8} "
              f"{'b [m]':>8} {'mass[kg]':>9} {'position range':>20} {'vel':>7} {'effort':>8}")
    print(header)
    print("-" * len(header))
    for i in range(robot.n_dof):
        unit = robot.unit(i)
        lo, hi = lim.position_lower[i], lim.position_upper[i]
        span = "continuous" if not (np.isfinite(lo) or np.isfinite(hi)) else \
            f"[{lo:.3f}, {hi:.3f}] {unit}"
        print(f"{i:>2} {robot.joint_names[i]:<{width}} {robot.joint_types[i]:<12} "
              f"{robot.alpha[i]:8.4f} {robot.beta[i]:8.4f} {robot.a[i]:8.4f} {robot.b[i]:8.4f} "
              f"{robot.links[i].mass:9.3f} {span:>20} {lim.velocity[i]:7.3f} {lim.effort[i]:8.1f}")
    if robot.origin is not None and np.any(robot.origin):
        print("origins (fixed transform before each joint's A; xyz [m], rpy [rad]):")
        for i in np.flatnonzero(np.any(robot.origin != 0, axis=1)):
            o = np.round(robot.origin[i], 6) + 0.0
            print(f"  {robot.joint_names[i]}: xyz {o[0:3].tolist()} rpy {o[3:6].tolist()}")
    print(f"total mass: {robot.total_mass:.3f} kg")
    print(f"reach (max gripper distance from the base origin, sampled): {robot.reach():.4f} m")
    rpy = np.round(robot.tool_rpy, 9) + 0.0  # (+ 0.0: no "-0.0")
    print(f"tool offset: {robot.tool_offset.tolist()} m"
          + (f", rpy {rpy.tolist()} rad" if np.any(rpy) else "")
          + f"; gravity: {robot.gravity.tolist()} m/s^2")
    for note in robot.notes:  # gaps of the description (URDF: massless links, no limits)
        print(f"warning: {note}")
    return 0


def _cmd_convert(args) -> int:
    from models.convert import convert

    text, dh = convert(args.urdf, base_link=args.base_link, tip_link=args.tip_link)
    if args.output:
        out = Path(args.output)
        tmp = out.with_name(f".{out.name}.tmp")
        tmp.write_text(text)
        tmp.replace(out)  # atomic: no half-written robot file
        print(f"wrote {out} ({'DH form' if dh else 'origin form'})", file=sys.stderr)
    else:
        sys.stdout.write(text)
    return 0


def _plots_expected(path) -> bool:
    """Whether the job file asks for its figures (``plots``, true by default), guessed from its
    text before anything heavy is imported: a top-level ``plots: false`` (or another YAML 1.1
    false) says no. Not parsed: a hostile file (huge, an alias bomb) is ``load_job``'s to
    reject with its limits, and a wrong guess only starts the workers at another moment.
    False if the file is missing, unreadable or larger than 1 MB."""
    import re

    try:
        p = Path(path)
        if p.stat().st_size > 1 << 20:
            return False
        text = p.read_text(encoding="utf-8", errors="replace")
    except OSError:
        return False
    return re.search(r"(?m)^plots[ \t]*:[ \t]*(false|False|FALSE|no|No|NO|off|Off|OFF)"
                     r"[ \t\r]*(#.*)?$", text) is None


def _plot_workers_for(job, early: bool) -> None:
    """The plot workers the job wants, making its per-joint figure while it solves: those
    started ``early`` are told its joints, else they start now; ``plots: false`` ends them."""
    if not (job.plots or early):
        return
    from ocp.app import plots

    if job.plots and early:
        plots.prepare_plot_workers(job.robot.n_dof, job.robot.is_revolute)
    elif job.plots:
        plots.prestart_plot_workers(n_dof=job.robot.n_dof, revolute=job.robot.is_revolute)
    else:
        plots.stop_plot_workers()


def _cmd_solve(args) -> int:
    early = _plots_expected(args.job)
    if early:  # forked first, while this process is small: a fork after the imports and the
        # job's set-up costs it 0.05 s of copy-on-write page faults (issue 13)
        from ocp.app.plots import prestart_plot_workers

        prestart_plot_workers()  # they import matplotlib while this process loads and solves
    from models.errors import ConfigError
    from ocp.app.job import load_job
    from ocp.app.outdir import OutputFolderBusy, clear_outputs_atomically, staged_outputs
    from ocp.app.pipeline import run_job

    _out_dir(args.out)
    try:
        job = load_job(args.job)
    except ConfigError:
        if args.out:  # bad input: no earlier table in the output folder survives as a result
            clear_outputs_atomically(args.out)
        raise
    out = Path(args.out) if args.out else Path("results") / job.name
    # One job solves each NLP structure once or twice: if the NLP runs interpreted (first run
    # of a structure, no C compiler, codegen: false) the MX form with its block derivatives
    # (ocp.problem.derivatives) sets up in ~0.2 s instead of expanding it to SX in 2.8 s
    # (results/bench/nlp_serialize.md); a compiled NLP is unaffected, a study still expands.
    job.solver.setdefault("expand", False)
    _plot_workers_for(job, early)

    # the new result is written beside the old one and swapped in at the end (ocp.app.outdir):
    # a kill at any moment leaves the previous complete set or the new one; the folder's lock
    # refuses a second run into it
    try:
        with staged_outputs(out) as stage:
            summary = run_job(job, stage)
    except OutputFolderBusy:
        raise
    except ConfigError:  # bad input: no old result survives
        clear_outputs_atomically(out)
        raise

    def fmt(v):
        return "n/a" if v is None else f"{v:.4f}"

    limited = ""
    if summary["status"] == "solved" and "limiting_share" in summary:
        from ocp.profile.limiting import describe

        text = describe(summary["limiting_share"], closest=summary.get("limiting_closest"))
        limited = f"  {text}"
    print(f"{job.name}: {summary['status']}  cycle {fmt(summary.get('cycle_time_s'))} s "
          f"(OCP {fmt(summary.get('ocp_cycle_time_s'))} s){limited}  -> {out}")
    if summary["status"] != "solved":
        print(f"{job.name}: failed: {summary.get('reason', '')}", file=sys.stderr)
        return 1
    return 0


def _progress_bar(quiet: bool):
    """An on_progress callback for run_study: a tqdm bar on stderr (cases done, failed, running,
    ETA), disabled with --quiet or when stderr is not a terminal."""
    state: dict = {}

    def update(ev: dict) -> None:
        if ev["phase"] == "start":
            where = (f"{ev['workers']} local worker{'s' if ev['workers'] != 1 else ''}"
                     if ev["workers"] else "the Dask cluster")
            print(f"{ev['cases']} cases: {ev['skipped']} finished earlier (skipped), "
                  f"{ev['total']} to run on {where}", file=sys.stderr)
            if quiet or not sys.stderr.isatty() or not ev["total"]:
                return
            from tqdm import tqdm

            state["bar"] = tqdm(total=ev["total"], file=sys.stderr, unit="case",
                                dynamic_ncols=True, desc="cases")
            state["bar"].set_postfix(failed=0, running=ev["running"])
            return
        bar = state.get("bar")
        if bar is None:
            return
        if ev["phase"] == "end":
            bar.close()
            return
        bar.update(ev["done"] - bar.n)
        bar.set_postfix(failed=ev["failed"], running=ev["running"])

    return update


def _cmd_study(args) -> int:
    from models.errors import ConfigError
    from ocp.app.study import StudyInterrupted, finished, load_study, run_study, variant_label

    _out_dir(args.out)
    study = load_study(args.study)
    out = Path(args.out) if args.out else Path("results") / study.name
    if args.scheduler and args.workers:
        raise ConfigError("--workers sets the number of local worker processes; with "
                          "--scheduler the cluster's workers run the cases (drop --workers)")
    if args.workers is not None and args.workers < 1:
        raise ConfigError(f"--workers = {args.workers}, must be >= 1")
    if args.dry_run:
        done = finished(study, out)
        for case in study.cases:
            rec = done.get(case.digest)
            print(case.label + (f"  [finished: {rec['status']}]" if rec else ""))
        n_done = sum(1 for c in study.cases if c.digest in done)
        print(f"{len(study.cases)} cases ({study.mode} of "
              f"{' x '.join(str(len(a.values)) for a in study.axes) or '1'}"
              f"{f' x {len(study.line.operations)} operations' if study.line else ''}); "
              f"{n_done} finished in {out}, {len(study.cases) - n_done} to run")
        return 0
    try:
        summary = run_study(study, out, workers=args.workers, scheduler=args.scheduler,
                            retry_failed=args.retry_failed,
                            on_progress=_progress_bar(args.quiet))
    except StudyInterrupted as exc:
        s = exc.summary
        print(f"{study.name}: interrupted; {s['cases'] - s['not_run']} of {s['cases']} cases "
              f"finished and kept in {out / 'cases'} (rerun the same command to resume)",
              file=sys.stderr)
        return 130
    fails = (f"{summary['failed']} failed, {summary['infeasible']} infeasible, "
             f"{summary['error']} errors")
    print(f"{study.name}: {summary['cases']} cases: {summary['solved']} solved, {fails}; "
          f"{summary['skipped']} reused, {summary['ran']} run in {summary['wall_time_s']:.1f} s"
          + (f", {summary['lost']} lost (not recorded, rerun to retry)" if summary["lost"]
             else "") + f" -> {out}")
    line = summary.get("line")
    if line:
        print(f"line sizing (takt {line['takt_time_s']:g} s per part):")
        for e in line["variants"]:
            what = (f"cycle per part {e['cycle_per_part_s']:.3f} s -> {e['robots']} robot"
                    f"{'s' if e['robots'] != 1 else ''}" if e["robots"] else
                    "no robot count: " + ", ".join(
                        f"{k} {st}" for k, st in e["operation_status"].items() if st != "solved")
                    + " (line.csv says why)")
            print(f"  {variant_label(e['values'])}: {what}")
    return 0


def _cmd_paper(args) -> int:
    from ocp.app.paper import reproduce

    out = Path(args.out) if args.out else Path("results") / "paper"
    reproduce(out)
    print(f"paper reproduction written to {out}")
    return 0


def _cmd_export(args) -> int:
    from ocp.app.export import reexport

    with _folder_lock(Path(args.dir)):
        summary = _solved_cycle_summary(Path(args.dir))
        if summary is not None:  # a work cycle: its sections are made again (ocp.app.cycle)
            from ocp.app.cycle import reexport_cycle

            path = reexport_cycle(Path(args.dir), args.cycle, args.format, summary)
        else:
            path = reexport(Path(args.dir), cycle=args.cycle, fmt=args.format)
    print(f"wrote {path}")
    return 0


def _folder_lock(d: Path):
    """The output folder's lock while ``export``/``report`` read it and write into it: with
    a solve or study writing the folder (about to swap a new result in) they refuse, exit 2,
    instead of writing a file made from the old result into the new one. Nothing for a path
    that is not a folder (the command says what is wrong)."""
    import contextlib

    from ocp.app.outdir import staged_outputs_lock

    return staged_outputs_lock(d) if d.is_dir() else contextlib.nullcontext()


def _solved_cycle_summary(d: Path) -> dict | None:
    """The summary of a solved work cycle's folder, else None (reexport reports the rest)."""
    import json

    try:
        summary = json.loads((d / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    ok = isinstance(summary, dict) and summary.get("status") == "solved"
    return summary if ok and summary.get("law") == "cycle" else None


def _cmd_report(args) -> int:
    from ocp.app.report import write_report

    with _folder_lock(Path(args.dir)):
        path = write_report(Path(args.dir))
    print(f"wrote {path} ({path.stat().st_size / 1e6:.1f} MB)")
    return 0


def _cmd_cache(args) -> int:
    from models import codegen

    if args.clear:
        removed = codegen.clear_cache()
        print(f"removed {removed} files from {codegen.default_cache_dir()}")
        return 0
    info = codegen.cache_summary()
    print(f"{info['path']}: {info['libraries']} compiled libraries, "
          f"{info['bytes'] / 1e6:.1f} MB, {info['compiling']} compiling, "
          f"{info['failed']} failed")
    return 0


class _Parser(argparse.ArgumentParser):
    """argparse with the project's bad-input convention: one line on stderr, exit 2."""

    def error(self, message):
        self.exit(2, f"error: {self.prog}: {message} (see {self.prog} --help)\n")


def _out_dir(value: str | None) -> None:
    """--out must be a folder (or not exist yet, below a folder): ConfigError, exit 2, for a
    file, or a path below a file (it cannot be made), before any work."""
    from models.errors import ConfigError

    if value is None:
        return
    if Path(value).exists() and not Path(value).is_dir():
        raise ConfigError(f"--out {value}: is a file, expected a folder for the outputs")
    for up in Path(value).absolute().parents:
        if up.exists():
            if not up.is_dir():
                raise ConfigError(f"--out {value}: {up} is a file, expected a folder (the "
                                  "output folder cannot be made below it)")
            break


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="cycleopt", description=__doc__.splitlines()[0])
    p.add_argument("--debug", action="store_true", help="show tracebacks and debug logging")
    sub = p.add_subparsers(dest="command", required=True)
    s = sub.add_parser("model", help="validate a robot file (or a .urdf) and print its joint "
                       "table")
    s.add_argument("robot")
    s.set_defaults(func=_cmd_model)
    s = sub.add_parser("convert", help="write a URDF chain as a robot file in the paper's form")
    s.add_argument("urdf", help="a .urdf file, or a robot file that names one")
    s.add_argument("-o", "--output", default=None, help="robot file to write (default: stdout)")
    s.add_argument("--base-link", default=None, help="default: the robot file's, else the root")
    s.add_argument("--tip-link", default=None,
                   help="default: the robot file's, else the end of the only movable chain")
    s.set_defaults(func=_cmd_convert)
    s = sub.add_parser("solve", help="run one job")
    s.add_argument("job")
    s.add_argument("--out", default=None)
    s.set_defaults(func=_cmd_solve)
    s = sub.add_parser("study", help="run a study (sweep of jobs)")
    s.add_argument("study")
    s.add_argument("--out", default=None)
    s.add_argument("--workers", type=int, default=None,
                   help="local worker processes (default: one per usable core)")
    s.add_argument("--scheduler", default=None, help="Dask scheduler address (tcp://host:port)")
    s.add_argument("--dry-run", action="store_true", help="list the cases and stop")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.add_argument("--retry-failed", action="store_true",
                   help="run again the cases recorded as failed, infeasible or error")
    s.set_defaults(func=_cmd_study)
    s = sub.add_parser("paper", help="reproduce the paper's Cauchy problem")
    s.add_argument("--out", default=None)
    s.set_defaults(func=_cmd_paper)
    s = sub.add_parser("export", help="re-export a solved job at another cycle or format")
    s.add_argument("dir")
    s.add_argument("--cycle", type=float, default=None)
    s.add_argument("--format", choices=("csv", "json", "npz"), default="csv")
    s.set_defaults(func=_cmd_export)
    s = sub.add_parser("report", help="rewrite report.html of a job's or a study's output "
                                      "folder (no solving)")
    s.add_argument("dir")
    s.set_defaults(func=_cmd_report)
    s = sub.add_parser("cache", help="show (or --clear) the compiled-NLP cache")
    s.add_argument("--clear", action="store_true", help="delete the compiled libraries")
    s.set_defaults(func=_cmd_cache)
    return p


def main(argv=None) -> int:
    import signal
    import threading

    watched, previous = False, None
    try:
        if threading.current_thread() is threading.main_thread():
            from models.errors import watch_interrupts  # a Ctrl-C that CasADi hides is one too

            previous = signal.getsignal(signal.SIGINT)
            watch_interrupts()
            watched = True
        return _main(argv)
    except KeyboardInterrupt:  # also while the modules are imported
        print("interrupted", file=sys.stderr)
        return 130
    except Exception as exc:
        from models.errors import is_interrupt

        if not is_interrupt(exc):  # a bug: its traceback
            raise
        print("interrupted", file=sys.stderr)  # Ctrl-C inside a CasADi call
        return 130
    finally:
        if watched:
            from models.errors import watch_interrupts

            signal.signal(signal.SIGINT, previous if previous is not None
                          else signal.default_int_handler)
            watch_interrupts(reset_only=True)


def entry() -> None:
    """The ``cycleopt`` console script and ``python -m ocp``: ``main()``, then ``quick_exit``.
    (``main`` itself returns, so that tests and other programs can call it in process.)"""
    one_blas_thread()
    try:
        code = main()
    except BrokenPipeError:  # the reader went away (``cycleopt model ARM.urdf | head``):
        code = _quiet_broken_pipe()
    quick_exit(code)


def _quiet_broken_pipe() -> int:
    """Exit status 141 (128 + SIGPIPE, what a shell reports for a command its pipe closed) and
    no traceback: stdout pointed at /dev/null, so that the interpreter's own last flush of the
    closed pipe fails silently too (the Python documentation's recipe for SIGPIPE)."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())
    return 141


def one_blas_thread(environ=None) -> None:
    """One BLAS/OpenMP thread for the command's process and its children, unless the user set
    a count (``ocp.app.threads.single_threaded``). Its matrices are small, and OpenBLAS's idle
    threads spin after each call: on 2 cores one took a quarter of the process's samples, on
    the core the plot workers and the background compiler draw on. Measured on the paper job,
    warm: 1.17x wall, 1.22x CPU (results/bench/process.md). Called before numpy or CasADi
    are imported: the libraries read it once, when loaded."""
    from ocp.app.threads import single_threaded

    single_threaded(environ)


def quick_exit(code: int) -> None:
    """End the process with ``code`` once every output is complete: the exit handlers run
    (plot workers, logging), the standard streams are flushed, then ``os._exit``. This skips
    the interpreter's teardown of its modules and objects (CasADi's functions, the NLP): 0.1 s
    of a 1.3 s command (issue 13), with nothing left to write. Every file is written and
    closed (atomically renamed) before ``main`` returns. The normal exit runs instead with
    other threads still running (their own exit may matter), under a profiler or debugger
    (``python -m cProfile``, pdb: they write on the way out), or if a handler or flush fails."""
    import os
    import threading

    if threading.active_count() > 1 or sys.getprofile() is not None or \
            sys.gettrace() is not None:
        raise SystemExit(code)
    try:
        import atexit

        atexit._run_exitfuncs()  # (and clears them: the fallback does not run them twice)
        logging.shutdown()
        try:
            sys.stdout.flush()
        except BrokenPipeError:  # the reader went away before the buffered output was written
            code = _quiet_broken_pipe()
        sys.stderr.flush()
    except BaseException:  # noqa: BLE001 - a failing handler or stream: the normal exit reports
        raise SystemExit(code) from None
    os._exit(code)


def _main(argv=None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    if args.debug:
        for name in ("models", "ocp", "cycleopt"):
            logging.getLogger(name).setLevel(logging.DEBUG)
    from models.errors import ConfigError, CycleoptError

    try:
        import os

        from ocp.problem.transcription import CODEGEN_ENV, codegen_mode

        if os.environ.get(CODEGEN_ENV):
            codegen_mode({})  # a bad $CYCLEOPT_CODEGEN is bad input, before any work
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
    entry()
