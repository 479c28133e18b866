"""Nonlinear (calibrated) multi-view Ensemble Kalman Smoother (paper Appendix "Nonlinear EKS").

Per keypoint the latent is the 3D world point and each view observes it through its camera model
``f_v`` (Rodrigues rotation, perspective divide, radial + tangential distortion, intrinsics; the
shared `methods.geometry.project_points` in JAX):

    p_t ~ N(p_{t-1}, s E),        x_t^v ~ N(f_v(p_t), D_t^v),

inferred with dynamax's `extended_kalman_filter` / `extended_kalman_smoother`. For conditioning
the latent is centred and scaled, ``p = c + a z`` (``c`` the median triangulated point, ``a`` the
RMS per-frame step of the triangulated trajectory), so filter covariances stay near 1 whatever
the world unit or focal length; everything is float64, so rigs with focal lengths of tens of
thousands of pixels and strong distortion neither overflow nor lose pixels.

* Initial state, ``E`` and the starting s come from Anipose-style triangulation of the ensemble
  median (`methods.geometry.triangulate_pairwise`): ``z_0`` is the first triangulated frame with
  the trajectory's spread as covariance; ``E`` is the second moment of the triangulated steps
  normalized to unit mean diagonal; s starts at that spread and is fixed or fitted by Adam on the
  EKF's NLL with the per-frame ``D_t`` (as in the linear EKS). Inside that search the NLL comes
  from `kalman.extended_kalman_nll`, the same first-order EKF in information form with the
  closed-form camera Jacobian (`projection_jacobian`): it equals dynamax's value to 1e-9 (tested)
  at a sixth of the cost, which matters over a hundred-odd Adam steps. Reported s is in world
  units² per frame.
* A missing entry gets an emission that ignores the state (``h`` returns a constant there, with
  unit variance), which is exact: it contributes no information and a known constant to the
  log-likelihood, removed from the reported NLL.
* Posterior predictive of view v: mean ``f_v(p^s_t)``, variance ``diag(J_v P^s_t J_v^T) + D_t^v``
  with that view's own ensemble variance (the published EKS adds camera 0's to every view); a
  missing entry uses that entry's largest ensemble variance over the sequence (the keypoint's
  largest in any view if the view never saw it).
* Variance inflation uses the projection linearized at the triangulated point (`inflation`).
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from methods.geometry import CameraRig, RigArrays, project_points, triangulate_pairwise
from methods.postprocess.ensemble import ensemble_stats
from methods.postprocess.inflation import inflate_variances
from methods.postprocess.kalman import extended_kalman_nll
from methods.postprocess.projection_jacobian import projection_jacobian
from methods.postprocess.linear_eks import UNOBSERVED_VAR, observations, padded_length, predictive_fill, stack_views, unstack_views
from methods.postprocess.smoothing import AdamConfig, fit_log_s
from methods.postprocess.types import EnsembleStats, Observations, PostprocessResult

__all__ = ["NonlinearModel", "fit_nonlinear_model", "eks_nonlinear", "linearize_projection"]

LOG_2PI = 1.8378770664093453


class NonlinearModel(NamedTuple):
    """Random-walk 3D model of one keypoint in scaled coordinates ``p = center + scale * z``."""

    m0: Float[Array, " 3"]
    P0: Float[Array, "3 3"]
    E: Float[Array, "3 3"]
    center: Float[Array, " 3"]
    scale: Float[Array, ""]


def fit_nonlinear_model(points: Float[np.ndarray, "time 3"], fallback_center: np.ndarray) -> NonlinearModel:
    """Initial state, dynamics shape and latent scaling from a triangulated trajectory (NaN = untriangulated)."""
    ok = np.all(np.isfinite(points), axis=1)
    if ok.sum() == 0:
        return NonlinearModel(np.zeros(3), np.eye(3) * 1e2, np.eye(3), np.asarray(fallback_center, float), 1.0)
    center = np.median(points[ok], axis=0)
    steps = (points[1:] - points[:-1])[ok[1:] & ok[:-1]]
    spread = np.cov(points[ok].T).reshape(3, 3) if ok.sum() > 3 else np.eye(3) * 0.0
    motion = steps.T @ steps / len(steps) if len(steps) >= 4 else spread * 0.01
    step2 = np.trace(motion) / 3.0
    if not step2 > 0:
        step2 = max(np.trace(spread) / 3.0 * 1e-2, 1e-12)
    scale = float(np.sqrt(step2))
    E = motion / step2 + 1e-6 * np.eye(3)
    P0 = spread / step2 + (np.trace(spread) / step2 / 3 * 1e-3 + 1.0) * np.eye(3)
    m0 = (points[np.argmax(ok)] - center) / scale
    return NonlinearModel(m0, P0, E, center, scale)


def _dynamax():
    """Import dynamax's nonlinear module lazily (it pulls in TFP, ~1 s) without its side effect:
    ``import dynamax`` sets ``jax_default_matmul_precision`` globally, which would change the key of
    every compiled function mid-run (and so recompile them all). The previous value is restored;
    it does not matter for these float64 computations."""
    previous = jax.config.jax_default_matmul_precision
    import dynamax.nonlinear_gaussian_ssm as nlgssm

    jax.config.update("jax_default_matmul_precision", previous)
    return nlgssm


def _project_scaled(cams: RigArrays, model: NonlinearModel, z: Array) -> Array:
    """``h(z)``: all views' pixels ``(2V,)`` of the point ``center + scale * z``."""
    return project_points(model.center + model.scale * z, cams).reshape(-1)


def _jacobian_scaled(cams: RigArrays, model: NonlinearModel, z: Array) -> Array:
    """``dh/dz``: ``(2V, 3)``."""
    return (projection_jacobian(model.center + model.scale * z, cams) * model.scale).reshape(-1, 3)


def _ekf_params(cams: RigArrays, model: NonlinearModel, obs: Observations, s: Array):
    """dynamax parameters; the inputs carry the mask and the constant emitted for missing entries."""
    ParamsNLGSSM = _dynamax().ParamsNLGSSM

    n = obs.y.shape[-1]

    def emission(z, u):
        return jnp.where(u[:n] > 0.5, _project_scaled(cams, model, z), u[n:])

    R = jax.vmap(jnp.diag)(jnp.where(obs.mask, obs.r, 1.0))
    params = ParamsNLGSSM(
        initial_mean=model.m0,
        initial_covariance=model.P0,
        dynamics_function=lambda z, u: z,
        dynamics_covariance=s * model.E,
        emission_function=emission,
        emission_covariance=R,
    )
    inputs = jnp.concatenate([obs.mask.astype(obs.y.dtype), jnp.where(obs.mask, 0.0, obs.y)], axis=-1)
    return params, inputs


def _ekf_nll(cams, model, obs, s):
    """``-log p(y)`` of dynamax's extended Kalman filter (missing entries' constants removed)."""
    extended_kalman_filter = _dynamax().extended_kalman_filter
    params, inputs = _ekf_params(cams, model, obs, s)
    post = extended_kalman_filter(params, obs.y, inputs=inputs, output_fields=[])
    n_missing = jnp.sum(~obs.mask)
    return -post.marginal_loglik - 0.5 * LOG_2PI * n_missing


def _fast_ekf_nll(cams, model, obs, s):
    """The same NLL as `_ekf_nll`, by the information-form EKF of `kalman.extended_kalman_nll`."""
    return extended_kalman_nll(
        model.m0, model.P0, s * model.E, partial(_project_scaled, cams, model), obs, partial(_jacobian_scaled, cams, model)
    )


@partial(jax.jit, static_argnames=("config",))
def _fit_s(cams, model, obs, log_s0, config: AdamConfig):
    def one(m, o, ls):
        res = fit_log_s(lambda v: _fast_ekf_nll(cams, m, o, jnp.exp(v)), ls, config)
        return res.log_s, res.n_iter

    return jax.vmap(one)(model, obs, log_s0)


@jax.jit
def _smooth(cams, model, obs, log_s):
    nlgssm = _dynamax()
    extended_kalman_filter, extended_kalman_smoother = nlgssm.extended_kalman_filter, nlgssm.extended_kalman_smoother

    def one(m, o, ls):
        params, inputs = _ekf_params(cams, m, o, jnp.exp(ls))
        filt = extended_kalman_filter(
            params, o.y, inputs=inputs, output_fields=["filtered_means", "filtered_covariances"]
        )
        post = extended_kalman_smoother(params, o.y, filtered_posterior=filt, inputs=inputs)
        nll = -post.marginal_loglik - 0.5 * LOG_2PI * jnp.sum(~o.mask)
        proj = jax.vmap(lambda z: _project_scaled(cams, m, z))(post.smoothed_means)
        jac = jax.vmap(partial(_jacobian_scaled, cams, m))(post.smoothed_means)
        var = jnp.einsum("tni,tij,tnj->tn", jac, post.smoothed_covariances, jac)
        points = m.center + m.scale * post.smoothed_means
        points_var = m.scale**2 * jnp.diagonal(post.smoothed_covariances, axis1=-2, axis2=-1)
        return nll, proj, var, points, points_var

    return jax.vmap(one)(model, obs, log_s)


@jax.jit
def linearize_projection(cams: RigArrays, points: Float[Array, "*B 3"]):
    """Projection ``f(p)`` and its Jacobian at each point: ``W = df/dp (*B, V, 2, 3)``, ``mu = f(p) - W p``."""
    flat = points.reshape(-1, 3)
    jac = projection_jacobian(flat, cams)  # (N, V, 2, 3)
    uv = project_points(flat, cams)
    mu = uv - jnp.einsum("nvci,ni->nvc", jac, flat)
    V = uv.shape[-2]
    return jac.reshape(*points.shape[:-1], V, 2, 3), mu.reshape(*points.shape[:-1], V, 2)


def eks_nonlinear(
    preds: Float[np.ndarray, "members time views keypoints 2"],
    likelihood: Float[np.ndarray, "members time views keypoints"] | None,
    rig: CameraRig,
    *,
    smooth_param: float | np.ndarray | None = None,
    inflate: bool = False,
    threshold: float = 5.0,
    max_doublings: int = 20,
    adam: AdamConfig = AdamConfig(),
    s_fit_frames: int | None = 10000,
    stats: EnsembleStats | None = None,
) -> PostprocessResult:
    """Run the nonlinear mvEKS on an ensemble from a calibrated rig.

    Args:
        preds: ``(M, T, V, K, 2)`` ensemble predictions (px), NaN where missing.
        likelihood: ``(M, T, V, K)`` or None.
        rig: the cameras, in the views' order.
        smooth_param: None for Adam per keypoint, else a fixed s (world units² per frame), scalar or ``(K,)``.
        inflate: apply variance inflation with the projection linearized at the triangulated point.
        threshold, max_doublings: inflation settings.
        adam: `AdamConfig` of the automatic smoothing.
        s_fit_frames: s is fitted on the first this-many frames (None: all); smoothing uses all.
        stats: precomputed `ensemble_stats`.

    Returns:
        `PostprocessResult` with ``points3d`` (world units) and ``latent`` equal to it.
    """
    stats = stats if stats is not None else ensemble_stats(preds, likelihood)
    T, V, K, _ = stats.median.shape
    if len(rig) != V:
        raise ValueError(f"nonlinear EKS: the rig has {len(rig)} cameras for {V} views ({rig.names})")
    cams_np = RigArrays.from_rig(rig)
    cams = RigArrays(*(jnp.asarray(a, dtype=jnp.float64) for a in cams_np))
    tri = triangulate_pairwise(np.swapaxes(stats.median, 1, 2), cams_np)  # (T, K, V, 2) -> (T, K, 3)
    finite = np.isfinite(tri).all(-1)
    fallback = np.median(tri[finite], axis=0) if finite.any() else np.zeros(3)
    models = [fit_nonlinear_model(tri[:, k], fallback) for k in range(K)]
    model = NonlinearModel(*(jnp.asarray(np.stack(f), dtype=jnp.float64) for f in zip(*models)))
    scale2 = np.asarray(model.scale) ** 2

    used_var = stats.var
    n_doublings = np.zeros((T, V, K))
    if inflate:
        W, mu = linearize_projection(cams, jnp.asarray(np.where(finite[..., None], tri, 0.0)))
        W = np.where(finite[..., None, None, None], np.asarray(W), np.nan)
        mu = np.where(finite[..., None, None], np.asarray(mu), np.nan)
        infl = inflate_variances(stats.median, stats.var, W, mu, threshold=threshold, max_doublings=max_doublings)
        used_var, n_doublings = infl.var, infl.n_doublings
    x, r = stack_views(stats.median), stack_views(used_var)

    if smooth_param is None:
        n_fit = T if s_fit_frames is None else min(T, int(s_fit_frames))
        obs_fit = observations(x[:, :n_fit], r[:, :n_fit], padded_length(n_fit))
        log_s, _ = _fit_s(cams, model, obs_fit, jnp.zeros(K), config=adam)
    else:
        s = np.broadcast_to(np.asarray(smooth_param, dtype=np.float64), (K,))
        if not np.all(np.isfinite(s) & (s > 0)):
            raise ValueError(f"smooth_param must be positive and finite, got {smooth_param}")
        log_s = jnp.asarray(np.log(s / scale2))
    obs = observations(x, r, padded_length(T))
    nll, proj, var, points, points_var = (np.asarray(o)[:, :T] if o.ndim > 1 else np.asarray(o)
                                          for o in _smooth(cams, model, obs, log_s))
    # a view that never saw a keypoint still has a located prediction (from the 3D point): give it
    # the keypoint's largest ensemble variance in any view rather than the "unobserved" flag value
    any_view = np.max(np.where(np.isfinite(r), r, -np.inf), axis=(1, 2), keepdims=True)
    pred_var = var + predictive_fill(r, np.where(np.isfinite(any_view), any_view, UNOBSERVED_VAR))
    observed = np.all(np.isfinite(stats.median), axis=-1)
    frac = (n_doublings > 0).sum(axis=(0, 1)) / np.maximum(observed.sum(axis=(0, 1)), 1)
    points3d = np.transpose(points, (1, 0, 2))
    return PostprocessResult(
        mean=unstack_views(proj),
        var=unstack_views(pred_var),
        ens_median=stats.median,
        ens_var=stats.var,
        inflated_fraction=frac,
        s=np.exp(np.asarray(log_s)) * scale2,
        nll=nll,
        latent=points3d,
        latent_var=np.transpose(points_var, (1, 0, 2)),
        points3d=points3d,
    )
