"""Top-down video prediction for cropped datasets (paper Appendix A.3): the harness side.

A cropped dataset (``ds.bboxes`` set: labeled frames are crops around the animal, videos full frames) gets
a coarse detector, trained once per (dataset, detector and training config) on the full frames of the
labeled rows and cached at ``<results_dir>/networks/<dataset>/detector/<config hash>/best.ckpt``; its
videos are then predicted with `methods.networks.topdown.predict_videos_topdown`. The detector's frames:

- synthetic cropped presets: rendered on demand into ``<dataset root>/detector-frames/``
  (`benchmark.synthetic.full_frames`);
- real data: the dataset config's ``detector_data: <folder>``, a Lightning Pose layout of full frames with
  full-frame labels whose frame ids are those of the crop rows (so the seeded split applies to both).

Written per video beside the predictions: ``video_<session>_boxes_<view>.csv`` (the Lightning Pose
``bboxes_<view>.csv`` format of `benchmark.loaders.boxes`: frame index, ``x, y, h, w`` in full-frame
pixels), the boxes the crops were cut at.
"""

from __future__ import annotations

import dataclasses
import json
import shutil
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from omegaconf import OmegaConf

from benchmark.core.code_digest import target_module
from benchmark.core.config import to_plain
from benchmark.core.keyed_folder import build_once
from benchmark.core.run_layout import BEST_CKPT, RunFolder, detector_dir
from benchmark.core.schema import DetectorSection, train_options
from benchmark.core.sentinels import ALL
from benchmark.core.tracking import keyed_run
from benchmark.evaluation.entries import video_truth_path
from benchmark.loaders.boxes import read_bboxes, write_bboxes
from benchmark.loaders.digest import dataset_digest
from benchmark.loaders.errors import DatasetError, DatasetFileNotFoundError, file_error
from benchmark.loaders.lightning_pose import load_lightning_pose
from benchmark.loaders.paths import resolve_path
from benchmark.loaders.predictions import write_predictions
from benchmark.loaders.splits import split_for_dataset
from benchmark.network_run.pretrain import PretrainRequest, resolve_backbone
from benchmark.network_run.shared import BOX_ONLY_DETECTOR_KEYS, model_backbone, resolve_image_size
from methods.errors import BenchUserError
from methods.geometry import RigArrays

__all__ = [
    "DetectorSettingError",
    "RIG_MODES",
    "detector_settings",
    "check_detector_settings",
    "box_rig",
    "box_rule",
    "box_min_sizes",
    "load_detector_frames",
    "train_or_reuse_detector",
    "predict_dataset_videos",
    "write_video_boxes",
    "read_video_boxes",
    "box_coverage",
]

# How boxes are cut from a trained detector, not what it learns
# (`benchmark.network_run.shared.BOX_ONLY_DETECTOR_KEYS`) is left out of the detector's config hash, so
# changing them reuses the cached detector.
RIG_MODES = ("off", "outliers", "all")
_CONF = Path(__file__).resolve().parents[1] / "conf"


class DetectorSettingError(BenchUserError, ValueError):
    """A ``detector.*`` setting the top-down boxes cannot use (the message names the key)."""


def detector_settings(cfg: Any) -> dict[str, Any]:
    """The ``detector:`` block of a train config over the schema's defaults
    (`benchmark.core.schema.DetectorSection`)."""
    return {**dataclasses.asdict(DetectorSection()), **dict(to_plain(cfg.get("detector")) or {})}


def check_detector_settings(ds, dataset_cfg: Any, settings: dict[str, Any]) -> None:
    """Refuse bad box settings before anything trains (they are first used after training, at the videos).

    Raises:
        DetectorSettingError: naming the key and the reason.
    """
    box_min_sizes(ds, dataset_cfg, settings)
    if str(settings.get("center")) not in ("extent", "median"):
        raise DetectorSettingError(f"detector.center={settings.get('center')!r}: expected 'extent' or 'median'")
    if str(settings.get("rig")) not in RIG_MODES:
        raise DetectorSettingError(f"detector.rig={settings.get('rig')!r}: expected one of {list(RIG_MODES)}")
    offset = settings.get("rig_max_offset")
    if isinstance(offset, bool) or not (isinstance(offset, (int, float)) and offset > 0):
        raise DetectorSettingError(f"detector.rig_max_offset={offset!r}: expected a positive number of pixels")


