import os
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

# The tests build hundreds of NLP structures: by default (solver.codegen auto) each would start a
# background C compilation. They run interpreted; tests/problem/test_ocp.py tests the compiled and
# auto routes explicitly, each with its own cache folder.
os.environ.setdefault("CYCLEOPT_CODEGEN", "off")
_ROBOT_YAMLS = sorted((ROOT / "configs" / "robots").glob("*.yaml"))
# robot files in the paper's form (tests read their joints directly) and those naming a URDF
# (tests/models/test_urdf.py compares them with Pinocchio's URDF parser)
URDF_ROBOT_FILES = [p for p in _ROBOT_YAMLS if "\nurdf:" in "\n" + p.read_text()]
ROBOT_FILES = [p for p in _ROBOT_YAMLS if p not in URDF_ROBOT_FILES]


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT
