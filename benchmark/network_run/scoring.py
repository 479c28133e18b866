"""Scoring of one network run (its result): train through `benchmark.network_run.train`, predict, and score the test
frames and, with the renderer's truth, the videos against the mean-pose floor; log it all to the open MLflow run.

This module and `benchmark.network_run.train` are a network run's code (`benchmark.network_run.spec.NETWORK_CODE`):
a change here makes finished network runs stale; the ablation loop, its printing and its tables do not.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from benchmark.core.run_layout import RunFolder
from benchmark.core.sentinels import ALL
from benchmark.core.tracking import RunKey, Tracker
from benchmark.evaluation.entries import entry_table, long_rows, pose_floor_rows, video_truth
from benchmark.evaluation.metrics import pca_reprojection_error, pixel_error, reprojection_error_2d

__all__ = ["train_and_score", "reprojection_error", "warn_below_floor", "video_entries"]


def train_and_score(spec, train_cfg, tracker: Tracker, experiment: str, *, key: RunKey, resolved, ds) -> dict:
    """One network run's body: train, predict, score the test frames (and videos with ground truth), log.

    Returns:
        The training summary (`benchmark.network_run.train.train_one`).
    """
    # lazy: the loaders and the training code bring OmegaConf; the ablations import this without
    from benchmark.loaders.splits import split_datasets
    from benchmark.network_run.shared import labels_in_original, load_run_predictions, mean_pose_of, split_for_run
    from benchmark.network_run.train import train_one

    params = {
        "method": spec.name,
        "dataset": resolved["dataset"]["name"],
        "seed": spec.seed,
        "n_train": spec.n_train,
        "backbone": resolved["backbone"]["name"],
        "profile": resolved.get("profile_name"),
        "overrides": " ".join(spec.overrides),
    }
    with tracker.run(experiment, f"{spec.name}-{params['dataset']}-s{spec.seed}-n{spec.n_train}", key, params) as log:
        summary = train_one(train_cfg, spec.seed)
        log.params(
            {
                "n_train_used": summary["n_train"],
                "n_val": summary["n_val"],
                "n_test": summary["n_test"],
                "backbone_init": summary["backbone_init"],
                "in_domain": bool(summary.get("in_domain", False)),
            }
        )
        train, _, test = split_datasets(ds, split_for_run(ds, train_cfg, spec.seed, train_cfg.n_train))
        mean = mean_pose_of(train)  # the floor: the training labels' mean pose (in each frame's box when cropped)
        pred, _ = load_run_predictions([summary["run_dir"]], "test", ds.view_names)
        entries = entry_table(
            pred[0],
            labels_in_original(test),
            method=spec.name,
            dataset=ds.name,
            seed=spec.seed,
            n_train=summary["n_train"],
            frames=test.frame_ids,
            views=ds.view_names,
            keypoints=ds.keypoint_names,
        )
        truth, floor = labels_in_original(test), mean.predict(test)
        entries["mean_pose_error"] = pixel_error(floor, truth).ravel()
        table = pd.concat([long_rows(entries, "pixel_error"), pose_floor_rows(entries, pred[0], truth, floor)])
        reprojection = reprojection_error(ds, pred[0])
        if reprojection is not None:
            entries["reprojection_error"] = reprojection.ravel()  # same (frame, view, keypoint) order
            table = pd.concat(
                [table, long_rows(entries, "reprojection_error", "reprojection_error")], ignore_index=True
            )
        video = video_entries(spec, ds, summary, mean)
        if video is not None:
            on_video, video_pred, video_truth_xy, video_mean = video
            video_floor = pose_floor_rows(on_video, video_pred, video_truth_xy, video_mean, prefix="video_")
            table = pd.concat([table, long_rows(on_video, "video_pixel_error"), video_floor], ignore_index=True)
        table = table.reset_index(drop=True)
        warn_below_floor(spec, table)
        log.metrics(
            {
                "test_pixel_error": float(np.nanmean(entries["error"])),
                "train_seconds": summary["train_seconds"],
                "seconds_per_step": summary["seconds_per_step"],
                **{f"{k}_pixel_error": v for k, v in summary["pixel_error"].items()},
            }
        )
        log.table(table)
        log.csv(entries, "entries.csv")
        folder = RunFolder(summary["run_dir"])
        log.files(sorted(folder.predictions.glob("*.csv")), "predictions")
        for extra in (folder.curves, folder.summary):
            if extra.exists():
                log.files([extra])
    return summary


def reprojection_error(ds, pred: np.ndarray) -> np.ndarray | None:
    """Cross-view consistency of predictions ``(N, V, K, 2)``: triangulate and reproject when calibrated
    (one rig for the dataset), else reproject through a per-keypoint PCA of the dataset's latent dimension."""
    if ds.calibrated:
        try:
            rig = ds.rig.subset(ds.view_names)
        except (ValueError, KeyError):  # per-session rigs that differ: no single rig to score with
            return None
        return reprojection_error_2d(pred, rig)[0]
    latent_dim = int(ds.meta.get("latent_dim", 3))
    return pca_reprojection_error(pred, latent_dim) if latent_dim < 2 * len(ds.view_names) else None


