"""The top-down box study behind `bench boxes` (`benchmark.commands.boxes` has the verb's page): the detector
-> box -> crop-network pipeline run on the full frames of a cropped dataset's labeled validation rows, one
box side rule per row of the result."""

from __future__ import annotations

import itertools
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.core.sentinels import ALL

__all__ = ["validation_box_errors"]

DEFAULT_SCALES = (0.0, 0.75, 1.0, 1.25, 1.5, 2.0)


def validation_box_errors(
    cfg: Any, ds, pose_checkpoint: Path, seed: int, side_scales: Sequence[float], rigs: Sequence[str] = ("off",)
) -> list[dict]:
    """Per ``detector.rig`` mode and ``side_scale``: the mean full-frame pixel error of the top-down pipeline on
    the validation rows (``rigs`` other than ``off`` need a calibrated dataset: each row's own rig).

    Returns:
        One dict per (rig, scale): ``rig``, ``side_scale``, ``side`` (the median over views of the least box side),
        ``pixel_error``, ``inside`` (the fraction of predictions inside their box) and ``n_rows``; plus the
        detector's own error on the same rows as ``detector_error`` in each. First, with ``side_scale`` NaN, the
        rows' own labeled boxes cut from the full frames (the detector left out; ``side`` their median side),
        with ``rendered_crops_error``: the network on the dataset's labeled crops of the same rows. The three
        apart: the detector's boxes cost the difference to the labeled-box row, and cutting the crop from the
        full frame instead of the dataset's crop image costs the difference between the labeled-box row and
        ``rendered_crops_error``.
    """
    # lazy: the detector code and methods.networks (torch, Lightning), once a finished run is found
    from benchmark.network_run.shared import labels_in_original
    from benchmark.network_run.topdown import (
        box_min_sizes,
        box_rule,
        detector_settings,
        load_detector_frames,
        train_or_reuse_detector,
    )
    from methods.networks import load_module, predict_samples
    from methods.networks.topdown import detector_boxes

    if ds.bboxes is None:
        raise SystemExit(f"dataset {ds.name!r} is not cropped (no bboxes_<view>.csv): no boxes to choose")
    frames = load_detector_frames(ds, cfg.dataset, False)
    settings = detector_settings(cfg)
    rows = _study_rows(ds, cfg, seed, frames, settings)
    part = frames.select(rows)
    truth = labels_in_original(part)
    detected = predict_samples(load_module(train_or_reuse_detector(cfg, ds, progress=False)), part)
    detector_error = float(np.nanmean(np.linalg.norm(detected.xy - truth, axis=-1)))
    pose = load_module(pose_checkpoint)
    scorer = _CropScorer(pose, part, truth, tuple(int(s) for s in ds.image_hw[0, 0]))
    margin, _ = box_rule(cfg.dataset, settings)
    common = {"n_rows": len(rows), "detector_error": detector_error}
    crops_of_rows = ds.select(list(part.frame_ids))  # the rows as labeled crops, the images the network trained on
    labeled, rendered = np.asarray(crops_of_rows.bboxes, float), predict_samples(pose, crops_of_rows)
    out = [
        {
            "side_scale": float("nan"),  # the labeled crops' own boxes: the detector left out
            "side": float(np.median(labeled[..., 2])),
            **scorer.score(labeled),
            "rendered_crops_error": float(np.nanmean(np.linalg.norm(rendered.xy - truth, axis=-1))),
            **common,
        }
    ]
    for rig, scale in itertools.product(rigs, side_scales):
        xy, confidence = _rig_keypoints(ds, settings, detected, crops_of_rows, rig)
        sides = box_min_sizes(ds, cfg.dataset, {**settings, "side_scale": float(scale)})
        boxes = detector_boxes(
            xy,
            confidence,
            scorer.frame_hw,
            margin=margin,
            min_size=sides,
            min_confidence=float(settings["min_confidence"]),
            min_keypoints=int(settings["min_keypoints"]),
            quantiles=tuple(float(q) for q in settings["extent_quantiles"]),
            center=str(settings["center"]),
            window=1,
        )
        row = {"rig": rig, "side_scale": float(scale), "side": float(np.median(sides)), **scorer.score(boxes), **common}
        out.append(row)
    return out


