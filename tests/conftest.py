from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ROBOT_FILES = sorted((ROOT / "configs" / "robots").glob("*.yaml"))


@pytest.fixture(scope="session")
def root() -> Path:
    return ROOT
