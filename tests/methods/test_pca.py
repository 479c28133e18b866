"""`methods.pca` against the oracle, the eigendecomposition of the sample covariance."""

from __future__ import annotations

import numpy as np
import pytest

from methods.pca import fit_pca, project, reconstruct


def low_rank(rng, n=200, p=6, rank=3):
    return rng.normal(size=(n, rank)) * [30.0, 10.0, 3.0][:rank] @ rng.normal(size=(rank, p)) + 50.0


def test_matches_the_covariance_eigendecomposition():
    rng = np.random.default_rng(0)
    x = low_rank(rng) + rng.normal(size=(200, 6)) * 0.1
    fit = fit_pca(x, 4)
    evals, evecs = np.linalg.eigh(np.cov(x.T))
    np.testing.assert_allclose(fit.mean, x.mean(axis=0), rtol=1e-12)
    np.testing.assert_allclose(fit.explained_variance, evals[::-1][:4], rtol=1e-10)
    np.testing.assert_allclose(np.abs(fit.components @ evecs[:, ::-1][:, :4]), np.eye(4), atol=1e-8)
    assert fit.components.shape == (4, 6) and fit.n_samples == 200
    assert fit_pca(x).components.shape == (6, 6)


def test_rows_with_a_missing_entry_are_left_out_and_project_reads_gaps_as_the_mean():
    rng = np.random.default_rng(1)
    x = low_rank(rng)
    holed = x.copy()
    holed[::7, 2] = np.nan
    fit = fit_pca(holed, 3)
    complete = fit_pca(x[np.isfinite(holed).all(axis=1)], 3)
    assert fit.n_samples == complete.n_samples == np.isfinite(holed).all(axis=1).sum()
    np.testing.assert_array_equal(fit.components, complete.components)
    gap = holed[7:8]
    filled = np.where(np.isfinite(gap), gap, fit.mean)
    np.testing.assert_array_equal(project(fit, gap), project(fit, filled))
    np.testing.assert_allclose(reconstruct(fit, x), x, atol=1e-9)  # rank-3 data is its own reconstruction


def test_fewer_rows_than_components_complete_an_orthonormal_basis():
    fit = fit_pca(np.array([[0.0, 1.0, 2.0, 3.0], [1.0, 1.0, 1.0, 1.0]]), 3)
    np.testing.assert_allclose(fit.components @ fit.components.T, np.eye(3), atol=1e-12)
    assert fit.explained_variance[0] == pytest.approx(3.0) and np.all(fit.explained_variance[1:] < 1e-20)


def test_refuses_data_without_a_complete_row_and_bad_component_counts():
    with pytest.raises(ValueError, match="missing"):
        fit_pca(np.array([[np.nan, 1.0], [2.0, np.inf]]))
    with pytest.raises(ValueError, match="n_components"):
        fit_pca(np.ones((3, 2)), 3)
