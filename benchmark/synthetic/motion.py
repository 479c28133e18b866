"""Smooth random signals that drive the animals: slow drifts, gait phases and occasional fast moves.

All functions are pure given a `numpy.random.Generator`; lengths are in frames. Smoothness is what the
smoothers (EKS) rely on: every signal is a sum of Gaussian-filtered noise, sinusoids of a smoothly
varying phase, and raised-cosine events, so it is infinitely differentiable, and its frame-to-frame
steps are small except during the (rare, short) fast moves.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float
from scipy.ndimage import gaussian_filter1d

__all__ = ["Signal", "smooth_noise", "gait_phase", "fast_events", "smoothstep", "activity_gate"]

Signal = Float[np.ndarray, " time"]  # one value per frame


def smooth_noise(
    rng: np.random.Generator, n_frames: int, n_dims: int, timescale: float
) -> Float[np.ndarray, "time dims"]:
    """Gaussian-filtered white noise with unit standard deviation per dimension.

    Args:
        rng: random source.
        n_frames: T.
        n_dims: D.
        timescale: the filter's standard deviation in frames (the signal's correlation time).

    Returns:
        ``(T, D)``; each column has sample mean 0 and standard deviation 1 (when T > 1).
    """
    pad = int(np.ceil(4 * timescale))
    white = rng.standard_normal((n_frames + 2 * pad, n_dims))
    smooth = gaussian_filter1d(white, sigma=max(timescale, 1e-3), axis=0, mode="nearest")[pad : pad + n_frames]
    if n_frames > 1:
        smooth = (smooth - smooth.mean(axis=0)) / np.maximum(smooth.std(axis=0), 1e-12)
    return smooth


def smoothstep(x: np.ndarray) -> np.ndarray:
    """C1 ramp from 0 (x <= 0) to 1 (x >= 1): ``3 x^2 - 2 x^3``."""
    x = np.clip(x, 0.0, 1.0)
    return x * x * (3.0 - 2.0 * x)


def activity_gate(rng: np.random.Generator, n_frames: int, mean_bout: float, p_active: float, ramp: float) -> Signal:
    """A smooth 0/1 gate: bouts of activity (1) and rest (0) with smooth ramps between them.

    Bout lengths are exponential with mean ``mean_bout`` frames; a bout is active with probability
    ``p_active``; switching takes ``ramp`` frames (smoothstep).
    """
    gate = np.zeros(n_frames)
    t, state = 0, float(rng.random() < p_active)
    edges = []
    while t < n_frames:
        length = max(1, int(rng.exponential(mean_bout)))
        edges.append((t, state))
        t += length
        state = float(rng.random() < p_active)
    frames = np.arange(n_frames)
    level = edges[0][1]
    gate[:] = level
    for start, new in edges[1:]:
        gate = gate + (new - level) * smoothstep((frames - start) / max(ramp, 1.0))
        level = new
    return gate


def gait_phase(
    rng: np.random.Generator,
    n_frames: int,
    fps: float,
    freq_hz: tuple[float, float],
    speed: Signal | None = None,
) -> Signal:
    """Phase (rad) of a locomotion cycle whose frequency drifts smoothly within ``freq_hz``.

    ``phase_t = 2 pi sum_{s <= t} f_s / fps`` with ``f_t = speed_t * (lo + (hi - lo) sigmoid(noise_t))``;
    ``speed`` (0..1) stops the cycle during rest bouts.
    """
    lo, hi = freq_hz
    drift = 1.0 / (1.0 + np.exp(-1.5 * smooth_noise(rng, n_frames, 1, timescale=fps * 0.5)[:, 0]))
    freq = lo + (hi - lo) * drift
    if speed is not None:
        freq = freq * speed
    return rng.uniform(0, 2 * np.pi) + 2 * np.pi * np.cumsum(freq) / fps


def fast_events(
    rng: np.random.Generator, n_frames: int, rate: float, duration: float, n_dims: int
) -> Float[np.ndarray, "time dims"]:
    """Occasional fast moves: raised-cosine bumps ``0.5 (1 - cos(2 pi s))``, s in [0, 1], of random sign.

    Args:
        rate: expected events per frame (Poisson).
        duration: frames an event lasts (its bump has zero slope at both ends, so it stays smooth).
        n_dims: each event moves every dimension with its own N(0, 1) amplitude.

    Returns:
        ``(T, D)`` sum of the events' bumps (zero between events).
    """
    out = np.zeros((n_frames, n_dims))
    n_events = rng.poisson(rate * n_frames)
    frames = np.arange(n_frames)
    for start in rng.uniform(-duration, n_frames, size=n_events):
        s = (frames - start) / duration
        bump = np.where((s > 0) & (s < 1), 0.5 * (1 - np.cos(2 * np.pi * s)), 0.0)
        out += bump[:, None] * rng.standard_normal(n_dims)[None, :]
    return out
