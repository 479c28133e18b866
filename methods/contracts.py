"""Shared data contracts at the bottom of the stack (docs/design.md §3).

Both the harness (``benchmark``) and the contestants (``methods``) import these, so this module
depends on numpy only (no torch, no JAX).

Conventions:
    * Views axis sits just before the keypoint axis: labels are ``(V, K, 2)`` per sample.
    * Pixel coordinates are (x, y) = (column, row) in the pixels of the image a view hands out;
      NaN marks a keypoint that is unlabeled or outside that image.
    * A crop box is ``(x, y, h, w)`` in full-frame pixels (Lightning Pose ``bboxes_<view>.csv``):
      upper-left corner ``(x, y)``, height ``h``, width ``w``. A cropped image may have been
      resized after cropping, so mapping crop pixels back to the full frame needs the crop
      image's own size (see :func:`crop_to_full`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Union

import numpy as np
from jaxtyping import Bool, Float, UInt8

__all__ = ["MultiViewSample", "ViewImages", "crop_to_full", "full_to_crop"]

#: Images of one sample: one ``(V, H, W, 3)`` array when every view has the same size, else a
#: tuple of V arrays ``(H_v, W_v, 3)``. Both index as ``images[v]`` and iterate over views.
ViewImages = Union[  # noqa: UP007 (a run-time alias of jaxtyping types)
    UInt8[np.ndarray, "views height width 3"], Sequence[UInt8[np.ndarray, "height width 3"]]
]


@dataclass(frozen=True, eq=False)
class MultiViewSample:
    """One instant seen by V cameras.

    Attributes:
        images: RGB uint8 images, ``(V, H, W, 3)`` when all views share a size, otherwise a
            tuple of V arrays ``(H_v, W_v, 3)`` (e.g. the mirror mouse: top 168 rows, bot 238).
        labels: ``(V, K, 2)`` float64 pixel coordinates (x, y) in each view's image; NaN where
            unlabeled or out of frame.
        view_names: the V view names, in the order of the views axis.
        keypoint_names: the K keypoint names, in the order of the keypoint axis.
        frame_id: identifier of the instant, unique within its dataset (the image path with the
            view name removed, e.g. ``labeled-data/session0/img0001.png``).
        visible: ``(V, K)`` bool visibility flags when the labels carry them, else None.
        points3d: ``(K, 3)`` ground-truth 3D points (synthetic data), else None.
        bboxes: ``(V, 4)`` crop boxes ``(x, y, h, w)`` in full-frame pixels when the images are
            crops (labels are then in crop pixels), else None.
        session: the recording session the frame belongs to ("" when the layout has none).
    """

    images: ViewImages
    labels: Float[np.ndarray, "views keypoints 2"]
    view_names: tuple[str, ...]
    keypoint_names: tuple[str, ...]
    frame_id: str
    visible: Bool[np.ndarray, "views keypoints"] | None = None
    points3d: Float[np.ndarray, "keypoints 3"] | None = None
    bboxes: Float[np.ndarray, "views 4"] | None = None
    session: str = ""

    def __post_init__(self) -> None:
        n_views, n_kp = len(self.view_names), len(self.keypoint_names)
        if len(self.images) != n_views:
            raise ValueError(f"sample {self.frame_id!r}: {len(self.images)} images for {n_views} views")
        if np.shape(self.labels) != (n_views, n_kp, 2):
            raise ValueError(
                f"sample {self.frame_id!r}: labels have shape {np.shape(self.labels)}, expected {(n_views, n_kp, 2)}"
            )
        for name, value, shape in (
            ("visible", self.visible, (n_views, n_kp)),
            ("points3d", self.points3d, (n_kp, 3)),
            ("bboxes", self.bboxes, (n_views, 4)),
        ):
            if value is not None and np.shape(value) != shape:
                raise ValueError(f"sample {self.frame_id!r}: {name} has shape {np.shape(value)}, expected {shape}")

    @property
    def image_hw(self) -> list[tuple[int, int]]:
        """(height, width) of each view's image."""
        return [(int(im.shape[0]), int(im.shape[1])) for im in self.images]


def crop_to_full(
    xy: Float[np.ndarray, "*batch 2"],
    bboxes: Float[np.ndarray, "*batch 4"],
    crop_hw: Float[np.ndarray, "*batch 2"] | tuple[int, int],
) -> Float[np.ndarray, "*batch 2"]:
    """Map crop-image pixels to full-frame pixels.

    ``x_full = x_box + x_crop * w_box / W_crop`` and ``y_full = y_box + y_crop * h_box / H_crop``,
    where ``(W_crop, H_crop)`` is the size of the (possibly resized) crop image.

    Args:
        xy: ``(*B, 2)`` crop pixel coordinates (x, y).
        bboxes: ``(*B, 4)`` boxes ``(x, y, h, w)`` in full-frame pixels, broadcast against ``xy``.
        crop_hw: ``(*B, 2)`` or a pair: (height, width) of the crop image.

    Returns:
        ``(*B, 2)`` full-frame pixel coordinates (NaN stays NaN).
    """
    xy, bb, hw = np.asarray(xy, float), np.asarray(bboxes, float), np.asarray(crop_hw, float)
    scale = np.stack([bb[..., 3] / hw[..., 1], bb[..., 2] / hw[..., 0]], axis=-1)
    return bb[..., :2] + xy * scale


def full_to_crop(
    xy: Float[np.ndarray, "*batch 2"],
    bboxes: Float[np.ndarray, "*batch 4"],
    crop_hw: Float[np.ndarray, "*batch 2"] | tuple[int, int],
) -> Float[np.ndarray, "*batch 2"]:
    """Inverse of :func:`crop_to_full`: full-frame pixels to crop-image pixels."""
    xy, bb, hw = np.asarray(xy, float), np.asarray(bboxes, float), np.asarray(crop_hw, float)
    scale = np.stack([hw[..., 1] / bb[..., 3], hw[..., 0] / bb[..., 2]], axis=-1)
    return (xy - bb[..., :2]) * scale
