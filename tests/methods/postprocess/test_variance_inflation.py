"""Variance inflation: distances against a direct numpy evaluation of the Appendix formulas, and the
doubling rules (other views, all-views fallback, two views inflated together, the cap)."""

import numpy as np
import pytest

import methods.postprocess  # noqa: F401
from methods.postprocess.inflation import inflate_variances, mahalanobis_per_view


def linear_views(rng, T=20, V=4, K=3, d=3, noise=1.0):
    """Consistent observations of a linear latent model: x^v = W^v z + mu^v + noise."""
    W = rng.normal(size=(K, V, 2, d)) * 5.0
    mu = rng.normal(size=(K, V, 2)) * 50.0
    z = rng.normal(size=(T, K, d)) * 3.0
    x = np.einsum("kvci,tki->tvkc", W, z) + np.transpose(mu, (1, 0, 2))[None] + rng.normal(size=(T, V, K, 2)) * noise
    var = np.full((T, V, K, 2), noise**2) * rng.uniform(0.8, 1.25, size=(T, V, K, 2))
    return x, var, W[None], mu[None]


def numpy_distance(x, D, W, mu, v, use_all=False):
    """Appendix formula for one (frame, keypoint): x (V,2), D (V,2), W (V,2,d), mu (V,2)."""
    others = [u for u in range(len(x)) if u != v or use_all]
    lam = sum(W[u].T @ np.diag(1 / D[u]) @ W[u] for u in others)
    eta = sum(W[u].T @ np.diag(1 / D[u]) @ (x[u] - mu[u]) for u in others)
    B = np.linalg.inv(lam)
    xhat = W[v] @ B @ eta + mu[v]
    Q = np.diag(D[v]) + W[v] @ B @ W[v].T
    r = x[v] - xhat
    return r @ np.linalg.solve(Q, r)


def test_distances_match_numpy_other_views():
    rng = np.random.default_rng(0)
    x, var, W, mu = linear_views(rng)
    xt, Dt = np.transpose(x, (0, 2, 1, 3)), np.transpose(var, (0, 2, 1, 3))
    valid = np.ones(xt.shape[:3], bool)
    d2, ok = mahalanobis_per_view(
        xt, Dt, valid, np.broadcast_to(W, (20, 3, 4, 2, 3)), np.broadcast_to(mu, (20, 3, 4, 2))
    )
    assert np.all(ok)
    for t, k, v in [(0, 0, 0), (5, 2, 3), (19, 1, 1)]:
        assert float(d2[t, k, v]) == pytest.approx(numpy_distance(xt[t, k], Dt[t, k], W[0, k], mu[0, k], v), rel=1e-7)


def test_two_views_with_three_latents_use_the_all_views_posterior():
    rng = np.random.default_rng(1)
    x, var, W, mu = linear_views(rng, V=2)
    xt, Dt = np.transpose(x, (0, 2, 1, 3)), np.transpose(var, (0, 2, 1, 3))
    valid = np.ones(xt.shape[:3], bool)
    d2, ok = mahalanobis_per_view(
        xt, Dt, valid, np.broadcast_to(W, (20, 3, 2, 2, 3)), np.broadcast_to(mu, (20, 3, 2, 2))
    )
    assert np.all(ok)
    want = numpy_distance(xt[3, 1], Dt[3, 1], W[0, 1], mu[0, 1], 0, use_all=True)
    assert float(d2[3, 1, 0]) == pytest.approx(want, rel=1e-7)


def test_only_the_confident_outlier_view_is_inflated_until_consistent():
    rng = np.random.default_rng(2)
    x, var, W, mu = linear_views(rng, T=30, V=5, K=2, noise=0.5)
    bad = (slice(10, 14), 3, 1)  # frames 10-13, view 3, keypoint 1: confidently wrong
    x[bad] += np.array([25.0, -18.0])
    var[bad] = 0.05
    res = inflate_variances(x, var, W, mu, threshold=5.0, max_doublings=20)
    assert np.all(res.n_doublings[bad] >= 5)  # from 0.05 px² up to the size of the 30 px residual
    others = np.ones(res.n_doublings.shape, bool)
    others[bad] = False
    assert res.n_doublings[others].mean() < 0.1  # innocent views are (almost) never inflated
    np.testing.assert_array_equal(
        res.var[~np.broadcast_to(others[..., None], var.shape)] / var[~np.broadcast_to(others[..., None], var.shape)]
        > 1,
        True,
    )
    # after inflation the outlier is consistent with the other views
    xt, Dt = np.transpose(x, (0, 2, 1, 3)), np.transpose(res.var, (0, 2, 1, 3))
    d2, _ = mahalanobis_per_view(
        xt, Dt, np.ones(xt.shape[:3], bool), np.broadcast_to(W, (30, 2, 5, 2, 3)), np.broadcast_to(mu, (30, 2, 5, 2))
    )
    assert np.all(np.asarray(d2)[10:14, 1, 3] <= 5.0)
    assert np.all(res.mahalanobis[bad] > 100)  # reported distance is the one before inflation


def test_cap_bounds_the_doublings():
    rng = np.random.default_rng(3)
    x, var, W, mu = linear_views(rng, T=10, V=4, K=1, noise=0.5)
    x[5, 2, 0] += 1000.0
    var[5, 2, 0] = 1e-3
    res = inflate_variances(x, var, W, mu, threshold=5.0, max_doublings=3)
    assert res.n_doublings.max() == 3
    np.testing.assert_allclose(res.var[5, 2, 0], var[5, 2, 0] * 8)


def test_two_views_are_inflated_together():
    rng = np.random.default_rng(4)
    x, var, W, mu = linear_views(rng, T=12, V=2, K=1, noise=0.5)
    x[6, 1, 0] += np.array([40.0, 0.0])  # views disagree: which is wrong cannot be told
    res = inflate_variances(x, var, W, mu)
    assert res.n_doublings[6, 0, 0] == res.n_doublings[6, 1, 0] >= 1
    np.testing.assert_allclose(res.var[6, :, 0] / var[6, :, 0], np.repeat(2.0 ** res.n_doublings[6, :, 0, None], 2, 1))


def test_missing_views_are_skipped_and_untouched():
    rng = np.random.default_rng(5)
    x, var, W, mu = linear_views(rng, T=8, V=3, K=2, noise=0.5)
    x[2, 0, 1] = np.nan
    var[2, 0, 1] = np.nan
    x[3, :2, 0] = np.nan  # only one view left: nothing to compare with
    var[3, :2, 0] = np.nan
    x[3, 2, 0] += 100.0
    res = inflate_variances(x, var, W, mu)
    assert np.isnan(res.var[2, 0, 1]).all() and np.isnan(res.var[3, :2, 0]).all()
    assert res.n_doublings[3, 2, 0] == 0
    assert np.all(np.isfinite(res.var[np.isfinite(var)]))
