"""Every ablation figure but distillation (its own file) from fabricated tidy tables: the plotted data,
read back from the matplotlib Axes (line x/y, bar heights and widths, scatter offsets), equal the
table values the figure is documented to show; `render` writes the PNG and PDF."""

from __future__ import annotations

import importlib

import matplotlib

matplotlib.use("Agg")

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest
from matplotlib.collections import PathCollection

DATASETS = ("synth-fly", "chickadee")
SEEDS = (0, 1)
THRESHOLDS = (0.0, 2.0, 5.0)


def _curves(methods, seeds=SEEDS) -> pd.DataFrame:
    """e.s.d. curves with values that differ per method, dataset, seed and threshold."""
    rows = []
    for d, dataset in enumerate(DATASETS):
        for m, method in enumerate(methods):
            for seed in seeds:
                for t, threshold in enumerate(THRESHOLDS):
                    rows.append(
                        dict(
                            method=method,
                            dataset=dataset,
                            seed=seed,
                            n_train=100,
                            esd_threshold=threshold,
                            mean_error=3.0 + m + 2.0 * t + 0.3 * seed + 0.5 * d,
                            fraction_kept=(1.0 - 0.25 * t) * (1.0 + 0.02 * m) - 0.01 * seed,
                        )
                    )
    return pd.DataFrame(rows)


def _metrics(methods, n_trains=(100,), metric="pixel_error") -> pd.DataFrame:
    """Overall (view=all, keypoint=all) rows plus per-keypoint rows the figures must leave out."""
    rows = []
    for d, dataset in enumerate(DATASETS):
        for m, method in enumerate(methods):
            for n, n_train in enumerate(n_trains):
                for seed in SEEDS:
                    value = 4.0 + m - 0.5 * n + 0.2 * seed + d
                    for view, keypoint, v in (
                        ("all", "all", value),
                        ("top", "nose", value + 5.0),
                        ("all", "nose", value + 7.0),
                    ):
                        rows.append(
                            dict(
                                method=method,
                                dataset=dataset,
                                seed=seed,
                                n_train=n_train,
                                view=view,
                                keypoint=keypoint,
                                metric=metric,
                                value=v,
                                git_sha="abc",
                                config_hash="h",
                            )
                        )
    return pd.DataFrame(rows)


def _overall(metrics: pd.DataFrame, dataset: str) -> pd.DataFrame:
    return metrics[
        (metrics["dataset"] == dataset)
        & (metrics["metric"] == "pixel_error")
        & (metrics["view"] == "all")
        & (metrics["keypoint"] == "all")
    ]


def _write(tmp_path, **tables) -> object:
    for name, table in tables.items():
        table.to_csv(tmp_path / f"{name}.csv", index=False)
    return tmp_path


@pytest.fixture
def plot(tmp_path):
    """``plot(name, **tables)``: write the tables, plot figure ``name``, close it after the test."""
    figures = []

    def make(name, **tables):
        fig = importlib.import_module(f"figures.{name}").plot(_write(tmp_path, **tables))
        figures.append(fig)
        return fig

    yield make
    for fig in figures:
        plt.close(fig)


def _lines(ax) -> dict:
    return {line.get_label(): line for line in ax.lines}


def _bar_heights(ax) -> list[float]:
    return [p.get_height() for p in sorted(ax.patches, key=lambda p: p.get_x())]


def _assert_esd_curves(ax, curves: pd.DataFrame) -> None:
    """One line per method: x the thresholds, y the mean error over seeds."""
    lines = _lines(ax)
    for method, part in curves.groupby("method"):
        stats = part.groupby("esd_threshold")["mean_error"].mean()
        np.testing.assert_allclose(lines[method].get_xdata(), stats.index.to_numpy())
        np.testing.assert_allclose(lines[method].get_ydata(), stats.to_numpy())


