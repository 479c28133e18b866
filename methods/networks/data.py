"""Torch dataset of labeled multi-view frames at the network's input size.

The harness hands over any sequence of :class:`methods.contracts.MultiViewSample` (the
`MultiViewDataset` of the loaders is one) plus the rig(s); this module never imports the harness.

Coordinate frames (pixel centers at integers, OpenCV's convention):
    * *view* pixels: the pixels of the image a view hands out (a crop for chickadee-like data);
    * *original* pixels: the camera's full frame (= view pixels unless the sample carries crop boxes),
      the frame of the rig and of the written predictions;
    * *network* pixels: the view resized to the network size ``(H, W)``:
      ``x_net = (x_view + 0.5) W / W_view - 0.5``.
Each item carries ``orig_from_net`` ``(V, 2, 3)`` to map predictions back.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import cv2
import numpy as np
import torch
from jaxtyping import Float

from methods.contracts import MultiViewSample
from methods.geometry import CameraRig, RigArrays, triangulate_pairwise
from methods.networks.augment3d import augment_3d
from methods.networks.method import Augment3DSpec

__all__ = ["PoseDataset", "resize_matrix", "invert_affine", "compose_affine", "rig_arrays_or_nan"]


def resize_matrix(src_hw: tuple[int, int], dst_hw: tuple[int, int]) -> Float[np.ndarray, "3 3"]:
    """Pixel map of `cv2.resize` from ``src_hw`` to ``dst_hw``: ``x' = (x + 0.5) s - 0.5``."""
    sy, sx = dst_hw[0] / src_hw[0], dst_hw[1] / src_hw[1]
    return np.array([[sx, 0.0, 0.5 * sx - 0.5], [0.0, sy, 0.5 * sy - 0.5], [0.0, 0.0, 1.0]])


def invert_affine(m: Float[np.ndarray, "*V 3 3"]) -> Float[np.ndarray, "*V 3 3"]:
    return np.linalg.inv(m)


def compose_affine(*ms: np.ndarray) -> np.ndarray:
    """``ms[0] @ ms[1] @ ...`` on homogeneous 3x3 (or 2x3, promoted) matrices."""
    out = None
    for m in ms:
        if m.shape[-2] == 2:
            bottom = np.broadcast_to(np.array([0.0, 0.0, 1.0]), (*m.shape[:-2], 1, 3))
            m = np.concatenate([m, bottom], axis=-2)
        out = m if out is None else out @ m
    return out


def rig_arrays_or_nan(rig: CameraRig | None, n_views: int) -> dict[str, torch.Tensor]:
    """The rig as float64 tensors ``cam_K (V,3,3)``, ``cam_dist (V,5)``, ``cam_rvec``, ``cam_tvec``
    (NaN when uncalibrated), plus ``has_rig``."""
    if rig is None:
        nan = float("nan")
        arrays = (
            np.full((n_views, 3, 3), nan),
            np.full((n_views, 5), nan),
            np.full((n_views, 3), nan),
            np.full((n_views, 3), nan),
        )
    else:
        arrays = RigArrays.from_rig(rig)
    names = ("cam_K", "cam_dist", "cam_rvec", "cam_tvec")
    out = {n: torch.as_tensor(np.asarray(a, dtype=np.float64)) for n, a in zip(names, arrays)}
    out["has_rig"] = torch.tensor(rig is not None)
    return out


