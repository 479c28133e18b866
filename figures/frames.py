"""Paper Fig. 3c-e: example frames with crosses, the ensemble median ± its ensemble s.d. in orange and mvEKS
(with inflation) ± its posterior predictive s.d. in green, the truth as a black x where it exists, in three
cases chosen by rule (`benchmark.ablations.panels`; each panel's title gives the rule and its number):
the views agree; they disagree and inflation corrects the error; a confident error stays but its variance
is inflated.

Reads ``panel_frames.csv``; the video frame is read from the path in the table when the file is there.
"""

from __future__ import annotations

import textwrap
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from figures.common import read_table, save
from figures.inflation import COLORS, video_frame

__all__ = ["plot", "render", "CASES", "CROSS_METHODS"]

CASES = {
    "agree": "views agree",
    "corrected": "views disagree, inflation corrects",
    "confident_wrong": "confident error, variance inflated",
}
CROSS_METHODS = ("ensemble median", "mvEKS + inflation")
HALF = 16  # crop half-width in pixels around the truth (else the median)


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
            if image is not None:
                ax.imshow(image, cmap="gray")
            for method in CROSS_METHODS:
                row = rows[rows["method"] == method].iloc[0]
                ax.errorbar(
                    row["x"],
                    row["y"],
                    xerr=np.sqrt(row["var_x"]),
                    yerr=np.sqrt(row["var_y"]),
                    fmt="+",
                    color=COLORS[method],
                    ms=10,
                    mew=1.8,
                    capsize=2,
                    label=f"{method} ± s.d.",
                )
            centre = (first["truth_x"], first["truth_y"])
            if np.isfinite(centre).all():
                ax.plot(*centre, "x", color="black", ms=6, mew=1.2, label="truth")
            else:
                centre = (first["x"], first["y"])
            ax.set_xlim(centre[0] - HALF, centre[0] + HALF)
            ax.set_ylim(centre[1] + HALF, centre[1] - HALF)
            ax.set_xticks([])
            ax.set_yticks([])
            rule = textwrap.fill(f"{first['rule']} = {first['score']:.3g}", 48)
            ax.set_title(
                f"{title}\n{dataset} {first['session']} frame {first['frame']}, {first['view']}, "
                f"{first['keypoint']}\n{rule}",
                fontsize=7,
            )
        axes[d, 0].legend(frameon=False, fontsize=7, loc="lower left")
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path, stem: str = "eks_frames") -> list[Path]:
    """``<stem>.png`` and ``<stem>.pdf`` in ``out_dir``."""
    return save(plot(tables_dir), out_dir, stem)
