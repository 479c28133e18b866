"""3D loss weight sweep: test pixel error against the log weight of the 3D loss."""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from figures.common import overall_errors, read_table, save


def plot(tables_dir: Path) -> Figure:
    """The figure, from the tidy tables in ``tables_dir`` (see the module docstring)."""
    metrics = read_table(tables_dir, "metrics.csv")
    if metrics is None:
        raise FileNotFoundError(f"{tables_dir}/metrics.csv is missing")
    errors = overall_errors(metrics).copy()
    errors["log_weight"] = [float(re.findall(r"-?\d+(?:\.\d+)?", m)[-1]) for m in errors["method"]]
    fig, ax = plt.subplots(figsize=(5, 4))
    for dataset, part in errors.groupby("dataset", sort=False):
        stats = part.groupby("log_weight")["value"].agg(["mean", "std"]).reset_index()
        ax.errorbar(
            stats["log_weight"], stats["mean"], yerr=stats["std"].fillna(0), marker="o", capsize=3, label=dataset
        )
        ax.scatter(part["log_weight"], part["value"], color="k", s=8, zorder=3)
    ax.axvline(0.3, color="0.6", ls="--", lw=1, label="paper default (0.3)")
    ax.set_xlabel("log weight of the 3D loss")
    ax.set_ylabel("test pixel error (px)")
    ax.legend(frameon=False)
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """loss3d_weight.png and loss3d_weight.pdf in ``out_dir``."""
    return save(plot(tables_dir), out_dir, "loss3d_weight")
