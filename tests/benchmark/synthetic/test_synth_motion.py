"""Motion generators and the smoothness of every preset's simulated keypoints."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.synthetic import simulate
from benchmark.synthetic.motion import activity_gate, fast_events, gait_phase, smooth_noise, smoothstep
from tests.helpers.synth_configs import load_config


def test_smooth_noise_has_unit_std_and_the_gaussian_filter_autocorrelation():
    rng = np.random.default_rng(0)
    tau = 10.0
    x = smooth_noise(rng, 200_000, 2, tau)
    np.testing.assert_allclose(x.std(axis=0), 1.0, rtol=1e-9)
    # Gaussian-filtered white noise: correlation exp(-k^2 / (4 tau^2)) at lag k
    for lag in (5, 10, 20):
        corr = np.mean(x[lag:] * x[:-lag], axis=0)
        np.testing.assert_allclose(corr, np.exp(-(lag**2) / (4 * tau**2)), atol=0.03)


def test_fast_events_are_zero_between_events_and_smooth_within():
    rng = np.random.default_rng(1)
    duration = 12.0
    x = fast_events(rng, 5000, rate=1 / 500, duration=duration, n_dims=1)[:, 0]
    active = np.abs(x) > 0
    assert 0 < active.mean() < 0.2
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, active.astype(int), 0])))[::2]
    assert runs.max() <= 4 * duration  # events overlap rarely
    # a raised cosine of amplitude A changes by at most A * pi / duration per frame
    amp = np.abs(x).max()
    assert np.abs(np.diff(x)).max() <= 2 * amp * np.pi / duration


def test_activity_gate_switches_smoothly_between_zero_and_one():
    rng = np.random.default_rng(2)
    gate = activity_gate(rng, 20000, mean_bout=300, p_active=0.5, ramp=30)
    assert gate.min() >= -1e-12 and gate.max() <= 1 + 1e-12
    assert (gate > 0.99).mean() > 0.2 and (gate < 0.01).mean() > 0.2
    assert np.abs(np.diff(gate)).max() <= 1.5 / 30 + 1e-9  # smoothstep slope is at most 1.5 / ramp
    np.testing.assert_allclose(smoothstep(np.array([-1.0, 0.0, 0.5, 1.0, 2.0])), [0, 0, 0.5, 1, 1])


def test_gait_phase_frequency_stays_in_range():
    rng = np.random.default_rng(3)
    phase = gait_phase(rng, 10000, fps=300.0, freq_hz=(6.0, 12.0))
    freq = np.diff(phase) * 300.0 / (2 * np.pi)
    assert freq.min() >= 6.0 - 1e-9 and freq.max() <= 12.0 + 1e-9
    assert freq.max() - freq.min() > 1.0  # it drifts


@pytest.mark.parametrize("name", ["synth-mouse", "synth-fly", "synth-chickadee"])
def test_keypoints_move_smoothly_with_occasional_fast_moves(name):
    sim = simulate(load_config(name, tiny=False), seed=0, n_frames=3000, session="train0")
    step = np.diff(sim.points3d, axis=0)
    accel = np.diff(sim.points3d, n=2, axis=0)
    speed = np.linalg.norm(step, axis=-1)
    moving = speed.mean(axis=0) > 1e-9  # the fly's body-coxa joints sit still on the glued thorax
    assert moving.sum() >= 0.8 * len(sim.keypoint_names)
    # smooth: frame-to-frame change of the velocity is small next to the velocity (white noise: ~1.7,
    # a random walk: ~1.4)
    ratio = np.sqrt((accel[:, moving] ** 2).sum(-1).mean(0)) / np.sqrt((step[:, moving] ** 2).sum(-1).mean(0))
    assert ratio.max() < 0.6, dict(zip(np.array(sim.keypoint_names)[moving], ratio.round(2)))
    # occasional fast moves: the fastest frames are much faster than typical ones (version 1: > 10x; the
    # version-2 fly and mouse move all the time, which raises the typical speed to 6-8x below the fastest)
    s = speed[:, moving]
    assert np.percentile(s, 99.9) > 5 * np.median(s)
