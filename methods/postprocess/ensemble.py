"""Ensemble statistics: NaN-aware median and variance over members.

The ensemble median is the point estimate every post-processor starts from; the ensemble
variance is the per-entry observation noise ``D_t`` of the smoothers (paper, "Linear mvEKS").
"""

from __future__ import annotations

import warnings

import numpy as np
from jaxtyping import Float

from methods.postprocess.types import EnsembleStats

__all__ = ["ensemble_stats", "check_predictions"]


def check_predictions(
    preds: np.ndarray, likelihood: np.ndarray | None = None, what: str = "predictions"
) -> tuple[np.ndarray, np.ndarray | None]:
    """Validate and convert ensemble predictions to float64.

    Args:
        preds: ``(M, T, V, K, 2)``; NaN marks a missing prediction.
        likelihood: ``(M, T, V, K)`` or None.
        what: a name for error messages (e.g. the input folder).

    Raises:
        ValueError: naming the array and the expected shape.
    """
    preds = np.asarray(preds, dtype=np.float64)
    if preds.ndim != 5 or preds.shape[-1] != 2:
        raise ValueError(f"{what}: expected predictions of shape (M, T, V, K, 2), got {preds.shape}")
    if np.isinf(preds).any():
        raise ValueError(f"{what}: predictions contain inf (use NaN for missing values)")
    if likelihood is not None:
        likelihood = np.asarray(likelihood, dtype=np.float64)
        if likelihood.shape != preds.shape[:-1]:
            raise ValueError(
                f"{what}: likelihood shape {likelihood.shape} does not match predictions {preds.shape[:-1]}"
            )
    return preds, likelihood


def ensemble_stats(
    preds: Float[np.ndarray, "members time views keypoints 2"],
    likelihood: Float[np.ndarray, "members time views keypoints"] | None = None,
    single_member_var: float = 25.0,
    min_var: float = 1e-2,
) -> EnsembleStats:
    """Median and variance over ensemble members, per (frame, view, keypoint, coordinate).

    With ``M >= 2`` members the variance is the NaN-aware population variance over members
    (``ddof=0``). A single member has no spread, so its variance comes from its confidence:
    ``var = single_member_var / clip(likelihood, 1e-3, 1)`` (25 px² at full confidence, growing as
    confidence drops); entries where only one of ``M >= 2`` members is valid are treated the same
    way. Every finite variance is floored at ``min_var`` px² so the smoothers never see zero noise.

    Args:
        preds: ``(M, T, V, K, 2)`` pixel predictions, NaN where missing.
        likelihood: ``(M, T, V, K)`` network confidences, or None (treated as 1).
        single_member_var: px² variance of a fully confident lone prediction.
        min_var: px² floor on the variance.

    Returns:
        `EnsembleStats` with median and variance ``(T, V, K, 2)`` (NaN where every member is NaN)
        and the mean likelihood ``(T, V, K)``.
    """
    preds, likelihood = check_predictions(preds, likelihood)
    valid = np.all(np.isfinite(preds), axis=-1)  # (M,T,V,K): a member counts only with both x and y
    masked = np.where(valid[..., None], preds, np.nan)
    count = valid.sum(axis=0)  # (T,V,K)
    if likelihood is None:
        likelihood = np.ones(preds.shape[:-1])
    like = np.where(valid, likelihood, np.nan)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN slices are expected data
        median = np.nanmedian(masked, axis=0)
        var = np.nanvar(masked, axis=0)
        mean_like = np.nanmean(like, axis=0)
    lone = single_member_var / np.clip(np.nan_to_num(mean_like, nan=1.0), 1e-3, 1.0)
    var = np.where((count == 1)[..., None], lone[..., None], var)
    var = np.where((count == 0)[..., None], np.nan, np.maximum(var, min_var))
    return EnsembleStats(median=median, var=var, likelihood=mean_like)