def _study_rows(ds, cfg: Any, seed: int, frames, settings: dict[str, Any]) -> list[str]:
    """The validation rows of ``seed`` that the detector frames hold and the detector never trained on."""
    # lazy: the split code brings OmegaConf and jaxtyping; `bench boxes` imports this at start
    from benchmark.loaders.splits import split_for_dataset
    from benchmark.network_run.shared import split_for_run

    detector_train = set(split_for_dataset(ds, cfg.dataset, int(settings["seed"]), ALL).train)
    have = set(frames.frame_ids)
    rows = [f for f in split_for_run(ds, cfg, seed, cfg.n_train).val if f in have and f not in detector_train]
    if not rows:
        raise SystemExit(f"no validation row of seed {seed} lies outside the detector's training rows")
    return rows


def _rig_keypoints(ds, settings: dict[str, Any], detected, crops_of_rows, rig: str):
    """The detector's keypoints and confidences of each row, made consistent through its session's rig
    (`methods.networks.topdown.rig_consistent_keypoints`) unless ``rig`` is ``off``."""
    # lazy: the detector code brings pandas, and methods.networks (torch, Lightning): only for the rig modes
    from benchmark.network_run.topdown import box_rig
    from methods.networks.topdown import rig_consistent_keypoints

    xy, confidence = detected.xy, detected.confidence
    if rig == "off":
        return xy, confidence
    if not ds.calibrated:
        raise SystemExit(f"detector.rig={rig}: dataset {ds.name!r} is uncalibrated")
    xy, confidence = xy.copy(), confidence.copy()
    for i in range(len(xy)):  # each row through its own session's rig
        cams, offset = box_rig(crops_of_rows.rig_for(i), ds.view_names, {**settings, "rig": rig})
        xy[i], confidence[i] = rig_consistent_keypoints(
            xy[i], confidence[i], cams, min_confidence=float(settings["min_confidence"]), max_offset=offset
        )
    return xy, confidence


class _CropScorer:
    """The pose network on crops cut at given boxes from the rows' full frames, scored in full-frame pixels."""

    def __init__(self, pose, part, truth: np.ndarray, crop_hw: tuple[int, int]):
        # lazy: methods.networks (torch, Lightning); `bench boxes` imports this at start
        from methods.networks.data import invert_affine, resize_matrix

        self.pose, self.truth, self.crop_hw = pose, truth, crop_hw
        self.net_hw = tuple(pose.network_spec.image_size)
        self.crop_from_net = invert_affine(resize_matrix(crop_hw, self.net_hw))[:2]
        self.images = [part.load_images(i) for i in range(len(part))]
        self.frame_hw = [im.shape[:2] for im in self.images[0]]

    def score(self, boxes: np.ndarray) -> dict[str, float]:
        """Crop at each box, predict, map back to full-frame pixels: ``pixel_error`` against the truth and
        ``inside``, the fraction of predictions inside their box (half a pixel of slack)."""
        # lazy: OpenCV and methods.networks (torch, Lightning), only to score a box setting
        import cv2
        import torch

        from methods.contracts import crop_to_full
        from methods.networks.predict import predict_batches
        from methods.networks.topdown import crop_view

        h, w = self.net_hw
        crops = np.stack(
            [[cv2.resize(crop_view(im, box, self.crop_hw), (w, h), interpolation=cv2.INTER_AREA)
              for im, box in zip(row, b)]
             for row, b in zip(self.images, boxes)]
        )  # fmt: skip
        batch = {
            "images": torch.from_numpy(crops.transpose(0, 1, 4, 2, 3).copy()),
            "orig_from_net": torch.from_numpy(np.broadcast_to(self.crop_from_net, (*crops.shape[:2], 2, 3)).copy()),
        }
        xy = crop_to_full(predict_batches(self.pose, iter([batch])).xy, boxes[:, :, None, :], self.crop_hw)
        b = boxes[:, :, None, :]
        inside = (xy[..., 0] >= b[..., 0] - 0.5) & (xy[..., 0] <= b[..., 0] + b[..., 3] + 0.5)
        inside &= (xy[..., 1] >= b[..., 1] - 0.5) & (xy[..., 1] <= b[..., 1] + b[..., 2] + 0.5)
        return {
            "pixel_error": float(np.nanmean(np.linalg.norm(xy - self.truth, axis=-1))),
            "inside": float(inside.mean()),
        }
