"""Rules that choose the smoothing parameter s per keypoint, none of which reads ground truth.

* ``paper``: Adam on log s of the filter's NLL with the per-frame (inflated) ensemble variances
  ``D_t`` as observation noise (paper Appendix "Automatic smoothing"; `smoothing.fit_log_s`).
* ``constant_r``: the same Adam search, on the NLL with ``D_t`` replaced by its time mean per
  entry, as the published EKS package does.
* ``heldout``: 5-fold cross-validation in time: every 5th frame is held out in turn, the rest is
  smoothed at s and the squared distance of the smoothed mean to the held-out medians is summed.
* ``lomo``: leave one member out: the ensemble statistics of the other ``M - 1`` members are smoothed
  at s and the squared distance of the smoothed mean to the left-out member's predictions is summed
  over members.
* ``cv_min`` (the default): per keypoint, the smaller of the ``heldout`` and ``lomo`` choices.

Why the likelihood rules overshoot: a network errs on an occluded keypoint the same way on
consecutive frames, so the error is correlated in time while ``D_t`` (the members' spread) stays
small. A white-noise observation model can only explain such a slow error as motion, and prefers an
s 10-100x above the one that minimises the true error.

Why the smaller of two cross-validation choices: each cross-validation score is the true error plus
a reward for following the part of the error its target shares with the inputs, and following an
error only ever asks for a larger s. A held-out frame shares the errors that are slow in time (its
neighbours carry the same occlusion bias); a left-out member shares the errors common to all members
on that frame, slow or not. Each rule is blind to one kind of error, and the smaller s is the one
less pulled by the error it cannot see. Measured (README, "Choosing s"; error above the best fixed
s): on the network-like cases of `benchmark.synthetic.ensembles.CASES` (slow shared bias) ``lomo``
lands 0-11% above, ``heldout`` 3-31% and ``paper`` 18-61%; on an ensemble whose members share white
per-frame errors (the synth-mouse ensemble of `tests/methods/postprocess/test_linear_eks.py`)
``heldout`` lands on it, ``lomo`` 76% above and ``paper`` 42%; ``cv_min`` follows the better of the
two cross-validation rules on each.

The cross-validation rules search a grid in log s around the model's starting s (coarse steps of 1,
then steps of 0.25 around the best), each grid point one vmapped smoother run over keypoints and
folds (or members).
"""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import jax
import jax.numpy as jnp
import numpy as np

from methods.postprocess.eks import (
    EKSModel,
    fit_smoothing,
    observations,
    padded_length,
    smooth_all,
    smoother_inputs,
    stack_views,
)
from methods.postprocess.ensemble import ensemble_stats
from methods.postprocess.smoothing import AdamConfig

__all__ = ["S_RULES", "DEFAULT_S_RULE", "choose_log_s"]

S_RULES = ("cv_min", "paper", "constant_r", "heldout", "lomo")
DEFAULT_S_RULE = "cv_min"
COARSE = np.arange(-9.0, 3.01, 1.0)  # log s offsets from the model's starting s
FINE = np.arange(-0.75, 0.76, 0.25)
N_FOLDS = 5


def _constant_r(r: np.ndarray) -> np.ndarray:
    """``D_t`` replaced by its mean over the observed frames, per (keypoint, entry)."""
    finite = np.isfinite(r)
    mean = np.sum(np.where(finite, r, 0.0), axis=1, keepdims=True) / np.maximum(finite.sum(1, keepdims=True), 1)
    return np.where(finite, mean, np.nan)


def _grid_search(score: Callable[[np.ndarray], np.ndarray], log_s0: np.ndarray) -> np.ndarray:
    """Per keypoint, the log s of the lowest ``score(log_s (K,)) -> (K,)`` on a coarse then a fine grid."""

    def best_of(offsets_per_k):  # (G, K) log s values
        scores = np.stack([score(ls) for ls in offsets_per_k])
        scores = np.where(np.isfinite(scores), scores, np.inf)
        return offsets_per_k[np.argmin(scores, axis=0), np.arange(len(log_s0))]

    coarse = best_of(log_s0[None] + COARSE[:, None])
    return best_of(coarse[None] + FINE[:, None])


