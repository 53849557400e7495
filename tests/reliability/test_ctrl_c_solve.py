"""Ctrl-C in a terminal interrupts the whole process group of ``cycleopt solve``, its plot
workers included: the command says "interrupted" in one line and exits 130, no worker prints a
traceback or outlives it, and the output folder keeps its previous content (nothing new)."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from .conftest import JOB, ROOT


def _session_processes(sid: int) -> list[int]:
    out = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit():
            try:
                if os.getsid(int(d.name)) == sid:
                    out.append(int(d.name))
            except OSError:
                pass
    return out


@pytest.mark.skipif(not Path("/proc/self").exists(), reason="needs /proc")
def test_ctrl_c_while_the_figures_are_drawn(tmp_path):
    text = JOB.read_text().replace("robots/paper_6dof.yaml",
                                   str(ROOT / "configs" / "robots" / "paper_6dof.yaml"))
    job = tmp_path / "job.yaml"
    job.write_text(text.replace("intervals: 50", "intervals: 16") + "plots: true\n")
    out = tmp_path / "out"
    env = {**os.environ, "CYCLEOPT_CODEGEN": "off", "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-m", "ocp", "solve", str(job), "--out", str(out)],
                            cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None and \
            not list(tmp_path.glob(".*/plots")):  # the workers have started drawing
        time.sleep(0.005)
    assert proc.poll() is None, "the run ended before its figures were drawn"
    os.killpg(proc.pid, signal.SIGINT)  # what a terminal's Ctrl-C does
    _, stderr = proc.communicate(timeout=60)
    assert proc.returncode == 130, stderr
    assert stderr.strip() == "interrupted", stderr
    deadline = time.monotonic() + 10
    while _session_processes(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not _session_processes(proc.pid)
    assert not (out / "summary.json").exists()
    assert [p.name for p in tmp_path.glob(".*")] == []  # no staging folder left


def _disguised_interrupt() -> SystemError:
    """What Ctrl-C inside a CasADi call raises: a SystemError caused by the interrupt."""
    try:
        try:
            raise KeyboardInterrupt
        except KeyboardInterrupt as ki:
            raise SystemError("<function DM.__array__> returned a result with an exception "
                              "set") from ki
    except SystemError as exc:
        return exc


def test_a_disguised_ctrl_c_is_not_swallowed(tmp_path, monkeypatch):
    """The report writer keeps a solved job going whatever fails in it, but not through the
    user's Ctrl-C: a SystemError caused by a KeyboardInterrupt is raised as the interrupt, and
    the CLI answers it as one (one line, 130). A plain error is still only recorded."""
    import contextlib
    import io

    from models.errors import is_interrupt
    from ocp.app import cli, report

    assert is_interrupt(_disguised_interrupt()) and not is_interrupt(ValueError("x"))

    def broken(_d):
        raise _disguised_interrupt()

    monkeypatch.setattr(report, "write_report", broken)
    with pytest.raises(KeyboardInterrupt):
        report.write_job_report(tmp_path)
    monkeypatch.setattr(report, "write_report", lambda _d: (_ for _ in ()).throw(OSError("x")))
    assert report.write_job_report(tmp_path) == "OSError: x"

    def interrupted(_argv):
        raise _disguised_interrupt()

    monkeypatch.setattr(cli, "_main", interrupted)
    err = io.StringIO()
    with contextlib.redirect_stderr(err):
        assert cli.main([]) == 130
    assert err.getvalue() == "interrupted\n"


def test_ctrl_c_that_casadi_turned_into_another_error_is_not_swallowed(tmp_path, monkeypatch):
    """Ctrl-C while SWIG converts a CasADi call's arguments can surface as a plain
    NotImplementedError ("Wrong number or type of arguments for function 'Function_call'")
    with no KeyboardInterrupt attached. Seen as a flaky test_ctrl_c_while_the_figures_are_drawn:
    the report hook logged "report.html ... not written" and the run exited 0. With the
    CLI's SIGINT handler (``models.errors.watch_interrupts``) the hook re-raises it."""
    from models import errors
    from ocp.app import report

    def casadi_call(_out):
        try:
            signal.raise_signal(signal.SIGINT)  # the user's Ctrl-C, inside the C call
        except KeyboardInterrupt:
            pass  # (SWIG drops it while trying the next overload)
        raise NotImplementedError("Wrong number or type of arguments for function "
                                  "'Function_call'.")

    monkeypatch.setattr(report, "write_report", casadi_call)
    previous = signal.getsignal(signal.SIGINT)
    try:
        errors.watch_interrupts()
        with pytest.raises(KeyboardInterrupt):
            report.write_job_report(tmp_path)
    finally:
        signal.signal(signal.SIGINT, previous)
        errors.watch_interrupts(reset_only=True)
    # and without a Ctrl-C, the same error is a report failure, not an interrupt
    monkeypatch.setattr(report, "write_report", lambda _o: (_ for _ in ()).throw(
        NotImplementedError("x")))
    assert report.write_job_report(tmp_path) == "NotImplementedError: x"


def test_ctrl_c_inside_ipopt_is_an_interrupt_not_a_failed_solve():
    """CasADi catches a KeyboardInterrupt raised inside an IPOPT solve and IPOPT returns
    ``User_Requested_Stop``: that must come out as KeyboardInterrupt (the command then exits
    130), not as a failed attempt that ``solve_problem`` retries to "solved" (it did: a Ctrl-C
    0.8 s into ``cycleopt solve`` ended in exit 0). The Ctrl-C is raised by a CPU-time timer's
    handler, which CasADi runs at its interrupt check in IPOPT's iteration callback."""
    import numpy as np

    from models import load_robot
    from ocp.problem.guess import initial_guess
    from ocp.problem.min_time import MinTimeProblem
    from ocp.problem.transcription import Collocation, TranscribedProblem

    robot = load_robot(ROOT / "configs" / "robots" / "paper_6dof.yaml")
    problem = MinTimeProblem(robot, "free", np.array([0.0, 3.14, 4.71, 0.0, 0.0, 3.14]),
                             np.array([0.35, -0.25, 0.75]))
    tp = TranscribedProblem(problem, Collocation(40, "hermite_simpson"),
                            {"codegen": "off", "expand": False})
    start = tp.start_point(problem, initial_guess(problem, tp))

    from models.errors import watch_interrupts

    previous = signal.getsignal(signal.SIGINT), signal.getsignal(signal.SIGPROF)
    watch_interrupts()  # what the command installs for SIGINT; the timer's signal gets it too
    signal.signal(signal.SIGPROF, signal.getsignal(signal.SIGINT))
    try:
        signal.setitimer(signal.ITIMER_PROF, 0.03)  # well inside the solve (0.3 s and more)
        with pytest.raises(KeyboardInterrupt):
            tp._run(tp.solver, problem, start)
    finally:
        signal.setitimer(signal.ITIMER_PROF, 0)
        signal.signal(signal.SIGINT, previous[0])
        signal.signal(signal.SIGPROF, previous[1])
        watch_interrupts(reset_only=True)
    # CasADi's own path: the solve ended as IPOPT's failure, not as the interrupt
    assert tp.solver.stats()["return_status"] in ("User_Requested_Stop",
                                                  "NonIpopt_Exception_Thrown")
