"""Prediction: labeled frames and videos -> original-pixel coordinates and confidences.

Outputs are arrays ``xy (T, V, K, 2)`` and ``confidence (T, V, K)`` (the ensemble contract of
docs/design.md §3 stacks M of them); the harness writes them as Lightning Pose CSVs. Videos are streamed:
frames are decoded, resized and batched on the fly, so memory does not grow with video length.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
import torch
from jaxtyping import Float

from methods.contracts import MultiViewSample
from methods.networks.data import PoseDataset, invert_affine, resize_matrix
from methods.networks.module import PoseModule
from methods.video import iter_video_frames

__all__ = [
    "Predictions",
    "predict_samples",
    "predict_videos",
    "predict_batches",
    "iter_video_batches",
    "stack_ensemble",
]


class Predictions(NamedTuple):
    """``xy (T, V, K, 2)`` original pixels and ``confidence (T, V, K)`` in [0, 1]."""

    xy: Float[np.ndarray, "frames views keypoints 2"]
    confidence: Float[np.ndarray, "frames views keypoints"]


def _device(module: PoseModule) -> torch.device:
    return next(module.parameters()).device


def predict_batches(module: PoseModule, batches: Iterator[dict[str, torch.Tensor]]) -> Predictions:
    """Predict batches of ``images (B, V, 3, H, W)`` + ``orig_from_net (B, V, 2, 3)``; coordinates come back in
    the frame ``orig_from_net`` maps to."""
    module.eval()
    device = _device(module)
    xy, conf = [], []
    autocast = torch.autocast(device.type, enabled=device.type == "cuda")
    with torch.no_grad(), autocast:
        for batch in batches:
            out = module.predict_batch({k: batch[k].to(device) for k in ("images", "orig_from_net")})
            xy.append(out["xy"].double().cpu().numpy())
            conf.append(out["confidence"].float().cpu().numpy())
    if not xy:
        k = module.network_spec.n_keypoints
        v = module.network_spec.n_views
        return Predictions(np.zeros((0, v, k, 2)), np.zeros((0, v, k)))
    return Predictions(np.concatenate(xy), np.concatenate(conf).astype(np.float64))


def predict_samples(module: PoseModule, samples: Sequence[MultiViewSample], batch_size: int = 16) -> Predictions:
    """Predict labeled (or any) multi-view samples; crops are mapped back to full-frame pixels."""
    dataset = PoseDataset(samples, module.network_spec.image_size, cache_images=False)
    loader = torch.utils.data.DataLoader(dataset, batch_size=batch_size, shuffle=False)
    return predict_batches(module, iter(loader))


def iter_video_batches(
    paths: Sequence[str | Path],
    image_size: tuple[int, int],
    batch_size: int = 16,
    view_crops: Sequence[tuple[int, int, int, int] | None] | None = None,
    max_frames: int | None = None,
) -> Iterator[dict[str, torch.Tensor]]:
    """Batches ``images (B, V, 3, H, W)`` uint8 + ``orig_from_net`` from V synchronized videos.

    Args:
        paths: one video per view (the same file may serve several views with ``view_crops``).
        image_size: network ``(H, W)``.
        batch_size: frames per batch.
        view_crops: per view ``(y0, y1, x0, x1)`` window of the frame (fused mirror videos), or None.
        max_frames: stop after this many frames.

    Stops at the shortest video.
    """
    h, w = image_size
    orig_from_net = None
    frames: list[np.ndarray] = []
    for views in iter_video_frames(paths, max_frames, crops=view_crops):
        if orig_from_net is None:
            orig_from_net = np.stack([invert_affine(resize_matrix(v.shape[:2], (h, w)))[:2] for v in views])
        frames.append(np.stack([cv2.resize(v, (w, h), interpolation=cv2.INTER_AREA) for v in views]))
        if len(frames) == batch_size:
            yield _video_batch(frames, orig_from_net)
            frames = []
    if frames:
        yield _video_batch(frames, orig_from_net)


def _video_batch(frames: list[np.ndarray], orig_from_net: np.ndarray) -> dict[str, torch.Tensor]:
    images = torch.from_numpy(np.stack(frames).transpose(0, 1, 4, 2, 3).copy())
    a = torch.from_numpy(np.broadcast_to(orig_from_net, (len(frames), *orig_from_net.shape)).copy())
    return {"images": images, "orig_from_net": a}


def predict_videos(
    module: PoseModule,
    paths: Sequence[str | Path],
    batch_size: int = 16,
    view_crops: Sequence[tuple[int, int, int, int] | None] | None = None,
    max_frames: int | None = None,
) -> Predictions:
    """Predict every frame of V synchronized videos (one per view, in the network's view order)."""
    if len(paths) != module.network_spec.n_views:
        raise ValueError(f"network has {module.network_spec.n_views} views, got {len(paths)} videos")
    batches = iter_video_batches(paths, module.network_spec.image_size, batch_size, view_crops, max_frames)
    return predict_batches(module, batches)


def stack_ensemble(members: Sequence[Predictions]) -> tuple[np.ndarray, np.ndarray]:
    """``(M, T, V, K, 2)`` coordinates and ``(M, T, V, K)`` likelihoods of M members (same frames)."""
    shapes = {m.xy.shape for m in members}
    if len(shapes) != 1:
        raise ValueError(f"ensemble members disagree on shapes: {sorted(shapes)}")
    return np.stack([m.xy for m in members]), np.stack([m.confidence for m in members])
