"""Paper Fig. 2a-b: one instance in every view with both models' keypoints (top row; the frame where the
single-view model's reprojection error is largest), the x trace of one keypoint from the single-view model
(SVT) and the multi-view one (MVT++) in two views with the truth as a thin black line, and below the 3D
reprojection error over time (3D PCA when there is no calibration).

Reads ``view_traces.csv``, ``view_reprojection.csv`` and ``view_frames.csv``
(`benchmark.ablations.view_traces`); draws, never computes a model.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
from matplotlib.figure import Figure

from figures.common import read_table, save
from figures.inflation import video_frame

__all__ = ["plot", "render", "available", "method_color"]


def method_color(method: str) -> str:
    """Single-view vermillion, multi-view blue (Okabe-Ito)."""
    return "#D55E00" if method == "svt" else "#0072B2"


def available(tables_dir: Path) -> bool:
    return all(read_table(tables_dir, f"{n}.csv") is not None for n in ("view_traces", "view_reprojection"))


def plot(tables_dir: Path) -> Figure:
    traces = read_table(tables_dir, "view_traces.csv")
    reproj = read_table(tables_dir, "view_reprojection.csv")
    frames = read_table(tables_dir, "view_frames.csv")
    if traces is None or reproj is None:
        raise FileNotFoundError(f"{tables_dir}: view_traces.csv and view_reprojection.csv are needed")
    views = list(dict.fromkeys(traces["view"]))
    methods = list(dict.fromkeys(traces["method"]))
    shown = views[:2]
    fig = plt.figure(figsize=(max(10, 1.8 * len(views)), 9))
    grid = fig.add_gridspec(2 + len(shown), len(views), height_ratios=[1.2] + [1] * len(shown) + [0.8], hspace=0.5)
    if frames is not None and len(frames):
        t = int(frames["frame"].iloc[0])
        for v, view in enumerate(views):
            ax = fig.add_subplot(grid[0, v])
            rows = frames[frames["view"] == view]
            image = video_frame(rows["video"].iloc[0], t)
            if image is not None:
                ax.imshow(image)
            else:
                ax.invert_yaxis()
            for method in methods:
                m = rows[rows["method"] == method]
                ax.plot(m["x"], m["y"], "+", color=method_color(method), ms=5, mew=1.0, label=method)
            ax.set_xticks([])
            ax.set_yticks([])
            ax.set_title(view, fontsize=8)
        fig.axes[0].set_ylabel(f"frame {t}", fontsize=8)
        fig.axes[0].legend(frameon=False, fontsize=6, loc="lower left")
    keypoint = traces["keypoint"].iloc[0]
    for i, view in enumerate(shown, 1):
        ax = fig.add_subplot(grid[i, :])
        part = traces[traces["view"] == view]
        first = part[part["method"] == methods[0]].sort_values("frame")
        if first["truth_x"].notna().any():
            ax.plot(first["frame"], first["truth_x"], color="black", lw=0.6, label="truth")
        for method in methods:
            line = part[part["method"] == method].sort_values("frame")
            ax.plot(line["frame"], line["x"], color=method_color(method), lw=1.1, label=method)
        ax.set_ylabel(f"{view}\n{keypoint} x (px)")
        if i == 1:
            ax.set_title(f"{keypoint} ({traces['rule'].iloc[0]} = {traces['score'].iloc[0]:.3g})", fontsize=8)
            ax.legend(frameon=False, fontsize=7, ncol=3)
    ax = fig.add_subplot(grid[-1, :])
    for method in methods:
        line = reproj[reproj["method"] == method].sort_values("frame")
        ax.plot(line["frame"], line["reprojection_error"], color=method_color(method), lw=1.0, label=method)
    ax.set_ylabel("reprojection\nerror (px)")
    ax.set_xlabel("frame")
    ax.legend(frameon=False, fontsize=7)
    fig.suptitle(f"{traces['dataset'].iloc[0]}, session {traces['session'].iloc[0]}", fontsize=9)
    return fig


def render(tables_dir: Path, out_dir: Path, stem: str = "mvt_views") -> list[Path]:
    """``<stem>.png`` and ``<stem>.pdf`` in ``out_dir``."""
    return save(plot(tables_dir), out_dir, stem)
