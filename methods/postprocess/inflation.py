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

import numpy as np
from jaxtyping import Float

from methods.postprocess import small_linalg as sl
from methods.postprocess.types import InflationResult

__all__ = ["inflate_variances", "mahalanobis_per_view"]

# NumPy, not JAX: the loop runs a handful of rounds of batched 2 x 2 / d x d algebra once per command,
# where XLA's compile of the while loop (0.55 s cold) cost more than the whole computation (issue 15).


def mahalanobis_per_view(
    x: Float[np.ndarray, "time keypoints views 2"],
    D: Float[np.ndarray, "time keypoints views 2"],
    valid: np.ndarray,
    W: Float[np.ndarray, "time keypoints views 2 latent"],
    mu: Float[np.ndarray, "time keypoints views 2"],
) -> tuple[Float[np.ndarray, "time keypoints views"], np.ndarray]:
    """Squared Mahalanobis distance of each view against its prediction from the other views.

    Args:
        x: observations (any finite value where not ``valid``).
        D: diagonal observation variances (positive where ``valid``).
        valid: ``(T, K, V)`` bool, view observed.
        W, mu: per-view linear(ized) observation model.

    Returns:
        ``(d2, ok)``: distances ``(T, K, V)`` and whether each could be computed (enough views).
    """
    d2, ok, _, _, _ = _distances(
        *(np.asarray(a, dtype=float) for a in (x, D)),
        np.asarray(valid, bool),
        np.asarray(W, dtype=float),
        np.asarray(mu, dtype=float),
    )
    return d2, ok


def _distances(x, D, valid, W, mu):
    """`mahalanobis_per_view` plus what a view's own doubling needs: whether its prediction came from
    the other views only, its residual ``x - x_hat`` and ``G = W^v B W^v^T``."""
    d, n_views = W.shape[-1], x.shape[-2]
    Wt = np.swapaxes(W, -1, -2)
    prec = np.where(valid[..., None], 1.0 / np.where(valid[..., None], D, 1.0), 0.0)
    resid = np.where(valid[..., None], x - mu, 0.0)
    lam_v = Wt @ (prec[..., None] * W)  # (..., V, d, d): each view's information
    eta_v = (Wt @ (prec * resid)[..., None])[..., 0]
    lam_all, eta_all = lam_v.sum(axis=-3, keepdims=True), eta_v.sum(axis=-2, keepdims=True)
    n_valid = np.sum(valid, axis=-1, keepdims=True)
    others_ok = 2 * (n_valid - valid) >= d
    all_ok = np.broadcast_to(2 * n_valid >= d, valid.shape)
    others = np.array([[u for u in range(n_views) if u != v] for v in range(n_views)]).reshape(n_views, -1)
    # summed over the other views (not all minus own: a confident view would cancel the others' digits)
    lam_o, eta_o = lam_v[..., others, :, :].sum(axis=-3), eta_v[..., others, :].sum(axis=-2)
    lam = np.where(others_ok[..., None, None], lam_o, lam_all)  # the other views, or all of them
    eta = np.where(others_ok[..., None], eta_o, eta_all)
    ridge = 1e-12 * np.trace(lam, axis1=-2, axis2=-1)[..., None, None] / d + 1e-300
    with np.errstate(all="ignore"):  # entries without enough views overflow; they are masked by ``ok``
        inv_chol = sl.tri_inv_lower(sl.cholesky(lam + ridge * np.eye(d)))
        B = np.swapaxes(inv_chol, -1, -2) @ inv_chol  # (L L^T)^{-1} = L^{-T} L^{-1}
        xhat = (W @ (B @ eta[..., None]))[..., 0] + mu
        G = W @ B @ Wt
        r = x - xhat
        ok = valid & (others_ok | all_ok)
        d2 = np.where(ok, _quad2(G, D, r), 0.0)
    return d2, ok, others_ok, r, G


