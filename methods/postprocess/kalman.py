"""Kalman filter and RTS smoother for the random-walk linear-Gaussian model of one keypoint.

Model (paper Appendix "Linear EKS"), with per-frame diagonal observation noise and missing data:

    z_0 ~ N(m0, P0),   z_t | z_{t-1} ~ N(z_{t-1}, s E),
    y_t | z_t ~ N(W z_t + mu, diag(r_t)),   only the entries with mask_t = True observed.

The update is written in information form because ``R_t`` is diagonal: the observation enters
through ``Lam_t = W^T R_t^{-1} W`` (d x d), ``eta_t = W^T R_t^{-1} (y_t - mu)`` and
``c_t = (y_t - mu)^T R_t^{-1} (y_t - mu)``, which are computed for every frame at once before the
scan, so each sequential step only handles d x d matrices whatever the number of views. With
``J = P^-^{-1} + Lam_t`` and ``h = eta_t - Lam_t m^-``:

    m_t = m^- + J^{-1} h,          P_t = J^{-1},
    -log p(y_t | y_{<t}) = 1/2 [ sum_obs log(2 pi r) + log det(P^- J) + c_t - 2 m^-.eta_t
                                 + m^-.Lam_t m^- - h.J^{-1} h ]

(Woodbury and the matrix determinant lemma applied to ``S = W P^- W^T + R_t``). Missing entries
simply drop out of ``Lam``, ``eta``, ``c`` and the log-det, which is the exact marginal of the
observed entries. The smoother is the standard Rauch-Tung-Striebel recursion. Everything is
float64 (the package enables ``jax_enable_x64`` on import).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax
from jaxtyping import Array, Float

from methods.postprocess import small_linalg as sl
from methods.postprocess.types import FilterPosterior, LGSSMParams, Observations, SmootherPosterior

__all__ = [
    "kalman_filter",
    "kalman_nll",
    "kalman_smoother",
    "rts_smoother",
    "observation_terms",
    "extended_kalman_nll",
    "extended_kalman_smoother",
]

LOG_2PI = 1.8378770664093453
UNROLL = 1


class ObsTerms(NamedTuple):
    """Per-frame sufficient statistics of the observations (see module docstring)."""

    lam: Float[Array, "time latent latent"]
    eta: Float[Array, "time latent"]
    c: Float[Array, " time"]
    const: Float[Array, " time"]


def observation_terms(params: LGSSMParams, obs: Observations) -> ObsTerms:
    """``Lam_t, eta_t, c_t`` and ``sum_obs log(2 pi r_t)`` for every frame (vectorized over time)."""
    mask = obs.mask
    safe_r = jnp.where(mask, obs.r, 1.0)
    prec = jnp.where(mask, 1.0 / safe_r, 0.0)  # (T, n)
    resid = jnp.where(mask, obs.y - params.mu, 0.0)
    lam = jnp.einsum("ni,tn,nj->tij", params.W, prec, params.W)
    eta = jnp.einsum("ni,tn->ti", params.W, prec * resid)
    c = jnp.sum(prec * resid * resid, axis=-1)
    const = jnp.sum(jnp.where(mask, LOG_2PI + jnp.log(safe_r), 0.0), axis=-1)
    return ObsTerms(lam, eta, c, const)


def _mm(a: Array, b: Array) -> Array:
    """Small matrix product as a broadcast-sum (fuses with the surrounding elementwise code)."""
    return jnp.sum(a[..., :, :, None] * b[..., None, :, :], axis=-2)


def _mv(a: Array, v: Array) -> Array:
    return jnp.sum(a * v[..., None, :], axis=-1)


def _predict(mean: Array, cov: Array, Q: Array) -> tuple[Array, Array]:
    """Random-walk prediction ``p(z_{t+1} | y_{<=t}) = N(m_t, P_t + Q)``."""
    return mean, cov + Q


def _condition(
    pred_mean: Array, pred_cov: Array, lam: Array, h: Array, quad_resid: Array, const: Array
) -> tuple[Array, Array, Array]:
    """Condition ``N(pred_mean, pred_cov)`` on one frame given in residual form.

    ``lam = H^T R^{-1} H``, ``h = H^T R^{-1} e`` and ``quad_resid = e^T R^{-1} e`` with the residual
    ``e = y - (H m^- + offset)``. With ``P^- = L L^T`` and ``M = I + L^T lam L = C C^T`` (eigenvalues
    >= 1, so well conditioned even when the observation noise is tiny or huge):
    ``P = (L C^{-T})(L C^{-T})^T``, ``m = m^- + L C^{-T} C^{-1} L^T h``, ``log det(P^- J) = log det M``
    and ``e^T S^{-1} e = quad_resid - |C^{-1} L^T h|^2``.

    Returns:
        Filtered mean, covariance and ``-log p(y_t | y_{<t})``.
    """
    d = pred_mean.shape[-1]
    eye = jnp.eye(d, dtype=pred_mean.dtype)
    chol_pred = sl.cholesky(pred_cov)
    chol_pred_t = jnp.swapaxes(chol_pred, -1, -2)
    chol_m = sl.cholesky(eye + _mm(_mm(chol_pred_t, lam), chol_pred))
    inv_chol_m = sl.tri_inv_lower(chol_m)
    a = _mm(chol_pred, jnp.swapaxes(inv_chol_m, -1, -2))  # L C^{-T}
    u = _mv(inv_chol_m, _mv(chol_pred_t, h))  # C^{-1} L^T h
    mean = pred_mean + _mv(a, u)
    cov = _mm(a, jnp.swapaxes(a, -1, -2))
    nll = 0.5 * (const + sl.logdet_chol(chol_m) + quad_resid - jnp.sum(u * u, -1))
    return mean, cov, nll


def _update(pred_mean: Array, pred_cov: Array, terms: ObsTerms) -> tuple[Array, Array, Array]:
    """Information-form conditioning on one frame of the linear model (see `_condition`)."""
    lam, eta, c, const = terms
    lam_m = _mv(lam, pred_mean)
    h = eta - lam_m
    quad = c - 2.0 * jnp.sum(pred_mean * eta, -1) + jnp.sum(pred_mean * lam_m, -1)
    return _condition(pred_mean, pred_cov, lam, h, quad, const)


def _extended_filter_scan(
    m0: Array, P0: Array, Q: Array, emission: Callable[[Array], Array], obs: Observations, jacobian, *, keep: bool
):
    """First-order EKF over the frames (see `extended_kalman_nll`); with ``keep``, the per-frame
    filtered and predicted moments too."""
    jacobian = jax.jacfwd(emission) if jacobian is None else jacobian

    def step(carry, frame):
        nll, pred_mean, pred_cov = carry
        y, r, mask = frame
        pred_y, H = emission(pred_mean), jacobian(pred_mean)
        prec = jnp.where(mask, 1.0 / jnp.where(mask, r, 1.0), 0.0)
        e = jnp.where(mask, y - pred_y, 0.0)
        lam = jnp.einsum("ni,n,nj->ij", H, prec, H)
        h = H.T @ (prec * e)
        const = jnp.sum(jnp.where(mask, LOG_2PI + jnp.log(jnp.where(mask, r, 1.0)), 0.0))
        mean, cov, nll_t = _condition(pred_mean, pred_cov, lam, h, jnp.sum(prec * e * e), const)
        next_mean, next_cov = _predict(mean, cov, Q)
        out = (mean, cov, pred_mean, pred_cov) if keep else None
        return (nll + nll_t, next_mean, next_cov), out

    init = (jnp.zeros((), m0.dtype), m0, P0)
    (nll, _, _), outs = lax.scan(step, init, (obs.y, obs.r, obs.mask))
    return nll, outs


def extended_kalman_nll(
    m0: Float[Array, " latent"],
    P0: Float[Array, "latent latent"],
    Q: Float[Array, "latent latent"],
    emission: Callable[[Array], Array],
    obs: Observations,
    jacobian: Callable[[Array], Array] | None = None,
) -> Float[Array, ""]:
    """Negative log-likelihood of the first-order extended Kalman filter (random-walk dynamics).

    Each frame linearizes ``y_t ~ N(h(z_t), diag(r_t))`` at the predicted mean (``H = dh/dz``,
    residual ``e = y_t - h(m^-)``), exactly as dynamax's `extended_kalman_filter` with one iteration,
    and conditions in information form (`_condition`), so only d x d matrices enter the sequential
    step. Used inside the s search, where it is called hundreds of times; the returned value equals
    dynamax's ``-marginal_loglik`` of the same model (tested).

    Args:
        m0, P0: initial state.
        Q: dynamics covariance.
        emission: ``h``, ``(d,) -> (2V,)``.
        obs: ``(T, 2V)`` observations with variances and mask.
        jacobian: ``dh/dz``, ``(d,) -> (2V, d)``; ``jax.jacfwd(emission)`` when None.
    """
    return _extended_filter_scan(m0, P0, Q, emission, obs, jacobian, keep=False)[0]


def extended_kalman_smoother(
    m0: Float[Array, " latent"],
    P0: Float[Array, "latent latent"],
    Q: Float[Array, "latent latent"],
    emission: Callable[[Array], Array],
    obs: Observations,
    jacobian: Callable[[Array], Array] | None = None,
) -> SmootherPosterior:
    """The EKF of `extended_kalman_nll`, then the RTS recursion (`rts_smoother`).

    The dynamics are the identity, so dynamax's `extended_kalman_smoother` (which linearizes the
    dynamics at the filtered means) reduces to the linear RTS recursion on the EKF's moments: the same
    smoothed moments (tested), without importing dynamax and TFP (1.2 s of every nonlinear command).
    """
    nll, (means, covs, pred_means, pred_covs) = _extended_filter_scan(m0, P0, Q, emission, obs, jacobian, keep=True)
    return rts_smoother(FilterPosterior(nll, means, covs, pred_means, pred_covs), Q)


def _filter_scan(params: LGSSMParams, obs: Observations, s: Array, keep: bool):
    terms = observation_terms(params, obs)
    Q = s * params.E

    def step(carry, frame_terms):
        nll, pred_mean, pred_cov = carry
        mean, cov, nll_t = _update(pred_mean, pred_cov, ObsTerms(*frame_terms))
        next_mean, next_cov = _predict(mean, cov, Q)
        out = (mean, cov, pred_mean, pred_cov) if keep else None
        return (nll + nll_t, next_mean, next_cov), out

    init = (jnp.zeros((), params.m0.dtype), params.m0, params.P0)
    (nll, _, _), outs = lax.scan(step, init, tuple(terms), unroll=UNROLL)
    return nll, outs


def kalman_nll(params: LGSSMParams, obs: Observations, s: Float[Array, ""]) -> Float[Array, ""]:
    """Negative marginal log-likelihood ``-log p(y_{0:T-1} | s)`` of the observed entries.

    Args:
        params: model of one keypoint (`LGSSMParams`).
        obs: ``(T, 2V)`` observations, variances and mask.
        s: smoothing parameter (dynamics covariance ``s E``).
    """
    return _filter_scan(params, obs, s, keep=False)[0]


def kalman_filter(params: LGSSMParams, obs: Observations, s: Float[Array, ""]) -> FilterPosterior:
    """Kalman filter: ``p(z_t | y_{<=t})`` and the one-step predictions ``p(z_t | y_{<t})``."""
    nll, (means, covs, pred_means, pred_covs) = _filter_scan(params, obs, s, keep=True)
    return FilterPosterior(nll, means, covs, pred_means, pred_covs)


def rts_smoother(filtered: FilterPosterior, Q: Float[Array, "latent latent"]) -> SmootherPosterior:
    """Rauch-Tung-Striebel recursion for the random walk.

    ``G_t = P_t (P_t + Q)^{-1}``, ``m^s_t = m_t + G_t (m^s_{t+1} - m_t)``,
    ``P^s_t = P_t + G_t (P^s_{t+1} - P_t - Q) G_t^T``.
    """

    def step(carry, args):
        next_mean, next_cov = carry
        mean, cov = args
        pred_mean, pred_cov = _predict(mean, cov, Q)
        inv_chol = sl.tri_inv_lower(sl.cholesky(pred_cov))
        gain = _mm(cov, _mm(jnp.swapaxes(inv_chol, -1, -2), inv_chol))  # P_t (P_t + Q)^{-1}
        sm_mean = mean + _mv(gain, next_mean - pred_mean)
        sm_cov = cov + _mm(_mm(gain, next_cov - pred_cov), jnp.swapaxes(gain, -1, -2))
        sm_cov = 0.5 * (sm_cov + jnp.swapaxes(sm_cov, -1, -2))
        return (sm_mean, sm_cov), (sm_mean, sm_cov)

    last = (filtered.filtered_means[-1], filtered.filtered_covs[-1])
    _, (means, covs) = lax.scan(step, last, (filtered.filtered_means[:-1], filtered.filtered_covs[:-1]), reverse=True)
    means = jnp.concatenate([means, last[0][None]], axis=0)
    covs = jnp.concatenate([covs, last[1][None]], axis=0)
    return SmootherPosterior(filtered.nll, means, covs)


def kalman_smoother(params: LGSSMParams, obs: Observations, s: Float[Array, ""]) -> SmootherPosterior:
    """Filter then RTS-smooth one keypoint; ``nll`` is the filter's negative log-likelihood."""
    return rts_smoother(kalman_filter(params, obs, s), s * params.E)
