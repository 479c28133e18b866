"""Appendix figure "Multi-view observations are low-dimensional": cumulative PCA variance explained
against the number of dimensions, one line per dataset (mean over keypoints, band = s.d.)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import seaborn as sns
from matplotlib.figure import Figure

from figures.common import PALETTE, read_table, save


def plot(tables_dir: Path) -> Figure:
    """The figure, from the tidy tables in ``tables_dir`` (see the module docstring)."""
    table = read_table(tables_dir, "variance.csv")
    if table is None or table.empty:
        raise FileNotFoundError(f"{tables_dir}/variance.csv is missing or empty")
    fig, ax = plt.subplots(figsize=(5, 4))
    sns.lineplot(
        data=table,
        x="n_components",
        y="variance_explained",
        hue="dataset",
        marker="o",
        errorbar="sd",
        palette=PALETTE,
        ax=ax,
    )
    ax.axhline(0.99, color="0.5", ls="--", lw=1)
    ax.text(ax.get_xlim()[1], 0.99, " 99%", va="center", fontsize=8, color="0.4")
    ax.set_xlabel("PCA dimensions")
    ax.set_ylabel("variance explained")
    ax.set_ylim(top=1.005)
    ax.legend(frameon=False)
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """latent_dim.png and latent_dim.pdf in ``out_dir``."""
    return save(plot(tables_dir), out_dir, "latent_dim")
