"""Synthetic ensembles with known ground truth for the post-processor tests.

Ground truth comes from the suite's renderer (`benchmark.synthetic.simulate`, no images), or from a
hand-built ring rig with smooth random 3D trajectories (`ring_rig`, `smooth_trajectories`) where a
test needs cameras the presets do not have (extreme focal lengths, strong distortion).

Ensemble model (`make_ensemble`), per (frame, view, keypoint) entry with difficulty ``sigma``
(log-normal around ``noise_px``, 3x where the keypoint is occluded in that view):

* every member = truth + a shared error ``N(0, sigma^2)`` + its own error ``N(0, sigma^2)``: members
  trained on the same labels fail together, so the ensemble spread is of the order of the median's
  error rather than sqrt(M) times smaller;
* confident outliers: bursts of 1-4 frames in one view where every member sits at the same wrong
  place (``outlier_px`` away) with a small spread: low ensemble variance, wrong location, which is
  what variance inflation is for.
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import numpy as np

from methods.geometry import Camera, CameraRig
from tests.helpers.rigs import look_at_rvec

REPO_ROOT = Path(__file__).resolve().parents[2]


class Truth(NamedTuple):
    rig: CameraRig
    points3d: np.ndarray  # (T, K, 3)
    uv: np.ndarray  # (T, V, K, 2)
    visible: np.ndarray  # (T, V, K)


class Ensemble(NamedTuple):
    preds: np.ndarray  # (M, T, V, K, 2)
    likelihood: np.ndarray  # (M, T, V, K)
    outlier: np.ndarray  # (T, V, K) bool


def simulated_truth(preset: str, seed: int, n_frames: int, image_size: tuple[int, int] | None = None) -> Truth:
    """Ground truth of one simulated session of a ``synth-*`` dataset config (optionally resized)."""
    from omegaconf import OmegaConf

    from benchmark.synthetic.simulate import simulate

    cfg = OmegaConf.load(REPO_ROOT / "benchmark" / "conf" / "dataset" / f"{preset}.yaml")
    cfg.data_root = "datasets"
    if image_size is not None:
        cfg.image_size = list(image_size)
    sim = simulate(cfg, seed, n_frames)
    return Truth(sim.rig, sim.points3d, sim.uv, sim.visible)


def ring_rig(
    n_cameras: int = 4,
    focal: float = 800.0,
    size: tuple[int, int] = (640, 480),
    distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0),
    radius: float = 3.0,
    seed: int = 0,
) -> CameraRig:
    """Cameras on a ring around the origin, looking at it (names ``cam0``, ``cam1``, ...)."""
    rng = np.random.default_rng(seed)
    cams = []
    for i in range(n_cameras):
        angle = 2 * np.pi * i / n_cameras + rng.uniform(-0.15, 0.15)
        center = np.array([radius * np.cos(angle), radius * np.sin(angle), rng.uniform(-0.5, 0.8)])
        rvec, tvec = look_at_rvec(center, np.zeros(3))
        f = focal * rng.uniform(0.95, 1.05)
        K = [[f, 0.0, size[0] / 2 + rng.uniform(-5, 5)], [0.0, f, size[1] / 2 + rng.uniform(-5, 5)], [0, 0, 1]]
        cams.append(Camera(f"cam{i}", size, K, np.asarray(distortion, float), rvec, tvec))
    return CameraRig(tuple(cams))


def smooth_trajectories(
    rng: np.random.Generator, n_frames: int, n_keypoints: int, extent: float, timescale: float = 40.0
) -> np.ndarray:
    """``(T, K, 3)`` smooth random paths within about ``extent`` of the origin (Gaussian-filtered noise)."""
    from scipy.ndimage import gaussian_filter1d

    raw = rng.normal(size=(n_frames + 8 * int(timescale), n_keypoints, 3))
    path = gaussian_filter1d(raw, timescale, axis=0)[4 * int(timescale) : 4 * int(timescale) + n_frames]
    return extent * path / path.std()


def make_ensemble(
    uv: np.ndarray,
    rng: np.random.Generator,
    n_members: int = 5,
    noise_px: float = 1.0,
    visible: np.ndarray | None = None,
    outlier_rate: float = 0.02,
    outlier_px: float = 10.0,
    outlier_view: int = 0,
) -> Ensemble:
    """Ensemble predictions around the true ``uv (T, V, K, 2)`` (see the module docstring)."""
    T, V, K, _ = uv.shape
    sigma = noise_px * np.exp(rng.normal(0.0, 0.4, size=(T, V, K, 1)))
    if visible is not None:
        sigma = np.where(visible[..., None], sigma, 3.0 * sigma)
    shared = rng.normal(size=(1, T, V, K, 2)) * sigma
    preds = uv[None] + shared + rng.normal(size=(n_members, T, V, K, 2)) * sigma
    outlier = np.zeros((T, V, K), bool)
    starts = rng.uniform(size=(T, K)) < outlier_rate / 2.5
    for t, k in zip(*np.nonzero(starts)):
        outlier[t : t + rng.integers(1, 5), outlier_view, k] = True
    direction = rng.normal(size=(T, K, 2))
    offset = outlier_px * direction / np.linalg.norm(direction, axis=-1, keepdims=True)
    wrong = uv[:, outlier_view] + offset + rng.normal(size=(n_members, T, K, 2)) * 0.3 * noise_px
    preds[:, :, outlier_view] = np.where(outlier[None, :, outlier_view, :, None], wrong, preds[:, :, outlier_view])
    likelihood = np.clip(1.0 - 0.05 * sigma[None, ..., 0] / noise_px, 0.05, 1.0) * np.ones((n_members, 1, 1, 1))
    return Ensemble(preds, likelihood, outlier)


def pixel_error(mean: np.ndarray, uv: np.ndarray) -> float:
    """Mean Euclidean distance (px) over every (frame, view, keypoint) entry."""
    return float(np.nanmean(np.linalg.norm(mean - uv, axis=-1)))


def coverage(mean: np.ndarray, var: np.ndarray, uv: np.ndarray, z: float = 1.6448536269514722) -> float:
    """Fraction of coordinates whose true value lies inside the central interval ``mean +- z sqrt(var)``."""
    return float(np.mean(np.abs(mean - uv) <= z * np.sqrt(var)))