class PoseDataset(torch.utils.data.Dataset):
    """Labeled frames resized to the network size, optionally 3D-augmented.

    Args:
        samples: a sequence of MultiViewSample (images ``(V, H_v, W_v, 3)`` uint8 RGB, labels in view px).
        image_size: network input ``(H, W)``.
        rigs: one CameraRig for every sample, one per sample, or None (uncalibrated). Rigs are put in
            the samples' view order by name.
        augment_3d: 3D augmentation (training only); needs rigs.
        cache_images: keep resized images in memory after the first read (per process).

    Items (dict of tensors): ``images`` uint8 ``(V, 3, H, W)``, ``keypoints`` float32 ``(V, K, 2)``
    network px (NaN = unlabeled or out of frame), ``orig_from_net`` float64 ``(V, 2, 3)``, the rig
    (:func:`rig_arrays_or_nan`), ``points3d`` float64 ``(K, 3)``: the triangulated (augmented) labels,
    the 3D loss's ground truth (NaN where fewer than two views are labeled in frame, or uncalibrated),
    and ``index``.
    """

    def __init__(
        self,
        samples: Sequence[MultiViewSample],
        image_size: tuple[int, int],
        rigs: CameraRig | Sequence[CameraRig | None] | None = None,
        augment_3d: Augment3DSpec | None = None,
        cache_images: bool = True,
    ) -> None:
        self.samples = samples
        self.image_size = (int(image_size[0]), int(image_size[1]))
        self.augment = augment_3d
        self.cache_images = cache_images
        self._cache: dict[int, tuple[np.ndarray, MultiViewSample]] = {}
        self._points: dict[int, np.ndarray] = {}
        self._rigs = rigs
        self._rig_entries: dict[int, tuple[CameraRig | None, RigArrays | None, dict]] = {}
        if augment_3d is not None and rigs is None:
            raise ValueError("3D augmentation needs a calibrated dataset (a camera rig); this one has none")

    def __len__(self) -> int:
        return len(self.samples)

    def rig_for(self, i: int, view_names: Sequence[str]) -> CameraRig | None:
        rigs = self._rigs
        rig = rigs if rigs is None or isinstance(rigs, CameraRig) else rigs[i]
        if rig is not None and list(rig.names) != list(view_names):
            rig = rig.subset(view_names)
        return rig

    def _rig_entry(self, i: int, view_names: Sequence[str]) -> tuple[CameraRig | None, RigArrays | None, dict]:
        """Item i's rig in its view order, its numpy arrays and its tensors (`rig_arrays_or_nan`), built once per
        item: Rodrigues, stacking and tensor conversion were ~0.7 ms an item (issue 13)."""
        if i not in self._rig_entries:
            rig = self.rig_for(i, view_names)
            arrays = None if rig is None else RigArrays.from_rig(rig)
            self._rig_entries[i] = (rig, arrays, rig_arrays_or_nan(rig, len(view_names)))
        return self._rig_entries[i]

    def _load(self, i: int) -> tuple[np.ndarray, MultiViewSample]:
        if i in self._cache:
            return self._cache[i]
        sample = self.samples[i]
        h, w = self.image_size
        images = np.stack([cv2.resize(np.asarray(im), (w, h), interpolation=cv2.INTER_AREA) for im in sample.images])
        if self.cache_images:
            self._cache[i] = (images, sample)
        return images, sample

    def frames(self, sample: MultiViewSample) -> tuple[np.ndarray, np.ndarray]:
        """``(net_from_view, full_from_view)`` 3x3 maps per view ``(V, 3, 3)``."""
        net_from_view = np.stack([resize_matrix(hw, self.image_size) for hw in sample.image_hw])
        full_from_view = np.tile(np.eye(3), (len(sample.images), 1, 1))
        if sample.bboxes is not None:
            for v, ((ch, cw), (x, y, bh, bw)) in enumerate(zip(sample.image_hw, np.asarray(sample.bboxes))):
                full_from_view[v] = [[bw / cw, 0.0, x], [0.0, bh / ch, y], [0.0, 0.0, 1.0]]
        return net_from_view, full_from_view

    def __getitem__(self, i: int) -> dict[str, Any]:
        images, sample = self._load(int(i))
        net_from_view, full_from_view = self.frames(sample)
        net_from_full = net_from_view @ invert_affine(full_from_view)
        full_from_net = invert_affine(net_from_full)
        labels_full = (
            np.einsum("vij,vkj->vki", full_from_view[:, :2, :2], sample.labels) + full_from_view[:, None, :2, 2]
        )
        rig, arrays, rig_tensors = self._rig_entry(int(i), sample.view_names)
        n_kp = len(sample.keypoint_names)
        points = np.full((n_kp, 3), np.nan)
        if rig is not None:
            if int(i) not in self._points:
                self._points[int(i)] = triangulate_pairwise(np.swapaxes(labels_full, 0, 1), arrays)
            points = self._points[int(i)]
        if self.augment is not None and rig is not None:
            seed = int(torch.randint(0, 2**62, (1,)).item())  # torch's RNG: seeded per worker by Lightning
            labels_full, a_full, points = augment_3d(
                labels_full, arrays, self.augment, np.random.default_rng(seed), points=points
            )
            a_net = compose_affine(net_from_full, a_full, full_from_net)
            h, w = self.image_size
            images = np.stack(
                [
                    cv2.warpAffine(
                        im, a[:2], (w, h), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT, borderValue=0
                    )
                    for im, a in zip(images, a_net)
                ]
            )
        keypoints = np.einsum("vij,vkj->vki", net_from_full[:, :2, :2], labels_full) + net_from_full[:, None, :2, 2]
        h, w = self.image_size
        with np.errstate(invalid="ignore"):
            outside = ~(
                (keypoints[..., 0] >= -0.5)
                & (keypoints[..., 0] <= w - 0.5)
                & (keypoints[..., 1] >= -0.5)
                & (keypoints[..., 1] <= h - 0.5)
            )
        keypoints[outside] = np.nan
        if self.augment is not None and rig is not None:
            # ground truth of the 3D loss: the augmented 3D pose itself, where at least two views still see
            # the keypoint (with affine labels it is within the similarity fit of their triangulation)
            seen = np.isfinite(keypoints).all(-1).sum(0)
            points = np.where((seen >= 2)[:, None], points, np.nan)
        item = {
            "images": torch.from_numpy(np.ascontiguousarray(images.transpose(0, 3, 1, 2))),
            "keypoints": torch.from_numpy(keypoints.astype(np.float32)),
            "orig_from_net": torch.from_numpy(full_from_net[:, :2].copy()),
            "points3d": torch.from_numpy(np.asarray(points, dtype=np.float64).copy()),
            "index": torch.tensor(int(i)),
        }
        item.update(rig_tensors)  # shared between items: collate copies them into the batch
        return item