def box_rig(rig, views: Sequence[str], settings: dict[str, Any]) -> tuple[Any, float | None]:
    """``(cams, max_offset)`` for `methods.networks.topdown.rig_consistent_keypoints` (and
    `predict_videos_topdown`'s ``rig`` and ``rig_max_offset``): ``rig`` (a `CameraRig`: a video session's or a
    labeled row's) in ``views`` when ``detector.rig`` is not ``off`` and there is a rig, else ``(None, None)``;
    ``max_offset`` None for ``all``."""
    mode = str(settings.get("rig", "off"))
    if mode == "off" or rig is None:
        return None, None
    return RigArrays.from_rig(rig.subset(views)), (None if mode == "all" else float(settings["rig_max_offset"]))


def box_rule(dataset_cfg: Any, settings: dict[str, Any]) -> tuple[float, float]:
    """``(margin, min_size)`` of the boxes: the detector settings, else the dataset's crop rule
    (``synthetic.crop`` or ``crop``), else the renderer's defaults 0.2 and 12 px."""
    dataset_cfg = dict(to_plain(dataset_cfg))
    crop = dict((dataset_cfg.get("synthetic") or {}).get("crop") or dataset_cfg.get("crop") or {})
    margin = settings.get("margin") if settings.get("margin") is not None else crop.get("margin", 0.2)
    min_size = settings.get("min_size") if settings.get("min_size") is not None else crop.get("min_size", 12)
    return float(margin), float(min_size)


def box_min_sizes(ds, dataset_cfg: Any, settings: dict[str, Any]) -> np.ndarray:
    """``(V,)`` least box side per view.

    ``side: keypoints``: the crop rule's ``min_size`` (:func:`box_rule`) for every view. ``side: labeled``: at
    least ``side_scale`` times the ``side_quantile`` quantile of the view's labeled crop sides
    (``ds.bboxes[:, v, 2]``, the train/val pool), so a box keeps the crops' scale when the detector's
    keypoints clump (an undertrained detector) instead of falling back to the tiny ``min_size``.

    Raises:
        DetectorSettingError: an unknown ``side``, or ``side: labeled`` on a dataset without boxes.
    """
    _, min_size = box_rule(dataset_cfg, settings)
    n_views = len(ds.view_names)
    side = str(settings.get("side") or "keypoints")
    if side == "keypoints":
        return np.full(n_views, min_size)
    if side != "labeled":
        raise DetectorSettingError(f"detector.side={side!r}: expected 'keypoints' or 'labeled'")
    if ds.bboxes is None:
        raise DetectorSettingError(
            f"detector.side=labeled: dataset {ds.name!r} has no labeled boxes (bboxes_<view>.csv)"
        )
    sides = np.asarray(ds.bboxes, float)[:, :, 2]
    if ds.test is None:  # no _new test file: the test rows are inside ds; keep their boxes out
        pool = split_for_dataset(ds, None, 0, ALL)
        sides = sides[[ds.index_of(f) for f in (*pool.train, *pool.val)]]
    q, scale = float(settings.get("side_quantile", 0.5)), float(settings.get("side_scale", 1.0))
    labeled = np.array(
        [np.nanquantile(sides[:, v], q) if np.isfinite(sides[:, v]).any() else min_size for v in range(n_views)]
    )
    return np.maximum(scale * labeled, min_size)


