"""Two-stage top-down video prediction for cropped datasets (paper Appendix A.3, chickadee).

Labeled frames of a cropped dataset are square crops around the animal, so the pose network never sees a
full frame. To predict full-frame videos: a coarse *detector* (any pose network trained on downsampled full
frames, all keypoints) localizes the animal in every view; a square box is built around its confident
keypoints with the crops' own rule (side ``(1 + 2 margin)`` times the keypoints' extent, at least
``min_size`` pixels; ``min_size`` may be per view, e.g. the labeled crops' median side, so a detector whose
keypoints clump still gets a box at the crops' scale; centered on the extent's middle or the median keypoint;
on a calibrated rig the keypoints are first made consistent across views by triangulation), carried over
frames where the detector is unsure and smoothed over time by a running median; each view is cut at its box
(pixels outside the sensor black, as in the labeled crops), resized to the pose network's input as the
labeled crops were, predicted, and mapped back to full-frame pixels:

    x_full = x_box + x_crop * w_box / W_crop,   y_full = y_box + y_crop * h_box / H_crop

Boxes are ``(x, y, h, w)`` in full-frame pixels (:mod:`methods.contracts`). Videos are streamed twice (the
detector pass, then the pose pass), so memory holds the boxes and predictions, never the frames.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from pathlib import Path

import cv2
import numpy as np
import torch
from jaxtyping import Float
from scipy.ndimage import median_filter

from methods.contracts import crop_to_full
from methods.geometry import RigArrays, project_points, triangulate_pairwise
from methods.networks.data import invert_affine, resize_matrix
from methods.networks.module import PoseModule
from methods.networks.predict import Predictions, predict_batches, predict_videos
from methods.video import iter_video_frames, video_frame_hw

__all__ = [
    "keypoint_boxes",
    "rig_consistent_keypoints",
    "smooth_boxes",
    "detector_boxes",
    "crop_view",
    "iter_crop_batches",
    "predict_videos_topdown",
]


def keypoint_boxes(
    xy: Float[np.ndarray, "*batch keypoints 2"],
    confidence: Float[np.ndarray, "*batch keypoints"] | None = None,
    *,
    margin: float = 0.2,
    min_size: float | np.ndarray = 12.0,
    min_confidence: float = 0.0,
    min_keypoints: int = 1,
    quantiles: tuple[float, float] = (0.0, 1.0),
    center: str = "extent",
) -> Float[np.ndarray, "*batch 4"]:
    """Square boxes ``(x, y, h, w)`` (not rounded) around the confident keypoints.

    With ``lo, hi`` the ``quantiles`` of the confident keypoints' coordinates (per axis), the box is centered
    on ``(lo + hi) / 2`` (``center="extent"``) or on the keypoints' per-axis median (``center="median"``) with
    side ``max((1 + 2 margin) max(hi - lo), min_size)``. ``quantiles=(0, 1)``, ``center="extent"`` is the
    labeled crops' rule (`benchmark.loaders.boxes.crop_boxes` before rounding); inner quantiles make the
    box robust to a stray keypoint.

    Args:
        xy: ``(*B, K, 2)`` keypoints (x, y), NaN = missing.
        confidence: ``(*B, K)`` in [0, 1] or None (all confident).
        margin, min_size: the crop rule; ``min_size`` a scalar or an array broadcasting against ``*B``
            (e.g. ``(V,)`` per view for ``(T, V, K, 2)`` keypoints).
        min_confidence: keypoints with a lower confidence are ignored.
        min_keypoints: fewer confident keypoints than this give a NaN box.
        quantiles: lower and upper quantile of the extent, in [0, 1].
        center: ``"extent"`` (middle of the extent) or ``"median"`` (median keypoint).

    Returns:
        ``(*B, 4)`` float boxes, NaN where there were too few confident keypoints.
    """
    if center not in ("extent", "median"):
        raise ValueError(f"center={center!r}: expected 'extent' or 'median'")
    xy = np.asarray(xy, float)
    ok = np.isfinite(xy).all(-1)
    if confidence is not None:
        with np.errstate(invalid="ignore"):
            ok &= np.asarray(confidence, float) >= min_confidence
    masked = np.where(ok[..., None], xy, np.nan)
    enough = ok.sum(-1) >= max(1, int(min_keypoints))
    safe = np.where(enough[..., None, None], masked, 0.0)  # all-NaN rows would warn in nanquantile
    lo = np.nanquantile(safe, quantiles[0], axis=-2)
    hi = np.nanquantile(safe, quantiles[1], axis=-2)
    side = np.maximum((hi - lo).max(-1) * (1 + 2 * margin), np.asarray(min_size, float))
    mid = (lo + hi) / 2 if center == "extent" else np.nanmedian(safe, axis=-2)
    boxes = np.concatenate([mid - side[..., None] / 2, side[..., None], side[..., None]], axis=-1)
    return np.where(enough[..., None], boxes, np.nan)


def rig_consistent_keypoints(
    xy: Float[np.ndarray, "*batch views keypoints 2"],
    confidence: Float[np.ndarray, "*batch views keypoints"],
    cams: RigArrays,
    *,
    min_confidence: float = 0.1,
    max_offset: float | None = None,
) -> tuple[Float[np.ndarray, "*batch views keypoints 2"], Float[np.ndarray, "*batch views keypoints"]]:
    """Detector keypoints made consistent across a calibrated rig's views.

    Each keypoint's confident views (confidence ``>= min_confidence``) are triangulated Anipose-style (a DLT
    per camera pair, the median over pairs: `methods.geometry.triangulate_pairwise`, robust to one stray
    view among several) and the 3D point is projected into every view. A view's keypoint is replaced by that
    projection where it was not confident, or, with ``max_offset`` set, where it lies more than
    ``max_offset`` pixels from the projection; ``max_offset=None`` replaces every view's keypoint. Replaced
    keypoints take confidence 1 (placed by the rig); a keypoint seen confidently in fewer than two views
    keeps its detector values.

    Args:
        xy: ``(*B, V, K, 2)`` full-frame (distorted) pixels of the detector, NaN = missing.
        confidence: ``(*B, V, K)`` in [0, 1].
        cams: the rig, in the views' order.
        min_confidence: views below this do not shape the 3D point and are replaced.
        max_offset: pixels from the projection beyond which a confident view is replaced; None = all.

    Returns:
        ``(xy, confidence)`` of the same shapes.
    """
    xy = np.asarray(xy, float)
    confidence = np.asarray(confidence, float)
    with np.errstate(invalid="ignore"):
        sure = confidence >= min_confidence
    points = triangulate_pairwise(np.swapaxes(np.where(sure[..., None], xy, np.nan), -3, -2), cams)  # (*B, K, 3)
    projected = np.swapaxes(project_points(points, cams), -3, -2)  # (*B, V, K, 2)
    if max_offset is None:
        replace = np.ones_like(sure)
    else:
        with np.errstate(invalid="ignore"):
            replace = ~sure | ~(np.linalg.norm(xy - projected, axis=-1) <= float(max_offset))
    replace &= np.isfinite(projected).all(-1)
    return np.where(replace[..., None], projected, xy), np.where(replace, 1.0, confidence)


def smooth_boxes(
    boxes: Float[np.ndarray, "frames views 4"],
    frame_hw: Sequence[tuple[int, int]],
    window: int = 5,
) -> Float[np.ndarray, "frames views 4"]:
    """Fill, smooth and round per-frame boxes so they neither jump nor jitter.

    A frame with no box (NaN: the detector was not confident) carries the previous frame's box (frames
    before the first box take the first one; a view with no box at all gets a box on the whole frame).
    Then the box centers and sides go through a centered running median of ``window`` frames, the center is
    kept inside the frame and the side at most the frame's larger side, and the box is rounded as the
    labeled crops are (side up to an integer, corner to the nearest integer).

    Args:
        boxes: ``(T, V, 4)`` boxes ``(x, y, h, w)``, NaN where missing.
        frame_hw: per view the frame's (height, width).
        window: frames of the running median (an even window grows by one; 1 = no smoothing).

    Returns:
        ``(T, V, 4)`` integer-valued square boxes, no NaN.
    """
    boxes = np.array(boxes, float)
    out = np.empty_like(boxes)
    for v, (height, width) in enumerate(frame_hw):
        b = boxes[:, v]
        valid = np.isfinite(b).all(-1)
        if not valid.any():
            side = float(max(height, width))
            b = np.tile([(width - side) / 2, (height - side) / 2, side, side], (len(b), 1))
        else:
            last = np.maximum.accumulate(np.where(valid, np.arange(len(b)), -1))  # carry the previous box
            b = b[np.where(last >= 0, last, np.argmax(valid))]
        center = b[:, :2] + b[:, 2:] / 2
        side = np.maximum(b[:, 2], b[:, 3])
        # centered running median of 2 (window // 2) + 1 frames; the edges repeat the first / last frame
        track = median_filter(
            np.concatenate([center, side[:, None]], axis=1), size=(2 * max(window // 2, 0) + 1, 1), mode="nearest"
        )
        side = np.ceil(np.clip(track[:, 2], 1.0, max(height, width)))
        center = np.clip(track[:, :2], 0.0, [width, height])
        corner = np.round(center - side[:, None] / 2)
        out[:, v] = np.concatenate([corner, side[:, None], side[:, None]], axis=1)
    return out


def detector_boxes(
    xy: Float[np.ndarray, "frames views keypoints 2"],
    confidence: Float[np.ndarray, "frames views keypoints"],
    frame_hw: Sequence[tuple[int, int]],
    *,
    margin: float = 0.2,
    min_size: float | Sequence[float] = 12.0,
    min_confidence: float = 0.1,
    min_keypoints: int = 3,
    quantiles: tuple[float, float] = (0.0, 1.0),
    center: str = "extent",
    window: int = 5,
) -> Float[np.ndarray, "frames views 4"]:
    """Per-frame boxes from detector keypoints (:func:`keypoint_boxes`), then :func:`smooth_boxes`.

    ``min_size`` is one side for all views or one per view. A view where the detector is never confident
    uses all its keypoints, confident or not.
    """
    xy = np.asarray(xy, float)
    sizes = np.broadcast_to(np.asarray(min_size, float), (xy.shape[1],))
    raw = keypoint_boxes(
        xy,
        confidence,
        margin=margin,
        min_size=sizes,
        min_confidence=min_confidence,
        min_keypoints=min_keypoints,
        quantiles=quantiles,
        center=center,
    )
    for v in range(raw.shape[1]):
        if not np.isfinite(raw[:, v]).all(-1).any():
            raw[:, v] = keypoint_boxes(
                xy[:, v], None, margin=margin, min_size=sizes[v], quantiles=quantiles, center=center
            )
    return smooth_boxes(raw, frame_hw, window)


def crop_view(frame: np.ndarray, box: Float[np.ndarray, "4"], crop_hw: tuple[int, int]) -> np.ndarray:
    """The ``crop_hw`` image of ``frame`` inside ``box = (x, y, h, w)``; pixels outside the frame are black.

    Crop pixel ``(i, j)`` samples the frame at ``(x + j w / W_crop, y + i h / H_crop)`` (the
    :func:`methods.contracts.crop_to_full` map), bilinearly; a box larger than the crop is low-pass filtered
    first (Gaussian, sigma ``(scale - 1) / 2``) so the shrunken crop does not alias.
    """
    x, y, bh, bw = (float(c) for c in box)
    ch, cw = crop_hw
    sx, sy = bw / cw, bh / ch
    scale = max(sx, sy)
    src, x0, y0 = frame, 0, 0
    if scale > 1.0:
        sigma = (scale - 1.0) / 2.0
        pad = int(np.ceil(3 * sigma)) + 2
        height, width = frame.shape[:2]
        x0, y0 = max(0, int(np.floor(x)) - pad), max(0, int(np.floor(y)) - pad)
        x1, y1 = min(width, int(np.ceil(x + bw)) + pad), min(height, int(np.ceil(y + bh)) + pad)
        if x1 <= x0 or y1 <= y0:
            return np.zeros((ch, cw, frame.shape[2]), frame.dtype)
        src = cv2.GaussianBlur(frame[y0:y1, x0:x1], (0, 0), sigmaX=sigma, sigmaY=sigma, borderType=cv2.BORDER_REPLICATE)
    matrix = np.array([[sx, 0.0, x - x0], [0.0, sy, y - y0]])  # crop pixel -> source pixel
    return cv2.warpAffine(
        src,
        matrix,
        (cw, ch),
        flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=0,
    )


def iter_crop_batches(
    paths: Sequence[str | Path],
    boxes: Float[np.ndarray, "frames views 4"],
    crop_hw: tuple[int, int],
    image_size: tuple[int, int],
    batch_size: int = 16,
) -> Iterator[dict[str, torch.Tensor]]:
    """Batches ``images (B, V, 3, H, W)`` uint8 of every view cut at its box, plus ``orig_from_net`` to
    *crop* pixels: each view is cropped at ``crop_hw`` (:func:`crop_view`) and resized to the network's
    ``image_size`` with `cv2.INTER_AREA`, as the labeled crops are in training."""
    h, w = image_size
    crop_from_net = invert_affine(resize_matrix(tuple(crop_hw), (h, w)))[:2]
    frames: list[np.ndarray] = []

    def batch() -> dict[str, torch.Tensor]:
        images = torch.from_numpy(np.stack(frames).transpose(0, 1, 4, 2, 3).copy())
        a = np.broadcast_to(crop_from_net, (len(frames), boxes.shape[1], 2, 3)).copy()
        return {"images": images, "orig_from_net": torch.from_numpy(a)}

    for t, views in enumerate(iter_video_frames(paths, max_frames=len(boxes))):
        crops = [
            cv2.resize(crop_view(f, boxes[t, v], crop_hw), (w, h), interpolation=cv2.INTER_AREA)
            for v, f in enumerate(views)
        ]
        frames.append(np.stack(crops))
        if len(frames) == batch_size:
            yield batch()
            frames = []
    if frames:
        yield batch()


def predict_videos_topdown(
    detector_module: PoseModule,
    pose_module: PoseModule,
    paths: Sequence[str | Path],
    *,
    box_margin: float = 0.2,
    box_min_size: float | Sequence[float] = 12.0,
    box_center: str = "extent",
    crop_hw: tuple[int, int] | None = None,
    min_confidence: float = 0.1,
    min_keypoints: int = 3,
    quantiles: tuple[float, float] = (0.0, 1.0),
    smooth_window: int = 5,
    rig: RigArrays | None = None,
    rig_max_offset: float | None = None,
    batch_size: int = 16,
    max_frames: int | None = None,
) -> tuple[Predictions, Float[np.ndarray, "frames views 4"]]:
    """Predict V synchronized full-frame videos with a detector, then a crop-trained pose network.

    Args:
        detector_module: network on full frames (any input size; all keypoints or a subset).
        pose_module: network trained on crops; same views (in order) as the videos.
        paths: one video per view.
        box_margin, box_min_size: the labeled crops' box rule (:func:`keypoint_boxes`); ``box_min_size`` one
            side or one per view (e.g. the labeled crops' median side of each view).
        box_center: ``"extent"`` (the crops' rule) or ``"median"`` (the median confident keypoint).
        crop_hw: (height, width) of the labeled crop images the pose network was trained on (they were
            resized from that to its input); None = the pose network's input size.
        min_confidence, min_keypoints, quantiles, smooth_window: box from the detector (:func:`detector_boxes`).
        rig: the calibrated rig of the videos (views in order): the detector's keypoints are first made
            consistent across views (:func:`rig_consistent_keypoints` with ``min_confidence`` and
            ``rig_max_offset``); None = each view's own keypoints.
        rig_max_offset: with ``rig``, the pixels from the reprojection beyond which a view's keypoint is
            replaced; None = every view takes the reprojection.
        batch_size: frames per network batch.
        max_frames: only the first frames.

    Returns:
        ``(predictions, boxes)``: ``xy (T, V, K, 2)`` full-frame pixels and ``confidence (T, V, K)`` of the pose
        network, and the ``(T, V, 4)`` boxes ``(x, y, h, w)`` it was run on.
    """
    n_views = pose_module.network_spec.n_views
    if len(paths) != n_views or detector_module.network_spec.n_views != n_views:
        raise ValueError(
            f"pose network has {n_views} views, detector {detector_module.network_spec.n_views}, "
            f"got {len(paths)} videos"
        )
    detected = predict_videos(detector_module, paths, batch_size=batch_size, max_frames=max_frames)
    xy, confidence = detected.xy, detected.confidence
    if rig is not None:
        xy, confidence = rig_consistent_keypoints(
            xy, confidence, rig, min_confidence=min_confidence, max_offset=rig_max_offset
        )
    boxes = detector_boxes(
        xy,
        confidence,
        video_frame_hw(paths),
        margin=box_margin,
        min_size=box_min_size,
        min_confidence=min_confidence,
        min_keypoints=min_keypoints,
        quantiles=quantiles,
        center=box_center,
        window=smooth_window,
    )
    crop_hw = tuple(int(s) for s in (crop_hw or pose_module.network_spec.image_size))
    batches = iter_crop_batches(paths, boxes, crop_hw, pose_module.network_spec.image_size, batch_size)
    pred = predict_batches(pose_module, batches)
    boxes = boxes[: len(pred.xy)]
    xy = crop_to_full(pred.xy, boxes[:, :, None, :], crop_hw)
    return Predictions(xy, pred.confidence), boxes
