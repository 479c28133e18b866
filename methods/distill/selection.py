"""Pseudo-label frame selection (Appendix "Ensembling and distillation").

Two stages per video:

1. **Quality.** Per frame, ``sigma2_max = max over keypoints k, views v of {var_x[k, v], var_y[k, v]}``
   of the post-processor's posterior predictive variance (the ensemble variance for post-processors
   without a posterior, e.g. the ensemble median). The ``n_keep`` frames with the lowest value stay.
2. **Diversity.** k-means with ``n_clusters`` clusters on the kept frames' 3D poses (triangulated or
   the smoother's 3D world latent when calibrated, a 3D PCA latent otherwise); in each cluster the
   frame nearest its center is picked.

The picked frames' 2D post-processor means become pseudo-labels in every view. Everything here works
on arrays; writing the pseudo-labeled frames as a dataset is the harness's job.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from jaxtyping import Float, Int

from methods.pca import fit_pca, project

__all__ = [
    "Selection",
    "frame_uncertainty",
    "default_n_keep",
    "lowest_uncertainty",
    "pose_features",
    "pca_latent",
    "kmeans_representatives",
    "select_frames",
    "random_frames",
]


class Selection(NamedTuple):
    """Frames picked from one video.

    Attributes:
        frames: ``(N_v,)`` picked frame indices into the video, sorted.
        kept: ``(N_f,)`` frames that passed the quality filter, sorted.
        sigma2_max: ``(T,)`` per-frame uncertainty of the whole video (inf where undefined).
        cluster: ``(N_v,)`` k-means cluster of each picked frame (-1 for a selection without clustering).
    """

    frames: Int[np.ndarray, " picked"]
    kept: Int[np.ndarray, " kept"]
    sigma2_max: Float[np.ndarray, " time"]
    cluster: Int[np.ndarray, " picked"]


def frame_uncertainty(var: Float[np.ndarray, "time views keypoints 2"]) -> Float[np.ndarray, " time"]:
    """``sigma2_max`` per frame: the largest variance over keypoints, views and both coordinates.

    A frame with a NaN variance anywhere (a keypoint nobody could predict) gets ``inf``, so the
    quality filter never keeps it.
    """
    var = np.asarray(var, float)
    flat = var.reshape(var.shape[0], -1)
    out = np.max(np.where(np.isnan(flat), np.inf, flat), axis=1) if flat.shape[1] else np.full(len(var), np.inf)
    return out


def default_n_keep(n_frames: int, fraction: float = 0.75) -> int:
    """The Appendix's N_f as a share of the video (450 of ~600 frames, 21,000 of ~30,000, 1,200 of ~1,800)."""
    if not 0.0 < fraction <= 1.0:
        raise ValueError(f"keep fraction must be in (0, 1], got {fraction}")
    return max(1, int(round(fraction * n_frames)))


def lowest_uncertainty(sigma2_max: Float[np.ndarray, " time"], n_keep: int) -> Int[np.ndarray, " kept"]:
    """Indices of the ``n_keep`` frames with the lowest finite ``sigma2_max``, sorted by frame.

    Ties are broken by frame index (a stable sort), so the result is deterministic.
    """
    sigma2_max = np.asarray(sigma2_max, float)
    finite = np.flatnonzero(np.isfinite(sigma2_max))
    order = finite[np.argsort(sigma2_max[finite], kind="stable")]
    return np.sort(order[: max(0, int(n_keep))])


def pca_latent(
    xy: Float[np.ndarray, "time views keypoints 2"], n_latent: int = 3
) -> Float[np.ndarray, "time keypoints latent"]:
    """Per-keypoint PCA of the stacked views ``[x_1, y_1, ..., x_V, y_V]`` (the uncalibrated 3D pose).

    The PCA (`methods.pca`) is fit on the frames where every view is present, at least two of them;
    frames with a missing view are projected with that coordinate's mean in place of the gap. With
    fewer complete frames than ``n_latent`` the latent coordinates past their count stay NaN.
    """
    xy = np.asarray(xy, float)
    t, v, k, _ = xy.shape
    d = min(int(n_latent), 2 * v)
    out = np.full((t, k, d), np.nan)
    for j in range(k):
        obs = xy[:, :, j, :].reshape(t, 2 * v)
        n_complete = int(np.isfinite(obs).all(axis=1).sum())
        if n_complete < 2:
            continue
        fit = fit_pca(obs, min(d, n_complete))
        out[:, j, : len(fit.components)] = project(fit, obs)
    return out