def load_detector_frames(ds, dataset_cfg: Any, progress: bool = True):
    """The full frames of a cropped dataset's labeled rows as a `MultiViewDataset` (full-frame labels).

    Raises:
        DatasetFileNotFoundError: a real dataset without ``detector_data``, or a ``detector_data`` folder that
            does not hold the layout.
    """
    dataset_cfg = dict(to_plain(dataset_cfg))
    need = (
        "a Lightning Pose layout of FULL frames with full-frame labels: CollectedData_<view>.csv for the views "
        f"{list(ds.view_names)}, labeled-data/<session>_<view>/<frame>.png, frame ids as the crop rows of "
        f"{ds.root}"
    )
    if dataset_cfg.get("detector_data"):
        root = resolve_path(dataset_cfg["detector_data"])
        if not root.is_dir() or not any(root.glob("CollectedData_*.csv")):
            raise file_error(root, f"detector_data of dataset {ds.name!r} must hold {need}", DatasetFileNotFoundError)
    elif dataset_cfg.get("kind") == "synthetic":
        # lazy: the full-frame renderer brings OpenCV, only for a synthetic dataset
        from benchmark.synthetic.full_frames import ensure_full_frames

        root = ensure_full_frames(dataset_cfg, ds.root, progress=progress)
    else:
        raise file_error(
            ds.root,
            f"dataset {ds.name!r} is cropped (bboxes_<view>.csv) and its videos are full frames: top-down "
            f"video prediction trains a detector on full frames; set `detector_data: <folder>` in its config to {need}",
            DatasetFileNotFoundError,
        )
    return load_lightning_pose(
        root,
        name=f"{ds.name}-detector",
        version=ds.version,
        views=ds.view_names,
        keypoints=ds.keypoint_names,
        calibrated=False,
    )


def _method(name: str, train: Any):
    """The detector's method config, its interpolations (e.g. ``${train.loss_3d_log_weight}``) read from the
    run's ``train:`` section."""
    # lazy: Hydra, only to instantiate the detector's method
    from hydra.utils import instantiate

    path = _CONF / "method" / f"{name}.yaml"
    if not path.is_file():
        known = sorted(p.stem for p in path.parent.glob("*.yaml"))
        raise ValueError(f"detector.method={name!r}: no {path}; registered methods: {known}")
    node = OmegaConf.create({"train": to_plain(train), "method": OmegaConf.load(path)})
    return instantiate(node.method, _convert_="all")


def train_or_reuse_detector(cfg: Any, ds, progress: bool = True) -> Path:
    """Train the coarse detector of a cropped dataset, or reuse the one with the same config hash.

    The detector is ``detector.method`` (svt) on the full frames (all keypoints) at ``detector.image_size``,
    or the profile's ``max_view_pixels`` rule applied to the frame size; ``detector.iterations`` (None =
    ``train.iterations``) steps; the train/val rows of the seeded split (seed ``detector.seed``, all training
    frames) of the crop dataset, so no test frame is used. Its folder is cached by key
    (`benchmark.core.keyed_folder.build_once`, `benchmark.core.run_layout.detector_dir`).

    Returns:
        The detector's ``best.ckpt``.
    """
    # lazy: methods.networks (torch, Lightning), only when a detector trains
    from methods.networks import train_network

    settings = detector_settings(cfg)
    frames = load_detector_frames(ds, cfg.dataset, progress)
    method = _method(str(settings["method"]), cfg.train)
    backbone = model_backbone(cfg.backbone)
    if method.extra.get("backbone"):
        backbone.update(method.extra["backbone"])
    train_cfg = {**dict(to_plain(cfg.train)), "image_size": settings["image_size"]}
    if settings.get("iterations"):
        train_cfg["iterations"] = int(settings["iterations"])
    options = train_options(train_cfg)
    options.image_size = resolve_image_size(train_cfg, None, frames.image_hw[0, 0])
    train_ids, val_ids = _detector_rows(ds, cfg, settings, frames)
    key = _detector_key(cfg, ds, settings, dataclasses.asdict(options), backbone, method)
    out = detector_dir(cfg.results_dir, ds.name, key)
    best = RunFolder(out).best_checkpoint
    h, w = options.image_size

    def build(tmp: Path) -> dict[str, Any]:
        if progress:
            print(
                f"[bench train] detector for {ds.name}: training {method.name} on {len(train_ids)} full frames "
                f"({len(val_ids)} val) at {h}x{w} for {options.iterations} steps -> {out}",
                flush=True,
            )
        result = train_network(
            method,
            resolve_backbone(PretrainRequest.from_config(cfg), backbone),
            options,
            frames.select(train_ids),
            frames.select(val_ids),
            tmp,
            seed=int(settings["seed"]),
        )
        kept = RunFolder(tmp).best_checkpoint
        if result.best_checkpoint.name != BEST_CKPT:  # no validation rows: the last state is the best
            shutil.copy2(result.best_checkpoint, kept)
        info = {
            "dataset": ds.name,
            "config_hash": key,
            "frames": str(frames.root),
            "settings": settings,
            "image_size": [h, w],
            "n_train": len(train_ids),
            "n_val": len(val_ids),
            "steps": result.steps,
            "train_seconds": result.seconds,
            "val_pixel_error": _val_error(kept, frames, val_ids),
        }
        (tmp / "detector.json").write_text(json.dumps(info, indent=2))
        return info

    # one trainer per detector: a second run waits, then reuses it (never swaps the folder under a reader)
    made, info = build_once(out, BEST_CKPT, build)
    if progress and not made:
        print(f"[bench train] detector for {ds.name}: reusing {best}", flush=True)
    elif progress:
        err = info["val_pixel_error"]
        print(
            f"[bench train] detector for {ds.name}: {info['steps']} steps in {info['train_seconds']:.1f} s"
            + ("" if err is None else f", val error {err:.2f} px (full frame)"),
            flush=True,
        )
    return best


