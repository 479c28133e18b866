"""The evaluation stage: one per-entry table for any prediction set, and the long table built from it.

Every runner scores through here. An *entry* is one (frame, view, keypoint) of a prediction set:

    method, dataset, seed, n_train, frame, view, keypoint, x, y, error [, esd]

``error`` is the pixel distance to the truth (labels for labeled frames, the renderer's 2D for video frames,
:func:`video_truth`), ``esd`` the e.s.d. difficulty pooled over every model and seed that predicted the same
entry (`benchmark.evaluation.metrics.ensemble_std`, the one e.s.d.). :func:`long_rows` averages entries into
the long metrics table (docs/design.md §7). :func:`mean_pose` is the trivial baseline every learned result is read
beside: the training labels' mean pose per view and keypoint.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.core.sentinels import ALL
from benchmark.core.tracking import LONG_COLUMNS
from benchmark.evaluation.metrics import ensemble_std, pixel_error

__all__ = [
    "MEAN_POSE",
    "pose_slopes",
    "pose_floor_rows",
    "floor_summary",
    "ENTRY_COLUMNS",
    "ENTRY_KEYS",
    "entry_table",
    "long_rows",
    "pooled_esd",
    "video_truth",
    "video_truth_path",
    "video_visibility",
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


def video_visibility(
    root: str | Path, session: str, n_frames: int | None = None, in_frame_only: bool = False
) -> np.ndarray | None:
    """The renderer's visibility ``(T, V, K)`` of a video session (not occluded and inside the frame; with
    ``in_frame_only``, inside the frame whether occluded or not); None for real data."""
    path = video_truth_path(root, session)
    if not path.exists():
        return None
    with np.load(path) as gt:
        seen = np.asarray(gt["in_frame"], bool)
        if not in_frame_only:
            seen = seen & np.asarray(gt["visible"], bool)
    return seen if n_frames is None else seen[:n_frames]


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
                grouped[col] = ALL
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
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return np.nanmean(np.asarray(train_labels, float), axis=0)


MEAN_POSE = "mean pose"  # the trivial baseline's method name in curves and figures


def pose_slopes(pred: np.ndarray, truth: np.ndarray, mean: np.ndarray) -> np.ndarray:
    """Per view, the slope of ``pred - mean`` on ``truth - mean`` (least squares through the origin, x and y
    pooled, entries with NaN left out): 1 tracks the pose, 0 predicts the mean pose whatever the animal does.

    Args:
        pred, truth: ``(N, V, K, 2)``; mean: ``(V, K, 2)`` (:func:`mean_pose` of the training labels), or
            the baseline per frame ``(N, V, K, 2)`` (`benchmark.network_run.shared.MeanPose.predict`: in each
            frame's box on cropped data).

    Returns:
        ``(V,)`` slopes (NaN for a view without finite entries).
    """
    dp, dt = np.asarray(pred, float) - mean, np.asarray(truth, float) - mean
    ok = np.isfinite(dp) & np.isfinite(dt)
    num = np.where(ok, dp * dt, 0.0).sum(axis=(0, 2, 3))
    den = np.where(ok, dt * dt, 0.0).sum(axis=(0, 2, 3))
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(den > 0, num / den, np.nan)


def floor_summary(pred: np.ndarray, truth: np.ndarray, mean: np.ndarray, views) -> dict:
    """One split's floor as ``summary.json`` keeps it: ``mean_pose_error`` (the mean pose on the same entries),
    ``pose_ratio`` (the prediction's error over it) and ``pose_slope`` per view (:func:`pose_slopes`)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # splits without a finite entry: NaN
        error = float(np.nanmean(pixel_error(pred, truth)))
        floor_error = float(np.nanmean(pixel_error(np.broadcast_to(mean, np.shape(truth)), truth)))
    return {
        "mean_pose_error": floor_error,
        "pose_ratio": error / floor_error if floor_error > 0 else float("nan"),
        "pose_slope": {v: float(s) for v, s in zip(views, pose_slopes(pred, truth, mean))},
    }


def pose_floor_rows(
    entries: pd.DataFrame, pred: np.ndarray, truth: np.ndarray, mean: np.ndarray, prefix: str = ""
) -> pd.DataFrame:
    """The mean-pose floor beside a run's pixel error, as long rows: ``<prefix>mean_pose_error`` (the mean pose
    scored on the same entries, per view/keypoint/overall), ``<prefix>pose_ratio`` (error / floor, per view and
    overall: below 0.5 beats the floor by 2x) and ``<prefix>pose_slope`` (:func:`pose_slopes`, per view; the
    overall row is the smallest view's).

    Args:
        entries: the run's :func:`entry_table` of ``pred`` against ``truth`` (its key columns are reused).
    """
    floor = entries.assign(error=pixel_error(np.broadcast_to(mean, np.shape(truth)), truth).ravel())
    floor_rows = long_rows(floor, f"{prefix}mean_pose_error")
    error_rows = long_rows(entries, "ratio")
    by = ["method", "dataset", "seed", "n_train", "view", "keypoint"]
    ratio = error_rows.merge(floor_rows[by + ["value"]], on=by, suffixes=("", "_floor"))
    ratio = ratio[ratio["keypoint"] == ALL].assign(value=lambda t: t["value"] / t["value_floor"])
    ratio = ratio.drop(columns="value_floor").assign(metric=f"{prefix}pose_ratio")
    slopes = pose_slopes(pred, truth, mean)
    first = entries.iloc[0]
    keys = {k: first[k] for k in ("method", "dataset", "seed", "n_train")}
    views = list(dict.fromkeys(entries["view"]))
    slope = pd.DataFrame(
        [{**keys, "view": v, "keypoint": ALL, "metric": f"{prefix}pose_slope", "value": float(s)}
         for v, s in zip(views, slopes)]
        + [{**keys, "view": ALL, "keypoint": ALL, "metric": f"{prefix}pose_slope", "value": float(np.nanmin(slopes))
            if np.isfinite(slopes).any() else np.nan}]
    )  # fmt: skip
    return pd.concat([floor_rows, ratio[LONG_COLUMNS], slope[LONG_COLUMNS]], ignore_index=True)
