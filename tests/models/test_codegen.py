"""models.codegen: compiled Functions equal the interpreted ones; the disk cache is hit."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import casadi as ca
import numpy as np
import pytest

from models import ModelError, codegen, load_robot

from ..conftest import ROOT

CODEGEN_REL = 1e-12  # compiled C vs CasADi's virtual machine, relative to max(1, |value|)

try:
    codegen.find_compiler()
    HAVE_CC = True
except ModelError:
    HAVE_CC = False
needs_cc = pytest.mark.skipif(not HAVE_CC, reason="no C compiler")


@pytest.fixture(scope="module")
def robot():
    return load_robot(ROOT / "configs" / "robots" / "paper_6dof.yaml")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("codegen")


def _close(a, b) -> bool:
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a.shape == b.shape and np.all(np.abs(a - b) <= CODEGEN_REL * np.maximum(1.0, np.abs(b)))


def _states(robot, count, seed):
    rng = np.random.default_rng(seed)
    q = robot.random_configurations(count, rng)
    qd = robot.limits.velocity * rng.uniform(-1, 1, (count, robot.n_dof))
    qdd = robot.limits.acceleration * rng.uniform(-1, 1, (count, robot.n_dof))
    return q, qd, qdd


@needs_cc
@pytest.mark.parametrize("key", ["tool_position", "inverse_dynamics"])
def test_compiled_equals_interpreted(robot, cache, key):
    f = robot.functions[key]
    fc = codegen.compile_function(f, cache_dir=cache)
    assert fc.name_in() == f.name_in() and fc.name_out() == f.name_out()
    q, qd, qdd = _states(robot, 20, seed=1)
    for k in range(q.shape[0]):
        args = (q[k], qd[k], qdd[k])[: f.n_in()]
        assert _close(fc(*args), f(*args)), f"{key}, state {k} (seed 1)"


@needs_cc
def test_several_inputs_and_outputs(cache):
    x, y = ca.SX.sym("x", 3), ca.SX.sym("y", 2, 2)
    f = ca.Function("multi", [x, y], [ca.sin(x) * y[0, 1], ca.mtimes(y, y.T), ca.sum1(x)],
                    ["x", "y"], ["a", "b", "c"])
    fc = codegen.compile_function(f, cache_dir=cache)
    rng = np.random.default_rng(2)
    xv, yv = rng.normal(size=3), rng.normal(size=(2, 2))
    for got, want in zip(fc(xv, yv), f(xv, yv)):
        assert _close(got, want)


@needs_cc
def test_mapped_function(robot, cache):
    n_batch = 50
    fm = robot.functions["inverse_dynamics"].map(n_batch)
    fc = codegen.compile_function(fm, cache_dir=cache)
    q, qd, qdd = _states(robot, n_batch, seed=3)
    got = np.array(fc(q.T, qd.T, qdd.T))
    assert got.shape == (robot.n_dof, n_batch)
    assert _close(got, np.array(fm(q.T, qd.T, qdd.T)))
    assert _close(got.T, robot.inverse_dynamics(q, qd, qdd))


@needs_cc
def test_second_call_hits_cache(robot, tmp_path):
    f = robot.functions["tool_position"]
    before = dict(codegen.STATS)
    codegen.compile_function(f, cache_dir=tmp_path)
    assert codegen.STATS["compilations"] == before["compilations"] + 1
    # the same Function again, and an equal one built afresh: no compiler run
    fresh = load_robot(ROOT / "configs" / "robots" / "paper_6dof.yaml").functions["tool_position"]
    for g in (f, fresh):
        fc = codegen.compile_function(g, cache_dir=tmp_path)
        assert _close(fc(np.ones(robot.n_dof)), f(np.ones(robot.n_dof)))
    assert codegen.STATS["compilations"] == before["compilations"] + 1
    assert codegen.STATS["cache_hits"] == before["cache_hits"] + 2
    # only finished files are left (no temporaries), the library, its source and its record
    names = sorted(p.name for p in tmp_path.iterdir())
    assert len(names) == 3 and names[0].endswith(".c") and names[1].endswith(".so") \
        and names[2] == names[1] + ".json", names


@needs_cc
def test_cache_is_shared_between_processes(robot, tmp_path):
    codegen.compile_function(robot.functions["tool_position"], cache_dir=tmp_path)
    script = (
        "from models import load_robot, codegen\n"
        "r = load_robot('configs/robots/paper_6dof.yaml')\n"
        "codegen.compile_function(r.functions['tool_position'])\n"
        "print(codegen.STATS['compilations'], codegen.STATS['cache_hits'])\n"
    )
    env = {**os.environ, "CYCLEOPT_CACHE": str(tmp_path)}
    out = subprocess.run([sys.executable, "-c", script], cwd=ROOT, env=env, capture_output=True,
                         text=True, check=True, timeout=120)
    assert out.stdout.split() == ["0", "1"], out.stdout + out.stderr


@needs_cc
def test_concurrent_compiles_are_safe(tmp_path):
    x = ca.SX.sym("x", 4)
    f = ca.Function("conc", [x], [ca.exp(x) * ca.cos(x)])
    with ThreadPoolExecutor(max_workers=2) as pool:
        fns = list(pool.map(lambda _: codegen.compile_function(f, cache_dir=tmp_path), range(2)))
    xv = np.linspace(-1, 1, 4)
    for fc in fns:
        assert _close(fc(xv), f(xv))
    assert sorted(p.suffix for p in tmp_path.iterdir()) == [".c", ".json", ".so"]


@needs_cc
def test_same_name_different_functions(tmp_path):
    x = ca.SX.sym("x")
    f, g = ca.Function("same", [x], [2 * x]), ca.Function("same", [x], [3 * x])
    fc, gc = (codegen.compile_function(h, cache_dir=tmp_path) for h in (f, g))
    assert float(fc(1.0)) == 2.0 and float(gc(1.0)) == 3.0


@needs_cc
def test_broken_cached_library_is_rebuilt(tmp_path):
    x = ca.SX.sym("x")
    f = ca.Function("broken", [x], [x + 2])
    (tmp_path / f"cg_{codegen.cache_key(f)}.so").write_bytes(b"not a shared library")
    before = codegen.STATS["compilations"]
    assert float(codegen.compile_function(f, cache_dir=tmp_path)(1.0)) == 3.0
    assert codegen.STATS["compilations"] == before + 1


def test_key_depends_on_flags_and_function():
    x = ca.SX.sym("x")
    f, g = ca.Function("f", [x], [2 * x]), ca.Function("f", [x], [3 * x])
    assert codegen.cache_key(f) == codegen.cache_key(ca.Function("f", [x], [2 * x]))
    assert codegen.cache_key(f) != codegen.cache_key(g)
    assert codegen.cache_key(f, ("-O2",)) != codegen.cache_key(f, ("-O1",))


def test_default_cache_dir_from_env(monkeypatch, tmp_path):
    monkeypatch.setenv("CYCLEOPT_CACHE", str(tmp_path / "c"))
    assert codegen.default_cache_dir() == tmp_path / "c"
    monkeypatch.delenv("CYCLEOPT_CACHE")
    assert codegen.default_cache_dir().parts[-3:] == (".cache", "cycleopt", "codegen")


def test_no_compiler(monkeypatch, tmp_path, caplog):
    monkeypatch.delenv("CC", raising=False)
    monkeypatch.setenv("PATH", str(tmp_path / "empty"))
    x = ca.SX.sym("x")
    f = ca.Function("nocc", [x], [x * x])
    with pytest.raises(ModelError, match="no C compiler"):
        codegen.compile_function(f, cache_dir=tmp_path)
    with caplog.at_level(logging.WARNING, logger="models.codegen"):
        assert codegen.compile_or_none(f, cache_dir=tmp_path) is None
    assert "no C compiler" in caplog.text
    monkeypatch.setenv("CC", "no-such-compiler-xyz")
    with pytest.raises(ModelError, match=r"\$CC"):
        codegen.compile_function(f, cache_dir=tmp_path)


@needs_cc
def test_compiler_failure_is_a_model_error(tmp_path):
    x = ca.SX.sym("x")
    f = ca.Function("badflag", [x], [x + 1])
    with pytest.raises(ModelError, match="compiling 'badflag' failed"):
        codegen.compile_function(f, cache_dir=tmp_path, flags=("-fno-such-flag-xyz",))
    assert list(tmp_path.iterdir()) == []  # nothing half-written left behind


@needs_cc
def test_buffered_function(robot, cache):
    n_batch = 50
    q, qd, qdd = _states(robot, n_batch, seed=4)
    ref = robot.inverse_dynamics(q, qd, qdd)
    f = robot.functions["inverse_dynamics"]
    single = codegen.BufferedFunction(codegen.compile_function(f, cache_dir=cache))
    for k in range(n_batch):
        assert _close(single(q[k], qd[k], qdd[k]), ref[k]), f"state {k} (seed 4)"
    mapped = codegen.BufferedFunction(codegen.compile_function(f.map(n_batch), cache_dir=cache))
    assert _close(mapped(q.T, qd.T, qdd.T), ref.T)
    energy = codegen.BufferedFunction(robot.functions["energy"])  # interpreted, two outputs
    t, p = energy(q[0], qd[0])
    assert _close([t[0], p[0]], robot.energy(q[0], qd[0]))
    with pytest.raises(ModelError, match=r"input 'q' has shape \(5,\)"):
        single(q[0][:5], qd[0], qdd[0])
    with pytest.raises(ModelError, match=r"has shape \(50, 6\), expected \(6, 50\)"):
        mapped(q, qd.T, qdd.T)


@pytest.mark.skipif(not Path("/proc/self/autogroup").is_file(),
                    reason="the kernel groups no sessions (no /proc/self/autogroup)")
def test_background_compiler_yields_to_the_job():
    """The background compiler runs in a session of its own; the kernel divides the processors
    between sessions' groups first, so its own nice value alone would not make it yield. Read
    back from the kernel: its group's nice is 19 and its own 10 more than it was."""
    # a process in the kernel's default group (never in a session of its own since boot, as
    # under some containers' init) reads the file as empty: "none" then stands for its nice
    code = ("import os; base = os.nice(0); from models.codegen import background_priority; "
            "background_priority(); print((open('/proc/self/autogroup').read().split() "
            "or ['none'])[-1], base, os.nice(0))")

    def run(**kw):
        proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                              timeout=120, cwd=ROOT, **kw)
        assert proc.returncode == 0, proc.stderr
        return proc.stdout.split()

    group_nice, base, final = run(start_new_session=True)
    assert group_nice == "19"
    assert int(final) == min(int(base) + 10, 19)
    # not a session's leader (run by hand, in this test's session): its group is left alone
    before = (Path("/proc/self/autogroup").read_text().split() or ["none"])[-1]
    group_nice, _, _ = run()
    assert group_nice == before
