"""Shared fixtures: the repository root and the real sample data shipped with the package; under
pytest-xdist, each worker's thread pools sized to its share of the cores."""

import os
from pathlib import Path

import pytest


def _share_the_cores() -> None:
    """Give each xdist worker (and the `bench` processes it starts, which inherit the environment) its
    share of the cores: torch's OpenMP pool and XLA's CPU pool otherwise start one thread per core in
    every worker, and the workers' spinning threads then contend for the same cores."""
    workers = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "0"))
    if workers < 2:
        return
    threads = str(max(1, (os.cpu_count() or 1) // workers))
    for name in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(name, threads)
    if "XLA_FLAGS" not in os.environ and threads == "1":
        os.environ["XLA_FLAGS"] = "--xla_cpu_multi_thread_eigen=false intra_op_parallelism_threads=1"


_share_the_cores()  # before any test module imports torch or JAX

REPO_ROOT = Path(__file__).resolve().parents[1]
SAMPLE_DATA = REPO_ROOT / "benchmark" / "sample_data"  # the configs' `sample_data` (benchmark/sample_data/README.md)


@pytest.fixture(scope="session")
def repo_root() -> Path:
    return REPO_ROOT


@pytest.fixture(scope="session")
def sample_data() -> Path:
    return SAMPLE_DATA
