"""Pairwise triangulation and the plain ensemble median, as post-processors.

Pairwise (``postprocess=triangulate``; the 3D step of the paper's triangulation loss, not Anipose's own
optimisation, which is `methods.postprocess.anipose`): triangulate the ensemble median of every frame by DLT
per camera pair with the median over pairs (`methods.geometry.triangulate_pairwise`), reproject the 3D point
into every view and report the reprojection as the 2D estimate. Its uncertainty is the per-frame reprojection error
``e_t^v = |f_v(p_t) - x_t^v|`` (px), reported as the variance ``e^2`` of both coordinates; where a
view has no median (but the point triangulates from the others) the variance is that keypoint's
largest squared error in the view over the sequence. Frames with fewer than two observed views
stay NaN: there is nothing to triangulate.
"""

from __future__ import annotations

import warnings

import numpy as np
from jaxtyping import Float

from methods.geometry import CameraRig, RigArrays, project_points, triangulate_pairwise
from methods.postprocess.ensemble import ensemble_stats
from methods.postprocess.types import EnsembleStats, PostprocessResult

__all__ = ["ensemble_median", "pairwise_triangulation", "reprojected"]


def ensemble_median(
    preds: Float[np.ndarray, "members time views keypoints 2"],
    likelihood: Float[np.ndarray, "members time views keypoints"] | None = None,
    stats: EnsembleStats | None = None,
) -> PostprocessResult:
    """The ensemble median with the ensemble variance as its uncertainty (the baseline)."""
    stats = stats if stats is not None else ensemble_stats(preds, likelihood)
    K = stats.median.shape[2]
    return PostprocessResult(
        mean=stats.median,
        var=stats.var,
        ens_median=stats.median,
        ens_var=stats.var,
        inflated_fraction=np.zeros(K),
    )


def pairwise_triangulation(
    preds: Float[np.ndarray, "members time views keypoints 2"],
    likelihood: Float[np.ndarray, "members time views keypoints"] | None,
    rig: CameraRig,
    stats: EnsembleStats | None = None,
) -> PostprocessResult:
    """Triangulate the ensemble median (pairwise DLT, median over pairs) and reproject.

    Args:
        preds: ``(M, T, V, K, 2)`` ensemble predictions (px).
        likelihood: ``(M, T, V, K)`` or None.
        rig: cameras in the views' order.
        stats: precomputed `ensemble_stats`.

    Returns:
        `PostprocessResult`: reprojected means, squared reprojection errors as variances and
        ``points3d`` ``(T, K, 3)``.
    """
    stats = stats if stats is not None else ensemble_stats(preds, likelihood)
    T, V, K, _ = stats.median.shape
    if len(rig) != V:
        raise ValueError(f"triangulation: the rig has {len(rig)} cameras for {V} views ({rig.names})")
    cams = RigArrays.from_rig(rig)
    points = triangulate_pairwise(np.swapaxes(stats.median, 1, 2), cams)  # (T, K, 3)
    return reprojected(points, cams, stats)


def reprojected(
    points: Float[np.ndarray, "time keypoints 3"], cams: RigArrays, stats: EnsembleStats
) -> PostprocessResult:
    """A triangulation's result: ``points`` reprojected into every view as the 2D estimate, and the squared
    reprojection error against the ensemble median as its variance (a view without a median: that keypoint's
    largest squared error in the view; NaN where the point did not triangulate)."""
    median = np.swapaxes(stats.median, 1, 2)  # (T, K, V, 2)
    reproj = np.asarray(project_points(points, cams))  # (T, K, V, 2)
    err2 = np.sum((reproj - median) ** 2, axis=-1)  # (T, K, V), NaN where the view is missing
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # all-NaN columns
        worst = np.nanmax(err2, axis=0, keepdims=True)
    err2 = np.where(np.isfinite(err2), err2, worst)
    err2 = np.where(np.isfinite(points[..., :1]), err2, np.nan)
    var = np.repeat(np.swapaxes(err2, 1, 2)[..., None], 2, axis=-1)
    return PostprocessResult(
        mean=np.swapaxes(reproj, 1, 2),
        var=var,
        ens_median=stats.median,
        ens_var=stats.var,
        inflated_fraction=np.zeros(points.shape[1]),
        latent=points,
        points3d=points,
    )
