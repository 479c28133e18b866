"""Appendix "variance inflation resolves cross-view inconsistencies": traces of one keypoint (x coordinate) from
the ensemble median, mvEKS and mvEKS + inflation in two views, the truth as a thin black line where it
exists, stretches where the keypoint is hidden shaded; below, the squared Mahalanobis distance of each
view to the other views' prediction with the inflation threshold; at the bottom, a frame strip over the
longest occlusion with the crosses of the three methods (where the session's video is there). Shaded: the
renderer's hidden frames, or on real data the frames whose distance exceeds the threshold.

Reads ``panel_traces.csv`` and ``panel_frames.csv`` (`benchmark.ablations.panels`); draws, never computes a
model. Colours (Okabe-Ito, colour-blind safe) keep the paper's roles: ensemble median orange, mvEKS green.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from matplotlib.figure import Figure

from figures.common import read_table, save

__all__ = ["plot", "render", "COLORS", "trace_views", "video_frame", "hidden_frames"]

COLORS = {"ensemble median": "#E69F00", "mvEKS": "#56B4E9", "mvEKS + inflation": "#009E73", "truth": "black"}
STYLES = {"ensemble median": "-", "mvEKS": "--", "mvEKS + inflation": "-"}
THRESHOLD = 5.0  # the inflation's default threshold on the squared distance (`methods.postprocess.inflation`)


def trace_views(traces: pd.DataFrame, frames: pd.DataFrame | None, n: int = 2) -> list[str]:
    """The views drawn: the strip's view first, then those with the most inflated entries."""
    counts = traces[traces["method"] == "mvEKS + inflation"].groupby("view", sort=False)["n_doublings"]
    order = list(counts.apply(lambda d: int((d > 0).sum())).sort_values(ascending=False, kind="stable").index)
    if frames is not None and (frames["case"] == "strip").any():
        first = frames.loc[frames["case"] == "strip", "view"].iloc[0]
        order = [first] + [v for v in order if v != first]
    return order[:n]


def video_frame(path, index: int) -> np.ndarray | None:
    """Frame ``index`` (RGB) of a video file, None when the file is not there."""
    if not isinstance(path, str) or not Path(path).is_file():
        return None
    # lazy: methods.video brings OpenCV, only where a frame is drawn
    from methods.video import iter_video_frames

    for i, (image,) in enumerate(iter_video_frames([path], index + 1)):
        if i == index:
            return image
    return None


def hidden_frames(part: pd.DataFrame) -> np.ndarray:
    """Frames shaded as hidden: the renderer's visibility, else (real data) a distance over the threshold."""
    if part["visible"].notna().any():
        return part["visible"].to_numpy() == 0
    return np.nan_to_num(part["mahalanobis"].to_numpy(), nan=0.0) > THRESHOLD


def _shade_hidden(ax, part: pd.DataFrame) -> None:
    hidden = hidden_frames(part)
    if not hidden.any():
        return
    frames = part["frame"].to_numpy()
    edges = np.flatnonzero(np.diff(np.r_[0, hidden.astype(int), 0]))
    for start, stop in zip(edges[::2], edges[1::2]):
        ax.axvspan(frames[start] - 0.5, frames[stop - 1] + 0.5, color="0.88", lw=0, zorder=0)


