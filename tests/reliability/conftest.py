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