def _assert_bars(ax, errors: pd.DataFrame, order: list[str]) -> None:
    """`bar_panel`: bar = mean over seeds per method in ``order``, one dot per seed."""
    assert [t.get_text() for t in ax.get_xticklabels()] == order
    np.testing.assert_allclose(_bar_heights(ax), errors.groupby("method")["value"].mean()[order].to_numpy())
    dots = np.concatenate([np.asarray(c.get_offsets())[:, 1] for c in ax.collections if isinstance(c, PathCollection)])
    np.testing.assert_allclose(np.sort(dots), np.sort(errors["value"].to_numpy()))


@pytest.mark.parametrize(
    "name, title", [("mvt", "Multi-view transformer ablation"), ("aug3d", "3D augmentation vs per-view augmentation")]
)
def test_mvt_and_aug3d_plot_the_curves_and_the_fraction_kept(plot, name, title):
    curves = _curves(["svt", "mvt", "mvt_pp"])
    fig = plot(name, curves=curves)
    assert fig._suptitle.get_text() == title
    assert len(fig.axes) == 2 * len(DATASETS)
    for dataset in DATASETS:
        (top,) = [ax for ax in fig.axes if ax.get_title() == dataset]
        part = curves[curves["dataset"] == dataset]
        _assert_esd_curves(top, part)
        (kept,) = [
            ax
            for ax in fig.axes
            if ax.get_ylabel() == "fraction kept"
            and ax.get_subplotspec().colspan.start == top.get_subplotspec().colspan.start
        ]
        expected = part.groupby("esd_threshold")["fraction_kept"].mean()  # mean over methods and seeds
        np.testing.assert_allclose(_bar_heights(kept), expected.to_numpy())
        assert [t.get_text() for t in kept.get_xticklabels()] == [str(t) for t in expected.index]


def test_backbones_bars_and_curves_per_dataset(plot):
    order = ["vit_b_dino", "vit_s_dino", "resnet50"]
    metrics, curves = _metrics(order), _curves(order)
    fig = plot("backbones", metrics=metrics, curves=curves)
    for dataset in DATASETS:
        (bars,) = [ax for ax in fig.axes if ax.get_title() == dataset]
        _assert_bars(bars, _overall(metrics, dataset), order)
        col = bars.get_subplotspec().colspan.start
        (below,) = [ax for ax in fig.axes if ax is not bars and ax.get_subplotspec().colspan.start == col]
        _assert_esd_curves(below, curves[curves["dataset"] == dataset])


def test_data_scaling_lines_are_the_mean_over_seeds_per_n_train(plot):
    order = ["svt", "mvt", "mvt_pp"]
    metrics = _metrics(order, n_trains=(50, 100, 200))
    fig = plot("data_scaling", metrics=metrics)
    for dataset in DATASETS:
        (ax,) = [ax for ax in fig.axes if ax.get_title() == dataset]
        errors = _overall(metrics, dataset)
        for method, line in zip(order, ax.lines):  # seaborn draws one line per hue level, in hue order
            stats = errors[errors["method"] == method].groupby("n_train")["value"].mean()
            np.testing.assert_allclose(line.get_xdata(), stats.index.to_numpy())
            np.testing.assert_allclose(line.get_ydata(), stats.to_numpy())
        assert [t.get_text() for t in ax.get_legend().get_texts()] == order