def warn_below_floor(spec, table: pd.DataFrame) -> None:
    """Name a run that does not beat the mean pose by 2x on its test frames, with its smallest per-view slope
    (near 0: it predicts the average pose; near 1: it tracks the pose, but coarsely)."""
    overall = table[(table["metric"] == "pose_ratio") & (table["view"] == ALL)]["value"]
    if len(overall) and np.isfinite(overall.iloc[0]) and overall.iloc[0] > 0.5:
        slopes = table[(table["metric"] == "pose_slope") & (table["view"] != ALL)]["value"].to_numpy(float)
        slope = f", smallest per-view slope {np.nanmin(slopes):.2f}" if np.isfinite(slopes).any() else ""
        print(
            f"[bench run] warning: {spec.name} seed {spec.seed} does not beat the mean pose by 2x "
            f"(error / mean-pose error = {overall.iloc[0]:.2f}{slope}): its numbers say little about the method",
            flush=True,
        )


def video_entries(spec, ds, summary, mean) -> tuple[pd.DataFrame, np.ndarray, np.ndarray, np.ndarray] | None:
    """Score video predictions against the renderer's ground truth (synthetic datasets only): the entries, the
    stacked predictions and truth ``(T, V, K, 2)`` over the sessions, and the `MeanPose` ``mean`` on the same
    frames (in the boxes the top-down run cut each frame at when cropped)."""
    # lazy: the loaders and the detector code bring OmegaConf; the ablations import this without
    from benchmark.network_run.shared import load_run_predictions
    from benchmark.network_run.topdown import read_video_boxes

    frames, preds, truths, floors = [], [], [], []
    for session in sorted(ds.videos):
        truth = video_truth(ds.root, session)
        pred_file = RunFolder(summary["run_dir"]).video_prediction(session, ds.view_names[0])
        if truth is None or not pred_file.exists():
            continue
        pred, _ = load_run_predictions([summary["run_dir"]], f"video_{session}", ds.view_names)
        t = min(len(truth), pred.shape[1])
        preds.append(pred[0, :t])
        truths.append(truth[:t])
        boxes = read_video_boxes(summary["run_dir"], session, ds.view_names) if mean.in_box else None
        floors.append(mean.for_frames(t, boxes))
        frames.append(
            entry_table(
                pred[0, :t],
                truth[:t],
                method=spec.name,
                dataset=ds.name,
                seed=spec.seed,
                n_train=summary["n_train"],
                frames=[f"{session}/{i}" for i in range(t)],
                views=ds.view_names,
                keypoints=ds.keypoint_names,
            )
        )
    if not frames:
        return None
    return pd.concat(frames, ignore_index=True), np.concatenate(preds), np.concatenate(truths), np.concatenate(floors)
