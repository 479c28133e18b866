"""Linear multi-view Ensemble Kalman Smoother (uncalibrated mvEKS; paper Appendix "Linear EKS").

Per keypoint, with the 2V observations of a frame stacked as ``x_t = [x_1, y_1, ..., x_V, y_V]``:

    z_t ~ N(z_{t-1}, s E),        x_t ~ N(W z_t + mu, D_t),

``D_t`` the diagonal (possibly inflated) ensemble variance of frame t. Parameters:

* ``W`` (2V x d) and ``mu``: PCA of the ensemble medians on the low-variance frames (all 2V entries
  observed and the largest ensemble variance at or below its ``pca_quantile`` quantile);
* ``E``: second moment of the temporal differences of the PCA projections (pairs of consecutive
  low-variance frames), normalized to unit mean diagonal, so that ``s`` is the per-frame latent step
  variance in px²; its starting value is that spread, ``mean(std(diff(z))²)``;
* ``z_0 ~ N(0, cov(z))``, the spread of the projections;
* ``s``: fixed (scalar or per keypoint) or chosen by Adam on the filter's NLL (`smoothing`).

Posterior predictive in every view: mean ``W m^s_t + mu`` and variance
``diag(W P^s_t W^T) + D_t`` (for an entry with no ensemble prediction, ``D_t`` is replaced by the
largest ensemble variance that keypoint/coordinate shows elsewhere in the sequence).
"""

from __future__ import annotations

import math
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from methods.postprocess.ensemble import ensemble_stats
from methods.postprocess.inflation import inflate_variances
from methods.postprocess.kalman import kalman_nll, kalman_smoother
from methods.postprocess.smoothing import AdamConfig, fit_log_s
from methods.postprocess.types import EnsembleStats, LGSSMParams, Observations, PostprocessResult

__all__ = [
    "fit_linear_model",
    "eks_linear",
    "stack_views",
    "unstack_views",
    "padded_length",
    "prepare_linear",
    "fit_smoothing_params",
    "smooth_keypoints",
    "observations",
    "predictive_fill",
]

UNOBSERVED_VAR = 1e6  # px², variance reported for a coordinate the ensemble never predicted


def padded_length(n_frames: int) -> int:
    """Frame count rounded up to a coarse grid (at most 1/8 extra), so nearby lengths share a compile.

    Trailing padded frames are unobserved; they change neither the NLL nor the smoothed real frames.
    """
    if n_frames <= 64:
        return 64
    step = 2 ** (int(math.floor(math.log2(n_frames))) - 3)
    return int(math.ceil(n_frames / step) * step)


def stack_views(a: Float[np.ndarray, "time views keypoints 2"]) -> Float[np.ndarray, "keypoints time obs"]:
    """``(T, V, K, 2)`` -> ``(K, T, 2V)`` with entries ``[x_1, y_1, ..., x_V, y_V]``."""
    T, V, K, _ = a.shape
    return np.ascontiguousarray(np.transpose(a, (2, 0, 1, 3)).reshape(K, T, 2 * V))


