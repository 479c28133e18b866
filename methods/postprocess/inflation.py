"""Variance inflation for cross-view inconsistent, overconfident predictions (paper "Inflating observed
variances" and Appendix "Variance inflation").

For one keypoint at one frame, the views follow the linear latent model ``x^v ~ N(W^v z + mu^v, D^v)``
(the PCA model of the linear EKS, or the camera projection linearized at the triangulated point for
the nonlinear EKS). For each view v, the **other** views with an uninformative prior on z give

    B_o = (sum_{u != v} W^u^T (D^u)^{-1} W^u)^{-1},   z_o = B_o sum_{u != v} W^u^T (D^u)^{-1} (x^u - mu^u),
    x_hat^v = W^v z_o + mu^v,   Q^v = D^v + W^v B_o W^v^T,
    d^v = (x^v - x_hat^v)^T (Q^v)^{-1} (x^v - x_hat^v)

(the Appendix's quadratic form; the threshold, 5 by default, applies to it). Where the other views
cannot determine the latent (``2 * (#other observed views) < d``, e.g. two views with d = 3), the
Appendix's all-views ``B = (W^T D^{-1} W)^{-1}`` and its posterior mean are used instead, the view
itself included. A tiny ridge (1e-12 of the mean diagonal) stands in for the flat prior's limit.

While a distance exceeds the threshold the view's ensemble variance is **doubled** and the
distance recomputed, at most ``max_doublings`` times per entry, so the loop always ends. The
observations of a (frame, keypoint) are handled in order of decreasing distance: the most
inconsistent view is doubled until it is consistent, then every distance is recomputed (inflating
an outlying view changes what the others predict, so innocent views it dragged over the threshold
are not inflated with it), and so on. With exactly two views the two cannot be told apart and both
are doubled together.
The published EKS package instead predicts a view from all views including itself, multiplies by
10 and has no cap; this suite follows the paper.
"""

from __future__ import annotations

from functools import partial

import jax
import jax.numpy as jnp
import numpy as np
from jax import lax
from jaxtyping import Array, Float

from methods.postprocess import small_linalg as sl
from methods.postprocess.types import InflationResult

__all__ = ["inflate_variances", "mahalanobis_per_view"]


def mahalanobis_per_view(
    x: Float[Array, "time keypoints views 2"],
    D: Float[Array, "time keypoints views 2"],
    valid: Array,
    W: Float[Array, "time keypoints views 2 latent"],
    mu: Float[Array, "time keypoints views 2"],
) -> tuple[Float[Array, "time keypoints views"], Array]:
    """Squared Mahalanobis distance of each view against its prediction from the other views.

    Args:
        x: observations (any finite value where not ``valid``).
        D: diagonal observation variances (positive where ``valid``).
        valid: ``(T, K, V)`` bool, view observed.
        W, mu: per-view linear(ized) observation model.

    Returns:
        ``(d2, ok)``: distances ``(T, K, V)`` and whether each could be computed (enough views).
    """
    d2, ok, _, _, _ = _distances(x, D, valid, W, mu)
    return d2, ok