def test_data_scaling_shows_the_mean_pose_floor_and_the_ratio_and_puts_all_past_the_largest_count(plot):
    """With the mean pose and the ratio in the tables: a dashed floor line (the mean over methods and seeds per
    size), a second panel of error / mean pose with the 0.5 line, and n_train=all one log step past 200."""
    order = ["svt", "mvt"]
    sizes = (50, 200, "all")
    metrics = pd.concat(
        [
            _metrics(order, n_trains=sizes),
            _metrics(order, n_trains=sizes, metric="mean_pose_error").assign(value=lambda t: 10.0 + t["value"]),
            _metrics(order, n_trains=sizes, metric="pose_ratio").assign(value=lambda t: t["value"] / 20.0),
        ]
    )
    fig = plot("data_scaling", metrics=metrics)
    for dataset in DATASETS:
        (left,) = [ax for ax in fig.axes if ax.get_title() == dataset]
        (right,) = [ax for ax in fig.axes if ax.get_title() == f"{dataset}: error / mean pose"]
        rows = metrics[(metrics["dataset"] == dataset) & (metrics["view"] == "all") & (metrics["keypoint"] == "all")]
        position = {50: 50.0, 200: 200.0, "all": 400.0}
        floor = rows[rows["metric"] == "mean_pose_error"].groupby("n_train", sort=False)["value"].mean()
        (dashed,) = [line for line in left.lines if line.get_label() == "mean pose (training labels)"]
        np.testing.assert_allclose(dashed.get_xdata(), [position[s] for s in sizes])
        np.testing.assert_allclose(dashed.get_ydata(), [floor[s] for s in sizes])
        ratio = rows[rows["metric"] == "pose_ratio"]
        for method, line in zip(order, right.lines):
            stats = ratio[ratio["method"] == method].groupby("n_train", sort=False)["value"].mean()
            np.testing.assert_allclose(line.get_xdata(), [position[s] for s in sizes])
            np.testing.assert_allclose(line.get_ydata(), [stats[s] for s in sizes])
        assert any(np.allclose(line.get_ydata(), 0.5) for line in right.lines[len(order) :])  # the 2x line
        assert [t.get_text() for t in left.get_xticklabels()] == ["50", "200", "all"]
        assert [t.get_text() for t in left.get_legend().get_texts()] == [*order, "mean pose (training labels)"]


def test_eks_curves_pool_the_members_and_bars_are_the_coverage(plot):
    curves = _curves(["member0", "member1", "median", "eks_linear"], seeds=(0,))
    metrics = pd.concat(
        [
            _metrics(["median", "eks_linear"]),
            _metrics(["median", "eks_linear"], metric="coverage_90").assign(
                value=lambda t: 0.5 + 0.1 * t["value"] / t["value"].max()
            ),
        ]
    )
    fig = plot("eks", curves=curves, metrics=metrics)
    for dataset in DATASETS:
        (left,) = [ax for ax in fig.axes if ax.get_title().startswith(f"{dataset}:")]
        part = curves[curves["dataset"] == dataset].copy()
        members = part["method"].str.startswith("member")
        part.loc[members, "method"] = "individual members"  # mean over the members, as over seeds
        assert set(_lines(left)) >= {"individual members", "median", "eks_linear"}
        assert not {"member0", "member1"} & set(_lines(left))
        _assert_esd_curves(left, part)
        row = left.get_subplotspec().rowspan.start
        (right,) = [ax for ax in fig.axes if ax is not left and ax.get_subplotspec().rowspan.start == row]
        cover = metrics[(metrics["dataset"] == dataset) & (metrics["metric"] == "coverage_90")]
        expected = cover.groupby("method", sort=False)["value"].mean()  # over seeds, views and keypoints
        bars = sorted(right.patches, key=lambda p: p.get_y())  # y axis inverted: first method on top
        np.testing.assert_allclose([b.get_width() for b in bars], expected.to_numpy())
        assert [t.get_text() for t in right.get_yticklabels()] == list(expected.index)


def test_latent_dim_lines_are_the_mean_over_keypoints(plot):
    rows = [
        dict(dataset=dataset, keypoint=f"kp{k}", n_components=n, variance_explained=1 - 0.5 ** (n + k + d))
        for d, dataset in enumerate(DATASETS)
        for k in range(3)
        for n in range(1, 6)
    ]
    table = pd.DataFrame(rows)
    fig = plot("latent_dim", variance=table)
    (ax,) = fig.axes
    for dataset, line in zip(DATASETS, ax.lines):
        stats = table[table["dataset"] == dataset].groupby("n_components")["variance_explained"].mean()
        np.testing.assert_allclose(line.get_xdata(), stats.index.to_numpy())
        np.testing.assert_allclose(line.get_ydata(), stats.to_numpy())
    assert any(np.allclose(line.get_ydata(), 0.99) for line in ax.lines)  # the 99% reference


