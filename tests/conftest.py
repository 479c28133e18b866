"""Shared fixtures: the repository root and the real sample data shipped with the package."""

from pathlib import Path

import pytest

REPO_ROOT = Path(__file__).resolve().parents[1]
SAMPLE_DATA = REPO_ROOT / "benchmark" / "sample_data"  # the configs' `sample_data` (benchmark/sample_data/README.md)


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def sample_data() -> Path:
    return SAMPLE_DATA
