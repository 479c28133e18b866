"""Fig. 3f and the calibrated post-processor figure: video pixel error versus ensemble std dev for
the individual members (mean over members), the ensemble median, linear / nonlinear EKS with and
without variance inflation, pairwise triangulation and Anipose's fit; right: 90% coverage of each method's
posterior predictive intervals (a calibrated method sits on the dashed line), as the post-processor gives
them and, where the run fitted one, after the variance calibration on held-out labelled frames."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from figures import frames, inflation, s_traces
from figures.common import esd_curve_panel, method_order, read_table, save


def plot(tables_dir: Path) -> Figure:
    """The figure, from the tidy tables in ``tables_dir`` (see the module docstring)."""
    curves = read_table(tables_dir, "curves.csv")
    metrics = read_table(tables_dir, "metrics.csv")
    if curves is None or metrics is None:
        raise FileNotFoundError(f"{tables_dir}: curves.csv and metrics.csv are needed")
    curves = curves.copy()
    members = curves["method"].str.startswith("member")
    curves.loc[members, "seed"] = curves.loc[members, "method"].str.extract(r"(\d+)", expand=False).astype(int)
    curves.loc[members, "method"] = "individual members"
    datasets = list(dict.fromkeys(curves["dataset"]))
    fig, axes = plt.subplots(
        len(datasets), 2, figsize=(12, 4.5 * len(datasets)), squeeze=False, gridspec_kw={"width_ratios": [3, 2]}
    )
    for row, dataset in enumerate(datasets):
        part = curves[curves["dataset"] == dataset]
        esd_curve_panel(axes[row, 0], part, method_order(part), f"{dataset}: video frames vs ground truth")
        axes[row, 0].legend(frameon=False, fontsize=8)
        here = metrics[metrics["dataset"] == dataset]
        cover = here[here["metric"] == "coverage_90"].groupby("method", sort=False)["value"].mean()
        calibrated = here[here["metric"] == "calibrated_coverage_90"].groupby("method", sort=False)["value"].mean()
        ax = axes[row, 1]
        if len(cover):
            y = np.arange(len(cover))
            height = 0.4 if len(calibrated) else 0.8
            ax.barh(y, cover.to_numpy(), height, color="tab:green", alpha=0.7, label="as given")
            if len(calibrated):
                values = calibrated.reindex(cover.index).to_numpy()
                ax.barh(
                    y + height, values, height, color="tab:purple", alpha=0.7, label="calibrated on held-out labels"
                )
                ax.legend(frameon=False, fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=2)
            ax.set_yticks(y + (height / 2 if len(calibrated) else 0), cover.index)
            ax.axvline(0.9, color="k", ls="--", lw=1)
            ax.set_xlim(0, 1)
            ax.set_xlabel("coverage of the 90% posterior predictive interval")
            ax.invert_yaxis()
        else:
            ax.set_axis_off()
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """eks.png and eks.pdf in ``out_dir``, and the qualitative panels when the run wrote their tables
    (eks_inflation: `figures.inflation`; eks_frames: `figures.frames`; eks_s_traces: `figures.s_traces`)."""
    paths = save(plot(tables_dir), out_dir, "eks")
    if read_table(tables_dir, "panel_traces.csv") is not None:
        paths += inflation.render(tables_dir, out_dir, "eks_inflation")
    if read_table(tables_dir, "panel_frames.csv") is not None:
        paths += frames.render(tables_dir, out_dir, "eks_frames")
    if read_table(tables_dir, "panel_s_traces.csv") is not None:
        paths += s_traces.render(tables_dir, out_dir, "eks_s_traces")
    return paths
