"""Data scaling: test pixel error of SVT, MVT and MVT++ against the number of labeled frames, beside the floor.

Per dataset, the left panel is the test pixel error (mean ± s.d. over seeds) with the training labels' mean pose
scored on the same entries (dashed, grey). Where the tables hold it, the right panel is the error as a fraction of
that mean pose, with the 0.5 line under which a network beats the mean pose by 2x. The labeled-frame axis is
logarithmic; ``n_train=all`` sits one step past the largest count.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import seaborn as sns
from matplotlib.figure import Figure

from figures.common import PALETTE, method_order, overall_errors, read_table, save

MEAN_POSE_LABEL = "mean pose (training labels)"


def size_positions(sizes) -> dict:
    """Where each ``n_train`` value sits on the log axis: its count, and ``all`` at twice the largest count."""
    counts = sorted({int(s) for s in sizes if str(s) != "all"})
    top = 2 * counts[-1] if counts else 1
    return {s: (top if str(s) == "all" else int(s)) for s in sizes}


def _positioned(frame: pd.DataFrame) -> pd.DataFrame:
    where = size_positions(frame["n_train"].unique())
    return frame.assign(size=frame["n_train"].map(where).astype(float))


def _size_axis(ax, frame: pd.DataFrame) -> None:
    where = size_positions(frame["n_train"].unique())
    ticks = sorted(set(where.values()))
    labels = {v: str(k) for k, v in where.items()}
    ax.set_xscale("log")
    ax.set_xticks(ticks, [labels[t] for t in ticks])
    ax.minorticks_off()
    ax.set_xlabel("labeled training frames")


def _method_lines(ax, frame: pd.DataFrame, order: list[str]) -> None:
    """One line per method, in the ablation's order: the mean over seeds at each size, ± their s.d."""
    sns.lineplot(data=frame, x="size", y="value", hue="method", hue_order=order, marker="o", errorbar="sd",
                 palette=PALETTE, ax=ax)  # fmt: skip


def _error_panel(ax, part: pd.DataFrame, floor: pd.DataFrame, order: list[str], dataset: str) -> None:
    _method_lines(ax, part, order)
    if len(floor):
        mean = floor.groupby("size")["value"].mean()
        ax.plot(mean.index, mean.to_numpy(), ls="--", color="0.5", marker="s", ms=4, label=MEAN_POSE_LABEL)
    _size_axis(ax, part)
    ax.set_ylabel("test pixel error (px)")
    ax.set_ylim(bottom=0)
    ax.set_title(dataset)
    ax.legend(frameon=False)


def _ratio_panel(ax, ratio: pd.DataFrame, order: list[str], dataset: str) -> None:
    _method_lines(ax, ratio, order)
    ax.axhline(0.5, ls=":", color="0.4", lw=1)
    ax.annotate("2x better than the mean pose", (0.02, 0.5), xycoords=("axes fraction", "data"), va="bottom",
                fontsize=8, color="0.3")  # fmt: skip
    _size_axis(ax, ratio)
    ax.set_ylabel("error / mean pose")
    ax.set_ylim(0, max(0.6, float(np.nanmax(ratio["value"])) * 1.1))
    ax.set_title(f"{dataset}: error / mean pose")
    ax.legend(frameon=False)


def plot(tables_dir: Path) -> Figure:
    """The figure, from the tidy tables in ``tables_dir`` (see the module docstring)."""
    metrics = read_table(tables_dir, "metrics.csv")
    if metrics is None:
        raise FileNotFoundError(f"{tables_dir}/metrics.csv is missing")
    errors = _positioned(overall_errors(metrics))
    floors = _positioned(overall_errors(metrics, "mean_pose_error"))
    ratios = _positioned(overall_errors(metrics, "pose_ratio"))
    datasets = list(dict.fromkeys(errors["dataset"]))
    columns = 2 if len(ratios) else 1
    fig, axes = plt.subplots(len(datasets), columns, figsize=(5 * columns, 4 * len(datasets)), squeeze=False)
    for row, dataset in zip(axes, datasets):
        part = errors[errors["dataset"] == dataset]
        order = method_order(part)
        _error_panel(row[0], part, floors[floors["dataset"] == dataset], order, dataset)
        if columns == 2:
            _ratio_panel(row[1], ratios[ratios["dataset"] == dataset], order, dataset)
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """data_scaling.png and data_scaling.pdf in ``out_dir``."""
    return save(plot(tables_dir), out_dir, "data_scaling")