def unstack_views(a: Float[np.ndarray, "keypoints time obs"]) -> Float[np.ndarray, "time views keypoints 2"]:
    """Inverse of `stack_views`."""
    K, T, n = a.shape
    return np.transpose(np.asarray(a).reshape(K, T, n // 2, 2), (1, 2, 0, 3))


def _second_moment(diffs: np.ndarray, d: int) -> np.ndarray:
    if len(diffs) < 1:
        return np.eye(d)
    return diffs.T @ diffs / len(diffs)


def fit_linear_model(
    x: Float[np.ndarray, "time obs"],
    var: Float[np.ndarray, "time obs"],
    n_latent: int = 3,
    pca_quantile: float = 0.5,
) -> tuple[LGSSMParams, float]:
    """PCA loading, offset, dynamics shape and initial s for one keypoint (see module docstring).

    Args:
        x: ``(T, 2V)`` ensemble medians, NaN where missing.
        var: ``(T, 2V)`` ensemble variances (uninflated), NaN where missing.
        n_latent: latent dimension d, ``1 <= d < 2V``.
        pca_quantile: fraction of fully observed frames (lowest largest-variance first) used for PCA.

    Returns:
        ``(params, s0)``: numpy `LGSSMParams` and the starting smoothing parameter.
    """
    T, n = x.shape
    d = int(n_latent)
    if not 1 <= d < n:
        raise ValueError(f"n_latent must satisfy 1 <= n_latent < 2V = {n}, got {n_latent}")
    full = np.all(np.isfinite(x), axis=1)
    maxvar = np.where(full, np.nanmax(np.where(np.isfinite(var), var, -np.inf), axis=1), np.inf)
    good = full.copy()
    if full.sum() > d:
        good = full & (maxvar <= np.quantile(maxvar[full], pca_quantile))
        if good.sum() <= d:
            good = full
    observed_cols = np.any(np.isfinite(x), axis=0)
    if good.sum() > d:
        data = x[good]
    else:
        # Too few complete frames: impute each missing entry by its coordinate's mean.
        rows = np.any(np.isfinite(x), axis=1)
        col_mean = np.where(observed_cols, np.nanmean(np.where(observed_cols, x, 0.0), axis=0), 0.0)
        data = np.where(np.isfinite(x[rows]), x[rows], col_mean) if rows.any() else np.zeros((1, n))
    mu = data.mean(axis=0)
    centered = data - mu
    cov = centered.T @ centered / max(len(data) - 1, 1)
    evals, evecs = np.linalg.eigh(cov)
    W = evecs[:, ::-1][:, :d].copy()
    W *= np.where(W[np.argmax(np.abs(W), axis=0), np.arange(d)] < 0, -1.0, 1.0)  # deterministic sign
    W[~observed_cols] = 0.0
    mu = np.where(observed_cols, mu, 0.0)

    z = (np.where(full[:, None], x, 0.0) - mu) @ W  # projections of complete frames
    pairs = good[1:] & good[:-1]
    if pairs.sum() < d + 1:
        pairs = full[1:] & full[:-1]
    motion = _second_moment((z[1:] - z[:-1])[pairs], d)
    spread = np.cov(z[full].T).reshape(d, d) if full.sum() > d else np.diag(np.maximum(evals[::-1][:d], 0.0))
    scale = max(np.trace(motion) / d, np.trace(spread) / d * 1e-6, 1e-8)
    E = motion / scale + 1e-6 * np.eye(d)
    P0 = spread + (np.trace(spread) / d * 1e-3 + 1e-6) * np.eye(d)
    params = LGSSMParams(m0=np.zeros(d), P0=P0, E=E, W=W, mu=mu)
    return params, float(scale)


def predictive_fill(
    var: Float[np.ndarray, "keypoints time obs"], never: float | np.ndarray = UNOBSERVED_VAR
) -> Float[np.ndarray, "keypoints time obs"]:
    """Observation variance for the predictive of missing entries: the entry's largest finite value
    over time, or ``never`` (broadcast to ``(K, 1, 2V)``) for a coordinate never observed."""
    finite = np.isfinite(var)
    worst = np.max(np.where(finite, var, -np.inf), axis=1, keepdims=True)
    worst = np.where(np.isfinite(worst), worst, never)
    return np.where(finite, var, worst)


@partial(jax.jit, static_argnames=("config",))
def fit_smoothing_params(
    params: LGSSMParams, obs: Observations, log_s0: Float[Array, " keypoints"], config: AdamConfig = AdamConfig()
):
    """Adam on log s per keypoint (vmapped); returns ``(log_s (K,), n_iter (K,))``.

    Args:
        params: `LGSSMParams` stacked over keypoints (leading axis K).
        obs: `Observations` ``(K, T, 2V)``.
        log_s0: ``(K,)`` starting points.
        config: `AdamConfig`.
    """

    def one(p, o, ls):
        res = fit_log_s(lambda v: kalman_nll(p, o, jnp.exp(v)), ls, config)
        return res.log_s, res.n_iter

    return jax.vmap(one)(params, obs, log_s0)


@jax.jit
def smooth_keypoints(params: LGSSMParams, obs: Observations, log_s: Float[Array, " keypoints"]):
    """RTS-smooth every keypoint at ``s = exp(log_s)`` (vmapped).

    Returns:
        ``(nll (K,), means (K,T,2V), latent part of the predictive variance (K,T,2V),
        latent means (K,T,d), latent variances (K,T,d))``.
    """

    def one(p, o, ls):
        post = kalman_smoother(p, o, jnp.exp(ls))
        mean = post.smoothed_means @ p.W.T + p.mu
        var = jnp.einsum("ni,tij,nj->tn", p.W, post.smoothed_covs, p.W)
        latent_var = jnp.diagonal(post.smoothed_covs, axis1=-2, axis2=-1)
        return post.nll, mean, var, post.smoothed_means, latent_var

    return jax.vmap(one)(params, obs, log_s)


def observations(x: np.ndarray, r: np.ndarray, n_frames: int) -> Observations:
    """`Observations` ``(K, n_frames, 2V)`` from stacked medians/variances, padded with unobserved frames."""
    T = x.shape[1]
    pad = ((0, 0), (0, n_frames - T), (0, 0))
    mask = np.isfinite(x) & np.isfinite(r)
    return Observations(
        y=jnp.asarray(np.pad(np.where(mask, x, 0.0), pad)),
        r=jnp.asarray(np.pad(np.where(mask, r, 1.0), pad, constant_values=1.0)),
        mask=jnp.asarray(np.pad(mask, pad)),
    )


def _stack_params(per_kp: list[LGSSMParams]) -> LGSSMParams:
    return LGSSMParams(*(jnp.asarray(np.stack(f)) for f in zip(*per_kp)))


def _smooth_param_array(smooth_param, n_keypoints: int) -> np.ndarray | None:
    if smooth_param is None:
        return None
    s = np.broadcast_to(np.asarray(smooth_param, dtype=np.float64), (n_keypoints,)).copy()
    if not np.all(np.isfinite(s) & (s > 0)):
        raise ValueError(f"smooth_param must be positive and finite, got {smooth_param}")
    return s


def prepare_linear(
    stats: EnsembleStats,
    n_latent: int = 3,
    pca_quantile: float = 0.5,
    inflate: bool = False,
    threshold: float = 5.0,
    max_doublings: int = 20,
):
    """Model parameters and the observations the smoother sees (after optional inflation).

    Returns:
        ``(params, s0, x, r, n_doublings)``: stacked `LGSSMParams` (leading axis K), starting s
        ``(K,)``, medians and (inflated) variances ``(K, T, 2V)`` and doublings ``(T, V, K)``.
    """
    T, V, K, _ = stats.median.shape
    x = stack_views(stats.median)
    var = stack_views(stats.var)
    fits = [fit_linear_model(x[k], var[k], n_latent, pca_quantile) for k in range(K)]
    params = _stack_params([f[0] for f in fits])
    s0 = np.array([f[1] for f in fits])
    used_var = stats.var
    n_doublings = np.zeros((T, V, K))
    if inflate:
        W = np.asarray(params.W).reshape(K, V, 2, n_latent)[None]
        mu = np.asarray(params.mu).reshape(K, V, 2)[None]
        infl = inflate_variances(stats.median, stats.var, W, mu, threshold=threshold, max_doublings=max_doublings)
        used_var, n_doublings = infl.var, infl.n_doublings
    return params, s0, x, stack_views(used_var), n_doublings


def eks_linear(
    preds: Float[np.ndarray, "members time views keypoints 2"],
    likelihood: Float[np.ndarray, "members time views keypoints"] | None = None,
    *,
    n_latent: int = 3,
    smooth_param: float | np.ndarray | None = None,
    inflate: bool = False,
    threshold: float = 5.0,
    max_doublings: int = 20,
    pca_quantile: float = 0.5,
    adam: AdamConfig = AdamConfig(),
    s_fit_frames: int | None = 10000,
    stats: EnsembleStats | None = None,
) -> PostprocessResult:
    """Run the linear mvEKS on an ensemble.

    Args:
        preds: ``(M, T, V, K, 2)`` ensemble predictions (px), NaN where missing.
        likelihood: ``(M, T, V, K)`` confidences or None.
        n_latent: latent dimension d (``1 <= d < 2V``; 3 by default, 6 for chickadee-like data).
        smooth_param: None to choose s per keypoint by Adam, else a scalar or ``(K,)`` fixed s.
        inflate: apply variance inflation (`inflation`) before smoothing.
        threshold: squared-Mahalanobis threshold of the inflation.
        max_doublings: cap on doublings per entry.
        pca_quantile: see `fit_linear_model`.
        adam: `AdamConfig` of the automatic smoothing.
        s_fit_frames: s is fitted on the first this-many frames (None: all); smoothing uses all.
        stats: precomputed `ensemble_stats` (else computed from ``preds``).

    Returns:
        `PostprocessResult` with means, posterior predictive variances, latents and per-keypoint
        s, NLL and inflated fraction.
    """
    stats = stats if stats is not None else ensemble_stats(preds, likelihood)
    T, V, K, _ = stats.median.shape
    if 2 * V <= n_latent:
        raise ValueError(f"linear EKS: n_latent={n_latent} needs more than {n_latent / 2:g} views, got {V}")
    params, s0, x, r, n_doublings = prepare_linear(
        stats, n_latent, pca_quantile, inflate=inflate, threshold=threshold, max_doublings=max_doublings
    )
    fixed = _smooth_param_array(smooth_param, K)
    if fixed is None:
        n_fit = T if s_fit_frames is None else min(T, int(s_fit_frames))
        obs_fit = observations(x[:, :n_fit], r[:, :n_fit], padded_length(n_fit))
        log_s, _ = fit_smoothing_params(params, obs_fit, jnp.asarray(np.log(s0)), config=adam)
    else:
        log_s = jnp.asarray(np.log(fixed))
    out = smooth_keypoints(params, observations(x, r, padded_length(T)), log_s)
    nll, mean, lat_var, latent, latent_var = (np.asarray(o) for o in out)
    log_s = np.asarray(log_s)
    mean, lat_var = mean[:, :T], lat_var[:, :T]
    pred_var = lat_var + predictive_fill(r)
    observed = np.all(np.isfinite(stats.median), axis=-1)  # (T,V,K)
    frac = (n_doublings > 0).sum(axis=(0, 1)) / np.maximum(observed.sum(axis=(0, 1)), 1)
    return PostprocessResult(
        mean=unstack_views(mean),
        var=unstack_views(pred_var),
        ens_median=stats.median,
        ens_var=stats.var,
        inflated_fraction=frac,
        s=np.exp(log_s),
        nll=nll,
        latent=np.transpose(latent[:, :T], (1, 0, 2)),
        latent_var=np.transpose(latent_var[:, :T], (1, 0, 2)),
    )
