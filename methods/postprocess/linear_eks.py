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
``diag(W P^s_t W^T) + D_t + M_t`` (for an entry with no ensemble prediction, ``D_t`` is replaced by the
largest ensemble variance that keypoint/coordinate shows elsewhere in the sequence). ``M_t`` is the
model's misfit (`misfit_variance`, setting ``model_misfit``; off: the paper's ``diag(W P W^T) + D_t``):
the smoothed mean lies in the d-dimensional PCA subspace, the truth does not (perspective and lens
distortion bend the views' joint image of a 3D point), so the error carries the truth's component off
the subspace, which no term of the paper's variance holds. It is estimated per frame and entry from the
median's own off-subspace residual, less what the ensemble variance explains there.

This module supplies the model (`linear_eks_model`); the shared driver `driver.run_eks` runs the inference.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from methods.pca import fit_pca
from methods.postprocess.checks import check_settings
from methods.postprocess.driver import run_eks
from methods.postprocess.eks import (
    UNOBSERVED_VAR,
    EKSModel,
    KeypointPosterior,
    observations,
    padded_length,
    predictive_fill,
    smoother_inputs,
    stack_views,
    unstack_views,
)
from methods.postprocess.ensemble import ensemble_stats
from methods.postprocess.kalman import kalman_nll, kalman_smoother
from methods.postprocess.smoothing import AdamConfig
from methods.postprocess.types import EnsembleStats, LGSSMParams, Observations, PostprocessResult

__all__ = [
    "fit_linear_model",
    "misfit_variance",
    "eks_linear",
    "linear_eks_model",
    "prepare_linear",
    # the driver's helpers, re-exported where callers have always found them
    "UNOBSERVED_VAR",
    "stack_views",
    "unstack_views",
    "padded_length",
    "observations",
    "predictive_fill",
]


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
    pca = fit_pca(data, d)
    W = pca.components.T.copy()
    W *= np.where(W[np.argmax(np.abs(W), axis=0), np.arange(d)] < 0, -1.0, 1.0)  # deterministic sign
    W[~observed_cols] = 0.0
    mu = np.where(observed_cols, pca.mean, 0.0)

    z = (np.where(full[:, None], x, 0.0) - mu) @ W  # projections of complete frames
    pairs = good[1:] & good[:-1]
    if pairs.sum() < d + 1:
        pairs = full[1:] & full[:-1]
    motion = _second_moment((z[1:] - z[:-1])[pairs], d)
    spread = np.cov(z[full].T).reshape(d, d) if full.sum() > d else np.diag(pca.explained_variance)
    scale = max(np.trace(motion) / d, np.trace(spread) / d * 1e-6, 1e-8)
    E = motion / scale + 1e-6 * np.eye(d)
    P0 = spread + (np.trace(spread) / d * 1e-3 + 1e-6) * np.eye(d)
    params = LGSSMParams(m0=np.zeros(d), P0=P0, E=E, W=W, mu=mu)
    return params, float(scale)


def misfit_variance(
    x: Float[np.ndarray, "keypoints time obs"],
    var: Float[np.ndarray, "keypoints time obs"],
    W: Float[np.ndarray, "keypoints obs latent"],
    mu: Float[np.ndarray, "keypoints obs"],
) -> Float[np.ndarray, "keypoints time obs"]:
    """Per-frame variance ``M_t`` of the truth's component off each keypoint's PCA subspace.

    With ``P = I - W W^T`` (the loadings are orthonormal) and the median ``x_t = truth_t + e_t``,
    ``e_t ~ N(0, D_t)``: ``E[(P (x_t - mu))_n^2] = (P (truth_t - mu))_n^2 + (P D_t P^T)_nn``, so
    ``M_t,n = max((P (x_t - mu))_n^2 - (P D_t P^T)_nn, 0)``. A frame with a missing entry has no
    residual; it takes the entry's median ``M`` over the complete frames (0 if there are none).

    Args:
        x: ``(K, T, 2V)`` ensemble medians, NaN where missing.
        var: ``(K, T, 2V)`` the variances the smoother sees.
        W, mu: ``(K, 2V, d)`` loadings and ``(K, 2V)`` offsets of `fit_linear_model`.
    """
    n = x.shape[-1]
    proj = np.eye(n) - np.einsum("kni,kmi->knm", W, W)  # (K, 2V, 2V)
    complete = np.all(np.isfinite(x) & np.isfinite(var), axis=-1)  # (K, T)
    resid = np.einsum("knm,ktm->ktn", proj, np.where(complete[..., None], x - mu[:, None], 0.0))
    noise = np.einsum("knm,ktm,knm->ktn", proj, np.where(complete[..., None], var, 0.0), proj)
    misfit = np.maximum(resid**2 - noise, 0.0)
    fill = np.zeros(x.shape[0::2])
    for k in np.nonzero(complete.any(axis=1))[0]:
        fill[k] = np.median(misfit[k, complete[k]], axis=0)
    return np.where(complete[..., None], misfit, fill[:, None])


def _nll(_, params: LGSSMParams, obs: Observations, s: Float[Array, ""]) -> Float[Array, ""]:
    return kalman_nll(params, obs, s)


def _smooth(_, params: LGSSMParams, obs: Observations, s: Float[Array, ""]) -> KeypointPosterior:
    """RTS-smooth one keypoint; the predictive mean ``W m^s_t + mu`` and latent variance ``diag(W P^s_t W^T)``."""
    post = kalman_smoother(params, obs, s)
    mean = post.smoothed_means @ params.W.T + params.mu
    var = jnp.einsum("ni,tij,nj->tn", params.W, post.smoothed_covs, params.W)
    latent_var = jnp.diagonal(post.smoothed_covs, axis1=-2, axis2=-1)
    return KeypointPosterior(post.nll, mean, var, post.smoothed_means, latent_var)


def linear_eks_model(stats: EnsembleStats, n_latent: int = 3, pca_quantile: float = 0.5) -> EKSModel:
    """The linear EKS as an `EKSModel`: `fit_linear_model` per keypoint, stacked.

    Raises:
        ValueError: ``n_latent >= 2V``.
    """
    _, V, K, _ = stats.median.shape
    if 2 * V <= n_latent:
        raise ValueError(f"linear EKS: n_latent={n_latent} needs more than {n_latent / 2:g} views, got {V}")
    x, var = stack_views(stats.median), stack_views(stats.var)
    fits = [fit_linear_model(x[k], var[k], n_latent, pca_quantile) for k in range(K)]
    params = LGSSMParams(*(jax.device_put(np.stack(f)) for f in zip(*(f[0] for f in fits))))

    def linearized():  # the PCA rows of each view, the same at every frame
        return np.asarray(params.W).reshape(K, V, 2, n_latent)[None], np.asarray(params.mu).reshape(K, V, 2)[None]

    return EKSModel(
        params=params,
        shared=None,
        nll=_nll,
        smooth=_smooth,
        s0=np.array([f[1] for f in fits]),
        s_unit=np.ones(K),
        linearized=linearized,
        places_unseen=False,
    )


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
    model = linear_eks_model(stats, n_latent, pca_quantile)
    x, r, n_doublings, _ = smoother_inputs(stats, model, inflate, threshold, max_doublings)
    return model.params, model.s0, x, r, n_doublings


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
    s_rule: str = "cv_min",
    model_misfit: bool = True,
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
        s_rule: how s is chosen when ``smooth_param`` is None (`s_rules`): ``"cv_min"`` (the
            smaller of the leave-one-member-out and held-out-frames choices, the default),
            ``"paper"`` (Adam on the NLL with per-frame ``D_t``), ``"constant_r"``, ``"heldout"``
            or ``"lomo"``.
        model_misfit: add the PCA model's misfit ``M_t`` (`misfit_variance`) to the posterior
            predictive variance (the default); False: the paper's ``diag(W P W^T) + D_t``.
        stats: precomputed `ensemble_stats` (else computed from ``preds``).

    Returns:
        `PostprocessResult` with means, posterior predictive variances, latents and per-keypoint
        s, NLL and inflated fraction.

    Raises:
        PostprocessSettingError: a setting of the wrong type or out of range (`checks.check_settings`),
            before any fitting.
    """
    stats = stats if stats is not None else ensemble_stats(preds, likelihood)
    _, V, K, _ = stats.median.shape
    driver = dict(smooth_param=smooth_param, inflate=inflate, threshold=threshold, max_doublings=max_doublings)
    driver |= dict(adam=adam, s_fit_frames=s_fit_frames, s_rule=s_rule)
    own = dict(n_latent=n_latent, pca_quantile=pca_quantile, model_misfit=model_misfit)
    check_settings(driver | own, n_views=V, n_keypoints=K)
    model = linear_eks_model(stats, n_latent, pca_quantile)
    if model_misfit:
        W, mu = np.asarray(model.params.W), np.asarray(model.params.mu)
        model = model._replace(model_error=lambda x, r: misfit_variance(x, r, W, mu))
    return run_eks(stats, model, **driver, members=None if preds is None else (preds, likelihood))
