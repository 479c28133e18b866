"""The body of one `bench train` run: train a network method on a dataset for one seed, then predict.

The command is `benchmark.commands.train` (one run per seed, each registered in the results' MLflow
store). A run: the seeded split (`benchmark.loaders.splits`), `methods.networks.train_network` on
the train/val frames (best validation checkpoint), then predictions of every labeled frame and of
every video, written as Lightning Pose CSVs per view (original image pixels; crops mapped back to
the full frame). Videos of a cropped dataset (labeled crops, full-frame videos) are predicted top-down
(`benchmark.network_run.topdown`): a coarse detector trained once on full frames (cached under
``<results_dir>/networks/<dataset>/detector/<config hash>/``) gives a box per frame and view, the pose
network predicts the crop, and the result is mapped back to full-frame pixels. What the run writes, and
where, is `benchmark.core.run_layout` (checkpoints, curves, the config, the summary, the prediction CSVs per
split and view, the video boxes of cropped datasets).

Seeds of one (dataset, method, backbone, n_train) form the ensemble the post-processors consume
(`benchmark.network_run.shared.load_run_predictions`).
"""

from __future__ import annotations

import json
import time
from typing import Any

import numpy as np

from benchmark.core.config import to_plain
from benchmark.core.progress import step_hook
from benchmark.core.run_layout import RunFolder
from benchmark.core.schema import train_options
from benchmark.evaluation.entries import floor_summary
from benchmark.evaluation.learning import plateau_step, validation_curve
from benchmark.loaders import concat_datasets
from benchmark.loaders.digest import dataset_digest
from benchmark.loaders.predictions import write_predictions
from benchmark.loaders.splits import split_datasets
from benchmark.network_run.pretrain import PretrainRequest, backbone_init, check_in_domain, resolve_backbone
from benchmark.network_run.shared import (
    image_index,
    labels_in_original,
    load_or_make_dataset,
    mean_pose_of,
    resolve_image_size,
    rigs_of,
    run_backbone,
    run_dir_for,
    split_for_run,
)
from benchmark.network_run.topdown import check_detector_settings, detector_settings, predict_dataset_videos

__all__ = ["train_one"]


def train_one(cfg: Any, seed: int) -> dict[str, Any]:
    """Train, predict and summarize one seed; returns the summary (also written as summary.json)."""
    # lazy: methods.networks (torch, Lightning), only when a run trains
    from methods.networks import load_module, train_network

    train_cfg = dict(to_plain(cfg.train))
    options = train_options(train_cfg)  # a bad training option is refused before any data is made
    method, ds = _method_and_dataset(cfg)
    split = split_for_run(ds, cfg, seed, cfg.n_train)
    train, val, test = split_datasets(ds, split)
    n_labeled = len(train)
    mean = mean_pose_of(train)  # the floor every result is read beside
    train = _with_pseudo_labels(train, ds, cfg)
    backbone = run_backbone(cfg)  # e.g. resnet50: the method fixes its backbone's name
    options.image_size = resolve_image_size(train_cfg, cfg.dataset.get("image_size"), train.image_hw[0, 0])
    folder = RunFolder(run_dir_for(cfg, method.name, seed))
    folder.root.mkdir(parents=True, exist_ok=True)
    folder.config.write_text(json.dumps(to_plain(cfg), indent=2, default=str))
    started = time.perf_counter()
    # stops here on an in-domain backbone unless it is allowed
    backbone = resolve_backbone(PretrainRequest.from_config(cfg), backbone)
    in_domain = check_in_domain(cfg.dataset, backbone.get("weights"), allow=True)
    result = train_network(
        method,
        backbone,
        options,
        train,
        val,
        folder.root,
        seed=seed,
        rigs_train=rigs_of(train),
        rigs_val=rigs_of(val),
        on_step=step_hook(),
    )
    module = load_module(result.best_checkpoint)
    predict_cfg = dict(to_plain(cfg.get("predict")) or {})
    batch = int(predict_cfg.get("batch_size", 16))
    errors, floor = _predict_labeled(module, {"train": train, "val": val, "test": test}, mean, folder, batch)
    curve = validation_curve(result.metrics_csv)
    video: dict[str, Any] = {"video_frames": 0}
    if predict_cfg.get("videos", True):  # cropped datasets: top-down through the cached detector
        video = predict_dataset_videos(
            cfg, ds, module, folder, batch_size=batch, max_frames=predict_cfg.get("max_video_frames")
        )
    summary = {
        "dataset": ds.name,
        "method": method.name,
        "backbone": backbone["name"],
        "backbone_init": backbone_init(backbone),
        "in_domain": in_domain,
        "seed": seed,
        "n_train": n_labeled,
        "n_train_asked": cfg.n_train,
        "dataset_digest": dataset_digest(ds),
        "n_pseudo": len(train) - n_labeled,
        "n_val": len(val),
        "n_test": len(test),
        "image_size": list(options.image_size),
        "iterations": result.steps,
        "train_seconds": result.seconds,
        "seconds_per_step": result.seconds / max(1, result.steps),
        "total_seconds": time.perf_counter() - started,
        "pixel_error": errors,
        "val_curve": curve,
        "val_plateau_step": plateau_step(curve),
        "mean_pose": floor,
        **video,
        "checkpoint": str(result.best_checkpoint),
        "run_dir": str(folder.root),
    }
    folder.summary.write_text(json.dumps(summary, indent=2))
    return summary