def _quad2(G: np.ndarray, D: np.ndarray, r: np.ndarray) -> np.ndarray:
    """``r^T (G + diag(D))^{-1} r`` for 2 x 2 blocks, elementwise over leading axes."""
    q00, q11, q01 = G[..., 0, 0] + D[..., 0], G[..., 1, 1] + D[..., 1], G[..., 0, 1]
    det = q00 * q11 - q01 * q01
    quad = q11 * r[..., 0] ** 2 - 2.0 * q01 * r[..., 0] * r[..., 1] + q00 * r[..., 1] ** 2
    return quad / np.where(det > 0, det, 1.0)


def _inflate(x, D, valid, W, mu, threshold: float, *, max_doublings: int):
    """Doubling loop over ``(N, V, ...)`` rows (one per frame and keypoint). Each round handles, per row,
    the most inconsistent view still over the threshold: it is doubled until its distance is at or below
    the threshold (closed form when its prediction comes from the other views, whose B does not depend
    on its own variance; one doubling per round when the all-views B is used), then the row's distances
    are recomputed. With two views both are scaled together, which scales every distance by 1/2 per
    doubling. Rows are independent, so a round recomputes only the rows still over the threshold."""
    n_views = x.shape[-2]
    powers = 2.0 ** np.arange(max_doublings + 1, dtype=float)
    D = D.copy()
    n = np.zeros(valid.shape, np.int64)
    d2, ok, others_ok, r, G = _distances(x, D, valid, W, mu)
    d2_first = d2
    rows = np.arange(len(x))  # the rows whose distances d2, ok, ... are
    for _ in range(n_views * max_doublings + 2):
        flag = ok & (d2 > threshold) & (n[rows] < max_doublings)
        live = np.any(flag, axis=-1)
        if not live.any():
            break
        rows, flag, d2, others_ok, r, G = rows[live], flag[live], d2[live], others_ok[live], r[live], G[live]
        room = max_doublings - n[rows]
        if n_views == 2:
            worst = np.max(np.where(flag, d2, 0.0), axis=-1, keepdims=True)
            need = np.ceil(np.log2(np.maximum(worst, threshold) / threshold)).astype(n.dtype)
            steps = np.where(valid[rows], np.clip(np.maximum(need, 1), 0, room), 0)
        else:
            worst = np.argmax(np.where(flag, d2, -np.inf), axis=-1)
            pick = np.arange(n_views) == worst[..., None]
            # distance of this view after j more doublings, j = 0..max_doublings (others fixed)
            d2_j = _quad2(G[..., None, :, :], D[rows][..., None, :] * powers[:, None], r[..., None, :])
            below = (d2_j <= threshold) | (np.arange(max_doublings + 1) >= room[..., None])
            need = np.argmax(below, axis=-1).astype(n.dtype)
            steps = np.where(pick, np.where(others_ok, np.maximum(need, 1), 1), 0)
            steps = np.clip(steps, 0, room)
        D[rows] *= (2.0 ** steps.astype(float))[..., None]
        n[rows] += steps
        d2, ok, others_ok, r, G = _distances(x[rows], D[rows], valid[rows], W[rows], mu[rows])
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
    rows = lambda a: np.reshape(a, (T * K, *a.shape[2:]))  # noqa: E731  (frame, keypoint) rows
    Dv, n, d2 = _inflate(
        rows(np.where(valid[..., None], x, 0.0)),
        rows(np.where(valid[..., None], D, 1.0)),
        rows(valid),
        rows(W),
        rows(mu),
        float(threshold),
        max_doublings=int(max_doublings),
    )
    Dv, n, d2 = (np.reshape(a, (T, K, *a.shape[1:])) for a in (Dv, n, d2))
    Dv = np.where(valid[..., None], np.asarray(Dv), D)
    return InflationResult(
        var=np.transpose(Dv, (0, 2, 1, 3)),
        n_doublings=np.transpose(np.asarray(n, dtype=np.float64), (0, 2, 1)),
        mahalanobis=np.transpose(np.asarray(d2), (0, 2, 1)),
    )
