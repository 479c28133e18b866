"""From a post-processed video to pseudo-labels: which frames, and their 2D labels in every view.

`pseudo_labels` takes one video's post-processor output (`methods.postprocess.PostprocessResult`),
picks frames with `methods.distill.selection` (quality + k-means diversity, or the random baseline)
and returns the picked frames' 2D means as labels. Which uncertainty ranks the frames follows the
Appendix: the posterior predictive variance when the post-processor has one (`uncertainty="posterior"`),
the ensemble variance otherwise (`"ensemble"`, e.g. for the ensemble-median baseline).
"""

from __future__ import annotations

from typing import Literal, NamedTuple

import numpy as np
from jaxtyping import Float, Int

from methods.distill.selection import Selection, pca_latent, random_frames, select_frames
from methods.geometry import RigArrays, triangulate_pairwise

__all__ = ["PseudoLabels", "video_poses", "pseudo_labels", "geometric_consistency"]


class PseudoLabels(NamedTuple):
    """Pseudo-labels of one video.

    Attributes:
        frames: ``(N,)`` video frame indices, sorted.
        xy: ``(N, V, K, 2)`` labels in the video's pixels (the post-processor means).
        var: ``(N, V, K, 2)`` their variances (px², what ranked them).
        selection: the full `Selection` (kept frames, per-frame sigma2_max, clusters).
    """

    frames: Int[np.ndarray, " picked"]
    xy: Float[np.ndarray, "picked views keypoints 2"]
    var: Float[np.ndarray, "picked views keypoints 2"]
    selection: Selection


def video_poses(result, rig=None, n_latent: int = 3) -> Float[np.ndarray, "time keypoints dims"]:
    """The 3D pose of every frame for the diversity stage.

    Calibrated (``rig`` given): the post-processor's world points when it has them (nonlinear EKS,
    Anipose), else the means triangulated pairwise. Uncalibrated: the smoother's latent (the linear
    EKS's 3D PCA space) when present, else a per-keypoint PCA of the means.
    """
    if rig is not None:
        if result.points3d is not None:
            return np.asarray(result.points3d, float)
        return triangulate_pairwise(np.swapaxes(np.asarray(result.mean, float), 1, 2), RigArrays.from_rig(rig))
    if result.latent is not None:
        return np.asarray(result.latent, float)
    return pca_latent(result.mean, n_latent)


def pseudo_labels(
    result,
    *,
    n_keep: int,
    n_clusters: int,
    rig=None,
    n_latent: int = 3,
    selector: Literal["kmeans", "random"] = "kmeans",
    uncertainty: Literal["posterior", "ensemble"] = "posterior",
    seed: int = 0,
    exclude: np.ndarray | None = None,
) -> PseudoLabels:
    """Pick a video's pseudo-labeled frames.

    Args:
        result: the video's `PostprocessResult` (``mean``, ``var``, ``ens_var``, ...; ``(T, V, K, 2)``).
        n_keep: N_f, frames kept by the quality filter (``kmeans`` only).
        n_clusters: N_v, frames picked (for ``random``: the count drawn).
        rig: the video's cameras (views' order) for calibrated data, else None.
        n_latent: latent dimension of the PCA pose of uncalibrated data.
        selector: ``kmeans`` (the paper's two stages) or ``random`` (the baseline: uniform over frames
            with a prediction in every view).
        uncertainty: which variance ranks the frames.
        seed: k-means initialization / random draw.
        exclude: optional ``(T,)`` bool of frames that must not become pseudo-labels (instants that are
            already labeled, in the training or the test set).
    """
    mean = np.asarray(result.mean, float)
    var = np.asarray(result.var if uncertainty == "posterior" else result.ens_var, float)
    if selector == "kmeans":
        selection = select_frames(var, video_poses(result, rig, n_latent), n_keep, n_clusters, seed, exclude)
    elif selector == "random":
        missing = ~np.isfinite(mean).all(axis=(1, 2, 3))
        if exclude is not None:
            missing |= np.asarray(exclude, bool)
        selection = random_frames(len(mean), n_clusters, seed, exclude_nan=missing)
    else:
        raise ValueError(f"selector must be 'kmeans' or 'random', got {selector!r}")
    frames = selection.frames
    return PseudoLabels(frames, mean[frames], var[frames], selection)


def geometric_consistency(
    xy: Float[np.ndarray, "time views keypoints 2"], rig
) -> Float[np.ndarray, "time views keypoints 2"]:
    """Triangulate one model's predictions (pairwise DLT, median over pairs) and reproject into every view.

    The "distilled + triangulation" step: Anipose-style triangulation of a one-member ensemble.
    """
    # lazy: methods.postprocess (JAX, optax), only for the distilled + triangulation step
    from methods.postprocess import pairwise_triangulation

    return pairwise_triangulation(np.asarray(xy, float)[None], None, rig).mean
