"""Issue 15 §1: a damaged compiled-NLP cache never crashes or fails a solve.

Before the fix: a library truncated to half its size killed the process with SIGBUS (exit
-7/135), random bytes or an empty file raised from nlpsol, another structure's library loaded
under this key and solved the wrong problem, a directory in its place raised IsADirectoryError
(codegen on), a read-only cache raised PermissionError, a dead process's lock blocked compiling
for 30 minutes.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys

import casadi as ca
import pytest

from models import ModelError, codegen

from .conftest import ROOT

try:
    codegen.find_compiler()
    HAVE_CC = True
except ModelError:
    HAVE_CC = False
pytestmark = pytest.mark.skipif(not HAVE_CC, reason="no C compiler")

# a tiny NLP whose solution is known in closed form: min (x0 - p)^2 + (x1 - 2)^2, x0 + x1 <= 1
# -> for p = 3: x = (1, 0) (projection of (3, 2) onto the half-plane)
SCRIPT = r"""
import sys, casadi as ca
from models import codegen
x = ca.MX.sym("x", 2); p = ca.MX.sym("p")
nlp = {"x": x, "p": p, "f": (x[0] - p) ** 2 + (x[1] - 2) ** 2 + K * 0, "g": x[0] + x[1]}
oracle = codegen.nlp_oracle(nlp)
if sys.argv[1] == "compile":
    print(codegen.compile_nlp(oracle))
    sys.exit(0)
load = getattr(codegen, "load_nlp_library", codegen.nlp_library)
lib = load(oracle)
src = str(lib) if lib is not None else nlp
solver = ca.nlpsol("s", "ipopt", src, {"print_time": False, "ipopt.print_level": 0,
                                       "ipopt.sb": "yes"})
sol = solver(x0=[0, 0], p=3.0, lbg=-1e20, ubg=1.0)
print("compiled" if lib is not None else "interpreted", float(sol["x"][0]), float(sol["x"][1]))
"""


def _run(cache, what, k=1.0):
    script = SCRIPT.replace("K * 0", f"{k - 1.0} * x[1] ** 2")  # k != 1: another problem
    env = {**os.environ, "CYCLEOPT_CACHE": str(cache), "PYTHONPATH": str(ROOT)}
    return subprocess.run([sys.executable, "-c", script, what], cwd=ROOT, env=env,
                          capture_output=True, text=True, timeout=300)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """A cache holding the tiny NLP's library (and another structure's, for the foreign case)."""
    cache = tmp_path_factory.mktemp("cg")
    out = _run(cache, "compile")
    assert out.returncode == 0, out.stderr
    other = tmp_path_factory.mktemp("cg_other")
    assert _run(other, "compile", k=2.0).returncode == 0
    return cache, other, out.stdout.strip().splitlines()[-1]


def _fresh(built, tmp_path):
    cache, other, lib = built
    dst = tmp_path / "cache"
    shutil.copytree(cache, dst)
    return dst, other, dst / os.path.basename(lib)


def _solves(out, how):
    assert out.returncode == 0, (out.returncode, out.stderr[-2000:])
    last = out.stdout.split()
    assert last[0] == how, out.stdout
    assert abs(float(last[1]) - 1.0) < 1e-6 and abs(float(last[2])) < 1e-6, out.stdout


def test_intact_library_is_used(built, tmp_path):
    cache, _, _ = _fresh(built, tmp_path)
    _solves(_run(cache, "solve"), "compiled")


def test_damaged_library_where_the_quarantine_name_is_a_file_is_deleted(built, tmp_path):
    """The quarantine folder's name taken by a file: the damaged library cannot be moved
    there; it is deleted (with its record), so that the next compilation can replace it (it
    stayed, and every run warned and solved interpreted)."""
    cache, _, lib = _fresh(built, tmp_path)
    lib.write_bytes(os.urandom(lib.stat().st_size))
    (cache / codegen.QUARANTINE_DIR).write_text("not a folder")
    _solves(_run(cache, "solve"), "interpreted")
    assert not os.path.lexists(lib) and not (cache / (lib.name + ".json")).exists()
    assert _run(cache, "compile").returncode == 0
    _solves(_run(cache, "solve"), "compiled")


@pytest.mark.parametrize("damage", ["truncated", "random", "empty", "foreign", "directory",
                                    "no record", "flipped byte"])
def test_damaged_library_is_quarantined_and_the_solve_interpreted(built, tmp_path, damage):
    cache, other, lib = _fresh(built, tmp_path)
    data = lib.read_bytes()
    if damage == "truncated":
        lib.write_bytes(data[: len(data) // 2])
    elif damage == "random":
        lib.write_bytes(os.urandom(len(data)))
    elif damage == "empty":
        lib.write_bytes(b"")
    elif damage == "foreign":  # another structure's library and record under this name
        (foreign,) = other.glob("nlp_*.so")
        shutil.copy(foreign, lib)
        rec = json.loads((other / (foreign.name + ".json")).read_text())
        rec["file"] = lib.name
        (cache / (lib.name + ".json")).write_text(json.dumps(rec))
    elif damage == "directory":
        lib.unlink()
        lib.mkdir()
    elif damage == "no record":
        (cache / (lib.name + ".json")).unlink()
    elif damage == "flipped byte":
        b = bytearray(data)
        b[len(b) // 3] ^= 0xFF
        lib.write_bytes(bytes(b))
    out = _run(cache, "solve")
    _solves(out, "interpreted")
    warnings = [ln for ln in out.stderr.splitlines() if "not using" in ln]
    assert len(warnings) == 1, out.stderr
    assert not os.path.lexists(lib)  # moved aside, with the reason
    assert list((cache / codegen.QUARANTINE_DIR).glob(lib.name + ".*.why"))
    if damage == "truncated":  # the next run compiles again and loads the fresh library
        assert _run(cache, "compile").returncode == 0
        _solves(_run(cache, "solve"), "compiled")


def test_read_only_cache_with_codegen_on(tmp_path, read_only):
    x = ca.SX.sym("x")
    f = ca.Function("ro", [x], [x + 1])
    read_only(tmp_path)
    for cache in (tmp_path, tmp_path / "absent"):
        with pytest.raises(ModelError, match="cannot (write into|create) the cache"):
            codegen.compile_function(f, cache_dir=cache)
    assert codegen.compile_or_none(f, cache_dir=tmp_path) is None  # -> interpreted


def test_cache_clear_on_read_only_cache(tmp_path, read_only, cli, monkeypatch):
    (tmp_path / "nlp_x.so").write_bytes(b"x")
    monkeypatch.setenv("CYCLEOPT_CACHE", str(tmp_path))
    read_only(tmp_path)
    rc, lines, _ = cli("cache", "--clear")
    assert rc == 2 and len(lines) == 1 and "read-only" in lines[0], lines


def test_lock_of_a_dead_process_is_stale_at_once(tmp_path):
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    lock = tmp_path / "nlp_k.lock"
    lock.write_text(f"{dead.pid} 12345 {dead.pid}-token\n")  # fresh mtime, dead process
    assert codegen.lock_holder(lock) is None
    token = codegen._take_lock(lock)
    assert token is not None
    assert codegen.lock_holder(lock) == os.getpid()
    codegen._release_lock(lock, token)
    assert not lock.exists()


def test_lock_of_a_live_process_holds(tmp_path):
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(30)"])
    try:
        lock = tmp_path / "nlp_k.lock"
        lock.write_text(codegen.lock_text(live.pid, "t"))
        assert codegen.lock_holder(lock) == live.pid
        assert codegen._take_lock(lock) is None
        # the same pid with another start time is another process: stale
        lock.write_text(f"{live.pid} 1 t\n")
        assert codegen.lock_holder(lock) is None
    finally:
        live.kill()
        live.wait()


def test_work_folders_of_killed_compilers_are_removed(tmp_path):
    """A compiler killed mid-way (SIGKILL, or SIGTERM: no handler runs) left its work
    folder (the generated C, 14-22 MB for the paper job) in the cache for good; the next
    compilation in that cache removes those of dead processes, and spares a live one's."""
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    key = "0" * 32
    left = tmp_path / f".nlp{key}.{dead.pid}.abcd1234"
    left.mkdir()
    (left / f"nlp_{key}.c").write_text("int x;\n")
    live = tmp_path / f".nlp{key}.{os.getpid()}.efgh5678"
    live.mkdir()
    old = tmp_path / f".nlp{key}.k2j3h4g5"  # an older version's name, without a pid: kept
    old.mkdir()
    work = codegen._work_dir(tmp_path, f".nlp{key}.")
    try:
        assert not left.exists()
        assert live.is_dir() and old.is_dir()
        assert work.name.startswith(f".nlp{key}.{os.getpid()}.")
    finally:
        shutil.rmtree(work)