def _detector_rows(ds, cfg: Any, settings: dict[str, Any], frames) -> tuple[list[str], list[str]]:
    """The detector's training and validation frame ids: the seeded split's (all training frames) that the
    detector frames hold."""
    split = split_for_dataset(ds, cfg.dataset, int(settings["seed"]), ALL)
    have = set(frames.frame_ids)
    train_ids, val_ids = [f for f in split.train if f in have], [f for f in split.val if f in have]
    if not train_ids:
        raise DatasetError(
            f"{frames.root}: none of the training rows of {ds.name!r} (e.g. {split.train[:2]}) "
            "are among the detector frames; their frame ids must be those of the crop rows"
        )
    return train_ids, val_ids


def _detector_key(cfg: Any, ds, settings: dict[str, Any], options: dict[str, Any], backbone, method) -> str:
    """The detector's cache key: its dataset (and content digest), settings (box-only ones left out), training
    options, backbone, pretraining and method, and as code the training code and the detector method's module
    (a code change retrains it)."""
    hashed_settings = {k: v for k, v in settings.items() if k not in BOX_ONLY_DETECTOR_KEYS}
    return keyed_run(
        {
            "dataset": cfg.dataset,
            "dataset_digest": dataset_digest(ds),
            "detector": hashed_settings,
            "train": options,
            "backbone": backbone,
            "pretrain": to_plain(cfg.get("pretrain")),
            "method": method.to_dict(),
        },
        (
            "benchmark.network_run.topdown",
            target_module(OmegaConf.load(_CONF / "method" / f"{settings['method']}.yaml")._target_),
        ),
    ).full


def _val_error(checkpoint: Path, frames, val_ids: Sequence[str]) -> float | None:
    # lazy: methods.networks (torch, Lightning), only when a detector is scored
    from methods.networks import load_module, predict_samples

    if not val_ids:
        return None
    part = frames.select(val_ids)
    err = np.linalg.norm(predict_samples(load_module(checkpoint), part).xy - part.labels, axis=-1)
    return float(np.nanmean(err)) if np.isfinite(err).any() else None


def write_video_boxes(path: Path, boxes: np.ndarray) -> Path:
    """Write ``(T, 4)`` boxes ``(x, y, h, w)`` of one view as a box CSV (`benchmark.loaders.boxes`: the format
    of Lightning Pose's ``bboxes_<view>.csv``, indexed by frame number), atomically."""
    return write_bboxes(path, [str(t) for t in range(len(boxes))], boxes)


def read_video_boxes(run_dir: str | Path, session: str, views: Sequence[str]) -> np.ndarray:
    """The ``(T, V, 4)`` boxes a top-down run cut video ``session`` at (``video_<session>_boxes_<view>.csv``)."""
    return np.stack([read_bboxes(RunFolder(run_dir).video_boxes(session, view))
                     for view in views], axis=1)  # fmt: skip