def _distances(x, D, valid, W, mu):
    """`mahalanobis_per_view` plus what a view's own doubling needs: whether its prediction came from
    the other views only, its residual ``x - x_hat`` and ``G = W^v B W^v^T``."""
    d = W.shape[-1]
    n_views = x.shape[-2]
    prec = jnp.where(valid[..., None], 1.0 / jnp.where(valid[..., None], D, 1.0), 0.0)
    resid = jnp.where(valid[..., None], x - mu, 0.0)
    lam_v = jnp.einsum("...vci,...vc,...vcj->...vij", W, prec, W)
    eta_v = jnp.einsum("...vci,...vc->...vi", W, prec * resid)
    others = 1.0 - jnp.eye(n_views, dtype=x.dtype)
    lam_o = jnp.einsum("vu,...uij->...vij", others, lam_v)
    eta_o = jnp.einsum("vu,...ui->...vi", others, eta_v)
    n_valid = jnp.sum(valid, axis=-1, keepdims=True)
    others_ok = 2 * (n_valid - valid) >= d
    all_ok = jnp.broadcast_to(2 * n_valid >= d, valid.shape)
    lam_all = jnp.broadcast_to(jnp.sum(lam_v, axis=-3, keepdims=True), lam_v.shape)
    eta_all = jnp.broadcast_to(jnp.sum(eta_v, axis=-2, keepdims=True), eta_v.shape)
    lam = jnp.where(others_ok[..., None, None], lam_o, lam_all)
    eta = jnp.where(others_ok[..., None], eta_o, eta_all)
    eye = jnp.eye(d, dtype=x.dtype)
    ridge = 1e-12 * jnp.trace(lam, axis1=-2, axis2=-1)[..., None, None] / d + 1e-300
    inv_chol = sl.tri_inv_lower(sl.cholesky(lam + ridge * eye))
    B = jnp.einsum("...ki,...kj->...ij", inv_chol, inv_chol)  # (L L^T)^{-1} = L^{-T} L^{-1}
    z = jnp.einsum("...ij,...j->...i", B, eta)
    xhat = jnp.einsum("...ci,...i->...c", W, z) + mu
    G = jnp.einsum("...ci,...ij,...ej->...ce", W, B, W)
    r = x - xhat
    ok = valid & (others_ok | all_ok)
    d2 = jnp.where(ok, _quad2(G, D, r), 0.0)
    return d2, ok, others_ok, r, G


def _quad2(G: Array, D: Array, r: Array) -> Array:
    """``r^T (G + diag(D))^{-1} r`` for 2 x 2 blocks, elementwise over leading axes."""
    q00, q11, q01 = G[..., 0, 0] + D[..., 0], G[..., 1, 1] + D[..., 1], G[..., 0, 1]
    det = q00 * q11 - q01 * q01
    quad = q11 * r[..., 0] ** 2 - 2.0 * q01 * r[..., 0] * r[..., 1] + q00 * r[..., 1] ** 2
    return quad / jnp.where(det > 0, det, 1.0)


@partial(jax.jit, static_argnames=("max_doublings",))
def _inflate(x, D, valid, W, mu, threshold, max_doublings: int):
    """Doubling loop. Each round handles, per (frame, keypoint), the most inconsistent view still
    over the threshold: it is doubled until its distance is at or below the threshold (closed form
    when its prediction comes from the other views, whose B does not depend on its own variance;
    one doubling per round when the all-views B is used), then every distance is recomputed.
    With two views both are scaled together, which scales every distance by 1/2 per doubling."""
    n_views = x.shape[-2]
    powers = 2.0 ** jnp.arange(max_doublings + 1, dtype=x.dtype)

    def evaluate(D, n):
        d2, ok, others_ok, r, G = _distances(x, D, valid, W, mu)
        return d2, ok & (d2 > threshold) & (n < max_doublings), others_ok, r, G

    def cond(state):
        _, _, _, done, rounds = state
        return ~done & (rounds < n_views * max_doublings + 2)

    def body(state):
        # evaluate, then double; a round that finds nothing over the threshold ends the loop
        D, n, d2_first, _, rounds = state
        d2, flag, others_ok, r, G = evaluate(D, n)
        d2_first = jnp.where(rounds == 0, d2, d2_first)
        room = max_doublings - n
        any_flag = jnp.any(flag, axis=-1, keepdims=True)
        if n_views == 2:
            worst = jnp.max(jnp.where(flag, d2, 0.0), axis=-1, keepdims=True)
            need = jnp.ceil(jnp.log2(jnp.maximum(worst, threshold) / threshold)).astype(n.dtype)
            steps = jnp.where(any_flag & valid, jnp.clip(jnp.maximum(need, 1), 0, room), 0)
        else:
            worst = jnp.argmax(jnp.where(flag, d2, -jnp.inf), axis=-1)
            pick = (jnp.arange(n_views) == worst[..., None]) & any_flag
            # distance of this view after j more doublings, j = 0..max_doublings (others fixed)
            d2_j = _quad2(G[..., None, :, :], D[..., None, :] * powers[:, None], r[..., None, :])
            below = (d2_j <= threshold) | (jnp.arange(max_doublings + 1) >= room[..., None])
            need = jnp.argmax(below, axis=-1).astype(n.dtype)
            steps = jnp.where(pick, jnp.where(others_ok, jnp.maximum(need, 1), 1), 0)
            steps = jnp.clip(steps, 0, room)
        D = D * (2.0 ** steps.astype(D.dtype))[..., None]
        return D, n + steps, d2_first, ~jnp.any(flag), rounds + 1

    n0 = jnp.zeros(valid.shape, jnp.int32)
    init = (D, n0, jnp.zeros(valid.shape, D.dtype), jnp.zeros((), bool), jnp.zeros((), jnp.int32))
    D, n, d2_first, _, _ = lax.while_loop(cond, body, init)
    return D, n, d2_first


