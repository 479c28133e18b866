"""Score a finished network run from its files alone: the test prediction CSVs against the dataset's test
label CSVs, joined by row name (not by position), beside the mean pose of the run's own training rows.

    python scripts/score_run_csvs.py RUN_DIR DATASET_DIR [--out table.csv]

RUN_DIR holds ``predictions/{train,test}_<view>.csv`` (a `bench train` run folder); DATASET_DIR holds
``CollectedData_<view>.csv`` and ``CollectedData_<view>_new.csv`` (the test sessions). Prints, per view and
overall: the network's mean Euclidean error (px), the mean pose's on the same entries, their ratio and the
slope of (prediction - mean) on (truth - mean) (`benchmark.evaluation.entries.pose_slopes`).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.evaluation.entries import pose_slopes
from benchmark.loaders.lp_csv import read_lp_csv


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("run_dir", type=Path)
    parser.add_argument("dataset_dir", type=Path)
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    views = sorted(p.stem.removeprefix("test_") for p in (args.run_dir / "predictions").glob("test_*.csv"))
    rows, preds, truths, means = [], [], [], []
    for view in views:
        test = read_lp_csv(args.run_dir / "predictions" / f"test_{view}.csv")
        train = read_lp_csv(args.run_dir / "predictions" / f"train_{view}.csv")
        labels = read_lp_csv(args.dataset_dir / f"CollectedData_{view}_new.csv")
        train_labels = read_lp_csv(args.dataset_dir / f"CollectedData_{view}.csv")
        at = {name: i for i, name in enumerate(labels.index)}
        truth = labels.xy[[at[name] for name in test.index]]  # joined by row name
        at_train = {name: i for i, name in enumerate(train_labels.index)}
        mean = np.nanmean(train_labels.xy[[at_train[name] for name in train.index]], axis=0)  # (K, 2)
        err = np.linalg.norm(test.xy - truth, axis=-1)
        floor = np.linalg.norm(mean[None] - truth, axis=-1)
        slope = pose_slopes(test.xy[:, None], truth[:, None], mean[None])[0]
        rows.append(
            {
                "view": view,
                "rows": len(test.index),
                "error_px": np.nanmean(err),
                "mean_pose_px": np.nanmean(floor),
                "ratio": np.nanmean(err) / np.nanmean(floor),
                "slope": slope,
            }
        )
        preds.append(test.xy), truths.append(truth), means.append(np.broadcast_to(mean, truth.shape))
    p, t, m = (np.stack(a, axis=1) for a in (preds, truths, means))
    err, floor = np.nanmean(np.linalg.norm(p - t, axis=-1)), np.nanmean(np.linalg.norm(m - t, axis=-1))
    rows.append(
        {
            "view": "all",
            "rows": p.shape[0],
            "error_px": err,
            "mean_pose_px": floor,
            "ratio": err / floor,
            "slope": float(np.min([r["slope"] for r in rows])),
        }
    )
    table = pd.DataFrame(rows)
    print(table.to_string(index=False, float_format=lambda v: f"{v:.3f}"))
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        table.to_csv(args.out, index=False)


if __name__ == "__main__":
    main()
