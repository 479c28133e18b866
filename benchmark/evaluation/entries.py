"""The evaluation stage: one per-entry table for any prediction set, and the long table built from it.

Every runner scores through here. An *entry* is one (frame, view, keypoint) of a prediction set:

    method, dataset, seed, n_train, frame, view, keypoint, x, y, error [, esd]

``error`` is the pixel distance to the truth (labels for labeled frames, the renderer's 2D for video frames,
:func:`video_truth`), ``esd`` the e.s.d. difficulty pooled over every model and seed that predicted the same
entry (`benchmark.evaluation.metrics.ensemble_std`, the one e.s.d.). :func:`long_rows` averages entries into
the long metrics table (DESIGN §7). :func:`mean_pose` is the trivial baseline every learned result is read
beside: the training labels' mean pose per view and keypoint.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.evaluation.metrics import ensemble_std, pixel_error
from benchmark.tracking import LONG_COLUMNS

__all__ = [
    "ENTRY_COLUMNS",
    "ENTRY_KEYS",
    "entry_table",
    "long_rows",
    "pooled_esd",
    "video_truth",
    "video_truth_path",
    "mean_pose",
]

ENTRY_COLUMNS = ["method", "dataset", "seed", "n_train", "frame", "view", "keypoint", "x", "y", "error"]
ENTRY_KEYS = ["frame", "view", "keypoint"]


def video_truth_path(root: str | Path, session: str) -> Path:
    """Where the renderer writes a video session's ground truth (synthetic datasets)."""
    return Path(root) / "ground_truth" / "videos" / f"{session}.npz"


def video_truth(root: str | Path, session: str, n_frames: int | None = None) -> np.ndarray | None:
    """The renderer's true 2D ``(T, V, K, 2)`` of a video session (its first ``n_frames``); None for real data."""
    path = video_truth_path(root, session)
    if not path.exists():
        return None
    with np.load(path) as gt:
        uv = np.asarray(gt["uv"], float)
    return uv if n_frames is None else uv[:n_frames]


def entry_table(
    pred: np.ndarray,
    truth: np.ndarray,
    *,
    method: str,
    dataset: str,
    seed: int,
    n_train,
    frames: Sequence,
    views: Sequence[str],
    keypoints: Sequence[str],
    esd: np.ndarray | None = None,
) -> pd.DataFrame:
    """One row per (frame, view, keypoint) of ``pred`` ``(N, V, K, 2)`` scored against ``truth`` (same shape).

    Args:
        frames: ``N`` frame ids (image paths, or ``<session>/<index>`` for video frames).
        esd: optional ``(N, V, K)`` difficulty, added as column ``esd``.
    """
    n, v, k, _ = pred.shape
    grid = np.meshgrid(np.arange(n), np.arange(v), np.arange(k), indexing="ij")
    table = pd.DataFrame(
        {
            "method": method,
            "dataset": dataset,
            "seed": seed,
            "n_train": n_train,
            "frame": np.asarray(frames)[grid[0].ravel()],
            "view": np.asarray(views)[grid[1].ravel()],
            "keypoint": np.asarray(keypoints)[grid[2].ravel()],
            "x": pred[..., 0].ravel(),
            "y": pred[..., 1].ravel(),
            "error": pixel_error(pred, truth).ravel(),
        }
    )
    if esd is not None:
        table["esd"] = np.asarray(esd, float).ravel()
    return table


def long_rows(entries: pd.DataFrame, metric: str, value_column: str = "error") -> pd.DataFrame:
    """Mean of ``value_column`` per (view, keypoint), per view, per keypoint and overall (``"all"``)."""
    keys = ["method", "dataset", "seed", "n_train"]
    parts = []
    for by in (["view", "keypoint"], ["view"], ["keypoint"], []):
        grouped = entries.groupby(keys + by, dropna=False)[value_column].mean().reset_index()
        for col in ("view", "keypoint"):
            if col not in by:
                grouped[col] = "all"
        parts.append(grouped)
    table = pd.concat(parts, ignore_index=True).rename(columns={value_column: "value"})
    table["metric"] = metric
    return table[LONG_COLUMNS]


def pooled_esd(entries: pd.DataFrame) -> np.ndarray:
    """The e.s.d. of every row of an entry table, pooled over all runs (method, seed) that predicted the
    same (dataset, n_train, frame, view, keypoint): :func:`ensemble_std` of their ``x, y``."""
    out = np.full(len(entries), np.nan)
    for _, group in entries.groupby(["dataset", "n_train"], sort=False):
        entry = group.groupby(ENTRY_KEYS, sort=False).ngroup().to_numpy()
        run = group.groupby(["method", "seed"], sort=False).ngroup().to_numpy()
        stacked = np.full((run.max() + 1, entry.max() + 1, 2), np.nan)
        stacked[run, entry] = group[["x", "y"]].to_numpy(float)
        out[entries.index.get_indexer(group.index)] = ensemble_std(stacked)[entry]
    return out


def mean_pose(train_labels: np.ndarray) -> np.ndarray:
    """The trivial baseline: the per-view, per-keypoint mean ``(V, K, 2)`` of training labels ``(N, V, K, 2)``
    (NaN labels left out; NaN where a keypoint is never labeled in a view)."""
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(np.asarray(train_labels, float), axis=0)
