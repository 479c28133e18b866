"""Synthetic ensembles whose errors look like networks' errors, with known ground truth.

Ground truth is renderer-like: smooth random 3D trajectories (`smooth_trajectories`) projected
through a calibrated rig (`ring_rig`, optionally strongly distorted), with occlusion episodes per
(view, keypoint) (`occlusion_episodes`). `make_ensemble` corrupts the true ``uv (T, V, K, 2)`` per
(frame, view, keypoint) entry with difficulty ``sigma`` (log-normal around ``noise_px``, 3x where
the keypoint is occluded in that view). Each error source has its own parameter (0 turns it off):

* every member = truth + a shared error ``N(0, sigma^2)`` + its own error ``N(0, sigma^2)``: members
  trained on the same labels fail together;
* ``occluded_bias_px``: on occluded entries, a bias shared by all members that follows an AR(1)
  process in time, ``b_t = phi b_{t-1} + sqrt(1 - phi^2) occluded_bias_px eps_t`` with
  ``phi = exp(-1 / bias_timescale)``: a network guesses an occluded keypoint the same wrong way on
  consecutive frames, so the ensemble variance is small there while the error is large and slow;
* ``outlier_rate``: confident outliers, bursts of 1-4 frames in one view where every member sits at
  the same wrong place (``outlier_px`` away) with a small spread;
* ``swap_rate``: left/right swaps, bursts of 2-9 frames in one view where every member predicts the
  partner keypoint of a ``swap_pairs`` pair (the pair's predictions exchanged);
* ``member_offset_px``: a constant offset per (member, view, keypoint), ``N(0, member_offset_px^2)``.

`network_like_case` builds one named, seeded case from these pieces (`CASES`).
"""

from __future__ import annotations

from pathlib import Path
from typing import NamedTuple

import cv2
import numpy as np
from omegaconf import OmegaConf
from scipy.ndimage import gaussian_filter1d

from benchmark.synthetic.simulate import simulate
from methods.geometry import Camera, CameraRig

__all__ = [
    "CASES",
    "CASE_KEYPOINTS",
    "Ensemble",
    "Truth",
    "coverage",
    "look_at_rvec",
    "make_ensemble",
    "network_like_case",
    "occlusion_episodes",
    "pixel_error",
    "ring_rig",
    "scores",
    "simulated_truth",
    "smooth_trajectories",
]

REPO_ROOT = Path(__file__).resolve().parents[2]


class Truth(NamedTuple):
    rig: CameraRig
    points3d: np.ndarray  # (T, K, 3)
    uv: np.ndarray  # (T, V, K, 2)
    visible: np.ndarray  # (T, V, K)


class Ensemble(NamedTuple):
    preds: np.ndarray  # (M, T, V, K, 2)
    likelihood: np.ndarray  # (M, T, V, K)
    outlier: np.ndarray  # (T, V, K) bool: confident outliers and swaps


def look_at_rvec(center: np.ndarray, target: np.ndarray = np.zeros(3)) -> tuple[np.ndarray, np.ndarray]:
    """Rodrigues vector and translation of a camera at ``center`` looking at ``target`` (y down)."""
    forward = target - center
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, np.array([0.0, 0.0, 1.0]))
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rot = np.stack([right, down, forward])  # rows: camera x, y, z axes in world
    rvec, _ = cv2.Rodrigues(rot)
    return rvec.ravel(), -rot @ center


def simulated_truth(preset: str, seed: int, n_frames: int, image_size: tuple[int, int] | None = None) -> Truth:
    """Ground truth of one simulated session of a ``synth-*`` dataset config (optionally resized)."""
    cfg = OmegaConf.load(REPO_ROOT / "benchmark" / "conf" / "dataset" / f"{preset}.yaml")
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
    raw = rng.normal(size=(n_frames + 8 * int(timescale), n_keypoints, 3))
    path = gaussian_filter1d(raw, timescale, axis=0)[4 * int(timescale) : 4 * int(timescale) + n_frames]
    return extent * path / path.std()


