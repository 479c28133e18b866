"""Masking figures: training curves (heatmap loss per iteration, patch vs view masking; the paper's
"patch masking produces smoother training curves") and pixel error per method."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from figures.common import bar_panel, mean_curves, method_order, overall_errors, read_table, save


def plot(tables_dir: Path) -> Figure:
    """The figure, from the tidy tables in ``tables_dir`` (see the module docstring)."""
    metrics = read_table(tables_dir, "metrics.csv")
    training = read_table(tables_dir, "training.csv")
    if metrics is None:
        raise FileNotFoundError(f"{tables_dir}/metrics.csv is missing")
    errors = overall_errors(metrics)
    order = method_order(errors)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    loss = next(
        (c for c in ("train/heatmap_loss", "train/loss") if training is not None and c in training.columns), None
    )
    if loss is not None:
        for _, _, label, curve in mean_curves(training, loss):
            axes[0].plot(curve.index, curve.to_numpy(), label=label)
        axes[0].set_yscale("log")
        axes[0].set_xlabel("iteration")
        axes[0].set_ylabel("heatmap MSE loss (train)")
        axes[0].legend(frameon=False)
        axes[0].set_title("training curves")
    else:
        axes[0].set_axis_off()
        axes[0].text(0.5, 0.5, "no training curves logged", ha="center")
    bar_panel(axes[1], errors, order, "test pixel error")
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """masking.png and masking.pdf in ``out_dir``."""
    return save(plot(tables_dir), out_dir, "masking")
