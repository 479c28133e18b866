"""One driver for the multi-view Ensemble Kalman Smoothers (linear and nonlinear EKS).

A smoother is a model of one keypoint, a random-walk latent observed in every view,

    z_t ~ N(z_{t-1}, s E),        x_t ~ N(h(z_t), D_t),

``D_t`` the diagonal (possibly inflated) ensemble variance of frame t and ``h`` the linear PCA map
(`linear_eks`) or the cameras' projection (`nonlinear_eks`). As in dynamax's ``ssm.py``, the model
supplies its pieces (an `EKSModel`: parameters stacked over keypoints, its filter's NLL, its
smoother, its linearization for the inflation) and this driver runs the same inference for both:

1. optionally inflate ``D_t`` where a view disagrees with the others (`inflation`), testing it
   against the model's per-view linear(ized) observation model;
2. choose s per keypoint over the first ``s_fit_frames`` frames by a rule of `s_rules` (``cv_min``,
   the default: the smaller of the leave-one-member-out and held-out-frames choices; ``paper``:
   Adam on the filter's NLL), or take it fixed;
3. smooth every keypoint at its s over all frames (keypoints vmapped in calls of one row count, the s
   search's, so both share one compile; frames padded to a coarse grid of lengths so nearby lengths
   share a compile too);
4. assemble the `PostprocessResult`: posterior predictive mean ``h(m^s_t)`` and variance
   ``diag(H P^s_t H^T) + D_t`` (plus the model's ``model_error``, if it has one) per view, latents, s,
   NLL and the inflated fraction. An entry with no ensemble prediction takes its largest ``D`` over the
   sequence; a coordinate never predicted
   takes `UNOBSERVED_VAR`, or, when the latent still places it (a 3D point projects into every
   camera), the keypoint's largest ``D`` in any view.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import partial
from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

from methods.postprocess.inflation import inflate_variances
from methods.postprocess.smoothing import AdamConfig, fit_log_s
from methods.postprocess.types import EnsembleStats, Observations

__all__ = [
    "UNOBSERVED_VAR",
    "EKSModel",
    "KeypointPosterior",
    "smoother_inputs",
    "fit_smoothing",
    "smooth_all",
    "smooth_rows",
    "rows_per_call",
    "ROWS_PER_CALL",
    "stack_views",
    "unstack_views",
    "padded_length",
    "observations",
    "predictive_fill",
    "fixed_log_s",
]

UNOBSERVED_VAR = 1e6  # px², variance reported for a coordinate the ensemble never predicted


class KeypointPosterior(NamedTuple):
    """What a model's ``smooth`` returns for one keypoint (``T`` padded frames).

    Attributes:
        nll: ``()`` the filter's negative log-likelihood at s.
        mean: ``(T, 2V)`` posterior predictive mean ``h(m^s_t)``, stacked views.
        var: ``(T, 2V)`` latent part ``diag(H P^s_t H^T)`` of the predictive variance.
        latent: ``(T, d)`` smoothed latent means (in the units reported).
        latent_var: ``(T, d)`` their marginal variances.
    """

    nll: Float[Array, ""]
    mean: Float[Array, "time obs"]
    var: Float[Array, "time obs"]
    latent: Float[Array, "time latent"]
    latent_var: Float[Array, "time latent"]


class EKSModel(NamedTuple):
    """One smoother's pieces, as `driver.run_eks` uses them.

    Attributes:
        params: per-keypoint parameters, a pytree whose leaves have the leading axis K.
        shared: a pytree every keypoint uses (the cameras), or None.
        nll: ``nll(shared, params_k, obs_k, s) -> ()``, the filter's NLL of one keypoint at s. A
            module-level function: `fit_smoothing` compiles once per function object.
        smooth: ``smooth(shared, params_k, obs_k, s) -> KeypointPosterior`` (module-level too).
        s0: ``(K,)`` Adam's starting s, in the model's units.
        s_unit: ``(K,)`` the reported s per model-unit s (ones when the model works in reported units).
        linearized: ``() -> (W, mu)``, ``W (T or 1, K, V, 2, d)`` and ``mu (T or 1, K, V, 2)``: the
            per-view linear(ized) observation model the inflation tests views against; called only
            when inflating.
        places_unseen: the latent places a view that never saw the keypoint (see module docstring).
        model_error: ``model_error(x, r) -> (K, T, 2V)``, a variance the model's own approximation adds to
            the posterior predictive (the linear model's misfit), from the observations the smoother saw;
            None: nothing added.
    """

    params: Any
    shared: Any
    nll: Callable[..., Array]
    smooth: Callable[..., KeypointPosterior]
    s0: Float[np.ndarray, " keypoints"]
    s_unit: Float[np.ndarray, " keypoints"]
    linearized: Callable[[], tuple[np.ndarray, np.ndarray]]
    places_unseen: bool
    model_error: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None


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


def observations(x: np.ndarray, r: np.ndarray, n_frames: int) -> Observations:
    """`Observations` ``(K, n_frames, 2V)`` from stacked medians/variances, padded with unobserved frames."""
    T = x.shape[1]
    pad = ((0, 0), (0, n_frames - T), (0, 0))
    mask = np.isfinite(x) & np.isfinite(r)
    return Observations(
        y=jax.device_put(np.pad(np.where(mask, x, 0.0), pad)),  # device_put: jnp.asarray compiles per shape
        r=jax.device_put(np.pad(np.where(mask, r, 1.0), pad, constant_values=1.0)),
        mask=jax.device_put(np.pad(mask, pad)),
    )


def predictive_fill(
    var: Float[np.ndarray, "keypoints time obs"], never: float | np.ndarray = UNOBSERVED_VAR
) -> Float[np.ndarray, "keypoints time obs"]:
    """Observation variance for the predictive of missing entries: the entry's largest finite value
    over time, or ``never`` (broadcast to ``(K, 1, 2V)``) for a coordinate never observed."""
    finite = np.isfinite(var)
    worst = np.max(np.where(finite, var, -np.inf), axis=1, keepdims=True)
    worst = np.where(np.isfinite(worst), worst, never)
    return np.where(finite, var, worst)


@partial(jax.jit, static_argnames=("nll", "config"))
def fit_smoothing(
    nll: Callable[..., Array],
    shared: Any,
    params: Any,
    obs: Observations,
    log_s0: Float[Array, " keypoints"],
    config: AdamConfig = AdamConfig(),
):
    """Adam on log s per keypoint, each on its own NLL (vmapped); returns ``(log_s (K,), n_iter (K,))``.

    Args:
        nll: the model's ``nll(shared, params_k, obs_k, s)`` (`EKSModel`).
        shared: what every keypoint shares.
        params: parameters stacked over keypoints (leading axis K).
        obs: `Observations` ``(K, T, 2V)``.
        log_s0: ``(K,)`` starting points.
        config: `AdamConfig`.
    """

    def one(p, o, ls):
        res = fit_log_s(lambda v: nll(shared, p, o, jnp.exp(v)), ls, config)
        return res.log_s, res.n_iter

    return jax.vmap(one)(params, obs, log_s0)


@partial(jax.jit, static_argnames=("smooth",))
def smooth_all(
    smooth: Callable[..., KeypointPosterior],
    shared: Any,
    params: Any,
    obs: Observations,
    log_s: Float[Array, " keypoints"],
) -> KeypointPosterior:
    """The model's ``smooth`` for every keypoint at ``s = exp(log_s)`` (vmapped; leaves gain axis K)."""
    return jax.vmap(lambda p, o, ls: smooth(shared, p, o, jnp.exp(ls)))(params, obs, log_s)


ROWS_PER_CALL = 128  # the smoother's per-row cost is flat up to 128 rows and 2.5x at 256 (2-core CPU)


def rows_per_call(n_rows: int) -> int:
    """Rows of each `smooth_rows` call for ``n_rows`` rows: equal calls of at most `ROWS_PER_CALL`."""
    n_calls = -(-n_rows // ROWS_PER_CALL)
    return -(-n_rows // n_calls)


def smooth_rows(
    model: EKSModel, params: Any, obs: Observations, log_s: Float[np.ndarray, " rows"], per_call: int
) -> KeypointPosterior:
    """`smooth_all` of any number of rows (keypoints, folds x keypoints, ...) in calls of ``per_call`` rows.

    One shape per call whatever the row count, so the s search and the final smoothing share one XLA
    compile (the keypoints are repeated to fill a call); large batches are split, where one big call
    runs out of cache (see `ROWS_PER_CALL`). Returns NumPy arrays with the leading axis ``rows``.
    """
    n = len(log_s)
    n_calls = -(-n // per_call)
    order = np.arange(n_calls * per_call) % n  # every row once, the last call filled with repeats
    leaves = (params, obs, np.asarray(log_s))
    outs = []
    for c in range(n_calls):
        idx = order[c * per_call : (c + 1) * per_call]
        p, o, ls = jax.tree.map(lambda a, idx=idx: np.asarray(a)[idx], leaves)
        outs.append(smooth_all(model.smooth, model.shared, p, o, ls))
    return jax.tree.map(lambda *a: np.concatenate([np.asarray(x) for x in a])[:n], *outs)


def smoother_inputs(
    stats: EnsembleStats, model: EKSModel, inflate: bool, threshold: float, max_doublings: int
) -> tuple[Float[np.ndarray, "keypoints time obs"], Float[np.ndarray, "keypoints time obs"], np.ndarray, np.ndarray]:
    """The observations the smoother sees: medians and (optionally inflated) variances.

    The settings have no defaults here: the public smoothers (`eks_linear`, `eks_nonlinear`) own them.

    Returns:
        ``(x, r, n_doublings, mahalanobis)``: stacked medians and variances ``(K, T, 2V)``, the doublings
        ``(T, V, K)`` of the inflation (zeros without it) and each entry's squared Mahalanobis distance to the
        other views' prediction before inflation ``(T, V, K)`` (NaN without inflation or where it cannot be
        computed).
    """
    T, V, K, _ = stats.median.shape
    used_var, n_doublings, d2 = stats.var, np.zeros((T, V, K)), np.full((T, V, K), np.nan)
    if inflate:
        W, mu = model.linearized()
        infl = inflate_variances(stats.median, stats.var, W, mu, threshold=threshold, max_doublings=max_doublings)
        used_var, n_doublings = infl.var, infl.n_doublings
        d2 = np.where(infl.mahalanobis > 0, infl.mahalanobis, np.nan)
    return stack_views(stats.median), stack_views(used_var), n_doublings, d2


def fixed_log_s(smooth_param, s_unit: np.ndarray) -> Array:
    s = np.broadcast_to(np.asarray(smooth_param, dtype=np.float64), s_unit.shape)
    if not np.all(np.isfinite(s) & (s > 0)):
        raise ValueError(f"smooth_param must be positive and finite, got {smooth_param}")
    return jax.device_put(np.log(s / s_unit))
