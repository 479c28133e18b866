"""Variance calibration on labelled frames no ensemble member trained on.

Members trained on the same few labels share most of their error, so the ensemble's spread (the only
variance the smoothers are given) is a fraction of the error, and every post-processor's intervals are
too narrow by a factor no choice of s repairs. The remedy here is one variance multiplier ``c²`` fitted
where the truth is known and no member has seen the frame: the squared Mahalanobis distance of the
ensemble median to the labels, ``(e_x² / D_x + e_y² / D_y)`` per (frame, view, keypoint), has its
``level`` quantile at ``c² · chi2_2.ppf(level)``; multiplying every posterior predictive variance by
``c²`` (`scale_variance`) moves the ``level`` interval to where it holds ``level`` of the held-out
entries. The means are untouched.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from methods.postprocess.ensemble import ensemble_stats
from methods.postprocess.types import PostprocessResult

__all__ = ["CalibrationDataError", "fit_variance_scale", "scale_variance"]


class CalibrationDataError(ValueError):
    """Too few (or mismatched) labelled entries to fit a variance scale."""


def fit_variance_scale(
    preds: Float[np.ndarray, "members frames views keypoints 2"],
    truth: Float[np.ndarray, "frames views keypoints 2"],
    likelihood: Float[np.ndarray, "members frames views keypoints"] | None = None,
    *,
    level: float = 0.9,
    per_keypoint: bool = False,
    min_entries: int = 50,
) -> np.ndarray:
    """The variance multiplier ``c²`` per keypoint ``(K,)`` that calibrates the ensemble's ``level`` interval.

    Args:
        preds: the members' predictions on labelled frames none of them trained on (px, NaN where missing).
        truth: the labels of those frames (NaN where unlabelled).
        likelihood: the members' confidences (for lone-member entries, as in `ensemble_stats`).
        level: the interval level matched (0.9: the 90% interval holds 90% of the entries).
        per_keypoint: one scale per keypoint (each keypoint needs ``min_entries``) instead of one for all.
        min_entries: the fewest finite (frame, view, keypoint) entries a scale is fitted on.

    Returns:
        ``(K,)`` multipliers of the variance (all equal unless ``per_keypoint``).

    Raises:
        CalibrationDataError: shapes that disagree, or fewer than ``min_entries`` usable entries.
    """
    preds, truth = np.asarray(preds, float), np.asarray(truth, float)
    if preds.ndim != 5 or truth.shape != preds.shape[1:]:
        raise CalibrationDataError(
            f"predictions {preds.shape} and labels {truth.shape} disagree: expected (M, N, V, K, 2) and (N, V, K, 2)"
        )
    if not 0.0 < level < 1.0:
        raise CalibrationDataError(f"level must be in (0, 1), got {level}")
    ens = ensemble_stats(preds, likelihood)
    maha = np.sum((ens.median - truth) ** 2 / ens.var, axis=-1)  # (N, V, K); NaN where unlabelled or missing
    target = -2.0 * np.log1p(-level)  # chi2_2.ppf(level) in closed form: scipy.stats costs 0.5 s to import
    n_kp = truth.shape[2]
    finite = np.isfinite(maha)
    if finite.sum() < min_entries:
        raise CalibrationDataError(
            f"{int(finite.sum())} labelled entries with predictions; at least {min_entries} are needed"
        )
    overall = float(np.quantile(maha[finite], level)) / target
    if not per_keypoint:
        return np.full(n_kp, overall)
    scale = np.empty(n_kp)
    for k in range(n_kp):
        values = maha[..., k][finite[..., k]]
        if len(values) < min_entries:
            raise CalibrationDataError(
                f"keypoint {k}: {len(values)} labelled entries with predictions; at least {min_entries} are "
                "needed per keypoint (or fit one scale for all keypoints)"
            )
        scale[k] = float(np.quantile(values, level)) / target
    return scale


def scale_variance(result: PostprocessResult, scale: Float[np.ndarray, " keypoints"]) -> PostprocessResult:
    """``result`` with its posterior predictive variances multiplied by ``scale`` per keypoint (means kept)."""
    scale = np.asarray(scale, float)
    if scale.shape != (result.var.shape[2],) or not np.all(np.isfinite(scale) & (scale > 0)):
        raise ValueError(f"scale must be {result.var.shape[2]} positive finite values, got {scale}")
    return result._replace(var=np.asarray(result.var) * scale[None, None, :, None])