def inflate_variances(
    median: Float[np.ndarray, "time views keypoints 2"],
    var: Float[np.ndarray, "time views keypoints 2"],
    W: Float[np.ndarray, "time_or_1 keypoints views 2 latent"],
    mu: Float[np.ndarray, "time_or_1 keypoints views 2"],
    threshold: float = 5.0,
    max_doublings: int = 20,
) -> InflationResult:
    """Double ensemble variances of entries inconsistent with the other views (module docstring).

    Args:
        median: ``(T, V, K, 2)`` ensemble medians (NaN where missing).
        var: ``(T, V, K, 2)`` ensemble variances.
        W: ``(T or 1, K, V, 2, d)`` per-view loading (PCA rows, or projection Jacobians).
        mu: ``(T or 1, K, V, 2)`` per-view offsets.
        threshold: squared Mahalanobis threshold (5).
        max_doublings: cap on doublings per entry (20).

    Returns:
        `InflationResult` in the ``(T, V, K, ...)`` layout.
    """
    if max_doublings < 0:
        raise ValueError(f"max_doublings must be >= 0, got {max_doublings}")
    T, V, K, _ = median.shape
    x = np.transpose(median, (0, 2, 1, 3))
    D = np.transpose(var, (0, 2, 1, 3))
    valid = np.all(np.isfinite(x), axis=-1) & np.all(np.isfinite(D) & (D > 0), axis=-1)
    W = np.asarray(W, dtype=np.float64)
    mu = np.asarray(mu, dtype=np.float64)
    row_ok = np.all(np.isfinite(W), axis=(-2, -1)) & np.all(np.isfinite(mu), axis=-1)  # linearization exists
    valid = valid & np.broadcast_to(row_ok, valid.shape)
    W = np.broadcast_to(np.where(np.isfinite(W), W, 0.0), (T, K, V, 2, W.shape[-1]))
    mu = np.broadcast_to(np.where(np.isfinite(mu), mu, 0.0), (T, K, V, 2))
    Dv, n, d2 = _inflate(
        jnp.asarray(np.where(valid[..., None], x, 0.0)),
        jnp.asarray(np.where(valid[..., None], D, 1.0)),
        jnp.asarray(valid),
        jnp.asarray(W),
        jnp.asarray(mu),
        float(threshold),
        max_doublings=int(max_doublings),
    )
    Dv = np.where(valid[..., None], np.asarray(Dv), D)
    return InflationResult(
        var=np.transpose(Dv, (0, 2, 1, 3)),
        n_doublings=np.transpose(np.asarray(n, dtype=np.float64), (0, 2, 1)),
        mahalanobis=np.transpose(np.asarray(d2), (0, 2, 1)),
    )
