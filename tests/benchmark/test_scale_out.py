"""Scale-out that has run (issue 13): a smoke multirun through Hydra's submitit launcher (the SLURM code
path, on this machine) ends with the same finished runs as a serial multirun; Lightning DDP with two CPU
processes (gloo) gives one finished run.

DDP runs as ``train.strategy=ddp_fork``: plain ``ddp`` re-executes the command line in each extra rank
(Lightning's script launcher), which `bench run` does not support yet (the re-executed command lacks the
verb, and a second rank would run the whole pipeline); ``ddp_spawn`` fails to start its workers under
`bench`'s wrapped stderr ("bad value(s) in fds_to_keep")."""

from __future__ import annotations

import importlib.util
import os
import subprocess
import sys
from pathlib import Path

import pytest

SMOKE = ["ablation=mvt", "ablation.methods=[svt]", "profile=smoke"]


def _bench_run(*args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = subprocess.run(
        [sys.executable, "-m", "benchmark.cli", "run", *args], capture_output=True, text=True, timeout=timeout, env=env
    )
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-3000:])
    return proc


def _finished(results_dir: Path) -> list[tuple[str, str]]:
    """(run name, config hash) of every finished run in the tracking store."""
    from benchmark.tracking import Tracker

    runs = Tracker(results_dir).finished_runs("mvt")
    return sorted((r.info.run_name, r.data.tags.get("config_hash", "")) for r in runs)


@pytest.mark.slow
@pytest.mark.skipif(
    importlib.util.find_spec("hydra_plugins.hydra_submitit_launcher") is None,
    reason="hydra-submitit-launcher not installed (pip install '.[slurm]')",
)
def test_submitit_multirun_finishes_the_same_runs_as_a_serial_one(tmp_path):
    data = f"data_root={tmp_path / 'data'}"  # one smoke dataset folder for both (made by the serial run)
    sweep = ["--multirun", *SMOKE, data, "seeds=[0],[1]"]
    _bench_run(*sweep, f"results_dir={tmp_path / 'serial'}")
    _bench_run(
        *sweep,
        f"results_dir={tmp_path / 'submitit'}",
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        "hydra.launcher.cpus_per_task=1",
    )
    serial = _finished(tmp_path / "serial")
    assert len(serial) == 2
    assert _finished(tmp_path / "submitit") == serial


def test_ddp_two_cpu_processes_give_one_finished_run(tmp_path):
    import torch.distributed as dist

    if not dist.is_available() or not dist.is_gloo_available():
        pytest.skip("torch.distributed with gloo is not available here")
    _bench_run(
        *SMOKE,
        f"results_dir={tmp_path}",
        "train.strategy=ddp_fork",
        "train.devices=2",
        "train.accelerator=cpu",
    )
    assert len(_finished(tmp_path)) == 1
