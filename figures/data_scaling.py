"""Data scaling: test pixel error of SVT, MVT and MVT++ against the number of labeled frames."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import seaborn as sns
from matplotlib.figure import Figure

from figures.common import PALETTE, method_order, overall_errors, read_table, save


def plot(tables_dir: Path) -> Figure:
    """The figure, from the tidy tables in ``tables_dir`` (see the module docstring)."""
    metrics = read_table(tables_dir, "metrics.csv")
    if metrics is None:
        raise FileNotFoundError(f"{tables_dir}/metrics.csv is missing")
    errors = overall_errors(metrics)
    datasets = list(dict.fromkeys(errors["dataset"]))
    fig, axes = plt.subplots(1, len(datasets), figsize=(5 * len(datasets), 4), squeeze=False)
    for ax, dataset in zip(axes[0], datasets):
        part = errors[errors["dataset"] == dataset]
        order = method_order(part)
        sns.lineplot(
            data=part,
            x="n_train",
            y="value",
            hue="method",
            hue_order=order,
            marker="o",
            errorbar="sd",
            palette=PALETTE,
            ax=ax,
        )
        ax.set_xlabel("labeled training frames")
        ax.set_ylabel("test pixel error (px)")
        ax.set_title(dataset)
        ax.legend(frameon=False)
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """data_scaling.png and data_scaling.pdf in ``out_dir``."""
    return save(plot(tables_dir), out_dir, "data_scaling")
