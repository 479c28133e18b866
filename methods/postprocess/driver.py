"""The one EKS driver (dynamax `ssm.py` style): a model supplies its pieces (`methods.postprocess.eks`), and
`run_eks` inflates, chooses s (`methods.postprocess.s_rules`), smooths and assembles the result for both the
linear and the nonlinear smoother."""

from __future__ import annotations

import numpy as np

from methods.postprocess.eks import (
    UNOBSERVED_VAR,
    EKSModel,
    fixed_log_s,
    observations,
    padded_length,
    predictive_fill,
    rows_per_call,
    smooth_rows,
    smoother_inputs,
    unstack_views,
)
from methods.postprocess.s_rules import choose_log_s
from methods.postprocess.smoothing import AdamConfig
from methods.postprocess.types import EnsembleStats, PostprocessResult

__all__ = ["run_eks"]


def run_eks(
    stats: EnsembleStats,
    model: EKSModel,
    *,
    smooth_param: float | np.ndarray | None,
    inflate: bool,
    threshold: float,
    max_doublings: int,
    adam: AdamConfig,
    s_fit_frames: int | None,
    s_rule: str = "paper",
    members: tuple[np.ndarray, np.ndarray | None] | None = None,
) -> PostprocessResult:
    """Inflate, fit s, smooth and assemble the result (module docstring, steps 1-4); the public
    smoothers own the settings' defaults.

    Args:
        stats: the ensemble's `ensemble_stats` (medians, variances).
        model: the smoother's `EKSModel`.
        smooth_param: None to choose s per keypoint by ``s_rule``, else a scalar or ``(K,)`` fixed s
            in the reported units.
        inflate, threshold, max_doublings: variance inflation and its settings (`inflation`).
        adam: `AdamConfig` of the automatic smoothing.
        s_fit_frames: s is fitted on the first this-many frames (None: all); smoothing uses all.
        s_rule: the rule choosing s (`s_rules.S_RULES`).
        members: ``(preds, likelihood)`` of the ensemble, which ``s_rule="lomo"`` leaves out in turn.

    Returns:
        `PostprocessResult` without ``points3d``.
    """
    T = stats.median.shape[0]
    x, r, n_doublings, mahalanobis = smoother_inputs(stats, model, inflate, threshold, max_doublings)
    if smooth_param is None:
        n_fit = T if s_fit_frames is None else min(T, int(s_fit_frames))
        settings = dict(inflate=inflate, threshold=threshold, max_doublings=max_doublings, adam=adam, n_fit=n_fit)
        log_s, batch = choose_log_s(s_rule, model=model, x=x, r=r, members=members, **settings)
    else:
        log_s, batch = fixed_log_s(smooth_param, model.s_unit), None
    n_frames = padded_length(T)
    # the s search's call shape when it ran on these frames, so its compile serves here too
    per_call = batch[0] if batch is not None and batch[1] == n_frames else rows_per_call(len(model.s0))
    post = smooth_rows(model, model.params, observations(x, r, n_frames), np.asarray(log_s), per_call)
    mean, var, latent, latent_var = (np.asarray(a)[:, :T] for a in post[1:])
    never = UNOBSERVED_VAR
    if model.places_unseen:
        any_view = np.max(np.where(np.isfinite(r), r, -np.inf), axis=(1, 2), keepdims=True)
        never = np.where(np.isfinite(any_view), any_view, UNOBSERVED_VAR)
    observed = np.all(np.isfinite(stats.median), axis=-1)  # (T, V, K)
    var = var + predictive_fill(r, never)
    if model.model_error is not None:
        var = var + model.model_error(x, r)
    return PostprocessResult(
        mean=unstack_views(mean),
        var=unstack_views(var),
        ens_median=stats.median,
        ens_var=stats.var,
        inflated_fraction=(n_doublings > 0).sum(axis=(0, 1)) / np.maximum(observed.sum(axis=(0, 1)), 1),
        s=np.exp(np.asarray(log_s)) * model.s_unit,
        nll=np.asarray(post.nll),
        latent=np.transpose(latent, (1, 0, 2)),
        latent_var=np.transpose(latent_var, (1, 0, 2)),
        n_doublings=n_doublings,
        mahalanobis=mahalanobis,
    )
