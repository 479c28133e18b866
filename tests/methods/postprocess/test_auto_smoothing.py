"""Automatic smoothing on the real mirror-mouse ensemble: with ``s_rule="paper"`` Adam lands at the NLL
minimum of a dense grid; a keypoint's s does not depend on its batch-mates (either rule); fixed s
(scalar or per keypoint) is honoured."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import methods.postprocess as pp
from benchmark.loaders.lp_csv import read_lp_csv
from methods.postprocess.kalman import kalman_nll
from methods.postprocess.linear_eks import observations, padded_length, prepare_linear
from methods.postprocess.types import LGSSMParams, Observations


@pytest.fixture(scope="module")
def mirror_mouse(sample_data):
    folder = sample_data / "ensembles" / "mirror-mouse-separate"
    preds, likes = [], []
    for m in range(5):
        tables = [read_lp_csv(folder / f"180607_004.train_frames=75.rng={m}.{v}.csv") for v in ("top", "bot")]
        preds.append(np.stack([t.xy for t in tables], axis=1))
        likes.append(np.stack([t.likelihood for t in tables], axis=1))
    return np.stack(preds), np.stack(likes)  # (5, 501, 2, 4, 2), (5, 501, 2, 4)


@pytest.fixture(scope="module")
def inflated_fit(mirror_mouse):
    return pp.eks_linear(*mirror_mouse, inflate=True, s_rule="paper")


def test_adam_lands_at_the_grid_minimum(mirror_mouse, inflated_fit):
    stats = pp.ensemble_stats(*mirror_mouse)
    params, s0, x, r, _ = prepare_linear(stats, inflate=True)
    obs = observations(x, r, padded_length(x.shape[1]))
    offsets = np.linspace(-4.0, 4.0, 401)  # spacing 0.02 in log s
    grid_nll = jax.jit(jax.vmap(lambda p, o, ls: jax.vmap(lambda v: kalman_nll(p, o, jnp.exp(v)))(ls)))
    log_grid = np.log(s0)[:, None] + offsets[None]
    values = np.asarray(grid_nll(params, obs, jnp.asarray(log_grid)))
    for k in range(x.shape[0]):
        best = np.argmin(values[k])
        assert 0 < best < len(offsets) - 1, "grid minimum on the edge: the NLL has no interior minimum"
        assert abs(np.log(inflated_fit.s[k]) - log_grid[k, best]) <= 0.03
        # NLL at Adam's s is no worse than the grid's best (1e-3 nats: far below statistical relevance)
        assert inflated_fit.nll[k] <= values[k, best] + 1e-3
        # and the NLL reported equals the filter's NLL at that s
        p_k = LGSSMParams(*(a[k] for a in params))
        o_k = Observations(*(a[k] for a in obs))
        assert float(kalman_nll(p_k, o_k, inflated_fit.s[k])) == pytest.approx(inflated_fit.nll[k], rel=1e-10)


def test_s_of_a_keypoint_does_not_depend_on_its_batch_mates(mirror_mouse, inflated_fit):
    preds, likes = mirror_mouse
    for k in (0, 3):
        alone = pp.eks_linear(preds[..., k : k + 1, :], likes[..., k : k + 1], inflate=True, s_rule="paper")
        assert alone.s[0] == pytest.approx(inflated_fit.s[k], rel=1e-6)
        np.testing.assert_allclose(alone.mean[:, :, 0], inflated_fit.mean[:, :, k], rtol=0, atol=1e-6)
    pair = pp.eks_linear(preds[..., [3, 1], :], likes[..., [3, 1]], inflate=True, s_rule="paper")
    np.testing.assert_allclose(pair.s, inflated_fit.s[[3, 1]], rtol=1e-6)


def test_lomo_s_of_a_keypoint_does_not_depend_on_its_batch_mates(mirror_mouse):
    preds, likes = mirror_mouse
    full = pp.eks_linear(preds, likes, inflate=True, s_rule="lomo")
    alone = pp.eks_linear(preds[..., 3:4, :], likes[..., 3:4], inflate=True, s_rule="lomo")
    assert alone.s[0] == pytest.approx(full.s[3], rel=1e-6)


def test_fixed_smoothing_parameter_scalar_and_per_keypoint(mirror_mouse):
    fixed = pp.eks_linear(*mirror_mouse, smooth_param=10.0)
    np.testing.assert_allclose(fixed.s, 10.0)
    per_kp = pp.eks_linear(*mirror_mouse, smooth_param=[10.0, 20.0, 30.0, 40.0])
    np.testing.assert_allclose(per_kp.s, [10.0, 20.0, 30.0, 40.0])
    np.testing.assert_allclose(per_kp.mean[..., 0, :], fixed.mean[..., 0, :], atol=1e-9)
    assert not np.allclose(per_kp.mean[..., 3, :], fixed.mean[..., 3, :])
    # a larger s smooths less: the output follows the ensemble median more closely
    auto = pp.eks_linear(*mirror_mouse)
    rough = pp.eks_linear(*mirror_mouse, smooth_param=auto.s * 100)
    smooth = pp.eks_linear(*mirror_mouse, smooth_param=auto.s / 100)
    dev = [np.nanmean(np.abs(r.mean - r.ens_median)) for r in (rough, auto, smooth)]
    assert dev[0] < dev[1] < dev[2]
    with pytest.raises(ValueError, match="smooth_param"):
        pp.eks_linear(*mirror_mouse, smooth_param=-1.0)


def test_real_data_outputs_are_finite_and_inflation_reported(inflated_fit):
    assert np.all(np.isfinite(inflated_fit.mean)) and np.all(inflated_fit.var > 0)
    assert inflated_fit.mean.dtype == np.float64
    assert np.all((inflated_fit.inflated_fraction > 0) & (inflated_fit.inflated_fraction < 0.5))
    # the posterior predictive variance is at least the (inflated) ensemble variance
    assert np.all(inflated_fit.var >= inflated_fit.ens_var * (1 - 1e-12))
