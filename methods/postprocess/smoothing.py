"""Automatic smoothing: the smoothing parameter s chosen by Adam on log s (paper Appendix "Linear EKS").

The loss is the negative log-likelihood of the filter with the **per-frame** (possibly inflated)
ensemble variances ``D_t`` as observation noise; the published EKS package uses a constant R here,
which this suite does not copy. s is one scalar per keypoint, so its gradient is one forward-mode
derivative (``jax.jvp``) of the filter: no reverse pass, no stored intermediates. Each keypoint is
optimized on its own loss; vmapping over keypoints runs the loops side by side, and a keypoint that
has converged keeps its value while the others continue (``while_loop`` under ``vmap`` selects), so
its s is the one it gets when run alone.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import NamedTuple

import jax
import jax.numpy as jnp
import optax
from jax import lax
from jaxtyping import Array, Float

__all__ = ["AdamConfig", "SmoothingFit", "fit_log_s"]


class AdamConfig(NamedTuple):
    """Adam on log s.

    Attributes:
        lr: learning rate (the paper's 0.25).
        max_iter: iteration cap.
        tol: stop once both the last step and the bias-corrected gradient-to-RMS ratio times lr
            are below this (in log s units), so a momentum reversal does not stop it early.
    """

    lr: float = 0.25
    max_iter: int = 300
    tol: float = 1e-3


class SmoothingFit(NamedTuple):
    """Result of `fit_log_s`: the iterate with the lowest loss Adam visited, that loss, and the number
    of Adam steps taken."""

    log_s: Float[Array, ""]
    loss: Float[Array, ""]
    n_iter: Array


def fit_log_s(
    loss_fn: Callable[[Array], Array], log_s0: Float[Array, ""], config: AdamConfig = AdamConfig()
) -> SmoothingFit:
    """Minimize ``loss_fn(log_s)`` with optax Adam from ``log_s0``.

    Args:
        loss_fn: scalar loss of a scalar log s (the filter's NLL at ``s = exp(log_s)``).
        log_s0: starting point.
        config: `AdamConfig`.

    Returns:
        `SmoothingFit`. Adam circles the minimum with a slowly shrinking amplitude; of the points it
        evaluated, the one with the lowest loss is returned (the last one is within ``tol`` of it).
    """
    opt = optax.adam(config.lr)
    b2 = 0.999  # optax.adam's default second-moment decay, tracked here for the stopping rule

    def value_and_grad(log_s):
        return jax.jvp(loss_fn, (log_s,), (jnp.ones_like(log_s),))

    def cond(state):
        _, _, it, done, _, _, _ = state
        return (it < config.max_iter) & ~done

    def body(state):
        log_s, opt_state, it, _, nu, best_log_s, best_loss = state
        loss, grad = value_and_grad(log_s)
        better = loss < best_loss
        best_log_s = jnp.where(better, log_s, best_log_s)
        best_loss = jnp.where(better, loss, best_loss)
        updates, opt_state = opt.update(grad, opt_state)
        nu = b2 * nu + (1.0 - b2) * grad * grad
        nu_hat = nu / (1.0 - b2 ** (it + 1.0))
        normalized = config.lr * jnp.abs(grad) / (jnp.sqrt(nu_hat) + 1e-12)
        done = (jnp.abs(updates) < config.tol) & (normalized < config.tol)
        # A non-finite loss or gradient ends the search at the last finite point.
        bad = ~jnp.isfinite(loss) | ~jnp.isfinite(grad)
        new_log_s = jnp.where(bad, log_s, log_s + updates)
        return new_log_s, opt_state, it + 1, done | bad, nu, best_log_s, best_loss

    log_s0 = jnp.asarray(log_s0, dtype=jnp.float64)
    zero = jnp.zeros_like(log_s0)
    init = (log_s0, opt.init(log_s0), jnp.zeros((), jnp.int32), jnp.zeros((), bool), zero, log_s0, zero + jnp.inf)
    _, _, n_iter, _, _, best_log_s, best_loss = lax.while_loop(cond, body, init)
    return SmoothingFit(best_log_s, best_loss, n_iter)
