"""Paper Fig. 3c-e: example frames with crosses, the ensemble median ± its ensemble s.d. in orange and mvEKS
(with inflation) ± its posterior predictive s.d. in green, the truth as a black x where it exists, in three
cases chosen by rule (`benchmark.ablations.panels`; each panel's title gives the rule and its number):
the views agree; they disagree and inflation corrects the error; a confident error stays but its variance
is inflated.

Reads ``panel_frames.csv``; the video frame is read from the path in the table when the file is there. Each
panel shows the whole view at its own pixels, so the animal is visible, with an inset magnifying the window
that holds the truth and every cross drawn with its error bars (`crop_window`), outlined in the view.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from figures.common import read_table, save
from figures.inflation import COLORS, video_frame

__all__ = ["plot", "render", "crop_window", "CASES", "CROSS_METHODS"]

CASES = {
    "agree": "views agree",
    "corrected": "views disagree, inflation corrects",
    "confident_wrong": "confident error, variance inflated",
}
CROSS_METHODS = ("ensemble median", "mvEKS + inflation")
MARGIN = 3.0  # pixels between the outermost cross or error bar and the inset's edge
MIN_HALF = 6.0  # the inset's least half-side in pixels


def crop_window(xs, ys, margin: float = MARGIN, min_half: float = MIN_HALF) -> tuple[float, float, float, float]:
    """The square ``(x0, x1, y0, y1)`` around every finite point ``(xs[i], ys[i])``, ``margin`` pixels beyond the
    outermost, at least ``2 * min_half`` on a side, centred on the points' bounding box."""
    xs, ys = np.asarray(xs, float), np.asarray(ys, float)
    keep = np.isfinite(xs) & np.isfinite(ys)
    if not keep.any():
        raise ValueError("crop_window: no finite point to frame")
    xs, ys = xs[keep], ys[keep]
    cx, cy = (xs.min() + xs.max()) / 2, (ys.min() + ys.max()) / 2
    half = max(min_half, (xs.max() - xs.min()) / 2 + margin, (ys.max() - ys.min()) / 2 + margin)
    return cx - half, cx + half, cy - half, cy + half


def _draw_crosses(ax, rows, first, big: bool) -> None:
    for method in CROSS_METHODS:
        row = rows[rows["method"] == method].iloc[0]
        ax.errorbar(
            row["x"],
            row["y"],
            xerr=np.sqrt(row["var_x"]),
            yerr=np.sqrt(row["var_y"]),
            fmt="+",
            color=COLORS[method],
            ms=10 if big else 6,
            mew=1.8 if big else 1.2,
            capsize=2,
            label=f"{method} ± s.d.",
        )
    if np.isfinite([first["truth_x"], first["truth_y"]]).all():
        ax.plot(first["truth_x"], first["truth_y"], "x", color="black", ms=6 if big else 4, mew=1.2, label="truth")


def _window_of(rows, first) -> tuple[float, float, float, float]:
    """`crop_window` of the truth and every drawn cross's error-bar ends."""
    xs, ys = [first["truth_x"]], [first["truth_y"]]
    for method in CROSS_METHODS:
        row = rows[rows["method"] == method].iloc[0]
        sx, sy = np.sqrt(row["var_x"]), np.sqrt(row["var_y"])
        xs += [row["x"] - sx, row["x"] + sx, row["x"]]
        ys += [row["y"] - sy, row["y"] + sy, row["y"]]
    return crop_window(xs, ys)


def plot(tables_dir: Path) -> Figure:
    """One row per dataset, one column per case present in ``panel_frames.csv``."""
    frames = read_table(tables_dir, "panel_frames.csv")
    if frames is None:
        raise FileNotFoundError(f"{tables_dir}: panel_frames.csv is needed")
    frames = frames[frames["case"].isin(list(CASES))]
    datasets = list(dict.fromkeys(frames["dataset"]))
    fig, axes = plt.subplots(len(datasets), len(CASES), figsize=(4.2 * len(CASES), 4.6 * len(datasets)),
                             squeeze=False)  # fmt: skip
    for d, dataset in enumerate(datasets):
        for c, (case, title) in enumerate(CASES.items()):
            ax = axes[d, c]
            rows = frames[(frames["dataset"] == dataset) & (frames["case"] == case)]
            if rows.empty:
                ax.set_axis_off()
                ax.set_title(f"{title}: no entry meets the rule", fontsize=8)
                continue
            first = rows.iloc[0]
            image = video_frame(first.get("video"), int(first["frame"]))
            x0, x1, y0, y1 = _window_of(rows, first)
            inset = ax
            if image is not None:  # the whole view, the window outlined and magnified in an inset
                ax.imshow(image, cmap="gray", interpolation="nearest")
                _draw_crosses(ax, rows, first, big=False)
                ax.add_patch(plt.Rectangle((x0, y0), x1 - x0, y1 - y0, fill=False, color="white", lw=0.8))
                ax.set_xlim(-0.5, image.shape[1] - 0.5)
                ax.set_ylim(image.shape[0] - 0.5, -0.5)
                inset = ax.inset_axes([0.52, 0.52, 0.46, 0.46])
                inset.imshow(image, cmap="gray", interpolation="nearest")
                for side in inset.spines.values():
                    side.set_color("white")
            _draw_crosses(inset, rows, first, big=True)
            inset.set_xlim(x0, x1)
            inset.set_ylim(y1, y0)
            for a in {ax, inset}:
                a.set_xticks([])
                a.set_yticks([])
            rule = textwrap.fill(f"{first['rule']} = {first['score']:.3g}", 48)
            ax.set_title(
                f"{title}\n{dataset} {first['session']} frame {first['frame']}, {first['view']}, "
                f"{first['keypoint']}\n{rule}",
                fontsize=7,
            )
        axes[d, 0].legend(frameon=True, fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path, stem: str = "eks_frames") -> list[Path]:
    """``<stem>.png`` and ``<stem>.pdf`` in ``out_dir``."""
    return save(plot(tables_dir), out_dir, stem)
