"""Backbone comparison figure: test pixel error per backbone (one panel per dataset) and the
error-versus-e.s.d. curves."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from figures.common import bar_panel, esd_curve_panel, method_order, overall_errors, read_table, save


def plot(tables_dir: Path) -> Figure:
    """The figure, from the tidy tables in ``tables_dir`` (see the module docstring)."""
    metrics = read_table(tables_dir, "metrics.csv")
    curves = read_table(tables_dir, "curves.csv")
    if metrics is None or curves is None:
        raise FileNotFoundError(f"{tables_dir}: metrics.csv and curves.csv are needed")
    errors = overall_errors(metrics)
    datasets = list(dict.fromkeys(errors["dataset"]))
    fig, axes = plt.subplots(2, len(datasets), figsize=(6 * len(datasets), 8), squeeze=False)
    for col, dataset in enumerate(datasets):
        part = errors[errors["dataset"] == dataset]
        bar_panel(axes[0, col], part, method_order(part), dataset)
        sub = curves[curves["dataset"] == dataset]
        esd_curve_panel(axes[1, col], sub, method_order(sub), "")
    axes[1, -1].legend(frameon=False, fontsize=8)
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """backbones.png and backbones.pdf in ``out_dir``."""
    return save(plot(tables_dir), out_dir, "backbones")
