"""The tables behind paper Fig. 2a-b (issue 16), written beside a network ablation's tables: the single-view
model (SVT) and the multi-view one (MVT++, else MVT) of the lowest seed, on the dataset's first video session.

- ``view_traces.csv``: every frame and view of one keypoint from both models, with the truth where it exists.
  The keypoint: with truth, the one whose SVT error is largest on average; else the one where the two models
  disagree most (the ``rule`` column says which).
- ``view_reprojection.csv``: per frame and model, the mean over views and keypoints of the 3D reprojection
  error (triangulate and reproject through the calibration; uncalibrated: through a per-keypoint PCA of the
  dataset's latent dimension, `benchmark.network_run.scoring.reprojection_error`).
- ``view_frames.csv``: the frame where SVT's reprojection error is largest, every view and keypoint of both
  models with the truth and the view's video file, for the "one instance in every view" row.

`figures/view_traces.py` draws them.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.ablations.common import member_predictions
from benchmark.ablations.request import AblationRequest
from benchmark.core.tracking import write_table_atomic

__all__ = ["SINGLE", "MULTI", "pick_runs", "view_trace_tables", "write_view_traces"]

SINGLE = "svt"
MULTI = ("mvt_pp", "mvt")  # the first present is drawn


def pick_runs(runs) -> dict[str, object]:
    """``{method: run}`` of SVT and the first multi-view method present, at the lowest seed of the first
    n_train; empty when either is missing."""
    by = {}
    for run in runs:
        p = run.data.params
        by.setdefault((p.get("method"), str(p.get("n_train"))), []).append(run)
    n_trains = [n for (m, n) in by if m == SINGLE]
    for n in n_trains:
        multi = next((m for m in MULTI if (m, n) in by), None)
        if multi is not None:
            lowest = {m: min(by[(m, n)], key=lambda r: int(r.data.params.get("seed", 0))) for m in (SINGLE, multi)}
            return lowest
    return {}


def view_trace_tables(
    ds, preds: dict[str, np.ndarray], session: str, truth: np.ndarray | None, in_frame: np.ndarray | None = None
) -> dict:
    """The three tables from each model's video predictions ``(T, V, K, 2)``; ``in_frame (T, V, K)``: where the
    truth lies inside the image (the keypoint rule scores only those entries)."""
    (single, xy_s), (multi, xy_m) = preds.items()
    T = int(min(len(xy_s), len(xy_m), len(truth) if truth is not None else len(xy_s)))
    models = {single: xy_s[:T], multi: xy_m[:T]}
    truth = truth[:T] if truth is not None else None
    k, rule, score = _trace_keypoint(models, truth, in_frame[:T] if in_frame is not None else None)
    columns = {"dataset": ds.name, "session": session}
    per_frame = _reprojection_per_frame(ds, models)
    return {
        "view_traces": _trace_table(ds, models, truth, columns, k=k, rule=rule, score=score),
        "view_reprojection": pd.concat(
            [
                pd.DataFrame({**columns, "method": m, "frame": np.arange(T), "reprojection_error": err})
                for m, err in per_frame.items()
            ],
            ignore_index=True,
        ),
        "view_frames": _frame_table(ds, models, truth, columns, worst=per_frame[single]),
    }


def _trace_keypoint(models: dict[str, np.ndarray], truth: np.ndarray | None, in_frame) -> tuple[int, str, float]:
    """``(keypoint index, rule, score)`` of the keypoint to trace: with truth, the one whose mean single-view
    error over its in-frame entries is largest; else the one where the two models disagree most on average."""
    # lazy: benchmark.evaluation brings scipy and jaxtyping, only when traces are written
    from benchmark.evaluation.metrics import pixel_error

    (single, xy_s), (multi, xy_m) = models.items()
    if truth is not None:
        err = pixel_error(xy_s, truth)
        if in_frame is not None:
            err = np.where(in_frame, err, np.nan)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)  # a keypoint never in frame: NaN, never chosen
            score = np.nanmean(err, axis=(0, 1))
        rule = f"largest mean {single} error against the truth, in-frame entries (px)"
    else:
        score = np.nanmean(pixel_error(xy_s, xy_m), axis=(0, 1))
        rule = f"largest mean distance between {single} and {multi} (px)"
    k = int(np.argmax(np.nan_to_num(score, nan=-np.inf)))
    return k, rule, float(score[k])


def _trace_table(ds, models: dict, truth, columns: dict, *, k: int, rule: str, score: float) -> pd.DataFrame:
    """``view_traces``: every frame and view of keypoint ``k`` from both models, with the truth where it exists."""
    T = len(next(iter(models.values())))
    views = list(ds.view_names)
    frame, view = np.meshgrid(np.arange(T), np.arange(len(views)), indexing="ij")
    return pd.concat(
        [
            pd.DataFrame(
                {
                    **columns,
                    "method": method,
                    "frame": frame.ravel(),
                    "view": np.asarray(views)[view.ravel()],
                    "keypoint": list(ds.keypoint_names)[k],
                    "x": xy[:, :, k, 0].ravel(),
                    "y": xy[:, :, k, 1].ravel(),
                    "truth_x": truth[:, :, k, 0].ravel() if truth is not None else np.nan,
                    "truth_y": truth[:, :, k, 1].ravel() if truth is not None else np.nan,
                    "rule": rule,
                    "score": score,
                }
            )
            for method, xy in models.items()
        ],
        ignore_index=True,
    )


def _reprojection_per_frame(ds, models: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """``{method: (T,)}``: per frame, the mean 3D reprojection error over views and keypoints (NaN where it cannot
    be computed)."""
    # lazy: benchmark.network_run.scoring brings scipy and jaxtyping, only when traces are written
    from benchmark.network_run.scoring import reprojection_error

    out = {}
    for method, xy in models.items():
        err = reprojection_error(ds, xy)
        out[method] = np.nanmean(err, axis=(1, 2)) if err is not None else np.full(len(xy), np.nan)
    return out


def _frame_table(ds, models: dict, truth, columns: dict, *, worst: np.ndarray) -> pd.DataFrame:
    """``view_frames``: the frame where ``worst``, the single-view model's per-frame reprojection error, is largest
    (frame 0 where no frame has one), every view and keypoint of both models with the truth and the view's video
    file."""
    single = next(iter(models))
    t = int(np.nanargmax(worst)) if np.isfinite(worst).any() else 0
    videos = ds.videos.get(columns["session"], {})
    rows = []
    for method, xy in models.items():
        for v, name in enumerate(list(ds.view_names)):
            for j, kp in enumerate(list(ds.keypoint_names)):
                rows.append(
                    {
                        **columns,
                        "method": method,
                        "frame": t,
                        "view": name,
                        "keypoint": kp,
                        "x": xy[t, v, j, 0],
                        "y": xy[t, v, j, 1],
                        "truth_x": truth[t, v, j, 0] if truth is not None else np.nan,
                        "truth_y": truth[t, v, j, 1] if truth is not None else np.nan,
                        "video": str(videos.get(name, "")),
                        "rule": f"largest mean {single} reprojection error (px)",
                        "score": float(worst[t]),
                    }
                )
    return pd.DataFrame(rows)


def write_view_traces(req: AblationRequest, tracker, runs, tables_dir: Path) -> list[Path]:
    """Write the tables for the ablation's dataset (nothing without SVT and a multi-view run, or their video
    predictions)."""
    # lazy: benchmark.evaluation and the loaders bring scipy and jaxtyping, only for the traces
    from benchmark.evaluation.entries import video_truth, video_visibility
    from benchmark.network_run.shared import load_or_make_dataset

    ds = load_or_make_dataset(req.dataset)
    chosen = pick_runs([r for r in runs if r.data.params.get("dataset") == ds.name])
    if not chosen:
        return []
    sessions = sorted(ds.videos)
    if not sessions:
        return []
    session = sessions[0]
    wanted = {f"{part}.csv" for part in (f"predictions/video_{session}_{v}" for v in ds.view_names)}
    for run in chosen.values():  # runs trained with predict.videos=false have no video to trace
        logged = {a.path for a in tracker.client.list_artifacts(run.info.run_id, "predictions")}
        if not wanted <= logged:
            print(
                f"[bench run] notice: {run.data.params.get('method')} seed {run.data.params.get('seed')} has no "
                f"predictions of video {session} (predict.videos=false?): Fig. 2a-b's tables are left out",
                flush=True,
            )
            return []
    preds = {
        m: member_predictions(tracker, r.data.tags["config_hash"], f"video_{session}", list(ds.view_names))[0]
        for m, r in chosen.items()
    }
    truth = video_truth(ds.root, session)
    in_frame = video_visibility(ds.root, session, in_frame_only=True)
    tables = view_trace_tables(ds, preds, session, truth, in_frame)
    paths = []
    for name, table in tables.items():
        path = Path(tables_dir) / f"{name}.csv"
        write_table_atomic(table, path)
        paths.append(path)
    return paths
