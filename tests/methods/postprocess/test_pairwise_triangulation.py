"""Anipose-style triangulation post-processor against an OpenCV oracle (undistortPoints,
triangulatePoints per camera pair, median over pairs, projectPoints)."""

import itertools
import warnings

import cv2
import numpy as np
import pytest

import methods.postprocess as pp
from methods.postprocess.ensemble import ensemble_stats
from tests.helpers.synthetic_ensembles import make_ensemble, ring_rig, smooth_trajectories

STRONG = (-0.35, 0.15, 0.002, -0.003, -0.03)


def opencv_pairwise(uv, rig):
    """uv (N, V, 2) distorted pixels -> (N, 3): OpenCV DLT per pair of valid views, median over pairs."""
    norm = []
    for v, cam in enumerate(rig):
        pts = cv2.undistortPoints(uv[:, v].reshape(-1, 1, 2).astype(np.float64), cam.matrix, cam.dist)
        norm.append(pts.reshape(-1, 2))
    proj = [np.hstack([cv2.Rodrigues(c.rvec)[0], c.tvec[:, None]]) for c in rig]
    points = []
    for a, b in itertools.combinations(range(len(rig)), 2):
        hom = cv2.triangulatePoints(proj[a], proj[b], norm[a].T, norm[b].T)
        p = (hom[:3] / hom[3]).T
        ok = np.all(np.isfinite(uv[:, a]), axis=1) & np.all(np.isfinite(uv[:, b]), axis=1)
        points.append(np.where(ok[:, None], p, np.nan))
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN: no valid pair
        return np.nanmedian(np.stack(points), axis=0)


def opencv_project(points, rig):
    return np.stack([cv2.projectPoints(points, c.rvec, c.tvec, c.matrix, c.dist)[0][:, 0] for c in rig], axis=1)


@pytest.fixture(scope="module")
def scene():
    rig = ring_rig(5, distortion=STRONG, seed=7)
    points = smooth_trajectories(np.random.default_rng(7), 60, 3, 0.3)
    uv = np.swapaxes(rig.project(points), 1, 2)  # (T, V, K, 2)
    return rig, points, uv


def test_noiseless_points_are_recovered_like_opencv(scene):
    rig, points, uv = scene
    res = pp.pairwise_triangulation(uv[None], None, rig)
    np.testing.assert_allclose(res.points3d, points, rtol=0, atol=1e-6 * np.abs(points).max())
    flat = np.swapaxes(uv, 1, 2).reshape(-1, len(rig), 2)
    cv_points = opencv_pairwise(flat, rig).reshape(points.shape)
    np.testing.assert_allclose(res.points3d, cv_points, rtol=0, atol=1e-6 * np.abs(points).max())
    np.testing.assert_allclose(res.mean, uv, atol=1e-6)
    assert np.all(res.var < 1e-10)


def test_noisy_ensemble_median_matches_opencv_pipeline(scene):
    rig, points, uv = scene
    ens = make_ensemble(uv, np.random.default_rng(8), n_members=3, noise_px=0.7, outlier_rate=0.0)
    preds = ens.preds.copy()
    preds[:, 10:20, 1, 0] = np.nan  # one view missing: the remaining pairs decide
    preds[:, 30, :4, 2] = np.nan  # one view left: nothing to triangulate
    res = pp.pairwise_triangulation(preds, ens.likelihood, rig)
    median = np.swapaxes(ensemble_stats(preds).median, 1, 2)  # (T, K, V, 2)
    cv_points = opencv_pairwise(median.reshape(-1, len(rig), 2), rig).reshape(points.shape)
    ok = np.isfinite(cv_points).all(-1)
    assert not ok[30, 2] and np.all(np.isnan(res.points3d[30, 2])) and np.all(np.isnan(res.mean[30, :, 2]))
    # the two DLT variants (homogeneous SVD vs. least squares with w = 1) agree to second order in the noise
    np.testing.assert_allclose(res.points3d[ok], cv_points[ok], rtol=0, atol=2e-3 * np.abs(points).max())
    reproj = opencv_project(res.points3d[ok], rig)  # (N, V, 2)
    np.testing.assert_allclose(np.swapaxes(res.mean, 1, 2)[ok], reproj, atol=1e-6)
    err2 = np.sum((reproj - median[ok]) ** 2, axis=-1)  # (N, V)
    have = np.isfinite(err2)
    np.testing.assert_allclose(np.swapaxes(res.var[..., 0], 1, 2)[ok][have], err2[have], rtol=1e-6, atol=1e-9)
    assert np.all(np.isfinite(res.var[10:20, 1, 0]))  # missing view: the keypoint's worst squared error
    assert np.all(np.linalg.norm(res.points3d[ok] - points[ok], axis=-1) < 0.05)


def test_ensemble_median_postprocessor_is_the_median_and_variance(scene):
    _, _, uv = scene
    ens = make_ensemble(uv, np.random.default_rng(9), n_members=4, outlier_rate=0.0)
    res = pp.ensemble_median(ens.preds, ens.likelihood)
    np.testing.assert_allclose(res.mean, np.median(ens.preds, axis=0))
    np.testing.assert_allclose(res.var, np.maximum(np.var(ens.preds, axis=0), 1e-2))