def occlusion_episodes(
    rng: np.random.Generator, shape: tuple[int, int, int], rate: float, mean_length: float = 30.0
) -> np.ndarray:
    """``visible (T, V, K)``: a two-state Markov chain per (view, keypoint), occluded a fraction ``rate``
    of the time in episodes of mean length ``mean_length`` frames."""
    T, V, K = shape
    if rate <= 0:
        return np.ones(shape, bool)
    leave = 1.0 / mean_length  # occluded -> visible
    enter = leave * rate / (1.0 - rate)  # visible -> occluded, stationary occluded fraction = rate
    occluded = np.zeros(shape, bool)
    state = rng.uniform(size=(V, K)) < rate
    u = rng.uniform(size=shape)
    for t in range(T):
        state = np.where(state, u[t] >= leave, u[t] < enter)
        occluded[t] = state
    return ~occluded


def _bursts(rng, T, K, rate, lo, hi):
    """``(T, K)`` bool: bursts starting at rate ``rate / mean length`` with lengths in ``[lo, hi)``."""
    out = np.zeros((T, K), bool)
    starts = rng.uniform(size=(T, K)) < rate / ((lo + hi - 1) / 2)
    for t, k in zip(*np.nonzero(starts)):
        out[t : t + rng.integers(lo, hi), k] = True
    return out


def make_ensemble(
    uv: np.ndarray,
    rng: np.random.Generator,
    n_members: int = 5,
    noise_px: float = 1.0,
    visible: np.ndarray | None = None,
    outlier_rate: float = 0.02,
    *,
    outlier_px: float = 10.0,
    outlier_view: int = 0,
    occluded_bias_px: float = 0.0,
    bias_timescale: float = 30.0,
    swap_rate: float = 0.0,
    swap_pairs: tuple[tuple[int, int], ...] = (),
    member_offset_px: float = 0.0,
) -> Ensemble:
    """Ensemble predictions around the true ``uv (T, V, K, 2)`` (see the module docstring).

    With the keyword-only error sources at 0 it draws exactly what it always drew for a given rng.
    """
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
    if occluded_bias_px > 0 and visible is not None:
        phi = float(np.exp(-1.0 / bias_timescale))
        eps = rng.normal(size=(T, V, K, 2)) * occluded_bias_px
        bias = np.empty_like(eps)
        bias[0] = eps[0]
        for t in range(1, T):
            bias[t] = phi * bias[t - 1] + np.sqrt(1.0 - phi**2) * eps[t]
        preds += np.where(visible[..., None], 0.0, bias)[None]
        likelihood = np.where(visible[None], likelihood, likelihood * 0.9)  # still confident
    if member_offset_px > 0:
        preds += rng.normal(size=(n_members, 1, V, K, 2)) * member_offset_px
    if swap_rate > 0 and swap_pairs:
        for v in range(V):
            for a, b in swap_pairs:
                burst = _bursts(rng, T, 1, swap_rate, 2, 10)[:, 0]
                pa, pb = preds[:, burst, v, a].copy(), preds[:, burst, v, b].copy()
                preds[:, burst, v, a], preds[:, burst, v, b] = pb, pa
                outlier[burst, v, a] = outlier[burst, v, b] = True
    return Ensemble(preds, likelihood, outlier)


# Named error mixes and rigs of `network_like_case`. "tune" cases were used to choose the default
# s rule's settings; the others are held out (other seeds, rigs and error mixes).
MIXES = {
    "occluded-bias": dict(occluded_bias_px=3.0, bias_timescale=30.0, outlier_rate=0.02, member_offset_px=0.0),
    "network": dict(occluded_bias_px=4.0, bias_timescale=50.0, outlier_rate=0.02, swap_rate=0.01, member_offset_px=0.3),
    "fast-bias": dict(occluded_bias_px=2.0, bias_timescale=10.0, outlier_rate=0.03, member_offset_px=0.2),
}
RIGS = {
    "ring4-distorted": dict(n_cameras=4, focal=900.0, distortion=(-0.25, 0.08, 0.0, 0.0, 0.0)),
    "ring3": dict(n_cameras=3, focal=700.0),
    "ring5-wide": dict(n_cameras=5, focal=500.0, distortion=(-0.15, 0.02, 0.001, -0.001, 0.0), radius=2.5),
    # telephoto cameras like the real rigs that break float32 (issue 13's speed case): f = 1e5 px, so the
    # 0.1-unit motion spans thousands of pixels
    "ring3-telephoto": dict(
        n_cameras=3, focal=1.0e5, size=(40000, 32000), distortion=(-0.3, 0.1, 0.0, 0.0, 0.0), radius=3.0
    ),
}
CASES = {
    # name: (rig, mix, seed, role)
    "tune": ("ring4-distorted", "occluded-bias", 0, "tune"),
    "heldout-seed": ("ring4-distorted", "occluded-bias", 7, "heldout"),
    "heldout-rig": ("ring3", "network", 3, "heldout"),
    "heldout-mix": ("ring5-wide", "fast-bias", 11, "heldout"),
    # issue 13's speed case (3 cameras, 12 keypoints, 3 members, 500 frames: `bench compare-eks case=extreme
    # n_frames=500`); not one of the smoothing study's accuracy cases
    "extreme": ("ring3-telephoto", "network", 5, "speed"),
}
CASE_KEYPOINTS = {"extreme": 12}  # keypoints of a case, where not `network_like_case`'s default 8