def test_a_terminated_background_compiler_takes_the_c_compiler_along(tmp_path, monkeypatch):
    """SIGTERM to the background compiler ends the C compiler it runs and what that started
    (cc1 compiled on to its end), and releases the lock. The C compiler here is a script that
    starts a long child and waits for it."""
    import signal
    import time

    pidfile = tmp_path / "child.pid"
    fake = tmp_path / "fakecc"
    fake.write_text(f"#!/bin/sh\nsleep 300 &\necho $! > {pidfile}\nwait\n")
    fake.chmod(0o755)
    monkeypatch.setenv("CC", str(fake))
    monkeypatch.setenv("PYTHONPATH", str(ROOT))
    cache = tmp_path / "cache"
    x = ca.MX.sym("x", 2)
    oracle = codegen.nlp_oracle({"x": x, "p": ca.MX.sym("p", 0), "f": ca.sumsqr(x),
                                 "g": x[0] + x[1]})
    proc = codegen.compile_nlp_in_background(oracle, cache_dir=cache)
    assert proc is not None
    deadline = time.monotonic() + 120
    while not (pidfile.is_file() and pidfile.read_text().strip()):
        assert time.monotonic() < deadline and proc.poll() is None, "the compiler never ran"
        time.sleep(0.1)
    child = int(pidfile.read_text())
    assert codegen.process_start(child) is not None
    proc.send_signal(signal.SIGTERM)
    proc.wait(timeout=60)
    deadline = time.monotonic() + 10
    while codegen.process_start(child) is not None and time.monotonic() < deadline:
        time.sleep(0.1)
    alive = codegen.process_start(child) is not None
    if alive:
        os.kill(child, signal.SIGKILL)
    assert not alive, "the C compiler's child outlived the terminated background compiler"
    assert not list(cache.glob("nlp_*.lock"))
