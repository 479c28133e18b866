"""Pseudo-label selection (Appendix "Ensembling and distillation") on arrays with known answers, and
on synthetic ensembles of simulated sessions scored against the renderer's ground truth."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.ndimage import gaussian_filter1d

from methods.distill import (
    default_n_keep,
    frame_uncertainty,
    geometric_consistency,
    kmeans_representatives,
    lowest_uncertainty,
    pca_latent,
    pseudo_labels,
    random_frames,
    select_frames,
)
from tests.helpers.synthetic_ensembles import make_ensemble, simulated_truth


def test_sigma2_max_is_the_largest_variance_over_keypoints_views_and_coordinates():
    var = np.ones((4, 2, 3, 2))
    var[1, 1, 2, 0] = 7.0
    var[2, 0, 0, 1] = 3.0
    var[3, 1, 1, 1] = np.nan
    assert frame_uncertainty(var).tolist() == [1.0, 7.0, 3.0, np.inf]


def test_quality_filter_keeps_the_lowest_and_never_an_undefined_frame():
    sigma2 = np.array([5.0, 1.0, np.inf, 0.5, 2.0, 1.0])
    assert lowest_uncertainty(sigma2, 3).tolist() == [1, 3, 5]
    assert lowest_uncertainty(sigma2, 10).tolist() == [0, 1, 3, 4, 5]
    assert default_n_keep(600) == 450 and default_n_keep(1800, 2 / 3) == 1200


def test_kmeans_picks_the_member_nearest_each_center():
    rng = np.random.default_rng(0)
    centers = np.array([[0.0, 0.0], [10.0, 0.0], [0.0, 10.0]])
    blobs = np.concatenate([c + rng.normal(scale=0.5, size=(30, 2)) for c in centers])
    rows, clusters = kmeans_representatives(blobs, 3, seed=0)
    assert len(rows) == 3 and len(set(clusters)) == 3
    for c in centers:  # one pick per blob, and it is that blob's member closest to the blob mean
        blob = np.flatnonzero(np.linalg.norm(blobs - c, axis=1) < 4)
        mean = blobs[blob].mean(axis=0)
        (picked,) = [r for r in rows if r in blob]
        assert picked == blob[np.argmin(np.linalg.norm(blobs[blob] - mean, axis=1))]


def test_pca_latent_spans_a_rank_three_observation_space():
    rng = np.random.default_rng(1)
    z = rng.normal(size=(200, 4, 3))
    w = rng.normal(size=(4, 3, 6))
    xy = np.einsum("tkd,kdo->tko", z, w).reshape(200, 4, 3, 2).transpose(0, 2, 1, 3) + 50.0  # (T, V=3, K=4, 2)
    latent = pca_latent(xy, 3)
    for k in range(4):  # the latent is an invertible linear map of the true one
        coef, res, *_ = np.linalg.lstsq(np.c_[latent[:, k], np.ones(200)], z[:, k], rcond=None)
        assert np.allclose(np.c_[latent[:, k], np.ones(200)] @ coef, z[:, k], atol=1e-8)


def test_random_baseline_draws_the_count_from_predicted_frames_only():
    missing = np.zeros(50, bool)
    missing[:10] = True
    sel = random_frames(50, 20, seed=3, exclude_nan=missing)
    assert len(sel.frames) == 20 == len(set(sel.frames)) and sel.frames.min() >= 10
    assert np.array_equal(sel.frames, random_frames(50, 20, seed=3, exclude_nan=missing).frames)


def test_geometric_consistency_reprojects_the_triangulated_point():
    truth = simulated_truth("synth-fly", 0, 30)
    assert np.allclose(geometric_consistency(truth.uv, truth.rig), truth.uv, atol=1e-6)
    noisy = truth.uv + np.random.default_rng(0).normal(scale=1.0, size=truth.uv.shape)
    again = geometric_consistency(noisy, truth.rig)
    assert np.nanmean(np.linalg.norm(again - truth.uv, axis=-1)) < np.nanmean(np.linalg.norm(noisy - truth.uv, axis=-1))
    assert np.allclose(geometric_consistency(again, truth.rig), again, atol=1e-3)  # consistent views stay put


def _session(seed: int, n_frames: int = 600):
    """A simulated synth-fly session (every third keypoint) and a nonlinear EKS of a synthetic ensemble
    whose difficulty drifts in time (bouts of hard frames) with confident single-view outliers."""
    from methods.postprocess import eks_nonlinear

    truth = simulated_truth("synth-fly", seed, n_frames)
    uv, visible = truth.uv[:, :, ::3], truth.visible[:, :, ::3]
    rng = np.random.default_rng(seed)
    ens = make_ensemble(uv, rng, n_members=3, noise_px=0.5, visible=visible, outlier_rate=0.05, outlier_px=15)
    drift = gaussian_filter1d(rng.normal(size=n_frames), 10)
    preds = uv[None] + (ens.preds - uv[None]) * np.exp(drift / drift.std())[None, :, None, None, None]
    return truth, uv, eks_nonlinear(preds, ens.likelihood, truth.rig, inflate=True)


@pytest.fixture(scope="module")
def sessions():
    return [_session(seed) for seed in range(3)]


def test_selected_pseudo_labels_are_more_accurate_than_random_frames(sessions):
    picked, drawn = [], []
    for truth, uv, result in sessions:
        frame_error = np.nanmean(np.linalg.norm(result.mean - uv, axis=-1), axis=(1, 2))
        labels = pseudo_labels(result, n_keep=default_n_keep(len(uv)), n_clusters=60, rig=truth.rig)
        assert np.allclose(labels.xy, result.mean[labels.frames])  # pseudo-labels are the EKS 2D means
        random = [
            pseudo_labels(result, n_keep=0, n_clusters=60, rig=truth.rig, selector="random", seed=s) for s in range(20)
        ]
        picked.append(frame_error[labels.frames].mean())
        drawn.append(np.mean([frame_error[r.frames].mean() for r in random]))
        assert picked[-1] < drawn[-1]
    # measured: 0.44 / 0.56 / 0.62 px selected vs 0.64 / 0.80 / 0.70 px random (ratio 0.76 pooled)
    assert np.mean(picked) < 0.85 * np.mean(drawn)


def test_kmeans_picks_cover_more_distinct_poses_than_the_lowest_variance_frames(sessions):
    from sklearn.cluster import KMeans

    for truth, uv, result in sessions:
        n_v = 40
        labels = pseudo_labels(result, n_keep=default_n_keep(len(uv)), n_clusters=n_v, rig=truth.rig)
        lowest = np.argsort(labels.selection.sigma2_max, kind="stable")[:n_v]
        poses = truth.points3d[:, ::3].reshape(len(uv), -1)  # true 3D poses, binned by a finer k-means
        bins = KMeans(2 * n_v, n_init=4, random_state=0).fit(poses).labels_
        covered, lowest_covered = len(set(bins[labels.frames])), len(set(bins[lowest]))
        assert covered >= 1.3 * lowest_covered, (covered, lowest_covered)  # measured 37/36/34 vs 15/17/20 bins


def test_select_frames_checks_its_inputs():
    with pytest.raises(ValueError, match="frames"):
        select_frames(np.ones((5, 1, 1, 2)), np.ones((4, 1, 3)), 3, 2)
    with pytest.raises(ValueError, match="n_clusters"):
        select_frames(np.ones((5, 1, 1, 2)), np.ones((5, 1, 3)), 3, 0)


def test_excluded_frames_are_never_picked(sessions):
    truth, uv, result = sessions[0]
    exclude = np.zeros(len(uv), bool)
    exclude[::2] = True  # e.g. instants that are already labeled rows
    for selector in ("kmeans", "random"):
        labels = pseudo_labels(
            result, n_keep=default_n_keep(len(uv)), n_clusters=40, rig=truth.rig, selector=selector, exclude=exclude
        )
        assert len(labels.frames) == 40 and not exclude[labels.frames].any()
