"""Paired differences over keypoints of one ensemble's post-processors (`docs/results/eks@leave_target_out/`).

    python scripts/paired_by_keypoint.py docs/results/eks@leave_target_out

Reads the folder's ``metrics.csv`` (`bench run ablation=eks`): each keypoint's video error averaged over the
views, for every row of :data:`PAIRS`, ``a - b`` over the keypoints with a 95% t interval and the number of
keypoints where ``a`` is lower. ``members' mean`` is the mean of the ensemble members' errors. Writes
``paired_by_keypoint.csv`` in the folder. One ensemble: the keypoints share frames, so the interval is narrower
than one over seeds would be.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import stats

PAIRS = [
    ("nonlinear EKS", "Anipose"),
    ("nonlinear EKS + inflation", "Anipose"),
    ("Anipose", "triangulation (pairwise median)"),
    ("nonlinear EKS + inflation", "triangulation (pairwise median)"),
    ("Anipose", "ensemble median"),
    ("nonlinear EKS + inflation", "members' mean"),
]
MEMBERS = "members' mean"


def per_keypoint(metrics: pd.DataFrame) -> pd.DataFrame:
    """keypoint x method: the video error averaged over the views, with the members' mean as a column."""
    rows = metrics[
        (metrics["metric"] == "video_pixel_error") & (metrics["view"] != "all") & (metrics["keypoint"] != "all")
    ]
    table = rows.pivot_table(index="keypoint", columns="method", values="value", aggfunc="mean")
    table[MEMBERS] = table[[c for c in table.columns if c.startswith("member ")]].mean(axis=1)
    return table


def paired(table: pd.DataFrame) -> pd.DataFrame:
    out = []
    for a, b in PAIRS:
        diff = (table[a] - table[b]).to_numpy(float)
        low, high = stats.ttest_1samp(diff, 0.0).confidence_interval(0.95)
        out.append(
            {
                "a": a,
                "b": b,
                "n_keypoints": len(diff),
                "diff": diff.mean(),
                "ci95_low": low,
                "ci95_high": high,
                "a_lower_in": int(np.sum(diff < 0)),
            }
        )
    return pd.DataFrame(out)


def main(folder: str) -> None:
    folder = Path(folder)
    result = paired(per_keypoint(pd.read_csv(folder / "metrics.csv")))
    result.to_csv(folder / "paired_by_keypoint.csv", index=False)
    print(result.to_string(index=False))


if __name__ == "__main__":
    main(sys.argv[1])