def box_coverage(boxes: np.ndarray, uv: np.ndarray, in_frame: np.ndarray) -> dict[str, float]:
    """How often the true keypoints fall inside the boxes.

    Args:
        boxes: ``(T, V, 4)`` boxes ``(x, y, h, w)``.
        uv: ``(T, V, K, 2)`` true full-frame keypoints.
        in_frame: ``(T, V, K)`` whether each lies in the frame (only those count).

    Returns:
        ``frames``: fraction of (frame, view) pairs with every in-frame keypoint inside the box;
        ``keypoints``: fraction of in-frame (frame, view, keypoint) entries inside.
    """
    b = np.asarray(boxes, float)[:, :, None, :]
    x, y = uv[..., 0], uv[..., 1]
    inside = (x >= b[..., 0]) & (x <= b[..., 0] + b[..., 3]) & (y >= b[..., 1]) & (y <= b[..., 1] + b[..., 2])
    in_frame = np.asarray(in_frame, bool)
    pairs = in_frame.any(-1)
    every = (inside | ~in_frame).all(-1)
    return {
        "frames": float(every[pairs].mean()) if pairs.any() else float("nan"),
        "keypoints": float(inside[in_frame].mean()) if in_frame.any() else float("nan"),
    }


def predict_dataset_videos(
    cfg: Any, ds, module, folder: RunFolder, *, batch_size: int, max_frames: int | None = None
) -> dict[str, Any]:
    """Predict every video of ``ds`` with ``module`` into the run folder's video CSVs (full-frame pixels, with
    each frame's box when cropped; `RunFolder`): top-down through the detector when ``ds`` is cropped,
    directly otherwise.

    Returns:
        ``video_frames`` (total), and for cropped datasets ``detector_checkpoint``, ``box_min_size`` (per view,
        :func:`box_min_sizes`), ``box_rig`` (the ``detector.rig`` mode used: ``off`` when uncalibrated),
        ``topdown_seconds`` and,
        where the renderer's ground truth exists, ``video_box_coverage`` (:func:`box_coverage` over all videos).
    """
    # lazy: methods.networks (torch, Lightning), only when videos are predicted
    from methods.networks import load_module, predict_videos, predict_videos_topdown

    info: dict[str, Any] = {"video_frames": 0}
    detector = None
    if ds.bboxes is not None and ds.videos:
        checkpoint = train_or_reuse_detector(cfg, ds)
        detector = load_module(checkpoint).to(next(module.parameters()).device)
        info["detector_checkpoint"] = str(checkpoint)
        settings = detector_settings(cfg)
        margin, _ = box_rule(cfg.dataset, settings)
        min_sizes = box_min_sizes(ds, cfg.dataset, settings)
        info["box_min_size"] = [float(s) for s in min_sizes]
        info["box_rig"] = str(settings["rig"]) if ds.calibrated else "off"
        crop_hw = tuple(int(s) for s in ds.image_hw[0, 0])
    started, covered = time.perf_counter(), []
    for session, views in sorted(ds.videos.items()):
        paths = [views[v] for v in ds.view_names]
        if detector is None:
            pred = predict_videos(module, paths, batch_size=batch_size, view_crops=ds.view_crops, max_frames=max_frames)
        else:
            cams, max_offset = box_rig(ds.rigs.get(session), ds.view_names, settings)
            pred, boxes = predict_videos_topdown(
                detector,
                module,
                paths,
                rig=cams,
                rig_max_offset=max_offset,
                box_margin=margin,
                box_min_size=min_sizes,
                box_center=str(settings["center"]),
                crop_hw=crop_hw,
                min_confidence=float(settings["min_confidence"]),
                min_keypoints=int(settings["min_keypoints"]),
                quantiles=tuple(float(q) for q in settings["extent_quantiles"]),
                smooth_window=int(settings["smooth_window"]),
                batch_size=batch_size,
                max_frames=max_frames,
            )
            for v, view in enumerate(ds.view_names):
                write_video_boxes(folder.video_boxes(session, view), boxes[:, v])
            truth = video_truth_path(ds.root, session)
            if truth.is_file():
                with np.load(truth) as gt:
                    t = min(len(boxes), len(gt["uv"]))
                    covered.append((boxes[:t], np.asarray(gt["uv"][:t], float), np.asarray(gt["in_frame"][:t])))
        info["video_frames"] += len(pred.xy)
        for v, view in enumerate(ds.view_names):
            write_predictions(
                folder.video_prediction(session, view),
                [str(t) for t in range(len(pred.xy))],
                ds.keypoint_names,
                pred.xy[:, v],
                pred.confidence[:, v],
            )
    if detector is not None:
        info["topdown_seconds"] = time.perf_counter() - started
        if covered:
            info["video_box_coverage"] = box_coverage(*(np.concatenate(parts) for parts in zip(*covered)))
    return info
