"""Tiny multi-view data for the network tests: a ring rig looking at a small 3D pose, images with a
colored blob at every visible keypoint (learnable in a few hundred steps, exact labels)."""

from __future__ import annotations

import cv2
import numpy as np

from methods.contracts import MultiViewSample
from methods.geometry import Camera, CameraRig
from tests.helpers.rigs import look_at_rvec

COLORS = np.array([[255, 40, 40], [40, 255, 40], [40, 40, 255], [255, 255, 40], [255, 40, 255], [40, 255, 255]])


def ring_rig(
    n_views: int = 3,
    size: tuple[int, int] = (64, 48),
    distance: float = 10.0,
    focal: float = 160.0,
    dist: tuple = (0.0, 0.0, 0.0, 0.0, 0.0),
    seed: int = 0,
) -> CameraRig:
    """Cameras on a ring at ``distance`` looking at the origin; image ``size = (width, height)``."""
    rng = np.random.default_rng(seed)
    cams = []
    for i in range(n_views):
        angle = 2 * np.pi * i / n_views + rng.uniform(-0.1, 0.1)
        center = distance * np.array([np.cos(angle), np.sin(angle), rng.uniform(-0.2, 0.2)])
        rvec, tvec = look_at_rvec(center)
        w, h = size
        matrix = [[focal, 0, (w - 1) / 2], [0, focal, (h - 1) / 2], [0, 0, 1]]
        cams.append(Camera(f"cam{i}", size, matrix, np.asarray(dist, float), rvec, tvec))
    return CameraRig(tuple(cams))


def poses(n: int, n_keypoints: int = 4, spread: float = 0.8, seed: int = 0) -> np.ndarray:
    """``(n, K, 3)`` random poses: a random center plus fixed offsets, slightly jittered."""
    rng = np.random.default_rng(seed)
    base = rng.uniform(-spread, spread, size=(n_keypoints, 3))
    centers = rng.uniform(-0.6, 0.6, size=(n, 1, 3))
    return centers + base[None] + rng.normal(0.0, 0.15, size=(n, n_keypoints, 3))


def render(labels: np.ndarray, size: tuple[int, int], radius: int = 2) -> np.ndarray:
    """Black images ``(V, H, W, 3)`` with a colored disk at every finite label."""
    w, h = size
    images = np.zeros((labels.shape[0], h, w, 3), np.uint8)
    for v in range(labels.shape[0]):
        for k, (x, y) in enumerate(labels[v]):
            if np.isfinite(x) and np.isfinite(y):
                cv2.circle(
                    images[v],
                    (int(round(x * 4)), int(round(y * 4))),
                    radius * 4,
                    COLORS[k % len(COLORS)].tolist(),
                    -1,
                    lineType=cv2.LINE_AA,
                    shift=2,
                )
    return images


def samples(
    n: int = 12,
    n_views: int = 3,
    n_keypoints: int = 4,
    size: tuple[int, int] = (64, 48),
    seed: int = 0,
    rig: CameraRig | None = None,
) -> tuple[list[MultiViewSample], CameraRig]:
    rig = rig or ring_rig(n_views, size, seed=seed)
    pts = poses(n, n_keypoints, seed=seed)
    out = []
    for i in range(n):
        labels = np.swapaxes(rig.project(pts[i]), 0, 1)  # (V, K, 2)
        w, h = size
        outside = (labels[..., 0] < 0) | (labels[..., 0] > w - 1) | (labels[..., 1] < 0) | (labels[..., 1] > h - 1)
        labels[outside] = np.nan
        out.append(
            MultiViewSample(
                images=render(labels, size),
                labels=labels,
                view_names=tuple(rig.names),
                keypoint_names=tuple(f"kp{k}" for k in range(n_keypoints)),
                frame_id=f"frame{i:03d}",
                points3d=pts[i],
            )
        )
    return out, rig