def network_like_case(
    name: str = "tune",
    n_frames: int = 600,
    n_keypoints: int | None = None,
    n_members: int = 3,
    noise_px: float = 0.5,
    occluded_rate: float = 0.2,
    *,
    seed: int | None = None,
) -> tuple[Truth, Ensemble]:
    """One named case of `CASES`: its rig, smooth 3D paths projected, occlusion episodes, and an
    ensemble with its error mix (``seed`` overrides the case's seed; ``n_keypoints`` None: the case's,
    `CASE_KEYPOINTS`, else 8)."""
    rig_name, mix, case_seed, _ = CASES[name]
    seed = case_seed if seed is None else seed
    n_keypoints = CASE_KEYPOINTS.get(name, 8) if n_keypoints is None else n_keypoints
    rng = np.random.default_rng(seed)
    rig = ring_rig(**RIGS[rig_name], seed=seed)
    points = smooth_trajectories(rng, n_frames, n_keypoints, extent=0.1, timescale=15.0)
    uv = np.swapaxes(rig.project(points), 1, 2)  # (T, V, K, 2)
    visible = occlusion_episodes(rng, (n_frames, len(rig.cameras), n_keypoints), occluded_rate)
    pairs = tuple((k, k + 1) for k in range(0, n_keypoints - 1, 2))
    ens = make_ensemble(uv, rng, n_members, noise_px, visible, outlier_view=0, swap_pairs=pairs, **MIXES[mix])
    return Truth(rig, points, uv, visible), ens


def pixel_error(mean: np.ndarray, uv: np.ndarray) -> float:
    """Mean Euclidean distance (px) over every (frame, view, keypoint) entry."""
    return float(np.nanmean(np.linalg.norm(mean - uv, axis=-1)))


def coverage(mean: np.ndarray, var: np.ndarray, uv: np.ndarray, z: float = 1.6448536269514722) -> float:
    """Fraction of coordinates whose true value lies inside the central interval ``mean +- z sqrt(var)``."""
    return float(np.mean(np.abs(mean - uv) <= z * np.sqrt(var)))


Z_BY_LEVEL = {50: 0.6744897501960817, 90: 1.6448536269514722, 95: 1.959963984540054}


def scores(mean: np.ndarray, var: np.ndarray | None, truth: Truth) -> dict[str, float]:
    """Accuracy and calibration of a post-processor's ``mean``/``var (T, V, K, 2)`` against ``truth``.

    Returns:
        ``error`` (mean Euclidean px over every entry), ``error_occluded``, ``error_visible``,
        ``p99`` (99th percentile of the Euclidean error) and, with ``var``, ``coverage_50/90/95``:
        the fraction of coordinates inside the central interval of that level.
    """
    dist = np.linalg.norm(mean - truth.uv, axis=-1)
    out = {
        "error": float(np.nanmean(dist)),
        "error_occluded": float(np.nanmean(dist[~truth.visible])) if (~truth.visible).any() else float("nan"),
        "error_visible": float(np.nanmean(dist[truth.visible])),
        "p99": float(np.nanpercentile(dist, 99)),
    }
    if var is not None:
        for level, z in Z_BY_LEVEL.items():
            out[f"coverage_{level}"] = coverage(mean, var, truth.uv, z)
    return out