def test_loss3d_weight_points_sit_at_the_parsed_log_weight(plot):
    methods = ["mvt_3d_w-1.0", "mvt_3d_w0.3", "log w = 1.5", "paper's 3D loss, e^0.3", "no 3D loss (MVT)"]
    weights = {"mvt_3d_w-1.0": -1.0, "mvt_3d_w0.3": 0.3, "log w = 1.5": 1.5}
    metrics = _metrics(methods)
    training = pd.DataFrame(
        [
            {"dataset": dataset, "method": method, "seed": seed, "step": step, "val/pixel_error": v}
            for d, dataset in enumerate(DATASETS)
            for m, method in enumerate(methods)
            for seed in SEEDS
            for step in (100, 200, 300)
            for v in [10.0 / step + m + 0.1 * seed + d]
        ]
        + [{"dataset": "synth-fly", "method": methods[0], "seed": 0, "step": 300, "train/loss": 0.5}]  # no val/
    )
    fig = plot("loss3d_weight", metrics=metrics, training=training)
    curves_ax, ax = fig.axes
    lines = {c.get_label(): c.lines[0] for c in ax.containers} | _lines(ax)  # errorbar: data line per dataset
    scatter = iter(c for c in ax.collections if isinstance(c, PathCollection))
    for dataset in DATASETS:
        overall = _overall(metrics, dataset)
        errors = overall[overall["method"].isin(weights)].assign(log_weight=lambda t: t["method"].map(weights))
        stats = errors.groupby("log_weight")["value"].mean()
        np.testing.assert_allclose(np.asarray(lines[f"{dataset} test"].get_xdata(), float), stats.index.to_numpy())
        np.testing.assert_allclose(np.asarray(lines[f"{dataset} test"].get_ydata(), float), stats.to_numpy())
        points = np.asarray(next(scatter).get_offsets())
        expected = errors[["log_weight", "value"]].to_numpy()
        np.testing.assert_allclose(points[np.lexsort(points.T[::-1])], expected[np.lexsort(expected.T[::-1])])
        # validation at the last step (300), mean over seeds, at each swept weight
        last = training[(training["dataset"] == dataset) & (training["step"] == 300)].dropna(subset=["val/pixel_error"])
        last = last[last["method"].isin(weights)].assign(log_weight=lambda t: t["method"].map(weights))
        vstats = last.groupby("log_weight")["val/pixel_error"].mean()
        val_line = lines[f"{dataset} validation (last step)"]
        np.testing.assert_allclose(val_line.get_xdata(), vstats.index.to_numpy())
        np.testing.assert_allclose(val_line.get_ydata(), vstats.to_numpy())
        # the method without a weight is a horizontal reference at its mean test error
        for method in methods[-2:]:  # the paper's loss ends in no weight of the sweep: a reference too
            reference = lines[f"{method} test ({dataset})"]
            np.testing.assert_allclose(reference.get_ydata(), overall[overall["method"] == method]["value"].mean())
    np.testing.assert_allclose(lines["paper default (0.3)"].get_xdata(), 0.3)
    curves = _lines(curves_ax)
    for (dataset, method), part in training.dropna(subset=["val/pixel_error"]).groupby(["dataset", "method"]):
        line = curves[f"{method} ({dataset})"]  # several datasets: the label names both
        stats = part.groupby("step")["val/pixel_error"].mean()
        np.testing.assert_allclose(line.get_xdata(), stats.index.to_numpy())
        np.testing.assert_allclose(line.get_ydata(), stats.to_numpy())
    assert curves[f"no 3D loss (MVT) ({DATASETS[0]})"].get_linestyle() == "--"


def test_masking_training_curves_and_bars(plot):
    order = ["mvt", "mvt_patchmask", "mvt_viewmask"]
    metrics = _metrics(order)
    rows = [
        {
            "dataset": dataset,
            "method": method,
            "seed": seed,
            "step": step,
            "train/heatmap_loss": (1 + m) / (1 + step) + 0.01 * seed + 0.1 * d,
        }
        for d, dataset in enumerate(DATASETS)
        for m, method in enumerate(order)
        for seed in SEEDS
        for step in range(0, 50, 10)
    ]
    training = pd.DataFrame(rows)
    fig = plot("masking", metrics=metrics, training=training)
    curves_ax, bars_ax = fig.axes
    lines = _lines(curves_ax)
    for (dataset, method), part in training.groupby(["dataset", "method"]):
        line = lines[f"{method} ({dataset})"]  # several datasets: the label names both
        stats = part.groupby("step")["train/heatmap_loss"].mean()
        np.testing.assert_allclose(line.get_xdata(), stats.index.to_numpy())
        np.testing.assert_allclose(line.get_ydata(), stats.to_numpy())
    overall = metrics[
        (metrics["metric"] == "pixel_error") & (metrics["view"] == "all") & (metrics["keypoint"] == "all")
    ]
    _assert_bars(bars_ax, overall, order)