def pose_features(poses: Float[np.ndarray, "time keypoints dims"]) -> Float[np.ndarray, "time features"]:
    """Flatten per-frame poses into k-means features: every coordinate of every keypoint, centered.

    Coordinates keep their common unit (world units, or PCA latent pixels): a keypoint that barely
    moves (a fixed body part) then adds its small variation, not its noise blown up to unit variance
    as per-column standardizing would. NaN entries become the column mean, so a frame with a missing
    keypoint still clusters on the rest.
    """
    flat = np.asarray(poses, float).reshape(len(poses), -1)
    if not len(flat):
        return flat
    with np.errstate(invalid="ignore"):
        mean = np.nanmean(flat, axis=0)
    mean = np.where(np.isfinite(mean), mean, 0.0)
    return np.where(np.isfinite(flat), flat - mean, 0.0)


def kmeans_representatives(
    features: Float[np.ndarray, "n features"], n_clusters: int, seed: int = 0, n_init: int = 10
) -> tuple[Int[np.ndarray, " picked"], Int[np.ndarray, " picked"]]:
    """k-means (scikit-learn) on ``features``; per cluster the member nearest its center.

    Returns:
        ``(rows, clusters)``: the picked row of each non-empty cluster (into ``features``) and its
        cluster label. With ``n_clusters >= n`` every row is picked.
    """
    # lazy: scikit-learn, only for k-means selection
    from sklearn.cluster import KMeans

    features = np.asarray(features, float)
    n = len(features)
    if n == 0:
        return np.zeros(0, int), np.zeros(0, int)
    if n_clusters >= n:
        return np.arange(n), np.arange(n)
    km = KMeans(n_clusters=int(n_clusters), n_init=n_init, random_state=seed).fit(features)
    rows, clusters = [], []
    for j in range(int(n_clusters)):
        members = np.flatnonzero(km.labels_ == j)
        if not len(members):
            continue
        dist = np.sum((features[members] - km.cluster_centers_[j]) ** 2, axis=1)
        rows.append(members[np.argmin(dist)])
        clusters.append(j)
    return np.asarray(rows, int), np.asarray(clusters, int)


def select_frames(
    var: Float[np.ndarray, "time views keypoints 2"],
    poses: Float[np.ndarray, "time keypoints dims"],
    n_keep: int,
    n_clusters: int,
    seed: int = 0,
    exclude: np.ndarray | None = None,
) -> Selection:
    """Quality then diversity selection of one video (module docstring).

    Args:
        var: posterior predictive (or ensemble) variances, px².
        poses: per-frame 3D poses (triangulated, smoother latent or PCA latent).
        n_keep: N_f, frames kept by the quality filter.
        n_clusters: N_v, frames picked (one per k-means cluster).
        seed: k-means initialization seed.
        exclude: optional ``(T,)`` bool, frames that must not be picked (e.g. already labeled instants);
            they count as undefined (``sigma2_max = inf``).
    """
    if len(var) != len(poses):
        raise ValueError(f"variances cover {len(var)} frames but poses {len(poses)}")
    if n_clusters < 1:
        raise ValueError(f"n_clusters must be >= 1, got {n_clusters}")
    sigma2 = frame_uncertainty(var)
    if exclude is not None:
        sigma2 = np.where(np.asarray(exclude, bool), np.inf, sigma2)
    kept = lowest_uncertainty(sigma2, n_keep)
    rows, clusters = kmeans_representatives(pose_features(np.asarray(poses)[kept]), n_clusters, seed)
    order = np.argsort(kept[rows])
    return Selection(kept[rows][order], kept, sigma2, clusters[order])


def random_frames(n_frames: int, n_pick: int, seed: int = 0, exclude_nan: np.ndarray | None = None) -> Selection:
    """The random-selection baseline: ``n_pick`` frames drawn uniformly without replacement.

    Args:
        exclude_nan: optional ``(T,)`` bool of frames that cannot be pseudo-labeled (no prediction).
    """
    rng = np.random.default_rng(seed)
    pool = np.arange(n_frames) if exclude_nan is None else np.flatnonzero(~np.asarray(exclude_nan, bool))
    picked = np.sort(rng.choice(pool, size=min(int(n_pick), len(pool)), replace=False))
    return Selection(picked, pool, np.full(n_frames, np.nan), np.full(len(picked), -1))
