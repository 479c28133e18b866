"""Appendix figure "Automatic smoothing for mvEKS": (a) NLL of the filter versus log s for each
keypoint, relative to its minimum, with the s chosen by Adam marked; (b) the chosen s per keypoint."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from figures.common import read_table, save


def plot(tables_dir: Path) -> Figure:
    """The figure, from the tidy tables in ``tables_dir`` (see the module docstring)."""
    grid = read_table(tables_dir, "nll_grid.csv")
    chosen = read_table(tables_dir, "chosen_s.csv")
    if grid is None or chosen is None:
        raise FileNotFoundError(f"{tables_dir}: nll_grid.csv and chosen_s.csv are needed")
    sources = list(dict.fromkeys(grid["source"]))
    fig, axes = plt.subplots(len(sources), 2, figsize=(11, 4 * len(sources)), squeeze=False)
    for row, source in enumerate(sources):
        part, pick = grid[grid["source"] == source], chosen[chosen["source"] == source]
        ax = axes[row, 0]
        for keypoint, curve in part.groupby("keypoint", sort=False):
            best = pick[pick["keypoint"] == keypoint]
            base = min(curve["nll"].min(), best["nll"].min())
            (line,) = ax.plot(curve["log_s"], curve["nll"] - base, lw=1)
            ax.plot(np.log(best["s"]), best["nll"] - base, "o", color=line.get_color())
        ax.set_yscale("symlog", linthresh=1.0)
        ax.set_xlabel("log s")
        ax.set_ylabel("NLL − minimum")
        ax.set_title(f"{source}: NLL vs smoothing (dots: chosen s)")
        ax = axes[row, 1]
        ax.bar(pick["keypoint"].astype(str), pick["s"], color="tab:blue", alpha=0.7)
        ax.set_yscale("log")
        ax.set_ylabel("chosen s (px² per frame)")
        ax.tick_params(axis="x", rotation=60, labelsize=7)
        ax.set_title("chosen smoothing per keypoint")
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """smoothing.png and smoothing.pdf in ``out_dir``."""
    return save(plot(tables_dir), out_dir, "smoothing")