def test_smoothing_nll_curves_relative_to_the_minimum_and_chosen_s(plot):
    rows, picks = [], []
    for r, source in enumerate(("synth-fly", "mirror-mouse")):
        for k in range(3):
            log_s = np.linspace(-2, 4, 7)
            best = 0.5 + k + 0.1 * r
            rows += [dict(source=source, keypoint=f"kp{k}", log_s=x, nll=100 + k + (x - best) ** 2) for x in log_s]
            picks.append(dict(source=source, keypoint=f"kp{k}", s=np.exp(best), nll=100 + k - 0.01))
    grid, chosen = pd.DataFrame(rows), pd.DataFrame(picks)
    fig = plot("smoothing", nll_grid=grid, chosen_s=chosen)
    for source in ("synth-fly", "mirror-mouse"):
        (curves,) = [ax for ax in fig.axes if ax.get_title().startswith(f"{source}:")]
        row = curves.get_subplotspec().rowspan.start
        (bars,) = [ax for ax in fig.axes if ax is not curves and ax.get_subplotspec().rowspan.start == row]
        part, pick = grid[grid["source"] == source], chosen[chosen["source"] == source]
        drawn = [line for line in curves.lines if line.get_marker() != "o"]
        dots = [line for line in curves.lines if line.get_marker() == "o"]
        for (keypoint, curve), line, dot in zip(part.groupby("keypoint", sort=False), drawn, dots, strict=True):
            best = pick[pick["keypoint"] == keypoint].iloc[0]
            base = min(curve["nll"].min(), best["nll"])
            np.testing.assert_allclose(line.get_xdata(), curve["log_s"].to_numpy())
            np.testing.assert_allclose(line.get_ydata(), curve["nll"].to_numpy() - base)
            np.testing.assert_allclose(
                [dot.get_xdata()[0], dot.get_ydata()[0]], [np.log(best["s"]), best["nll"] - base]
            )
        np.testing.assert_allclose(_bar_heights(bars), pick["s"].to_numpy())
        assert [t.get_text() for t in bars.get_xticklabels()] == list(pick["keypoint"])


def test_render_writes_png_and_pdf(tmp_path):
    from figures import mvt

    tables = tmp_path / "tables"
    tables.mkdir()
    paths = mvt.render(_write(tables, curves=_curves(["svt", "mvt"])), tmp_path / "out", stem="aug3d")
    assert [p.name for p in paths] == ["aug3d.png", "aug3d.pdf"]
    assert all(p.stat().st_size > 1000 for p in paths)


def test_bench_figures_rerenders_the_committed_evidence_layout_in_place(tmp_path):
    """`bench figures results_dir=docs/results`: ablation folders holding their tables directly (``mvt``,
    ``mvt@synth-mouse``) are found, re-rendered into themselves with their summary, and a folder with no
    figure module is passed over; the summary marks in-domain rows."""
    from omegaconf import OmegaConf

    from benchmark.commands.figures import main as figures_main
    from figures import available

    metrics = _metrics(["svt", "mvt"]).assign(in_domain=False)
    metrics.loc[metrics["method"] == "mvt", "in_domain"] = True
    for folder in ("mvt", "mvt@synth-mouse", "backbone_choice"):
        (tmp_path / folder).mkdir()
        _write(tmp_path / folder, metrics=metrics, curves=_curves(["svt", "mvt"]))
    assert available(tmp_path) == ["mvt", "mvt@synth-mouse"]
    paths = figures_main(OmegaConf.create({"results_dir": str(tmp_path), "ablation": None}))
    for folder in ("mvt", "mvt@synth-mouse"):
        assert {p.name for p in paths if p.parent.name == folder} == {"mvt.png", "mvt.pdf", f"{folder}_summary.md"}
    summary = (tmp_path / "mvt" / "mvt_summary.md").read_text()
    (mvt_row,) = [line for line in summary.splitlines() if line.startswith("| mvt | synth-fly")]
    (svt_row,) = [line for line in summary.splitlines() if line.startswith("| svt | synth-fly")]
    assert "in_domain" in mvt_row and "in_domain" not in svt_row
    assert not list((tmp_path / "backbone_choice").glob("*.png"))


