"""Evaluators (docs/design.md §7): pixel error, ensemble-std difficulty, error-versus-e.s.d. curves,
reprojection error and uncertainty calibration. Pure numpy functions on the suite's shapes:
predictions and labels ``(T, V, K, 2)`` in original image pixels, NaN where missing.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence

import numpy as np
import pandas as pd
from jaxtyping import Float
from scipy import stats

from methods.geometry import CameraRig, RigArrays, reprojection_error, triangulate_pairwise
from methods.pca import fit_pca, reconstruct

__all__ = [
    "pixel_error",
    "ensemble_std",
    "error_vs_esd",
    "esd_thresholds",
    "reprojection_error_2d",
    "pca_reprojection_error",
    "calibration_metrics",
    "paired_differences",
    "COVERAGE_LEVELS",
]

COVERAGE_LEVELS = (0.5, 0.9, 0.95)


def pixel_error(
    predictions: Float[np.ndarray, "T V K 2"], labels: Float[np.ndarray, "T V K 2"]
) -> Float[np.ndarray, "T V K"]:
    """Euclidean distance in pixels per (frame, view, keypoint); NaN where the label (or prediction) is NaN."""
    predictions, labels = np.asarray(predictions, float), np.asarray(labels, float)
    if predictions.shape != labels.shape:
        raise ValueError(f"predictions {predictions.shape} and labels {labels.shape} differ in shape")
    return np.sqrt(np.sum((predictions - labels) ** 2, axis=-1))


def ensemble_std(predictions: Float[np.ndarray, "M T V K 2"]) -> Float[np.ndarray, "T V K"]:
    """The e.s.d. difficulty: ``sqrt((var_x + var_y) / 2)`` over every model and seed of a comparison.

    Pool all methods' predictions of the same frames along the first axis; variance is the population
    variance over the members that are not NaN.
    """
    predictions = np.asarray(predictions, float)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN entries are data: they stay NaN
        var = np.nanvar(predictions, axis=0)
    return np.sqrt(var.mean(axis=-1))


def error_vs_esd(
    errors: Mapping[str, Float[np.ndarray, "T V K"]],
    esd: Float[np.ndarray, "T V K"],
    thresholds: Sequence[float] | None = None,
) -> list[dict]:
    """Mean error over entries whose e.s.d. exceeds each threshold, per method, with the fraction kept.

    Only entries where every method has an error (and the e.s.d. is defined) count, so every method is
    scored on the same entries. Thresholds default to the e.s.d. percentiles 0, 10, ..., 90 of those entries.

    Returns:
        Rows ``{"method", "esd_threshold", "mean_error", "fraction_kept", "n_kept"}``.
    """
    esd = np.asarray(esd, float)
    valid = np.isfinite(esd)
    for err in errors.values():
        valid &= np.isfinite(err)
    if thresholds is None:
        thresholds = np.percentile(esd[valid], np.arange(0, 100, 10)) if valid.any() else []
    rows = []
    n_valid = int(valid.sum())
    for threshold in thresholds:
        kept = valid & (esd > threshold) if threshold > 0 else valid
        for method, err in errors.items():
            rows.append(
                {
                    "method": method,
                    "esd_threshold": float(threshold),
                    "mean_error": float(np.mean(err[kept])) if kept.any() else float("nan"),
                    "fraction_kept": float(kept.sum() / n_valid) if n_valid else 0.0,
                    "n_kept": int(kept.sum()),
                }
            )
    return rows


def esd_thresholds(esd: np.ndarray) -> np.ndarray:
    """The e.s.d. thresholds of a comparison's curve: its 0/25/50/75/90/95th percentiles, rounded to 0.01 px."""
    finite = np.asarray(esd, float)
    finite = finite[np.isfinite(finite)]
    return np.unique(np.round(np.quantile(finite, [0, 0.25, 0.5, 0.75, 0.9, 0.95]), 2)) if len(finite) else np.array([])


def reprojection_error_2d(
    predictions: Float[np.ndarray, "T V K 2"], rig: CameraRig
) -> tuple[Float[np.ndarray, "T V K"], Float[np.ndarray, "T K 3"]]:
    """Triangulate (pairwise DLT, median over pairs) and reproject: pixel distance per (frame, view, keypoint)."""
    uv = np.moveaxis(np.asarray(predictions, float), 1, -2)  # (T, K, V, 2)
    cams = RigArrays.from_rig(rig)
    points = triangulate_pairwise(uv, cams)
    return np.moveaxis(reprojection_error(points, uv, cams), -1, 1), points