def _cv_score(model: EKSModel, x: np.ndarray, r: np.ndarray, targets: np.ndarray, n_frames: int):
    """``score(log_s)`` of the cross-validation rules.

    Args:
        model: the smoother's `EKSModel` (parameters with leading axis K).
        x, r: ``(B, K, T, 2V)`` the observations of each of B folds (or members); NaN where unseen.
        targets: ``(B, K, T, 2V)`` what each fold's smoothed mean should predict; NaN where not scored.
        n_frames: padded length.
    """
    B, K = x.shape[:2]
    params = jax.tree.map(lambda a: jnp.concatenate([a] * B), model.params)
    obs = observations(x.reshape(B * K, *x.shape[2:]), r.reshape(B * K, *r.shape[2:]), n_frames)
    T = x.shape[2]
    scored = np.isfinite(targets)
    tgt = np.where(scored, targets, 0.0)

    def score(log_s: np.ndarray) -> np.ndarray:
        post = smooth_all(model.smooth, model.shared, params, obs, jnp.asarray(np.tile(log_s, B)))
        mean = np.asarray(post.mean)[:, :T].reshape(x.shape)
        return np.sum(np.where(scored, (mean - tgt) ** 2, 0.0), axis=(0, 2, 3))

    return score


def choose_log_s(
    rule: str,
    *,
    model: EKSModel,
    x: np.ndarray,
    r: np.ndarray,
    members: tuple[np.ndarray, np.ndarray | None] | None,
    inflate: bool,
    threshold: float,
    max_doublings: int,
    adam: AdamConfig,
    n_fit: int,
) -> jax.Array:
    """log s per keypoint, in the model's units, by ``rule`` (module docstring).

    Args:
        rule: one of `S_RULES`.
        model: the smoother's `EKSModel`.
        x, r: ``(K, T, 2V)`` the medians and (inflated) variances the smoother sees.
        members: ``(preds (M, T, V, K, 2), likelihood or None)``, needed by ``lomo``; with fewer than
            2 members (nothing to leave out) or without them, ``lomo`` uses ``paper``.
        inflate, threshold, max_doublings: the inflation applied to each left-out ensemble.
        adam: `AdamConfig` of the likelihood rules.
        n_fit: s is chosen on the first this-many frames.
    """
    if rule == "cv_min":
        pick = partial(choose_log_s, model=model, x=x, r=r, members=members, inflate=inflate, adam=adam, n_fit=n_fit)
        pick = partial(pick, threshold=threshold, max_doublings=max_doublings)
        return jnp.minimum(pick("heldout"), pick("lomo"))
    log_s0 = np.log(model.s0)
    x, r = x[:, :n_fit], r[:, :n_fit]
    n_frames = padded_length(n_fit)
    if rule == "lomo" and (members is None or members[0].shape[0] < 2):
        rule = "paper"
    if rule in ("paper", "constant_r"):
        obs = observations(x, _constant_r(r) if rule == "constant_r" else r, n_frames)
        log_s, _ = fit_smoothing(model.nll, model.shared, model.params, obs, jnp.asarray(log_s0), config=adam)
        return log_s
    if rule == "heldout":
        held = (np.arange(n_fit)[None, :] % N_FOLDS) == np.arange(N_FOLDS)[:, None]  # (F, T)
        hold = held[:, None, :, None]
        xs = np.where(hold, np.nan, x[None])
        targets = np.where(hold, x[None], np.nan)
        score = _cv_score(model, xs, np.broadcast_to(r, xs.shape), targets, n_frames)
    elif rule == "lomo":
        preds, lik = members
        xs, rs, targets = [], [], []
        for m in range(preds.shape[0]):
            rest = np.delete(preds[:, :n_fit], m, axis=0)
            rest_lik = None if lik is None else np.delete(lik[:, :n_fit], m, axis=0)
            stats_m = ensemble_stats(rest, rest_lik)
            xm, rm, _, _ = smoother_inputs(stats_m, _truncated(model, n_fit), inflate, threshold, max_doublings)
            xs.append(xm)
            rs.append(rm)
            targets.append(stack_views(preds[m, :n_fit]))
        score = _cv_score(model, np.stack(xs), np.stack(rs), np.stack(targets), n_frames)
    else:
        raise ValueError(f"s_rule must be one of {S_RULES}, got {rule!r}")
    return jnp.asarray(_grid_search(score, log_s0))


def _truncated(model: EKSModel, n_fit: int) -> EKSModel:
    """The model with its per-frame linearization cut to the first ``n_fit`` frames (for inflation)."""

    def linearized():
        W, mu = model.linearized()
        return W[:n_fit], mu[:n_fit]

    return model._replace(linearized=linearized)
