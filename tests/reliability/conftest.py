"""Shared helpers of the fault tests: run the CLI in-process and read what it said."""

from __future__ import annotations

import time
from pathlib import Path

import pytest

from ocp.app.cli import main

ROOT = Path(__file__).resolve().parents[2]
JOB = ROOT / "configs" / "paper_6dof.yaml"
ROBOT = ROOT / "configs" / "robots" / "paper_6dof.yaml"


@pytest.fixture
def cli(capsys):
    """Run ``cycleopt ARGS`` in this process: (exit code, stderr lines, seconds)."""

    def run(*args):
        t0 = time.perf_counter()
        rc = main([str(a) for a in args])
        seconds = time.perf_counter() - t0
        err = capsys.readouterr().err
        return rc, [ln for ln in err.splitlines() if ln.strip()], seconds

    return run


@pytest.fixture
def read_only(monkeypatch):
    """``read_only(folder)``: every write under ``folder`` fails with EROFS, as on a read-only
    mount (the tests run as root, which chmod does not stop)."""
    import builtins
    import errno
    import io
    import os

    roots: list[str] = []

    def inside(path) -> bool:
        try:
            p = os.path.abspath(os.fspath(path))
        except TypeError:
            return False
        return any(p == r or p.startswith(r + os.sep) for r in roots)

    def deny(path):
        raise OSError(errno.EROFS, "Read-only file system", str(path))

    def guard(fn, *, write_mode=None, n_paths=1):
        def wrapped(*args, **kw):
            paths = args[:n_paths]
            if write_mode is not None:
                mode = args[1] if len(args) > 1 else kw.get("mode", "r")
                if isinstance(mode, str) and not any(c in mode for c in "wax+"):
                    return fn(*args, **kw)
                if isinstance(mode, int) and not mode & (os.O_WRONLY | os.O_RDWR | os.O_CREAT):
                    return fn(*args, **kw)
            for p in paths:
                if inside(p):
                    deny(p)
            return fn(*args, **kw)
        return wrapped

    monkeypatch.setattr(builtins, "open", guard(builtins.open, write_mode=True))
    monkeypatch.setattr(io, "open", guard(io.open, write_mode=True))
    monkeypatch.setattr(os, "open", guard(os.open, write_mode=True))
    for name, n in (("mkdir", 1), ("unlink", 1), ("remove", 1), ("rmdir", 1),
                    ("replace", 2), ("rename", 2)):
        monkeypatch.setattr(os, name, guard(getattr(os, name), n_paths=n))

    def add(folder):
        roots.append(os.path.abspath(folder))

    return add