def pca_reprojection_error(
    predictions: Float[np.ndarray, "T V K 2"], n_components: int = 3
) -> Float[np.ndarray, "T V K"]:
    """Uncalibrated reprojection error: per keypoint, project the 2V-vector onto its top PCA components.

    The PCA is fit on the frames where every view is present; the residual of each view's (x, y) is the error.
    """
    predictions = np.asarray(predictions, float)
    t, v, k, _ = predictions.shape
    if n_components >= 2 * v:
        raise ValueError(f"PCA reprojection needs n_components < 2V = {2 * v}, got {n_components}")
    out = np.full((t, v, k), np.nan)
    for kp in range(k):
        x = predictions[:, :, kp].reshape(t, 2 * v)
        full = np.all(np.isfinite(x), axis=1)
        if full.sum() <= n_components:
            continue
        recon = reconstruct(fit_pca(x, n_components), x[full])  # the fit uses the complete frames only
        out[full, :, kp] = np.linalg.norm((x[full] - recon).reshape(-1, v, 2), axis=-1)
    return out


def calibration_metrics(
    predictions: Float[np.ndarray, "T V K 2"],
    variances: Float[np.ndarray, "T V K 2"],
    labels: Float[np.ndarray, "T V K 2"],
    levels: Sequence[float] = COVERAGE_LEVELS,
) -> dict[str, float]:
    """Uncertainty calibration of a method that outputs posterior predictive variances.

    Coverage at level p: the fraction of entries whose error lies inside the Gaussian's p-ellipse,
    ``e_x^2 / s_x^2 + e_y^2 / s_y^2 <= chi2_2.ppf(p)`` (a calibrated method covers p). Also the Spearman
    rank correlation between the predicted std ``sqrt((s_x^2 + s_y^2) / 2)`` and the pixel error.
    """
    predictions, variances, labels = (np.asarray(a, float) for a in (predictions, variances, labels))
    diff = predictions - labels
    valid = np.all(np.isfinite(diff), axis=-1) & np.all(np.isfinite(variances) & (variances > 0), axis=-1)
    out: dict[str, float] = {"n_entries": float(valid.sum())}
    if not valid.any():
        return out | {f"coverage_{int(p * 100)}": float("nan") for p in levels} | {"spearman_std_error": float("nan")}
    maha = np.sum(diff[valid] ** 2 / variances[valid], axis=-1)
    for p in levels:
        out[f"coverage_{int(p * 100)}"] = float(np.mean(maha <= stats.chi2.ppf(p, df=2)))
    std = np.sqrt(variances[valid].mean(axis=-1))
    err = np.sqrt(np.sum(diff[valid] ** 2, axis=-1))
    out["spearman_std_error"] = float(stats.spearmanr(std, err).statistic) if valid.sum() > 2 else float("nan")
    return out


def paired_differences(per_run: pd.DataFrame, pairs: Sequence[tuple[str, str]], level: float = 0.95) -> pd.DataFrame:
    """Paired differences by seed, ``method - baseline``, with a t interval over the seeds.

    Args:
        per_run: one row per run with columns ``method, dataset, n_train, seed, value`` (e.g. the test error).
        pairs: ``(method, baseline)`` claims; a negative difference says the method's value is lower.
        level: the interval's coverage.

    Returns:
        One row per (pair, dataset, n_train) where both ran on a common seed: ``method, baseline, dataset,
        n_train, seeds`` (how many paired), ``mean_diff, sd_diff, ci_low, ci_high`` (NaN bounds with one seed),
        ``diffs`` (the per-seed differences, ``;``-joined, by seed).
    """
    rows = []
    value = per_run.groupby(["method", "dataset", "n_train", "seed"])["value"].mean()
    for method, baseline in pairs:
        if method not in value.index.get_level_values(0) or baseline not in value.index.get_level_values(0):
            continue
        a, b = value.xs(method, level="method"), value.xs(baseline, level="method")
        joined = pd.concat({"a": a, "b": b}, axis=1).dropna()
        for (dataset, n_train), part in joined.groupby(level=["dataset", "n_train"]):
            diff = (part["a"] - part["b"]).sort_index(level="seed").to_numpy(float)
            n = len(diff)
            mean = float(diff.mean())
            sd = float(diff.std(ddof=1)) if n > 1 else float("nan")
            half = float(stats.t.ppf(0.5 + level / 2, n - 1) * sd / np.sqrt(n)) if n > 1 else float("nan")
            rows.append(
                {
                    "method": method,
                    "baseline": baseline,
                    "dataset": dataset,
                    "n_train": n_train,
                    "seeds": n,
                    "mean_diff": mean,
                    "sd_diff": sd,
                    "ci_low": mean - half,
                    "ci_high": mean + half,
                    "diffs": ";".join(f"{d:.4g}" for d in diff),
                }
            )
    columns = ["method", "baseline", "dataset", "n_train", "seeds", "mean_diff", "sd_diff", "ci_low", "ci_high"]
    return pd.DataFrame(rows, columns=[*columns, "diffs"])
