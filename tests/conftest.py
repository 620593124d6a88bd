"""Shared fixtures; ``pytest --update-golden`` regenerates the golden files."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

# the tests' runs share a cache of their own (usdhair.cache), never the user's, removed at the end
_CACHE = tempfile.mkdtemp(prefix="usdhair-test-cache-")
os.environ["USDHAIR_CACHE"] = _CACHE

ROOT = Path(__file__).resolve().parent.parent
SAMPLES = ROOT / "samples"
SHARED_DATA = ROOT.parent / "shared" / "data"
GOLDEN = Path(__file__).resolve().parent / "golden"


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption("--update-golden", action="store_true", default=False,
                     help="rewrite tests/golden/* from the current output instead of comparing")


@pytest.fixture
def update_golden(request: pytest.FixtureRequest) -> bool:
    return bool(request.config.getoption("--update-golden"))


@pytest.fixture(scope="session")
def samples_dir() -> Path:
    return SAMPLES


@pytest.fixture(scope="session")
def shared_data() -> Path:
    if not SHARED_DATA.is_dir():
        pytest.skip(f"{SHARED_DATA} is not present (the real meshes live beside the repository)")
    return SHARED_DATA


def pytest_sessionfinish(session: pytest.Session, exitstatus: int) -> None:
    shutil.rmtree(_CACHE, ignore_errors=True)
