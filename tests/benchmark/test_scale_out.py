"""Scale-out that has run (issue 13): a smoke multirun through Hydra's submitit launcher (the SLURM code
path, on this machine) ends with the same finished runs as a serial multirun; Lightning DDP with two CPU
processes (gloo) gives one finished run.

Plain ``ddp`` (Lightning's subprocess launcher, the one that works with CUDA) re-runs the command line in
each extra rank: `train_network` hands those ranks its inputs through a job file, and the command, started
as such a rank, runs only that training. ``ddp_fork`` is tested too (-m slow: the same pipeline through
another launcher); ``ddp_spawn`` fails to start its workers under `bench`'s wrapped stderr ("bad value(s)
in fds_to_keep")."""

from __future__ import annotations

import importlib.util
import os
import subprocess
from pathlib import Path

import pytest

from tests.helpers.bench_process import bench_process

SMOKE = ["ablation=mvt", "ablation.methods=[svt]", "profile=smoke"]


def _bench_run(*args: str, timeout: int = 600) -> subprocess.CompletedProcess:
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    proc = bench_process(["run", *args], env=env, timeout=timeout)
    assert proc.returncode == 0, (proc.stdout[-2000:], proc.stderr[-3000:])
    return proc


def _finished(results_dir: Path) -> list[tuple[str, str]]:
    """(run name, config hash) of every finished run in the tracking store."""
    from benchmark.core.tracking import Tracker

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


@pytest.mark.parametrize("strategy", ["ddp", pytest.param("ddp_fork", marks=pytest.mark.slow)])
def test_ddp_two_cpu_processes_give_one_finished_run(tmp_path, strategy):
    import torch.distributed as dist

    if not dist.is_available() or not dist.is_gloo_available():
        pytest.skip("torch.distributed with gloo is not available here")
    proc = _bench_run(
        *SMOKE,
        "dataset=synth-mouse",  # 2 views: the smallest rig
        f"results_dir={tmp_path}",
        f"data_root={tmp_path / 'data'}",
        f"train.strategy={strategy}",
        "train.devices=2",
        "train.accelerator=cpu",
    )
    assert "Starting with 2 processes" in proc.stdout + proc.stderr
    assert len(_finished(tmp_path)) == 1
    run_dir = next((tmp_path / "networks").glob("*/svt/*/*/seed0-*"))
    assert {"best.ckpt", "last.ckpt", "metrics.csv"} <= {p.name for p in run_dir.iterdir()}
    assert not list((tmp_path / "networks").rglob("*ddp_job*"))  # the hand-off file is gone
    assert proc.stdout.count("[bench run] mvt: 1 trained") == 1  # the second rank ran no pipeline of its own
