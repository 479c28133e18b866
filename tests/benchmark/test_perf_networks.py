"""`bench perf`'s network timings build the profile's model without any weights file: profile=cpu names
`bench pretrain`'s file, which a timing run must neither need nor build."""

from __future__ import annotations

import math
import os

from benchmark.perf.networks import benchmark_networks, profile_settings


def test_cpu_profile_timing_backbone_is_random_init():
    backbone, train = profile_settings("cpu")
    assert backbone["pretrained"] is False and backbone["weights"] is None
    assert backbone["kwargs"] == {"embed_dim": 128, "depth": 4, "num_heads": 4, "patch_size": 8}  # the profile's ViT
    assert train["batch_size"] == 8


def test_cpu_size_step_times_without_a_pretrained_file(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no results/pretrained here: nothing to load
    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1}, raising=False)  # 2 cores, 1 thread: 1 worker
    rows = benchmark_networks(sizes=["cpu"], methods=["mvt_pp"], batch=2, steps=1, warmup=0, threads=1, rounds=1)
    works = [r["work"] for r in rows]
    assert works == [
        "bare backbone, joint tokens",
        "bare backbone, split views",
        "mvt_pp training step",
        "mvt_pp training step, loading in the main process",
    ]
    for row in rows[2:]:
        assert row["seconds_per_step"] > 0 and math.isfinite(row["ratio"]) and row["fps"] > 0
        assert math.isclose(row["ratio"], row["seconds_per_step"] / rows[0]["seconds_per_step"], rel_tol=1e-9)
    assert not (tmp_path / "results").exists()
