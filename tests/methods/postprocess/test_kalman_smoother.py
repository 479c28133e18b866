"""The information-form Kalman filter / RTS smoother against a dense joint-Gaussian solve and dynamax."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import methods.postprocess  # noqa: F401  (enables float64)
from methods.postprocess import small_linalg as sl
from methods.postprocess.kalman import kalman_filter, kalman_nll, kalman_smoother
from methods.postprocess.types import LGSSMParams, Observations


def random_model(rng, T=15, n=6, d=3, missing=0.15):
    W = rng.normal(size=(n, d)) * 3.0
    mu = rng.normal(size=n) * 10.0
    A = rng.normal(size=(d, d))
    E = A @ A.T / d + 0.1 * np.eye(d)
    B = rng.normal(size=(d, d))
    P0 = B @ B.T + np.eye(d)
    params = LGSSMParams(rng.normal(size=d), P0, E, W, mu)
    z = np.cumsum(rng.normal(size=(T, d)), axis=0)
    r = rng.uniform(0.2, 5.0, size=(T, n))
    y = z @ W.T + mu + rng.normal(size=(T, n)) * np.sqrt(r)
    mask = rng.uniform(size=(T, n)) > missing
    mask[4] = False  # one frame with nothing observed
    mask[7, : n // 2] = False  # a frame with half the entries missing
    obs = Observations(np.where(mask, y, 1e6), np.where(mask, r, np.nan), mask)  # garbage where missing
    return params, obs


def dense_posterior(params: LGSSMParams, obs: Observations, s: float):
    """Posterior of all latents and the marginal likelihood from the joint Gaussian of (z, y_observed)."""
    T, n = obs.y.shape
    d = params.m0.shape[0]
    Q = s * params.E
    cov_z = np.zeros((T * d, T * d))
    for a in range(T):
        for b in range(T):
            cov_z[a * d : (a + 1) * d, b * d : (b + 1) * d] = params.P0 + min(a, b) * Q
    mean_z = np.tile(params.m0, T)
    H = np.kron(np.eye(T), params.W)  # (T n, T d)
    keep = obs.mask.ravel()
    H = H[keep]
    R = np.diag(np.asarray(obs.r).ravel()[keep])
    y = np.asarray(obs.y).ravel()[keep]
    mean_y = H @ mean_z + np.tile(params.mu, T)[keep]
    S = H @ cov_z @ H.T + R
    gain = np.linalg.solve(S, H @ cov_z).T
    post_mean = mean_z + gain @ (y - mean_y)
    post_cov = cov_z - gain @ H @ cov_z
    _, logdet = np.linalg.slogdet(S)
    resid = y - mean_y
    nll = 0.5 * (len(y) * np.log(2 * np.pi) + logdet + resid @ np.linalg.solve(S, resid))
    covs = np.stack([post_cov[t * d : (t + 1) * d, t * d : (t + 1) * d] for t in range(T)])
    return post_mean.reshape(T, d), covs, nll


def as_jax(params, obs):
    return LGSSMParams(*map(jnp.asarray, params)), Observations(*map(jnp.asarray, obs))


@pytest.mark.parametrize("seed,d", [(0, 3), (1, 2), (2, 5)])
def test_smoother_matches_dense_joint_gaussian(seed, d):
    rng = np.random.default_rng(seed)
    params, obs = random_model(rng, d=d)
    s = 0.7
    mean, covs, nll = dense_posterior(params, obs, s)
    post = kalman_smoother(*as_jax(params, obs), s)
    scale = np.abs(mean).max()
    np.testing.assert_allclose(np.asarray(post.smoothed_means), mean, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(np.asarray(post.smoothed_covs), covs, rtol=0, atol=1e-8 * np.abs(covs).max())
    assert float(post.nll) == pytest.approx(nll, rel=1e-10)
    assert float(kalman_nll(*as_jax(params, obs), s)) == pytest.approx(nll, rel=1e-10)


def test_filter_last_frame_is_smoother_last_frame_and_predictions_are_random_walk():
    params, obs = random_model(np.random.default_rng(3))
    filt = kalman_filter(*as_jax(params, obs), 1.3)
    smooth = kalman_smoother(*as_jax(params, obs), 1.3)
    np.testing.assert_allclose(filt.filtered_means[-1], smooth.smoothed_means[-1], atol=1e-12)
    np.testing.assert_allclose(filt.predicted_means[1:], filt.filtered_means[:-1], atol=1e-12)
    np.testing.assert_allclose(filt.predicted_covs[1:], filt.filtered_covs[:-1] + 1.3 * params.E, atol=1e-10)
    # a frame with nothing observed leaves the prediction untouched
    np.testing.assert_allclose(filt.filtered_covs[4], filt.predicted_covs[4], atol=1e-12)


def test_dynamax_lgssm_smoother_agrees():
    precision = jax.config.jax_default_matmul_precision  # `import dynamax` changes it globally
    from dynamax.linear_gaussian_ssm.inference import lgssm_smoother, make_lgssm_params

    jax.config.update("jax_default_matmul_precision", precision)

    rng = np.random.default_rng(4)
    params, obs = random_model(rng, T=40, missing=0.0)  # dynamax has no missing-data mask
    obs = obs._replace(mask=np.ones_like(obs.mask))
    obs = obs._replace(y=np.where(np.abs(obs.y) > 1e5, 0.0, obs.y), r=np.where(np.isnan(obs.r), 1.0, obs.r))
    s = 0.4
    n, d = params.W.shape
    dyn = make_lgssm_params(
        jnp.asarray(params.m0),
        jnp.asarray(params.P0),
        jnp.eye(d),
        s * jnp.asarray(params.E),
        jnp.asarray(params.W),
        jnp.eye(n),
        emissions_bias=jnp.asarray(params.mu),
    )
    dyn = dyn._replace(emissions=dyn.emissions._replace(cov=jnp.asarray(obs.r)[:, :, None] * jnp.eye(n)))
    ref = lgssm_smoother(dyn, jnp.asarray(obs.y))
    post = kalman_smoother(*as_jax(params, obs), s)
    # dynamax adds a 1e-9 diagonal boost in its solves, hence 1e-7 rather than 1e-10
    np.testing.assert_allclose(
        post.smoothed_means, ref.smoothed_means, rtol=0, atol=1e-7 * np.abs(ref.smoothed_means).max()
    )
    np.testing.assert_allclose(post.smoothed_covs, ref.smoothed_covariances, rtol=0, atol=1e-7)
    assert float(post.nll) == pytest.approx(-float(ref.marginal_loglik), rel=1e-9)


def test_smoother_stays_finite_with_extreme_noise_scales():
    rng = np.random.default_rng(5)
    params, obs = random_model(rng, T=30)
    r = np.where(obs.mask, np.asarray(obs.r) * np.exp(rng.uniform(-20, 20, size=obs.r.shape)), np.nan)
    mean, covs, nll = dense_posterior(params, obs._replace(r=r), 0.5)
    post = kalman_smoother(*as_jax(params, obs._replace(r=r)), 0.5)
    assert np.all(np.isfinite(post.smoothed_means)) and np.all(np.isfinite(post.smoothed_covs))
    np.testing.assert_allclose(post.smoothed_means, mean, rtol=0, atol=1e-6 * np.abs(mean).max())
    assert float(post.nll) == pytest.approx(nll, rel=1e-8)


def test_unrolled_linear_algebra_matches_numpy():
    rng = np.random.default_rng(6)
    for d in (1, 2, 3, 6):
        A = rng.normal(size=(10, d, d))
        spd = A @ np.swapaxes(A, -1, -2) + 0.1 * np.eye(d)
        L = np.asarray(sl.cholesky(jnp.asarray(spd)))
        np.testing.assert_allclose(L, np.linalg.cholesky(spd), atol=1e-12)
        np.testing.assert_allclose(np.asarray(sl.tri_inv_lower(jnp.asarray(L))), np.linalg.inv(L), atol=1e-9)
        np.testing.assert_allclose(np.asarray(sl.logdet_chol(jnp.asarray(L))), np.linalg.slogdet(spd)[1], atol=1e-10)


def test_vmapped_smoother_equals_one_at_a_time():
    models = [random_model(np.random.default_rng(10 + i)) for i in range(3)]
    stacked_p = LGSSMParams(*(jnp.asarray(np.stack(f)) for f in zip(*[m[0] for m in models])))
    stacked_o = Observations(*(jnp.asarray(np.stack(f)) for f in zip(*[m[1] for m in models])))
    batch = jax.vmap(kalman_smoother)(stacked_p, stacked_o, jnp.array([0.3, 1.0, 3.0]))
    for i, s in enumerate([0.3, 1.0, 3.0]):
        one = kalman_smoother(*as_jax(*models[i]), s)
        np.testing.assert_allclose(batch.smoothed_means[i], one.smoothed_means, rtol=1e-12, atol=1e-10)
