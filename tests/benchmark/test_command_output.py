"""What a long command prints: each training's step with this training's and the whole command's ETA, and none
of the dependencies' noise (issue 34)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from benchmark.core.progress import CommandProgress, format_duration, step_hook
from tests.helpers.bench_process import bench_process

REPO_ROOT = Path(__file__).resolve().parents[2]


@pytest.mark.parametrize(("seconds", "text"), [(0.4, "0 s"), (45, "45 s"), (540, "9 min"), (7500, "2 h 05 min")])
def test_durations_read_as_seconds_minutes_or_hours(seconds, text):
    assert format_duration(seconds) == text


def test_the_command_eta_counts_the_runs_after_this_one_at_the_pace_of_finished_trainings():
    lines: list[str] = []
    progress = CommandProgress("[bench run]", 3, write=lines.append)
    with progress.run(1, "mvt seed 0"):
        step_hook()(100, 1000, 60.0)  # 0.6 s a step: 540 s left here, the two runs after at 600 s each
        step_hook()(1000, 1000, 600.0)
    with progress.run(2, "mvt seed 1"):
        step_hook()(500, 1000, 200.0)  # this one is faster (0.4 s/step); the next is counted at the finished 600 s
    with progress.run(3, "svt seed 0"):
        step_hook()(250, 1000, 100.0)
    assert lines == [
        "[bench run] mvt seed 0: step 100/1000, 0.60 s/step; this training ~9 min more, "
        "the command at most ~29 min (2 runs after this one)",
        "[bench run] mvt seed 0: step 1000/1000, 0.60 s/step; this training ~0 s more, "
        "the command at most ~20 min (2 runs after this one)",
        "[bench run] mvt seed 1: step 500/1000, 0.40 s/step; this training ~3 min more, "
        "the command at most ~13 min (1 run after this one)",
        "[bench run] svt seed 0: step 250/1000, 0.40 s/step; this training ~5 min more",
    ]
    assert progress.trained == [600.0]


def test_a_training_outside_a_command_reports_its_own_eta(capsys):
    step_hook()(10, 40, 5.0)
    assert capsys.readouterr().out == "[bench] training: step 10/40, 0.50 s/step; this training ~15 s more\n"


def test_bench_train_prints_its_steps_and_no_dependency_noise(tmp_path):
    """A real `bench train` in its own process (the noise filters act at the door, `benchmark.commands.cli.main`)."""
    args = ["profile=smoke", "method=svt", "dataset=synth-mouse", "predict.videos=false", "seeds=[0,1]"]
    args += [f"results_dir={tmp_path / 'results'}", f"data_root={tmp_path / 'data'}"]
    env = {**os.environ, "PYTHONWARNINGS": "default"}
    done = bench_process(["train", *args], env=env, cwd=REPO_ROOT)
    out = done.stdout + done.stderr
    assert done.returncode == 0, out[-3000:]
    steps = [line for line in out.splitlines() if line.startswith("[bench train] svt seed ") and ": step " in line]
    first = [line for line in steps if line.startswith("[bench train] svt seed 0: step ")]
    assert first and all("(1 run after this one)" in line for line in first)
    assert any(line.startswith("[bench train] svt seed 1: step ") for line in steps)
    noises = ("GPU available", "TPU available", "weights_only", "alembic", "INFO mlflow", "exists and is not empty")
    for noise in noises:
        assert noise not in out, noise
