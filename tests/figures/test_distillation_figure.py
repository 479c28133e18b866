"""The distillation figure (Fig. 4b + frame selection) from fabricated tidy tables alone: every panel
plots the table values (bar heights, dots, curves, reference lines, scatter points, read back from
the matplotlib Axes), including a real data set without ground truth and a tables folder holding only
metrics.csv."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PathCollection

import figures
from figures import distillation

SYNTH, REAL = "synthetic-mouse", "chickadee"
SEEDS = [0, 1]


def _metrics() -> pd.DataFrame:
    rng = np.random.default_rng(0)
    base = {
        "ensemble member": 6.0,
        "EKS": 4.0,
        "distilled": 4.3,
        "distilled + triangulation": 4.1,
        "random selection": 5.0,
        "median pseudo-labels": 5.2,
        "ResNet-50": 7.0,
        "ResNet-50 + Anipose": 6.5,
    }
    rows = []
    for dataset in (SYNTH, REAL):
        for method, err in reversed(base.items()):  # not the figure's order: it must sort them
            if dataset == REAL and method in ("distilled + triangulation", "ResNet-50 + Anipose"):
                continue  # uncalibrated: no triangulation rows
            seeds = [0, 1, 2, 3] if method == "ensemble member" else SEEDS
            for seed in seeds:
                metrics = ["pixel_error"] if method != "EKS" else []
                if dataset == SYNTH:
                    metrics.append("video_pixel_error")
                for metric in metrics:
                    rows.append(
                        dict(
                            method=method,
                            dataset=dataset,
                            seed=seed,
                            n_train=100,
                            view="all",
                            keypoint="all",
                            metric=metric,
                            value=err + rng.normal(0, 0.3),
                            git_sha="abc",
                            config_hash="h",
                        )
                    )
                    rows.append(
                        dict(
                            method=method,
                            dataset=dataset,
                            seed=seed,
                            n_train=100,
                            view="top",
                            keypoint="nose",
                            metric=metric,
                            value=err + 1.0,
                            git_sha="abc",
                            config_hash="h",
                        )
                    )
    return pd.DataFrame(rows)


def _curve() -> pd.DataFrame:
    rows = []
    for dataset in (SYNTH, REAL):
        methods = ["distilled", "distilled + triangulation"] if dataset == SYNTH else ["distilled"]
        metrics = ["video_pixel_error", "pixel_error"] if dataset == SYNTH else ["pixel_error"]
        for offset, method in enumerate(methods):
            for n in (10, 50, 200):
                for seed in SEEDS:
                    for m, metric in enumerate(metrics):
                        rows.append(
                            dict(
                                dataset=dataset,
                                method=method,
                                n_per_video=n,
                                n_pseudo=4 * n,
                                seed=seed,
                                metric=metric,
                                value=6.0 - np.log10(n) + 0.1 * seed - 0.3 * offset + 0.7 * m,
                            )
                        )
    return pd.DataFrame(rows)


def _selection() -> pd.DataFrame:
    rng = np.random.default_rng(1)
    rows = []
    for dataset in (SYNTH, REAL):
        for selector, scale in (("EKS k-means", 1.0), ("random", 3.0), ("median k-means", 2.0)):
            for n in (10, 50):
                for session in ("s1", "s2"):
                    for k in range(n):
                        rows.append(
                            dict(
                                dataset=dataset,
                                selector=selector,
                                n_per_video=n,
                                session=session,
                                frame=int(rng.integers(0, 1000)),
                                sigma2_max=rng.lognormal(1, 1),
                                cluster=k,
                                true_error=rng.lognormal(0, 1) * scale if dataset == SYNTH else np.nan,
                            )
                        )
    return pd.DataFrame(rows)


def _frames() -> pd.DataFrame:
    rng = np.random.default_rng(2)
    rows = []
    for dataset in (SYNTH, REAL):
        for session in ("s1", "s2"):
            sigma = rng.lognormal(1, 1.5, 500)
            for frame, s2 in enumerate(sigma):
                truth = dataset == SYNTH
                rows.append(
                    dict(
                        dataset=dataset,
                        session=session,
                        frame=frame,
                        sigma2_max_eks=s2,
                        sigma2_max_ensemble=s2 * 1.5,
                        error_eks=np.sqrt(s2) * rng.lognormal(0, 0.3) if truth else np.nan,
                        error_median=np.sqrt(s2) * 1.3 if truth else np.nan,
                        kept=bool(s2 < 20),
                    )
                )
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


# --- the plotted data ---------------------------------------------------------------------------------


def _panel(fig, prefix: str):
    """The one Axes whose title starts with ``prefix`` (e.g. ``"(a) chickadee"``)."""
    (ax,) = [ax for ax in fig.axes if ax.get_title().startswith(prefix)]
    return ax


def _titles(fig) -> set[str]:
    return {ax.get_title().split(":")[0] for ax in fig.axes if ax.get_title()}


def _overall(metrics: pd.DataFrame, dataset: str, metric: str) -> pd.core.groupby.SeriesGroupBy:
    """The per-seed errors over all views and keypoints, grouped by method (the bars' source)."""
    rows = metrics[
        (metrics["dataset"] == dataset)
        & (metrics["metric"] == metric)
        & (metrics["view"] == "all")
        & (metrics["keypoint"] == "all")
    ]
    return rows.groupby("method")["value"]


def _dots(ax) -> np.ndarray:
    """y of every point of the Axes' scatter/strip collections."""
    return np.concatenate([np.asarray(c.get_offsets())[:, 1] for c in ax.collections if isinstance(c, PathCollection)])


@pytest.fixture
def plotted(tmp_path):
    tables = _write(tmp_path / "tables" / "distillation")
    fig = distillation.plot(tables)
    yield fig, {name: pd.read_csv(tables / f"{name}.csv") for name in ("metrics", "curve", "selection", "frames")}
    plt.close(fig)


def test_panels_per_dataset(plotted):
    fig, _ = plotted
    assert _titles(fig) == {
        "(a) synthetic-mouse",
        "(b) synthetic-mouse",
        "(c) synthetic-mouse",
        "(d) synthetic-mouse",
        "(e) synthetic-mouse",
        "(a) chickadee",
        "(c) chickadee",
    }  # no ground truth: no (b), (d), (e)
    assert "video frames" in _panel(fig, "(a) synthetic-mouse").get_title()
    assert "labeled test frames" in _panel(fig, "(a) chickadee").get_title()  # falls back to the test frames


@pytest.mark.parametrize(
    "panel, dataset, metric",
    [
        ("(a) synthetic-mouse", SYNTH, "video_pixel_error"),
        ("(b) synthetic-mouse", SYNTH, "pixel_error"),
        ("(a) chickadee", REAL, "pixel_error"),
    ],
)
def test_bars_dots_and_error_bars_are_the_overall_errors(plotted, panel, dataset, metric):
    fig, tables = plotted
    ax = _panel(fig, panel)
    errors = _overall(tables["metrics"], dataset, metric)
    order = [m for m in distillation.METHODS if m in errors.groups]  # canonical order, present methods only
    assert [t.get_text() for t in ax.get_xticklabels()] == order
    bars = sorted(ax.patches, key=lambda p: p.get_x())
    np.testing.assert_allclose([b.get_height() for b in bars], errors.mean()[order].to_numpy())
    np.testing.assert_allclose(np.sort(_dots(ax)), np.sort(np.concatenate([errors.get_group(m) for m in order])))
    low, high = (line.get_ydata() for line in ax.lines if line.get_marker() == "_")  # error bar caps
    np.testing.assert_allclose((high - low) / 2, errors.std()[order].fillna(0).to_numpy())


@pytest.mark.parametrize(
    "dataset, metric, refs",
    [(SYNTH, "video_pixel_error", ("ensemble member", "EKS")), (REAL, "pixel_error", ("ensemble member",))],
)
def test_curve_is_the_mean_over_seeds_with_the_reference_means(plotted, dataset, metric, refs):
    fig, tables = plotted
    ax = _panel(fig, f"(c) {dataset}")
    curve = tables["curve"]
    curve = curve[(curve["dataset"] == dataset) & (curve["metric"] == metric)]
    lines = {line.get_label(): line for line in ax.lines}
    for method, part in curve.groupby("method"):
        stats = part.groupby("n_per_video")["value"].mean()
        np.testing.assert_array_equal(lines[method].get_xdata(), stats.index.to_numpy())
        np.testing.assert_allclose(lines[method].get_ydata(), stats.to_numpy())
    errors = _overall(tables["metrics"], dataset, metric).mean()
    assert {label for label in lines if label.endswith("(mean)")} == {f"{m} (mean)" for m in refs}
    for method in refs:  # horizontal reference lines at the mean error of the members and of EKS
        np.testing.assert_allclose(lines[f"{method} (mean)"].get_ydata(), errors[method])


def test_one_n_per_video_draws_no_curve_panel(tmp_path):
    """A run with a single N_v (``ablation.curve=[]``) has one point per method: panel (c) is left out."""
    tables = _write(tmp_path / "tables" / "distillation")
    curve = pd.read_csv(tables / "curve.csv")
    curve[curve["n_per_video"] == 50].to_csv(tables / "curve.csv", index=False)
    fig = distillation.plot(tables)
    try:
        titles = _titles(fig)
        assert not any(t.startswith("(c)") for t in titles)
        assert {"(a) synthetic-mouse", "(b) synthetic-mouse", "(d) synthetic-mouse"} <= titles
    finally:
        plt.close(fig)


def test_selection_means_are_marked_per_selector_and_n_per_video(plotted):
    fig, tables = plotted
    ax = _panel(fig, f"(d) {SYNTH}")
    selection = tables["selection"][tables["selection"]["dataset"] == SYNTH]
    means = selection.groupby(["selector", "n_per_video"])["true_error"].mean()
    levels = sorted(selection["n_per_video"].unique())
    expected = sorted(
        (i + (j - (len(levels) - 1) / 2) * 0.8 / len(levels), means[(selector, level)])
        for i, selector in enumerate(distillation.SELECTORS)
        for j, level in enumerate(levels)
    )
    marked = sorted((line.get_xdata()[0], line.get_ydata()[0]) for line in ax.lines if line.get_marker() == "D")
    np.testing.assert_allclose(marked, expected)
    assert [t.get_text() for t in ax.get_xticklabels()] == distillation.SELECTORS
    np.testing.assert_allclose(np.sort(_dots(ax)), np.sort(selection["true_error"].to_numpy()))


def test_quality_filter_scatter_splits_kept_and_filtered_frames(plotted):
    fig, tables = plotted
    ax = _panel(fig, f"(e) {SYNTH}")
    frames = tables["frames"][tables["frames"]["dataset"] == SYNTH]
    kept, dropped = (c for c in ax.collections if isinstance(c, PathCollection))
    for collection, part in ((kept, frames[frames["kept"]]), (dropped, frames[~frames["kept"]])):
        points = np.asarray(collection.get_offsets())
        expected = part[["sigma2_max_eks", "error_eks"]].to_numpy()
        np.testing.assert_allclose(points[np.argsort(points[:, 0])], expected[np.argsort(expected[:, 0])])
    assert 0 < len(dropped.get_offsets()) < len(kept.get_offsets())
    assert ax.get_xscale() == "log"


def test_metrics_only_and_no_video_ground_truth_keep_the_bars(tmp_path):
    tables = _write(tmp_path / "metrics-only", only_metrics=True)
    fig = distillation.plot(tables)
    assert _titles(fig) == {"(a) synthetic-mouse", "(b) synthetic-mouse", "(a) chickadee"}
    plt.close(fig)
    tables = _write(tmp_path / "no-video")
    metrics = pd.read_csv(tables / "metrics.csv")
    metrics = metrics[metrics["metric"] != "video_pixel_error"]
    metrics.to_csv(tables / "metrics.csv", index=False)
    fig = distillation.plot(tables)
    ax = _panel(fig, "(a) synthetic-mouse")
    assert "labeled test frames" in ax.get_title() and "(b) synthetic-mouse" not in _titles(fig)
    errors = _overall(metrics, SYNTH, "pixel_error")
    order = [m for m in distillation.METHODS if m in errors.groups]
    bars = sorted(ax.patches, key=lambda p: p.get_x())
    np.testing.assert_allclose([b.get_height() for b in bars], errors.mean()[order].to_numpy())
    plt.close(fig)
