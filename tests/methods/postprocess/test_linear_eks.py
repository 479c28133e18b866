"""Linear mvEKS on synthetic two-view (Treadmill-mouse-like) ensembles with known ground truth."""

import warnings

import numpy as np
import pytest

import methods.postprocess as pp
from methods.postprocess.linear_eks import fit_linear_model, padded_length, stack_views
from tests.helpers.synthetic_ensembles import (
    coverage,
    make_ensemble,
    pixel_error,
    simulated_truth,
)

T = 400


@pytest.fixture(scope="module", params=[0, 1], ids=["seed0", "seed1"])
def mouse(request):
    seed = request.param
    truth = simulated_truth("synth-mouse", seed, T, image_size=(128, 256))
    ens = make_ensemble(
        truth.uv, np.random.default_rng(seed), noise_px=1.0, visible=truth.visible, outlier_rate=0.08, outlier_px=8.0
    )
    results = {
        "median": pp.ensemble_median(ens.preds, ens.likelihood),
        "eks": pp.eks_linear(ens.preds, ens.likelihood, inflate=False),
        "eks_inflated": pp.eks_linear(ens.preds, ens.likelihood, inflate=True),
        # the coverage test's pair: the paper's s and predictive variance (the default rule's s and the
        # misfit term already cover ~90% uninflated)
        "eks_paper": pp.eks_linear(ens.preds, ens.likelihood, inflate=False, s_rule="paper", model_misfit=False),
        "eks_inflated_paper": pp.eks_linear(
            ens.preds, ens.likelihood, inflate=True, s_rule="paper", model_misfit=False
        ),
    }
    return truth, ens, results


def test_pixel_error_ranks_median_eks_inflated(mouse):
    truth, _, res = mouse
    err = {k: pixel_error(r.mean, truth.uv) for k, r in res.items()}
    assert err["median"] > 1.3 * err["eks"]
    assert err["eks"] >= err["eks_inflated"]


def test_inflation_brings_90_percent_coverage_closer_to_nominal(mouse):
    truth, ens, res = mouse
    cov = {k: coverage(r.mean, r.var, truth.uv) for k, r in res.items()}
    assert abs(cov["eks_inflated_paper"] - 0.9) < abs(cov["eks_paper"] - 0.9)
    assert 0.85 <= cov["eks_inflated"] <= 0.95
    # confident outliers are inflated far more often than clean entries (with two views and a 3D
    # latent only the offset component that breaks the one cross-view constraint is detectable)
    assert 0 < res["eks_inflated"].inflated_fraction.mean() < 0.5
    inflated = np.any(res["eks_inflated"].var > 1.5 * res["eks"].var, axis=-1)
    assert inflated[ens.outlier].mean() > 3 * inflated[~ens.outlier].mean()


def test_outputs_have_the_contract_shapes(mouse):
    truth, ens, res = mouse
    r = res["eks_inflated"]
    Tn, V, K, _ = truth.uv.shape
    assert r.mean.shape == r.var.shape == r.ens_median.shape == (Tn, V, K, 2)
    assert r.latent.shape == (Tn, K, 3) and r.s.shape == r.nll.shape == r.inflated_fraction.shape == (K,)
    assert r.points3d is None
    np.testing.assert_allclose(r.ens_median, np.median(ens.preds, axis=0))


def test_missing_views_and_frames_give_finite_output_with_large_variance(mouse):
    truth, ens, res = mouse
    preds = ens.preds.copy()
    preds[:, 100:140, 0, 2] = np.nan  # every member NaN in the top view of keypoint 2
    preds[:, 200:215] = np.nan  # every member NaN everywhere
    preds[:, :, 1, 5] = np.nan  # keypoint 5 never seen in the bottom view
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarnings leak out either
        r = pp.eks_linear(preds, ens.likelihood, inflate=True)
    assert np.all(np.isfinite(r.mean)) and np.all(np.isfinite(r.var))
    typical = np.median(r.var[:, :, 2])
    assert np.all(r.var[100:140, 0, 2] > 3 * typical)
    seen = np.ones(r.var.shape[1:], bool)
    seen[1, 5] = False
    assert np.all(r.var[200:215][:, seen] > 2 * np.median(r.var, axis=0)[seen])
    # the smoother carries the latent through the gap: the error there stays modest
    gap_err = np.linalg.norm(r.mean[100:140, 0, 2] - truth.uv[100:140, 0, 2], axis=-1).mean()
    assert gap_err < 10.0
    # a never-observed coordinate is flagged by a huge variance, not a crash
    assert np.all(r.var[:, 1, 5] >= 1e5)


