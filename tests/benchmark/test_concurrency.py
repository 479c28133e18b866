"""A results folder shared by several processes: concurrent `bench run`s, a new store created by two at
once, runs left RUNNING by a dead process, and orphans of a killed dataset generation."""

from __future__ import annotations

import os
import subprocess
import sys

from benchmark.core.tracking import Tracker


def test_two_concurrent_runs_of_one_ablation_leave_one_set_of_finished_runs(tmp_path):
    env = {**os.environ, "PYTHONWARNINGS": "ignore"}
    # two methods on the 2-view rig: enough runs to race for, the smallest work
    methods = ["ablation=mvt", "ablation.methods=[svt,mvt]", "dataset=synth-mouse"]
    cmd = [sys.executable, "-m", "benchmark.commands.cli", "run", *methods, "profile=smoke", f"results_dir={tmp_path}"]
    procs = [
        subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env) for _ in range(2)
    ]
    outs = [p.communicate(timeout=600) for p in procs]
    for proc, (_, err) in zip(procs, outs):
        assert proc.returncode == 0, err[-3000:]
    tracker = Tracker(tmp_path)
    experiments = [e.experiment_id for e in tracker.client.search_experiments()]
    runs = tracker.client.search_runs(experiments, max_results=1000)
    assert {r.info.status for r in runs} == {"FINISHED"}  # nothing FAILED or left RUNNING
    keys = [r.data.tags["config_hash"] for r in runs]
    assert len(keys) == len(set(keys)) == 2  # one run per method (smoke: one seed), none trained twice
    assert (tmp_path / "tables" / "mvt" / "metrics.csv").is_file()


def test_runs_of_a_dead_process_are_marked_killed(tmp_path):
    tracker = Tracker(tmp_path)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True, text=True)
    experiment = tracker.experiment_id("x")
    for pid in (int(dead.stdout), os.getpid()):  # a gone process, and this live one
        run = tracker.client.create_run(experiment, tags={"host": os.uname().nodename, "pid": str(pid)})
        if pid == os.getpid():
            alive = run.info.run_id
    again = Tracker(tmp_path)
    assert again.killed == 1
    statuses = {r.info.run_id: r.info.status for r in again.client.search_runs([experiment])}
    assert statuses[alive] == "RUNNING" and sorted(statuses.values()) == ["KILLED", "RUNNING"]


def test_orphans_of_a_killed_generation_are_removed(tmp_path, capsys):
    from benchmark.network_run.shared import dataset_lock

    root = tmp_path / "synth-fly"
    orphan = tmp_path / ".synth-fly.tmp-0123abcd"
    (orphan / "labeled-data").mkdir(parents=True)
    other = tmp_path / ".synth-mouse.tmp-0123abcd"
    other.mkdir()
    with dataset_lock(root):
        pass
    assert not orphan.exists() and other.exists()  # only this dataset's orphans
    assert "interrupted dataset generation" in capsys.readouterr().out
