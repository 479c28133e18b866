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
folds (or members); ``cv_min`` searches both rules' grids side by side, the 5 held-out folds and the
M left-out members in the same runs, so it costs one search, not two.
"""

from __future__ import annotations

from collections.abc import Callable
from concurrent.futures import ThreadPoolExecutor

import jax
import numpy as np

from methods.postprocess.eks import (
    EKSModel,
    fit_smoothing,
    observations,
    padded_length,
    rows_per_call,
    smooth_rows,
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
        scores = np.stack(_map_two_threads(score, offsets_per_k))
        scores = np.where(np.isfinite(scores), scores, np.inf)
        return offsets_per_k[np.argmin(scores, axis=0), np.arange(len(log_s0))]

    coarse = best_of(log_s0[None] + COARSE[:, None])
    return best_of(coarse[None] + FINE[:, None])


def _map_two_threads(fn: Callable, items) -> list:
    """``[fn(item) for item in items]`` on two threads after the first item (which compiles alone).

    One XLA CPU run of the smoother keeps one core busy, and JAX releases the GIL while it runs, so two
    grid points at once use both cores of a small machine: 1.35x on the 20-point search (2 cores)."""
    items = list(items)
    if len(items) < 3:
        return [fn(item) for item in items]
    first = fn(items[0])
    with ThreadPoolExecutor(max_workers=2) as pool:
        return [first, *pool.map(fn, items[1:])]


def _cv_score(model: EKSModel, x: np.ndarray, r: np.ndarray, targets: np.ndarray, group: np.ndarray, n_frames: int):
    """``(score, rows per call)``: ``score(log_s (G*K,)) -> (G*K,)`` of the cross-validation rules, G of
    them searched side by side, and the rows of each smoother call it makes (`eks.smooth_rows`).

    Args:
        model: the smoother's `EKSModel` (parameters with leading axis K).
        x, r: ``(B, K, T, 2V)`` the observations of each of B folds (or members); NaN where unseen.
        targets: ``(B, K, T, 2V)`` what each fold's smoothed mean should predict; NaN where not scored.
        group: ``(B,)`` which rule each fold belongs to (``0 .. G-1``): fold b is smoothed at
            ``log_s[group[b] * K + k]`` and its score summed into that entry.
        n_frames: padded length.
    """
    B, K = x.shape[:2]
    G = int(group.max()) + 1
    order = np.arange(B * K) % K  # fold b, keypoint k is row b * K + k
    params = jax.tree.map(lambda a: np.asarray(a)[order], model.params)
    obs = observations(x.reshape(B * K, *x.shape[2:]), r.reshape(B * K, *r.shape[2:]), n_frames)
    per_call = rows_per_call(B * K)
    T = x.shape[2]
    scored = np.isfinite(targets)
    tgt = np.where(scored, targets, 0.0)
    index = (group[:, None] * K + np.arange(K)[None]).ravel()  # (B*K,) into log_s

    def score(log_s: np.ndarray) -> np.ndarray:
        post = smooth_rows(model, params, obs, log_s[index], per_call)
        mean = post.mean[:, :T].reshape(x.shape)
        per_fold = np.sum(np.where(scored, (mean - tgt) ** 2, 0.0), axis=(2, 3))  # (B, K)
        return np.stack([per_fold[group == g].sum(axis=0) for g in range(G)]).ravel()

    return score, per_call


def _heldout_folds(x: np.ndarray, r: np.ndarray):
    """``(x, r, targets)`` of the held-out-frames rule: every `N_FOLDS`-th frame held out in turn."""
    held = (np.arange(x.shape[1])[None, :] % N_FOLDS) == np.arange(N_FOLDS)[:, None]  # (F, T)
    hold = held[:, None, :, None]
    xs = np.where(hold, np.nan, x[None])
    return xs, np.broadcast_to(r, xs.shape), np.where(hold, x[None], np.nan)


def _lomo_folds(model: EKSModel, members, n_fit: int, inflate: bool, threshold: float, max_doublings: int):
    """``(x, r, targets)`` of the leave-one-member-out rule: each member left out in turn."""
    preds, lik = members
    xs, rs, targets = [], [], []
    for m in range(preds.shape[0]):
        rest = np.delete(preds[:, :n_fit], m, axis=0)
        rest_lik = None if lik is None else np.delete(lik[:, :n_fit], m, axis=0)
        xm, rm, _, _ = smoother_inputs(
            ensemble_stats(rest, rest_lik), _truncated(model, n_fit), inflate, threshold, max_doublings
        )
        xs.append(xm)
        rs.append(rm)
        targets.append(stack_views(preds[m, :n_fit]))
    return np.stack(xs), np.stack(rs), np.stack(targets)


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
) -> tuple[jax.Array, tuple[int, int] | None]:
    """log s per keypoint, in the model's units, by ``rule`` (module docstring), and the
    ``(rows per call, padded frames)`` the search ran the smoother at (None for the likelihood rules),
    so the final smoothing can reuse that compile (`eks.smooth_rows`).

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
    if rule not in S_RULES:
        raise ValueError(f"s_rule must be one of {S_RULES}, got {rule!r}")
    K = x.shape[0]
    log_s0 = np.log(model.s0)
    x, r = x[:, :n_fit], r[:, :n_fit]
    n_frames = padded_length(n_fit)
    can_leave_out = members is not None and members[0].shape[0] >= 2
    if rule == "lomo" and not can_leave_out:
        rule = "paper"
    if rule in ("paper", "constant_r"):
        return _likelihood_log_s(model, x, _constant_r(r) if rule == "constant_r" else r, n_frames, log_s0, adam), None
    folds = []  # each rule's (x, r, targets), searched side by side
    if rule in ("heldout", "cv_min"):
        folds.append(_heldout_folds(x, r))
    if rule in ("lomo", "cv_min") and can_leave_out:
        folds.append(_lomo_folds(model, members, n_fit, inflate, threshold, max_doublings))
    xs, rs, targets = (np.concatenate([f[i] for f in folds]) for i in range(3))
    group = np.concatenate([np.full(len(f[0]), g) for g, f in enumerate(folds)])
    score, per_call = _cv_score(model, xs, rs, targets, group, n_frames)
    best = _grid_search(score, np.tile(log_s0, len(folds))).reshape(len(folds), K)
    if rule == "cv_min" and not can_leave_out:  # nothing to leave out: heldout beside paper
        best = np.concatenate([best, np.asarray(_likelihood_log_s(model, x, r, n_frames, log_s0, adam))[None]])
    return jax.device_put(best.min(axis=0)), (per_call, n_frames)


def _likelihood_log_s(model: EKSModel, x, r, n_frames: int, log_s0: np.ndarray, adam: AdamConfig) -> jax.Array:
    """Adam on the filter's NLL of the observations ``x, r`` (the likelihood rules)."""
    obs = observations(x, r, n_frames)
    log_s, _ = fit_smoothing(model.nll, model.shared, model.params, obs, jax.device_put(log_s0), config=adam)
    return log_s


def _truncated(model: EKSModel, n_fit: int) -> EKSModel:
    """The model with its per-frame linearization cut to the first ``n_fit`` frames (for inflation)."""

    def linearized():
        W, mu = model.linearized()
        return W[:n_fit], mu[:n_fit]

    return model._replace(linearized=linearized)
