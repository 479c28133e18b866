"""Masking figures: training curves (heatmap loss per iteration, patch vs view masking; the paper's
"patch masking produces smoother training curves") and pixel error per method."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt

from figures.common import bar_panel, method_order, overall_errors, read_table, save


def render(tables_dir: Path, out_dir: Path):
    metrics = read_table(tables_dir, "metrics.csv")
    training = read_table(tables_dir, "training.csv")
    if metrics is None:
        raise FileNotFoundError(f"{tables_dir}/metrics.csv is missing")
    errors = overall_errors(metrics)
    order = method_order(errors)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    if training is not None and "train_loss" in training.columns:
        step = "step" if "step" in training.columns else training.columns[0]
        for method in order:
            part = training[training["method"] == method].dropna(subset=["train_loss"])
            curve = part.groupby(step)["train_loss"].mean()
            axes[0].plot(curve.index, curve.to_numpy(), label=method)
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
    return save(fig, out_dir, "masking")
