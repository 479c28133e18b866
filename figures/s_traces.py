"""Paper Fig. 3b: one keypoint's x coordinate from mvEKS + inflation at the s its rule chose and at a much
smaller s (oversmoothed: s is the random walk's step variance, and the fast steps of a paw are cut), beside
the ensemble median, in each view; the truth as a thin black line where it exists.

Reads ``panel_s_traces.csv`` (`benchmark.ablations.panels`); draws, never computes a model.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from figures.common import read_table, save
from figures.inflation import COLORS

__all__ = ["plot", "render", "line_color"]


def line_color(method: str) -> str:
    """Median orange, chosen s green (the paper's mvEKS colour), oversmoothed s reddish purple."""
    if method == "ensemble median":
        return COLORS["ensemble median"]
    return COLORS["mvEKS + inflation"] if method == "chosen s" else "#CC79A7"


def plot(tables_dir: Path) -> Figure:
    """One row per (dataset, view)."""
    table = read_table(tables_dir, "panel_s_traces.csv")
    if table is None:
        raise FileNotFoundError(f"{tables_dir}: panel_s_traces.csv is needed")
    pairs = list(dict.fromkeys(zip(table["dataset"], table["view"])))
    fig, axes = plt.subplots(len(pairs), 1, figsize=(12, 2.6 * len(pairs)), squeeze=False)
    for ax, (dataset, view) in zip(axes[:, 0], pairs):
        part = table[(table["dataset"] == dataset) & (table["view"] == view)]
        base = part[part["method"] == "ensemble median"].sort_values("frame")
        if base["truth_x"].notna().any():
            ax.plot(base["frame"], base["truth_x"], color=COLORS["truth"], lw=0.6, label="truth")
        for method in dict.fromkeys(part["method"]):
            line = part[part["method"] == method].sort_values("frame")
            s = line["s"].iloc[0]
            label = method if method == "ensemble median" else f"mvEKS + inflation, {method} (s = {s:.3g})"
            width = 0.8 if method == "ensemble median" else 1.4
            ax.plot(line["frame"], line["x"], color=line_color(method), lw=width, label=label)
        ax.set_ylabel(f"{view}\n{part['keypoint'].iloc[0]} x (px)")
        ax.set_title(f"{dataset}: {part['keypoint'].iloc[0]} in {view}", fontsize=9)
        ax.legend(frameon=False, fontsize=7, loc="upper left", bbox_to_anchor=(1.0, 1.0))
    axes[-1, 0].set_xlabel("frame")
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path, stem: str = "s_traces") -> list[Path]:
    """``<stem>.png`` and ``<stem>.pdf`` in ``out_dir``."""
    return save(plot(tables_dir), out_dir, stem)