def _method_and_dataset(cfg: Any):
    """The run's method and dataset, after refusing what cannot train: a method that needs a calibration on an
    uncalibrated dataset, and (cropped datasets with videos) detector settings first used at the videos."""
    # lazy: Hydra and methods.networks (torch, Lightning), only when a run starts
    from hydra.utils import instantiate

    from methods.networks import CalibrationRequired

    method = instantiate(cfg.method, _convert_="all")
    ds = load_or_make_dataset(cfg.dataset)
    if method.needs_calibration and not ds.calibrated:
        raise CalibrationRequired(
            f"method {method.name!r} needs camera calibration (3D augmentation / 3D loss) but dataset "
            f"{ds.name!r} is uncalibrated; pick svt, mvt, mvt_patchmask, mvt_viewmask or resnet50"
        )
    if ds.bboxes is not None and ds.videos:  # box settings are first used at the videos: refuse them before training
        check_detector_settings(ds, cfg.dataset, detector_settings(cfg))
    return method, ds


def _predict_labeled(module, parts: dict[str, Any], mean, folder: RunFolder, batch: int):
    """Predict each non-empty labeled part (train, val, test), write its CSVs (one per view) and score it.

    Returns:
        ``{part: mean pixel error}`` and ``{part: the error beside the mean pose}`` (`floor_summary`).
    """
    # lazy: methods.networks (torch, Lightning), only when the labeled frames are predicted
    from methods.networks import predict_samples

    errors: dict[str, float] = {}
    floor: dict[str, dict] = {}
    for name, part in parts.items():
        if not len(part):
            continue
        pred = predict_samples(module, part, batch_size=batch)
        truth = labels_in_original(part)
        err = np.linalg.norm(pred.xy - truth, axis=-1)
        errors[name] = float(np.nanmean(err)) if np.isfinite(err).any() else float("nan")
        floor[name] = floor_summary(pred.xy, truth, mean.predict(part), part.view_names)
        for v, view in enumerate(part.view_names):
            write_predictions(
                folder.prediction(name, view),
                image_index(part, v),
                part.keypoint_names,
                pred.xy[:, v],
                pred.confidence[:, v],
            )
    return errors, floor


def _with_pseudo_labels(train, ds, cfg: Any):
    """The training frames plus the pseudo-labeled frames of ``pseudo_labels.root`` (distillation), if set."""
    root = (cfg.get("pseudo_labels") or {}).get("root")
    if not root:
        return train
    # lazy: the pseudo-label reader brings OpenCV, only with pseudo_labels.root
    from benchmark.loaders.pseudo_labels import load_pseudo_labeled

    extra = load_pseudo_labeled(root, ds)
    print(f"[bench train] {len(train)} labeled + {len(extra)} pseudo-labeled training frames ({root})")
    return concat_datasets(train, extra)