@pytest.mark.parametrize("n_latent", [1, 2, 3])
def test_every_latent_dimension_below_2v_works(mouse, n_latent):
    truth, ens, res = mouse
    r = pp.eks_linear(ens.preds[:, :200, :, :2], ens.likelihood[:, :200, :, :2], n_latent=n_latent)
    assert r.latent.shape == (200, 2, n_latent)
    assert np.all(np.isfinite(r.mean)) and np.all(np.isfinite(r.s)) and np.all(r.s > 0)
    # the smoothed 2V-vectors of a keypoint lie in a d-dimensional affine subspace
    stacked = stack_views(r.mean)[0]
    sv = np.linalg.svd(stacked - stacked.mean(0), compute_uv=False)
    assert np.all(sv[n_latent:] < 1e-8 * sv[0])
    if n_latent == 3:  # the true dimension of two views of 3D points
        assert pixel_error(r.mean, truth.uv[:200, :, :2]) < pixel_error(r.ens_median, truth.uv[:200, :, :2])


def test_latent_dimension_at_2v_is_refused(mouse):
    _, ens, _ = mouse
    with pytest.raises(ValueError, match="n_latent"):
        pp.eks_linear(ens.preds[:, :50], n_latent=4)


def test_single_member_gets_variance_from_likelihood(mouse):
    truth, ens, _ = mouse
    stats = pp.ensemble_stats(ens.preds[:1], ens.likelihood[:1], single_member_var=4.0)
    np.testing.assert_allclose(stats.var[..., 0], 4.0 / ens.likelihood[0])
    r = pp.eks_linear(ens.preds[:1, :200, :, :2], ens.likelihood[:1, :200, :, :2])
    assert np.all(np.isfinite(r.mean))


def test_pca_recovers_the_low_dimensional_subspace():
    rng = np.random.default_rng(0)
    W = rng.normal(size=(6, 3))
    z = np.cumsum(rng.normal(size=(500, 3)), axis=0)
    x = z @ W.T + 5.0 + rng.normal(size=(500, 6)) * 0.01
    params, s0 = fit_linear_model(x, np.full_like(x, 1e-4), n_latent=3)
    proj = params.W @ params.W.T  # projector on the fitted subspace
    np.testing.assert_allclose(proj @ W, W, atol=1e-3 * np.abs(W).max())
    np.testing.assert_allclose(np.trace(params.E), 3.0, rtol=1e-4)  # normalized shape
    assert s0 == pytest.approx(np.mean(np.sum((np.diff(z @ W.T, axis=0) @ params.W) ** 2, 1)) / 3, rel=0.05)


def test_padding_buckets_are_coarse():
    assert padded_length(501) == 512 and padded_length(30000) == 30720
    assert all(padded_length(n) >= n and padded_length(n) <= n * 1.125 + 64 for n in range(1, 5000, 37))
    assert stack_views(np.arange(24.0).reshape(1, 3, 4, 2)).shape == (4, 1, 6)


def test_misfit_variance_is_the_truths_off_subspace_part():
    """Oracle: a truth that leaves a known subspace by a known amount, observed with known noise."""
    from methods.postprocess.linear_eks import misfit_variance

    rng = np.random.default_rng(0)
    n, d, Tn = 8, 3, 20000
    W = np.linalg.qr(rng.normal(size=(n, d)))[0]
    mu = rng.normal(size=n) * 10
    off = np.eye(n) - W @ W.T
    bend = (off @ rng.normal(size=(n, Tn))).T * 3.0  # the truth's part off the subspace, per frame
    truth = mu + rng.normal(size=(Tn, d)) @ W.T * 20 + bend
    exact = misfit_variance(truth[None], np.zeros((1, Tn, n)), W[None], mu[None])[0]
    np.testing.assert_allclose(exact, bend**2, atol=1e-9)
    # with noise of known variance the estimate is unbiased where the bend dominates the noise
    var = np.full((Tn, n), 0.05)
    x = truth + rng.normal(size=(Tn, n)) * np.sqrt(var)
    noisy = misfit_variance(x[None], var[None], W[None], mu[None])[0]
    big = bend**2 > 1.0
    assert abs(noisy[big].mean() / (bend[big] ** 2).mean() - 1) < 0.02
    # a frame with a missing entry takes each entry's median over the complete frames
    x[5, 2] = np.nan
    filled = misfit_variance(x[None], var[None], W[None], mu[None])[0]
    np.testing.assert_allclose(filled[5], np.median(np.delete(noisy, 5, axis=0), axis=0))


def test_misfit_term_brings_90_percent_coverage_into_range_on_a_distorted_rig():
    """A strongly distorted 4-camera rig bends the views' joint image of a 3D point away from any 3-D
    PCA subspace: the paper's predictive variance undercovers; with the misfit term it is near 90%."""
    from benchmark.synthetic.ensembles import network_like_case

    truth, ens = network_like_case("heldout-seed", n_frames=300)
    common = dict(inflate=True, smooth_param=0.2)
    paper = pp.eks_linear(ens.preds, ens.likelihood, model_misfit=False, **common)
    ours = pp.eks_linear(ens.preds, ens.likelihood, **common)
    np.testing.assert_array_equal(ours.mean, paper.mean)
    assert np.all(ours.var >= paper.var)
    assert coverage(paper.mean, paper.var, truth.uv) < 0.85
    assert 0.85 <= coverage(ours.mean, ours.var, truth.uv) <= 0.95
