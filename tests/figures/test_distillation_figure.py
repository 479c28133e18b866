"""The distillation figure (Fig. 4b + frame selection) renders from fabricated tidy tables alone,
including a real data set without ground truth and a tables folder holding only metrics.csv."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest

import figures
from figures import distillation

SYNTH, REAL = "synthetic-mouse", "chickadee"
SEEDS = [0, 1]


def _metrics() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    base = {"ensemble member": 6.0, "EKS": 4.0, "distilled": 4.3, "distilled + triangulation": 4.1,
            "random selection": 5.0, "median pseudo-labels": 5.2, "ResNet-50": 7.0, "ResNet-50 + Anipose": 6.5}
    rows = []
    for dataset in (SYNTH, REAL):
        for method, err in base.items():
            if dataset == REAL and method in ("distilled + triangulation", "ResNet-50 + Anipose"):
                continue  # uncalibrated: no triangulation rows
            seeds = [0, 1, 2, 3] if method == "ensemble member" else SEEDS
            for seed in seeds:
                metrics = ["pixel_error"] if method != "EKS" else []
                if dataset == SYNTH:
                    metrics.append("video_pixel_error")
                for metric in metrics:
                    rows.append(dict(method=method, dataset=dataset, seed=seed, n_train=100, view="all",
                                     keypoint="all", metric=metric, value=err + rng.normal(0, 0.3),
                                     git_sha="abc", config_hash="h"))
                    rows.append(dict(method=method, dataset=dataset, seed=seed, n_train=100, view="top",
                                     keypoint="nose", metric=metric, value=err + 1.0, git_sha="abc",
                                     config_hash="h"))
    return pd.DataFrame(rows)


def _curve() -> pd.DataFrame:
    rows = []
    for dataset in (SYNTH, REAL):
        methods = ["distilled", "distilled + triangulation"] if dataset == SYNTH else ["distilled"]
        metrics = ["video_pixel_error", "pixel_error"] if dataset == SYNTH else ["pixel_error"]
        for method in methods:
            for n in (10, 50, 200):
                for seed in SEEDS:
                    for metric in metrics:
                        rows.append(dict(dataset=dataset, method=method, n_per_video=n, n_pseudo=4 * n,
                                         seed=seed, metric=metric, value=6.0 - np.log10(n) + 0.1 * seed))
    return pd.DataFrame(rows)


def _selection() -> pd.DataFrame:
    rng = np.random.default_rng(1)
    rows = []
    for dataset in (SYNTH, REAL):
        for selector, scale in (("EKS k-means", 1.0), ("random", 3.0), ("median k-means", 2.0)):
            for n in (10, 50):
                for session in ("s1", "s2"):
                    for k in range(n):
                        rows.append(dict(dataset=dataset, selector=selector, n_per_video=n, session=session,
                                         frame=int(rng.integers(0, 1000)), sigma2_max=rng.lognormal(1, 1),
                                         cluster=k, true_error=rng.lognormal(0, 1) * scale
                                         if dataset == SYNTH else np.nan))
    return pd.DataFrame(rows)


def _frames() -> pd.DataFrame:
    rng = np.random.default_rng(2)
    rows = []
    for dataset in (SYNTH, REAL):
        for session in ("s1", "s2"):
            sigma = rng.lognormal(1, 1.5, 500)
            for frame, s2 in enumerate(sigma):
                truth = dataset == SYNTH
                rows.append(dict(dataset=dataset, session=session, frame=frame, sigma2_max_eks=s2,
                                 sigma2_max_ensemble=s2 * 1.5,
                                 error_eks=np.sqrt(s2) * rng.lognormal(0, 0.3) if truth else np.nan,
                                 error_median=np.sqrt(s2) * 1.3 if truth else np.nan, kept=bool(s2 < 20)))
    return pd.DataFrame(rows)


def _write(tables_dir, only_metrics: bool = False):
    tables_dir.mkdir(parents=True, exist_ok=True)
    _metrics().to_csv(tables_dir / "metrics.csv", index=False)
    if not only_metrics:
        _curve().to_csv(tables_dir / "curve.csv", index=False)
        _selection().to_csv(tables_dir / "selection.csv", index=False)
        _frames().to_csv(tables_dir / "frames.csv", index=False)
    return tables_dir


def _assert_rendered(paths):
    names = {p.name for p in paths}
    assert {"distillation.png", "distillation.pdf"} <= names
    for path in paths:
        assert path.exists() and path.stat().st_size > 1000, path


@pytest.mark.parametrize("only_metrics", [False, True], ids=["all-tables", "metrics-only"])
def test_render(tmp_path, only_metrics):
    tables = _write(tmp_path / "tables" / "distillation", only_metrics)
    _assert_rendered(distillation.render(tables, tmp_path / "out"))


def test_render_without_video_ground_truth(tmp_path):
    tables = _write(tmp_path / "tables")
    metrics = pd.read_csv(tables / "metrics.csv")
    metrics[metrics["metric"] != "video_pixel_error"].to_csv(tables / "metrics.csv", index=False)
    _assert_rendered(distillation.render(tables, tmp_path / "out"))


def test_render_ablation_writes_summary(tmp_path):
    _write(tmp_path / "tables" / "distillation")
    paths = figures.render_ablation("distillation", tmp_path)
    assert paths and all(p.exists() for p in paths)
    summary = tmp_path / "figures" / "distillation_summary.md"
    assert summary in paths and "distilled" in summary.read_text()


def test_missing_metrics_raises(tmp_path):
    with pytest.raises(FileNotFoundError):
        distillation.render(tmp_path, tmp_path / "out")
