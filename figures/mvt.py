"""Fig. 2c and the MVT ablation figure: pixel error versus ensemble std dev for SVT, MVT, MVT + patch
masking, MVT + 3D loss and MVT++ (one column per dataset), with the fraction of data kept below."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from figures import view_traces
from figures.common import esd_curve_panel, method_order, read_table, save

TITLE = "Multi-view transformer ablation"


def plot(tables_dir: Path, title: str = TITLE) -> Figure:
    """The figure, from ``curves.csv`` in ``tables_dir``: e.s.d. curves above, fraction kept below."""
    curves = read_table(tables_dir, "curves.csv")
    if curves is None or curves.empty:
        raise FileNotFoundError(f"{tables_dir}/curves.csv is missing or empty: nothing to plot")
    datasets = list(dict.fromkeys(curves["dataset"]))
    fig, axes = plt.subplots(
        2, len(datasets), figsize=(5 * len(datasets), 6), squeeze=False, gridspec_kw={"height_ratios": [3, 1]}
    )
    for col, dataset in enumerate(datasets):
        part = curves[curves["dataset"] == dataset]
        esd_curve_panel(axes[0, col], part, method_order(part), dataset, kept_ax=axes[1, col])
    axes[0, -1].legend(frameon=False, fontsize=8)
    fig.suptitle(title)
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path, stem: str = "mvt", title: str = TITLE) -> list[Path]:
    """``<stem>.png`` and ``<stem>.pdf`` in ``out_dir``, and ``<stem>_views`` (Fig. 2a-b,
    `figures.view_traces`) when the run wrote its tables."""
    paths = save(plot(tables_dir, title), out_dir, stem)
    if view_traces.available(tables_dir):
        paths += view_traces.render(tables_dir, out_dir, f"{stem}_views")
    return paths