def test_bench_figures_names_a_missing_or_damaged_table_in_one_line(tmp_path, capsys):
    """Partial or corrupted tables: `bench figures` exits 2 with one line naming the file (issue 36)."""
    from benchmark.commands.cli import main

    tables = tmp_path / "tables" / "mvt"
    tables.mkdir(parents=True)

    def error(*damage) -> str:
        with pytest.raises(SystemExit) as exit_info:
            main(["figures", f"results_dir={tmp_path}", "ablation=mvt"])
        assert exit_info.value.code == 2
        err = capsys.readouterr().err
        assert err.count("\n") == 1, err
        return err

    assert "curves.csv" in error()  # the table the figure needs is missing
    (tables / "curves.csv").write_text("")
    assert f"{tables / 'curves.csv'}: empty" in error()
    (tables / "curves.csv").write_text('method,dataset\n"svt,synth-fly\n')
    assert f"{tables / 'curves.csv'}: not a readable CSV table" in error()
    (tables / "curves.csv").write_text("method,dataset\nsvt,synth-fly\n")
    assert "has no column" in error()


def _training(methods, n_trains=(100,), with_n_train=True) -> pd.DataFrame:
    """Validation curves whose lowest validation loss falls at step 200 of 300 (not the last step), with
    pixel errors that differ per method, n_train and seed; train-loss rows without validation between."""
    rows = []
    for m, method in enumerate(methods):
        for n, n_train in enumerate(n_trains):
            for seed in SEEDS:
                run = {"method": method, "dataset": "synth-fly", "seed": seed, "n_train": n_train}
                for step, loss in ((100, 0.3), (200, 0.1), (300, 0.2)):
                    error = 2.0 + m + n + 0.5 * seed + step / 100
                    rows.append({"step": step, "val/loss": loss, "val/pixel_error": error, **run})
                    rows.append({"step": step + 1, "train/loss": 0.5, **run})
    training = pd.DataFrame(rows)
    return training if with_n_train else training.drop(columns="n_train")


def test_summary_gives_each_runs_validation_error_at_its_best_checkpoint(tmp_path):
    from figures.common import validation_errors, write_summary

    training = _training(["svt", "mvt"], n_trains=(50, 200))
    best = validation_errors(training)
    assert len(best) == 8 and set(best["value"]) == {4.0, 4.5, 5.0, 5.5, 6.0, 6.5}  # step 200's, not the last's
    mvt_50 = best[(best["method"] == "mvt") & (best["n_train"] == 50)]["value"].to_numpy()
    np.testing.assert_allclose(sorted(mvt_50), [5.0, 5.5])
    tables = _write(tmp_path, metrics=_metrics(["svt", "mvt"], n_trains=(50, 200)), training=training)
    text = write_summary("data_scaling", tables, tmp_path / "out").read_text()
    assert (
        "| mvt | synth-fly | 50 | 2 | 5.25 ± 0.35 |" in text and "| svt | synth-fly | 200 | 2 | 5.25 ± 0.35 |" in text
    )
    # a table written before training.csv had n_train: attributed where the method ran at one size only
    old = _training(["svt", "mvt"], with_n_train=False)
    np.testing.assert_array_equal(validation_errors(old, _metrics(["svt", "mvt"]))["n_train"], [100] * 4)
    assert not len(validation_errors(old, _metrics(["svt", "mvt"], n_trains=(50, 200))))  # which size: unknown
    assert not len(validation_errors(None)) and not len(validation_errors(old.drop(columns="val/pixel_error")))
