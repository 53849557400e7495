"""The command's quick paths: its exit (``ocp.app.cli.quick_exit``: exit handlers run, output
is complete, exit codes are kept, other threads and profilers get the normal exit) and the
early guess of whether a job wants plots, and the library versions read without
importlib.metadata."""

from __future__ import annotations

import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


def _run(code: str, tmp_path: Path) -> subprocess.CompletedProcess:
    script = tmp_path / "script.py"
    script.write_text(textwrap.dedent(code))
    return subprocess.run([sys.executable, str(script)], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)


def test_exit_handlers_run_and_code_is_kept(tmp_path):
    flag = tmp_path / "handler_ran"
    proc = _run(f"""
        import atexit, sys
        from ocp.app.cli import quick_exit
        atexit.register(lambda: open({str(flag)!r}, "w").write("yes"))
        sys.stdout.write("x" * 100000)  # buffered, must be flushed
        quick_exit(3)
        """, tmp_path)
    assert proc.returncode == 3
    assert flag.read_text() == "yes"
    assert proc.stdout == "x" * 100000


def test_running_thread_gets_the_normal_exit(tmp_path):
    out = tmp_path / "thread_done"
    proc = _run(f"""
        import threading, time
        from ocp.app.cli import quick_exit
        def work():
            time.sleep(0.3)
            open({str(out)!r}, "w").write("done")
        threading.Thread(target=work).start()
        quick_exit(0)
        """, tmp_path)
    assert proc.returncode == 0
    assert out.read_text() == "done"  # os._exit would have killed the thread


def test_console_command_output_and_codes(tmp_path):
    robot = ROOT / "configs" / "robots" / "paper_6dof.yaml"
    proc = subprocess.run([sys.executable, "-m", "ocp", "model", str(robot)],
                          capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("robot ") and "6 joints" in lines[0]
    assert any(line.startswith("reach") for line in lines)  # the last lines arrived too
    assert lines[-1].startswith("tool offset")
    bad = subprocess.run([sys.executable, "-m", "ocp", "solve", str(tmp_path / "missing.yaml")],
                         capture_output=True, text=True, cwd=ROOT, timeout=120)
    assert bad.returncode == 2
    assert bad.stderr.startswith("error:") and len(bad.stderr.strip().splitlines()) == 1


def test_profiler_gets_the_normal_exit(tmp_path):
    """Under a profiler the normal exit runs (cProfile writes its stats after the program
    returns); without one the process ends at once (a ``finally`` around it does not run)."""
    code = """
        import sys
        from ocp.app.cli import quick_exit
        {profile}
        try:
            quick_exit(0)
        finally:
            open({path!r}, "w").write("normal exit")
        """
    plain = tmp_path / "plain"
    proc = _run(code.format(path=str(plain), profile=""), tmp_path)
    assert proc.returncode == 0 and not plain.exists()
    profiled = tmp_path / "profiled"
    proc = _run(code.format(path=str(profiled), profile="sys.setprofile(lambda *a: None)"),
                tmp_path)
    assert proc.returncode == 0 and profiled.read_text() == "normal exit"


@pytest.mark.parametrize("text, expected", [
    ("name: x\nplots: false\n", False),
    ("name: x\nplots: off   # no figures\n", False),
    ("name: x\r\nplots: false\r\n", False),  # Windows line ends
    ("name: x\nplots: true\n", True),
    ("name: x\n", True),  # the default
    ("name: x\nlimits:\n  plots: false\n", True),  # not the top-level key
])
def test_plots_guessed_from_the_job_text(tmp_path, text, expected):
    """``cycleopt solve`` starts its plot workers before it loads the job when the file's text
    does not say ``plots: false``; a file too large or missing starts none early."""
    from ocp.app.cli import _plots_expected

    job = tmp_path / "job.yaml"
    job.write_text(text)
    assert _plots_expected(job) is expected
    assert _plots_expected(tmp_path / "missing.yaml") is False
    job.write_text("name: x\n#" + "x" * (2 << 20) + "\n")
    assert _plots_expected(job) is False


def test_versions_without_the_metadata_lookup():
    """summary.json's versions and the job digest read the libraries' versions from their
    dist-info folders' names: the same as the package metadata says (the reference), and
    neither toppra nor importlib.metadata gets imported."""
    code = ("import sys; from ocp.profile.versions import dist_version; "
            "v = [dist_version(d) for d in ('casadi', 'numpy', 'toppra', 'ruckig')]; "
            "print(*v, 'toppra' in sys.modules, 'importlib.metadata' in sys.modules, "
            "dist_version('no-such-dist'))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120)
    import importlib.metadata as md

    expected = [md.version(d) for d in ("casadi", "numpy", "toppra", "ruckig")]
    assert proc.stdout.split() == [*expected, "False", "False", "?"], proc.stderr


def _threads_after_numpy_and_casadi(one_thread: bool) -> int:
    import os

    from ocp.app.threads import THREAD_ENV

    env = {k: v for k, v in os.environ.items() if k not in THREAD_ENV}
    code = ("import os; from ocp.app.cli import one_blas_thread; "
            + ("one_blas_thread(); " if one_thread else "")
            + "import numpy, casadi; numpy.ones((300, 300)) @ numpy.ones((300, 300)); "
              "print(len(os.listdir('/proc/self/task')))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          cwd=ROOT, timeout=120, env=env)
    assert proc.returncode == 0, proc.stderr
    return int(proc.stdout)


@pytest.mark.skipif(not Path("/proc/self/task").is_dir(), reason="needs Linux /proc")
def test_the_command_runs_one_blas_thread():
    """The command's process starts no BLAS worker threads (the kernel's thread count of the
    process is the reference); without ``one_blas_thread`` numpy's OpenBLAS starts one per
    extra core. A count the user set is kept."""
    import os

    assert _threads_after_numpy_and_casadi(True) == 1
    if len(os.sched_getaffinity(0)) > 1:  # (the cores OpenBLAS may use, as it counts them)
        assert _threads_after_numpy_and_casadi(False) > 1
    from ocp.app.cli import one_blas_thread

    env = {"OMP_NUM_THREADS": "2"}  # the user's count holds for every library
    one_blas_thread(env)
    assert env == {"OMP_NUM_THREADS": "2"}
    env = {"PATH": "/bin"}
    one_blas_thread(env)
    assert env["OPENBLAS_NUM_THREADS"] == env["OMP_NUM_THREADS"] == "1"


def test_a_closed_pipe_ends_the_command_quietly():
    """``cycleopt model ARM | head -1``: the reader has closed the pipe (here before the first
    line, so that no buffering lets a write through); the command exits 141 (128 + SIGPIPE)
    without a traceback (it printed BrokenPipeError's)."""
    robot = ROOT / "configs" / "robots" / "panda.yaml"
    proc = subprocess.Popen([sys.executable, "-m", "ocp", "model", str(robot)], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    err = proc.stderr.read().decode()
    assert proc.wait(timeout=120) == 141, err
    assert err == ""
