import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# The tests build hundreds of NLP structures: by default (solver.codegen auto) each would start a
# background C compilation. They run interpreted; tests/problem/test_ocp.py tests the compiled and
# auto routes explicitly, each with its own cache folder.
os.environ.setdefault("CYCLEOPT_CODEGEN", "off")
ROBOT_FILES = sorted((ROOT / "configs" / "robots").glob("*.yaml"))


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT
