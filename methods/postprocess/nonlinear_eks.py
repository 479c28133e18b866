"""Nonlinear (calibrated) multi-view Ensemble Kalman Smoother (paper Appendix "Nonlinear EKS").

Per keypoint the latent is the 3D world point and each view observes it through its camera model
``f_v`` (Rodrigues rotation, perspective divide, radial + tangential distortion, intrinsics; the
shared `methods.geometry.project_points` in JAX):

    p_t ~ N(p_{t-1}, s E),        x_t^v ~ N(f_v(p_t), D_t^v),

inferred with the first-order extended Kalman filter and the RTS smoother in information form
(`kalman.extended_kalman_smoother`, held to dynamax's `extended_kalman_filter` /
`extended_kalman_smoother` by the tests: importing dynamax and TFP costs 1.2 s, a tenth of a whole
nonlinear command, and the identity dynamics make its smoother the linear RTS). For conditioning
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
* A missing entry contributes no information (it drops out of the information-form update); the
  dynamax reference gives it an emission that ignores the state (a constant, with unit variance),
  which is the same, and removes that constant from the reported NLL.
* Posterior predictive of view v: mean ``f_v(p^s_t)``, variance ``diag(J_v P^s_t J_v^T) + D_t^v``
  with that view's own ensemble variance (the published EKS adds camera 0's to every view); a
  missing entry uses that entry's largest ensemble variance over the sequence (the keypoint's
  largest in any view if the view never saw it).
* Variance inflation uses the projection linearized at the triangulated point (`inflation`).

This module supplies the model (`nonlinear_eks_model`); the shared driver `driver.run_eks` runs the inference.
"""

from __future__ import annotations

from functools import partial
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from methods.geometry import CameraRig, RigArrays, project_points, triangulate_pairwise
from methods.postprocess.checks import check_settings
from methods.postprocess.driver import run_eks
from methods.postprocess.eks import EKSModel, KeypointPosterior
from methods.postprocess.ensemble import ensemble_stats
from methods.postprocess.kalman import LOG_2PI, extended_kalman_nll, extended_kalman_smoother
from methods.postprocess.projection_jacobian import projection_jacobian
from methods.postprocess.smoothing import AdamConfig
from methods.postprocess.types import EnsembleStats, Observations, PostprocessResult

__all__ = ["NonlinearModel", "fit_nonlinear_model", "nonlinear_eks_model", "eks_nonlinear", "linearize_projection"]


class NonlinearModel(NamedTuple):
    """Random-walk 3D model of one keypoint in scaled coordinates ``p = center + scale * z``.

    Attributes:
        m0, P0: ``z_0 ~ N(m0, P0)``, the first triangulated point and the trajectory's spread (scaled).
        E: dynamics shape, ``z_t ~ N(z_{t-1}, s E)`` with unit mean diagonal.
        center: ``(3,)`` world point the latent is centred on (median triangulated point).
        scale: world units per latent unit (RMS triangulated step), so s in world units² is ``scale² s``.
    """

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
    # lazy: dynamax and TFP are the tests' reference only; `bench smooth` never loads them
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
        model.m0,
        model.P0,
        s * model.E,
        partial(_project_scaled, cams, model),
        obs,
        partial(_jacobian_scaled, cams, model),
    )


def _smooth(cams: RigArrays, model: NonlinearModel, obs: Observations, s: Array) -> KeypointPosterior:
    """The extended Kalman smoother on one keypoint (`kalman.extended_kalman_smoother`, equal to
    dynamax's, `_dynamax_smooth`); the projection and its Jacobian at the smoothed point give the
    predictive mean and ``diag(J P^s_t J^T)``; the latent is in world units."""
    post = extended_kalman_smoother(
        model.m0,
        model.P0,
        s * model.E,
        partial(_project_scaled, cams, model),
        obs,
        partial(_jacobian_scaled, cams, model),
    )
    return _posterior(cams, model, post.nll, post.smoothed_means, post.smoothed_covs)


def _posterior(cams, model, nll, means, covs) -> KeypointPosterior:
    proj = jax.vmap(lambda z: _project_scaled(cams, model, z))(means)
    jac = jax.vmap(partial(_jacobian_scaled, cams, model))(means)
    var = jnp.einsum("tni,tij,tnj->tn", jac, covs, jac)
    points = model.center + model.scale * means
    points_var = model.scale**2 * jnp.diagonal(covs, axis1=-2, axis2=-1)
    return KeypointPosterior(nll, proj, var, points, points_var)


def _dynamax_smooth(cams: RigArrays, model: NonlinearModel, obs: Observations, s: Array) -> KeypointPosterior:
    """`_smooth` by dynamax's extended Kalman filter and smoother: the reference the tests hold it to."""
    nlgssm = _dynamax()
    params, inputs = _ekf_params(cams, model, obs, s)
    filt = nlgssm.extended_kalman_filter(
        params, obs.y, inputs=inputs, output_fields=["filtered_means", "filtered_covariances"]
    )
    post = nlgssm.extended_kalman_smoother(params, obs.y, filtered_posterior=filt, inputs=inputs)
    nll = -post.marginal_loglik - 0.5 * LOG_2PI * jnp.sum(~obs.mask)
    return _posterior(cams, model, nll, post.smoothed_means, post.smoothed_covariances)


@jax.jit
def linearize_projection(cams: RigArrays, points: Float[Array, "*B 3"]):
    """Projection ``f(p)`` and its Jacobian at each point: ``W = df/dp (*B, V, 2, 3)``, ``mu = f(p) - W p``."""
    flat = points.reshape(-1, 3)
    jac = projection_jacobian(flat, cams)  # (N, V, 2, 3)
    uv = project_points(flat, cams)
    mu = uv - jnp.einsum("nvci,ni->nvc", jac, flat)
    V = uv.shape[-2]
    return jac.reshape(*points.shape[:-1], V, 2, 3), mu.reshape(*points.shape[:-1], V, 2)


def nonlinear_eks_model(stats: EnsembleStats, rig: CameraRig) -> EKSModel:
    """The nonlinear EKS as an `EKSModel`: the median triangulated, `fit_nonlinear_model` per keypoint.

    Raises:
        ValueError: the rig's camera count is not the views'.
    """
    _, V, K, _ = stats.median.shape
    if len(rig) != V:
        raise ValueError(f"nonlinear EKS: the rig has {len(rig)} cameras for {V} views ({rig.names})")
    cams_np = RigArrays.from_rig(rig)
    cams = RigArrays(*(jax.device_put(np.asarray(a, dtype=np.float64)) for a in cams_np))
    tri = triangulate_pairwise(np.swapaxes(stats.median, 1, 2), cams_np)  # (T, K, V, 2) -> (T, K, 3)
    finite = np.isfinite(tri).all(-1)
    fallback = np.median(tri[finite], axis=0) if finite.any() else np.zeros(3)
    models = [fit_nonlinear_model(tri[:, k], fallback) for k in range(K)]
    model = NonlinearModel(*(jax.device_put(np.stack(f).astype(np.float64)) for f in zip(*models)))

    def linearized():  # the projection linearized at each frame's triangulated point
        W, mu = linearize_projection(cams, jax.device_put(np.where(finite[..., None], tri, 0.0)))
        W = np.where(finite[..., None, None, None], np.asarray(W), np.nan)
        return W, np.where(finite[..., None, None], np.asarray(mu), np.nan)

    return EKSModel(
        params=model,
        shared=cams,
        nll=_fast_ekf_nll,
        smooth=_smooth,
        s0=np.ones(K),
        s_unit=np.asarray(model.scale) ** 2,
        linearized=linearized,
        places_unseen=True,
    )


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
    s_rule: str = "cv_min",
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
        s_rule: how s is chosen when ``smooth_param`` is None (`s_rules`): ``"cv_min"`` (the
            smaller of the leave-one-member-out and held-out-frames choices, the default),
            ``"paper"`` (Adam on the NLL with per-frame ``D_t``), ``"constant_r"``, ``"heldout"``
            or ``"lomo"``.
        stats: precomputed `ensemble_stats`.

    Returns:
        `PostprocessResult` with ``points3d`` (world units) and ``latent`` equal to it.

    Raises:
        PostprocessSettingError: a setting of the wrong type or out of range (`checks.check_settings`),
            before any fitting.
    """
    stats = stats if stats is not None else ensemble_stats(preds, likelihood)
    _, V, K, _ = stats.median.shape
    driver = dict(smooth_param=smooth_param, inflate=inflate, threshold=threshold, max_doublings=max_doublings)
    driver |= dict(adam=adam, s_fit_frames=s_fit_frames, s_rule=s_rule)
    check_settings(driver, n_views=V, n_keypoints=K)
    model = nonlinear_eks_model(stats, rig)
    result = run_eks(stats, model, **driver, members=None if preds is None else (preds, likelihood))
    return result._replace(points3d=result.latent)
