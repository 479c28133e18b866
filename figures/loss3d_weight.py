"""3D loss weight sweep: validation curves per weight, and test and final validation error against the log
weight of the 3D loss.

A method whose label ends in a weight (``log w = -2``, ``mvt_3d_w0.3``) is a point of the sweep; any other
(e.g. ``no 3D loss (MVT)``) is drawn as a reference line. The weight is chosen on the validation points; the
test points are for the report.
"""

from __future__ import annotations

import re
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure
from matplotlib.ticker import ScalarFormatter

from figures.common import VAL_ERROR, mean_curves, overall_errors, read_table, save


def log_weight(label: str) -> float | None:
    """The log weight a sweep label ends in (``log w = -2`` -> -2.0, ``mvt_3d_w1.5`` -> 1.5), else None."""
    found = re.search(r"w\s*=?\s*(-?\d+(?:\.\d+)?)\s*$", str(label))
    return float(found.group(1)) if found else None


def final_validation(training: pd.DataFrame | None) -> pd.DataFrame:
    """Each run's validation error at its last validated step: columns dataset, method, seed, value."""
    if training is None or VAL_ERROR not in training.columns:
        return pd.DataFrame(columns=["dataset", "method", "seed", "value"])
    rows = training.dropna(subset=[VAL_ERROR]).sort_values("step")
    last = rows.groupby(["dataset", "method", "seed"], sort=False).tail(1)
    return last.rename(columns={VAL_ERROR: "value"})[["dataset", "method", "seed", "value"]]


def plot(tables_dir: Path) -> Figure:
    """The figure, from the tidy tables in ``tables_dir`` (see the module docstring)."""
    metrics = read_table(tables_dir, "metrics.csv")
    if metrics is None:
        raise FileNotFoundError(f"{tables_dir}/metrics.csv is missing")
    training = read_table(tables_dir, "training.csv")
    errors = overall_errors(metrics).copy()
    errors["log_weight"] = [log_weight(m) for m in errors["method"]]
    validation = final_validation(training)
    validation["log_weight"] = [log_weight(m) for m in validation["method"]]
    fig, (curves_ax, ax) = plt.subplots(1, 2, figsize=(11, 4))

    if training is not None and VAL_ERROR in training.columns:
        swept = sorted({w for w in map(log_weight, training["method"].unique()) if w is not None})
        colours = dict(zip(swept, plt.cm.viridis(np.linspace(0, 0.9, max(len(swept), 1)))))
        for _, method, label, curve in mean_curves(training, VAL_ERROR):
            w = log_weight(method)
            style = {"color": colours[w]} if w is not None else {"color": "k", "ls": "--"}
            curves_ax.plot(curve.index, curve.to_numpy(), label=label, **style)
        curves_ax.set_yscale("log")
        curves_ax.yaxis.set_major_formatter(ScalarFormatter())
        curves_ax.yaxis.set_minor_formatter(ScalarFormatter())
        curves_ax.set_xlabel("iteration")
        curves_ax.set_ylabel("validation pixel error (px)")
        curves_ax.set_title("validation curves (mean over seeds)")
        curves_ax.legend(frameon=False, fontsize="small")
    else:
        curves_ax.set_axis_off()
        curves_ax.text(0.5, 0.5, "no training curves logged", ha="center")

    sweep = errors.dropna(subset=["log_weight"])
    for dataset, part in sweep.groupby("dataset", sort=False):
        stats = part.groupby("log_weight")["value"].agg(["mean", "std"]).reset_index()
        ax.errorbar(
            stats["log_weight"],
            stats["mean"],
            yerr=stats["std"].fillna(0),
            marker="o",
            capsize=3,
            label=f"{dataset} test",
        )
        ax.scatter(part["log_weight"], part["value"], color="k", s=8, zorder=3)
        val = validation[validation["dataset"] == dataset].dropna(subset=["log_weight"])
        if len(val):
            vstats = val.groupby("log_weight")["value"].mean()
            ax.plot(vstats.index, vstats.to_numpy(), "s:", mfc="none", label=f"{dataset} validation (last step)")
    for (dataset, method), part in errors[errors["log_weight"].isna()].groupby(["dataset", "method"], sort=False):
        ax.axhline(part["value"].mean(), color="k", ls="--", lw=1, label=f"{method} test ({dataset})")
    ax.axvline(0.3, color="0.6", ls="--", lw=1, label="paper default (0.3)")
    floor = overall_errors(metrics, "mean_pose_error")["value"]
    ax.set_title("test and final validation error" + (f" (mean pose {floor.mean():.2f} px)" if len(floor) else ""))
    ax.set_xlabel("log weight of the 3D loss")
    ax.set_ylabel("pixel error (px)")
    ax.legend(frameon=False, fontsize="small")
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """loss3d_weight.png and loss3d_weight.pdf in ``out_dir``."""
    return save(plot(tables_dir), out_dir, "loss3d_weight")