def _dataset_rows(fig, grid, traces: pd.DataFrame, frames: pd.DataFrame | None, dataset: str) -> None:
    views = trace_views(traces, frames)
    keypoint = traces["keypoint"].iloc[0]
    axes = [fig.add_subplot(grid[i]) for i in range(len(views) + 1)]
    for ax, view in zip(axes, views):
        part = traces[traces["view"] == view]
        base = part[part["method"] == "ensemble median"].sort_values("frame")
        _shade_hidden(ax, base)
        if base["truth_x"].notna().any():
            ax.plot(base["frame"], base["truth_x"], color=COLORS["truth"], lw=0.6, label="truth")
        for method in COLORS:
            if method == "truth":
                continue
            line = part[part["method"] == method].sort_values("frame")
            ax.plot(line["frame"], line["x"], STYLES[method], color=COLORS[method], lw=1.2, label=method)
        ax.set_ylabel(f"{view}\n{keypoint} x (px)")
        ax.set_title(f"{dataset}, session {part['session'].iloc[0]}: {keypoint} in {view}", fontsize=9)
    axes[0].legend(frameon=False, fontsize=7, ncol=4)
    ax = axes[-1]
    for view, style in zip(views, ("-", ":")):
        line = traces[(traces["view"] == view) & (traces["method"] == "mvEKS + inflation")].sort_values("frame")
        ax.plot(line["frame"], line["mahalanobis"], style, color="0.3", lw=1.0, label=view)
    ax.axhline(THRESHOLD, color="#D55E00", lw=1, ls="--", label="inflation threshold")
    ax.set_yscale("log")
    ax.set_ylabel("squared Mahalanobis\ndistance")
    ax.set_xlabel("frame")
    ax.legend(frameon=False, fontsize=7)


def _strip_row(fig, grid, frames: pd.DataFrame) -> None:
    strip = frames[frames["case"] == "strip"]
    shown = list(dict.fromkeys(strip["frame"]))
    rule = strip["rule"].iloc[0]
    for i, t in enumerate(shown):
        ax = fig.add_subplot(grid[i])
        rows = strip[strip["frame"] == t]
        image = video_frame(rows["video"].iloc[0] if "video" in rows else None, int(t))
        if image is not None:
            ax.imshow(image, cmap="gray")
        for _, row in rows.iterrows():
            ax.plot(row["x"], row["y"], "+", color=COLORS[row["method"]], ms=9, mew=1.6)
        if rows["truth_x"].notna().any():
            ax.plot(rows["truth_x"].iloc[0], rows["truth_y"].iloc[0], "x", color="black", ms=5, mew=1)
        ax.set_title(f"frame {t}", fontsize=8)
        ax.set_xticks([])
        ax.set_yticks([])
        if image is None:
            ax.invert_yaxis()
    fig.text(0.5, 0.01, f"frame strip ({strip['view'].iloc[0]}): {rule} = {strip['score'].iloc[0]:g}", ha="center",
             fontsize=8)  # fmt: skip


def plot(tables_dir: Path) -> Figure:
    """The figure, from ``panel_traces.csv`` and ``panel_frames.csv`` in ``tables_dir``."""
    traces = read_table(tables_dir, "panel_traces.csv")
    frames = read_table(tables_dir, "panel_frames.csv")
    if traces is None:
        raise FileNotFoundError(f"{tables_dir}: panel_traces.csv is needed")
    datasets = list(dict.fromkeys(traces["dataset"]))
    fig = plt.figure(figsize=(12, 7.5 * len(datasets)))
    outer = fig.add_gridspec(len(datasets), 1)
    for d, dataset in enumerate(datasets):
        part = traces[traces["dataset"] == dataset]
        fpart = frames[frames["dataset"] == dataset] if frames is not None else None
        strip = fpart[fpart["case"] == "strip"] if fpart is not None else None
        has_strip = strip is not None and any(  # real ensembles without video have no frame strip
            isinstance(p, str) and Path(p).is_file() for p in strip["video"].dropna()
        )
        inner = outer[d].subgridspec(2 if has_strip else 1, 1, height_ratios=[3, 1] if has_strip else [1], hspace=0.3)
        n_views = len(trace_views(part, fpart))
        _dataset_rows(fig, inner[0].subgridspec(n_views + 1, 1, hspace=0.45), part, fpart, dataset)
        if has_strip:
            n = fpart.loc[fpart["case"] == "strip", "frame"].nunique()
            _strip_row(fig, inner[1].subgridspec(1, n, wspace=0.05), fpart)
    return fig


def render(tables_dir: Path, out_dir: Path, stem: str = "eks_inflation") -> list[Path]:
    """``<stem>.png`` and ``<stem>.pdf`` in ``out_dir``."""
    return save(plot(tables_dir), out_dir, stem)
