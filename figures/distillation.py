"""Fig. 4b and the frame-selection figure: distilling the EKS ensemble into a single network.

One row of panels per dataset:

a) overall video pixel error (against the renderer's ground truth; test pixel error where the data
   set has no video ground truth) per method: ensemble members, EKS, the distilled network with and
   without triangulation, the random-selection and median-pseudo-label controls and the ResNet-50
   baselines (mean over seeds, one dot per seed, error bar = s.d. over seeds);
b) the same for the test pixel error on the labeled frames (network-based methods only);
c) distilled error versus the number of pseudo-labeled frames per video N_v, with the mean ensemble
   member and EKS as horizontal references (drawn when the curve has two N_v values or more);
d) the true error of the selected pseudo-labels per frame selector (EKS k-means, random, median
   k-means);
e) the EKS posterior variance (max over keypoints) versus the EKS error for every frame of the
   pseudo-label source videos, kept frames versus frames removed by the quality filter.

Reads only the tidy tables metrics.csv, curve.csv, selection.csv and frames.csv; every table but
metrics.csv and every panel whose data are absent is skipped.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from figures.common import PALETTE, bar_panel, overall_errors, read_table, save

__all__ = ["plot", "render", "METHODS", "SELECTORS"]

METHODS = [
    "ensemble member",
    "EKS",
    "distilled",
    "distilled + triangulation",
    "random selection",
    "median pseudo-labels",
    "ResNet-50",
    "ResNet-50 + Anipose",
]
SELECTORS = ["EKS k-means", "random", "median k-means"]
CURVE_METHODS = ["distilled", "distilled + triangulation"]
LOG_SPREAD = 30.0  # use a log axis when max / min of the positive values exceeds this


def plot(tables_dir: Path) -> Figure:
    """The figure, one row of panels per data set; panel titles start with ``(<letter>) <dataset>:``."""
    tables_dir = Path(tables_dir)
    metrics = read_table(tables_dir, "metrics.csv")
    if metrics is None or metrics.empty:
        raise FileNotFoundError(f"{tables_dir}/metrics.csv is missing or empty: nothing to plot")
    curve = _nonempty(read_table(tables_dir, "curve.csv"))
    selection = _nonempty(read_table(tables_dir, "selection.csv"))
    frames = _nonempty(read_table(tables_dir, "frames.csv"))

    datasets = list(
        dict.fromkeys(
            pd.concat([t["dataset"] for t in (metrics, curve, selection, frames) if t is not None]).astype(str)
        )
    )
    rows = []
    for dataset in datasets:
        panels = {}  # panel letter -> (kind, *data); letters are fixed so columns line up across rows
        m = metrics[metrics["dataset"].astype(str) == dataset]
        video = overall_errors(m, "video_pixel_error")
        test = overall_errors(m, "pixel_error")
        if len(video):
            panels["a"] = ("bars", video, "video pixel error vs ground truth (px)", "video frames")
            if len(test):
                panels["b"] = ("bars", test, "test pixel error (px)", "labeled test frames")
        elif len(test):  # no video ground truth (real data): (a) falls back to the test frames, no (b)
            panels["a"] = ("bars", test, "test pixel error (px)", "labeled test frames")
        c = _subset(curve, dataset)
        if c is not None:
            metric = "video_pixel_error" if (c["metric"] == "video_pixel_error").any() else "pixel_error"
            c = c[c["metric"] == metric]
            if c["n_per_video"].nunique() > 1:  # one N_v is a point, not a curve: the bars already show it
                panels["c"] = ("curve", c, video if metric == "video_pixel_error" else test, metric)
        s = _subset(selection, dataset)
        if s is not None and np.isfinite(pd.to_numeric(s["true_error"], errors="coerce")).any():
            panels["d"] = ("selection", s)
        f = _subset(frames, dataset)
        if f is not None and np.isfinite(pd.to_numeric(f["error_eks"], errors="coerce")).any():
            panels["e"] = ("frames", f)
        rows.append((dataset, panels))

    letters = [x for x in "abcde" if any(x in panels for _, panels in rows)] or ["a"]
    fig, axes = plt.subplots(len(rows), len(letters), figsize=(5 * len(letters), 4.6 * len(rows)), squeeze=False)
    for r, (dataset, panels) in enumerate(rows):
        for col, letter in enumerate(letters):
            ax = axes[r, col]
            if letter not in panels:
                ax.set_axis_off()
                continue
            kind, *data = panels[letter]
            if kind == "bars":
                _bars(ax, data[0], data[1], f"({letter}) {dataset}: {data[2]}")
            elif kind == "curve":
                _curve(ax, data[0], data[1], data[2], f"({letter}) {dataset}: error vs N_v")
            elif kind == "selection":
                _selection(ax, data[0], f"({letter}) {dataset}: selected pseudo-labels")
            else:
                _frames(ax, data[0], f"({letter}) {dataset}: EKS quality filter")
        if not panels:
            axes[r, 0].text(
                0.5, 0.5, f"{dataset}: no overall errors", ha="center", va="center", transform=axes[r, 0].transAxes
            )
    fig.suptitle("Distilling the EKS ensemble into a single network")
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """distillation.png and distillation.pdf in ``out_dir``."""
    return save(plot(tables_dir), out_dir, "distillation")


def _nonempty(frame: pd.DataFrame | None) -> pd.DataFrame | None:
    return frame if frame is not None and not frame.empty else None


def _subset(frame: pd.DataFrame | None, dataset: str) -> pd.DataFrame | None:
    if frame is None:
        return None
    part = frame[frame["dataset"].astype(str) == dataset]
    return part if len(part) else None


def _order(present, canonical: list[str]) -> list[str]:
    """Canonical labels that are present first, then any unknown labels in their order of appearance."""
    present = list(dict.fromkeys(present))
    return [m for m in canonical if m in present] + [m for m in present if m not in canonical]


def _bars(ax, errors: pd.DataFrame, ylabel: str, title: str) -> None:
    # lazy: seaborn, only for this panel
    import seaborn as sns

    order = _order(errors["method"], METHODS)
    bar_panel(ax, errors, order, title)
    # one color per method across all data sets (bar_panel colors by position among present methods)
    colors = dict(
        zip(
            METHODS + [m for m in order if m not in METHODS],
            sns.color_palette(PALETTE, len(METHODS) + len(set(order) - set(METHODS))),
        )
    )
    if len(ax.patches) == len(order):
        for patch, method in zip(ax.patches, order):
            patch.set_facecolor((*colors[method][:3], 0.8))
    stats = errors.groupby("method")["value"].agg(["mean", "std"]).reindex(order)
    ax.errorbar(
        np.arange(len(order)),
        stats["mean"].to_numpy(),
        yerr=stats["std"].fillna(0).to_numpy(),
        fmt="none",
        ecolor="0.2",
        capsize=3,
        lw=1,
    )
    ax.set_ylabel(ylabel)
    ax.set_ylim(bottom=0)
    for label in ax.get_xticklabels():
        label.set_horizontalalignment("right")


def _curve(ax, curve: pd.DataFrame, refs: pd.DataFrame, metric: str, title: str) -> None:
    # lazy: seaborn, only for this panel
    import seaborn as sns

    methods = _order(curve["method"], CURVE_METHODS)
    colors = dict(zip(methods, sns.color_palette(PALETTE, len(methods))))
    for method in methods:
        part = curve[curve["method"] == method]
        stats = part.groupby("n_per_video")["value"].agg(["mean", "std"]).sort_index()
        ax.plot(stats.index, stats["mean"], marker="o", color=colors[method], label=method)
        if part["seed"].nunique() > 1:
            ax.fill_between(
                stats.index,
                stats["mean"] - stats["std"].fillna(0),
                stats["mean"] + stats["std"].fillna(0),
                color=colors[method],
                alpha=0.2,
            )
    for method, style in (("ensemble member", ":"), ("EKS", "--")):
        values = refs.loc[refs["method"] == method, "value"]
        if len(values):
            ax.axhline(values.mean(), color="0.3", ls=style, lw=1.2, label=f"{method} (mean)")
    n = curve["n_per_video"].to_numpy(float)
    if n.min() > 0 and n.max() / n.min() > 10:
        ax.set_xscale("log")
    ax.set_xlabel("pseudo-labeled frames per video N_v")
    ax.set_ylabel(
        ("video pixel error vs ground truth" if metric == "video_pixel_error" else "test pixel error") + " (px)"
    )
    ax.set_title(title)
    ax.legend(frameon=False, fontsize=8)


def _selection(ax, selection: pd.DataFrame, title: str) -> None:
    # lazy: seaborn, only for this panel
    import seaborn as sns

    data = selection.assign(true_error=pd.to_numeric(selection["true_error"], errors="coerce"))
    data = data[np.isfinite(data["true_error"])]
    order = _order(data["selector"], SELECTORS)
    levels = sorted(data["n_per_video"].unique())
    hue = "n_per_video" if len(levels) > 1 else None
    log = _log_spread(data["true_error"])
    if log:
        data = data[data["true_error"] > 0]
    sns.boxplot(
        data=data,
        x="selector",
        y="true_error",
        order=order,
        hue=hue,
        palette=PALETTE if hue else None,
        color=None if hue else "0.85",
        showfliers=False,
        ax=ax,
        legend=bool(hue),
    )
    sns.stripplot(
        data=data,
        x="selector",
        y="true_error",
        order=order,
        hue=hue,
        dodge=bool(hue),
        color="k" if hue is None else None,
        palette="dark:k" if hue else None,
        size=2,
        alpha=0.4,
        legend=False,
        ax=ax,
    )
    # annotate each box with its mean (positions follow seaborn's dodge: width 0.8 split over hue levels)
    means = data.groupby(["selector", "n_per_video"])["true_error"].mean()
    for i, selector in enumerate(order):
        for j, level in enumerate(levels):
            if (selector, level) not in means.index:
                continue
            x = i + ((j - (len(levels) - 1) / 2) * 0.8 / len(levels) if hue else 0.0)
            ax.annotate(
                f"{means[(selector, level)]:.2g}",
                (x, means[(selector, level)]),
                ha="center",
                va="bottom",
                fontsize=7,
                color="tab:red",
                xytext=(0, 2),
                textcoords="offset points",
            )
            ax.plot([x], [means[(selector, level)]], marker="D", color="tab:red", ms=4, ls="none")
    if log:
        ax.set_yscale("log")
    if hue:
        ax.legend(title="N_v", frameon=False, fontsize=7, title_fontsize=8)
    elif len(levels):
        title = f"{title} (N_v = {levels[0]})"
    ax.set_xlabel("")
    ax.set_ylabel("pseudo-label error vs ground truth (px)")
    ax.set_title(title + "\n(red: mean)", fontsize=10)
    ax.tick_params(axis="x", rotation=20)


def _frames(ax, frames: pd.DataFrame, title: str) -> None:
    data = frames.assign(
        sigma2_max_eks=pd.to_numeric(frames["sigma2_max_eks"], errors="coerce"),
        error_eks=pd.to_numeric(frames["error_eks"], errors="coerce"),
    )
    data = data[np.isfinite(data["error_eks"]) & np.isfinite(data["sigma2_max_eks"]) & (data["sigma2_max_eks"] > 0)]
    kept = _as_bool(data["kept"])
    for mask, label, color in ((kept, "kept", "tab:blue"), (~kept, "filtered out", "tab:orange")):
        part = data[mask]
        if len(part):
            ax.scatter(
                part["sigma2_max_eks"],
                part["error_eks"],
                s=4,
                alpha=0.4,
                color=color,
                label=f"{label} ({len(part)}, mean {part['error_eks'].mean():.2g} px)",
                rasterized=True,
                edgecolors="none",
            )
    ax.set_xscale("log")
    if _log_spread(data["error_eks"]):
        ax.set_yscale("log")
    ax.set_xlabel("EKS posterior variance, max over keypoints (px²)")
    ax.set_ylabel("EKS error vs ground truth (px)")
    ax.set_title(title)
    ax.legend(frameon=False, fontsize=8, markerscale=3)


def _as_bool(column: pd.Series) -> np.ndarray:
    if column.dtype == bool:
        return column.to_numpy()
    return column.astype(str).str.strip().str.lower().isin(["true", "1", "yes"]).to_numpy()


def _log_spread(values: pd.Series) -> bool:
    values = np.asarray(values, float)
    values = values[np.isfinite(values) & (values > 0)]
    return bool(len(values) > 1 and values.max() / values.min() > LOG_SPREAD)
