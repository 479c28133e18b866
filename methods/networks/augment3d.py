"""3D augmentation for calibrated rigs (paper Appendix "3D augmentations"), one sample at a time.

1. Triangulate the labels (pairwise DLT, median over pairs: the shared geometry).
2. Scale about the median, ``X' = s (X - m) + m`` with ``s ~ U(0.8, 1.2)``; translate by
   ``u * extent`` per axis with ``u ~ U(-0.25, 0.25)`` and ``extent = max - min`` of the pose along
   that axis (so the animal moves by at most a quarter of its size). Cameras stay fixed.
3. Reproject ``X`` and ``X'`` into every view and fit, per view, the similarity transform
   ``A_v`` (rotation, uniform scale, translation) from the original to the augmented 2D points by least
   squares (`fit_similarity`); the caller warps view v's image by ``A_v``.
4. Labels: with ``spec.labels == "reprojected"`` the reprojections of ``X'`` (the paper's wording;
   exactly consistent in 3D); with ``"affine"`` (default) ``A_v`` applied to the original labels,
   exactly where the warped image shows the keypoint (a similarity cannot follow perspective
   exactly, see `Augment3DSpec`). A label whose keypoint could not be triangulated (seen in fewer
   than two views) always moves with ``A_v``. Unlabeled entries stay NaN; the caller NaNs labels
   that leave the frame and takes ``X'`` as the 3D loss's ground truth where two views still see the
   keypoint.

The affine is fitted between reprojections of the triangulated points rather than the raw labels, so
it exists in every view that sees at least two triangulated keypoints, labeled there or not.
"""

from __future__ import annotations

import numpy as np
from jaxtyping import Float

from methods.geometry import RigArrays, nanmedian, project_points, triangulate_pairwise
from methods.networks.method import Augment3DSpec

__all__ = ["augment_3d", "apply_affine", "fit_similarity"]


def apply_affine(a: Float[np.ndarray, "*V 2 3"], xy: Float[np.ndarray, "*V K 2"]) -> Float[np.ndarray, "*V K 2"]:
    """``A [x, y, 1]^T`` for every point (NaN stays NaN)."""
    return np.einsum("...ij,...kj->...ki", a[..., :2], xy) + a[..., None, :, 2]


def fit_similarity(
    src: Float[np.ndarray, "V K 2"], dst: Float[np.ndarray, "V K 2"]
) -> tuple[Float[np.ndarray, "V 2 3"], np.ndarray]:
    """Least-squares similarity (rotation, uniform scale, translation) from ``src`` to ``dst`` in every view at
    once, over the points finite in both (closed form: with centred points as complex numbers z, w the best
    ``a = s e^{i theta}`` is ``sum conj(z) w / sum |z|^2``).

    Returns ``(A (V, 2, 3), fitted (V,))``; ``fitted`` is False where fewer than two points are usable or they
    coincide (A is then the identity). The same optimum as `cv2.estimateAffinePartial2D`'s refinement when every
    point is an inlier of its RANSAC (within 3 px), as on distant cameras. Under strong perspective RANSAC drops
    points and fits the rest, and least squares follows the 3D move better: on a 4-camera ring at 640x480,
    f = 600 px, 12 keypoints of spread 0.6, the affine labels lie 1.25 px from the reprojection of the moved
    3D pose on average against RANSAC's 1.30 (camera distance 6) and 2.90 against 3.24 (distance 4); identical
    at distance 12. It also costs a fraction of OpenCV's 0.17 ms a view (a third of the 3D augmentation's time).
    """
    ok = np.isfinite(src).all(-1) & np.isfinite(dst).all(-1)  # (V, K)
    weight = ok.astype(np.float64)
    count = weight.sum(-1)  # (V,)
    src0 = np.where(ok[..., None], src, 0.0)
    dst0 = np.where(ok[..., None], dst, 0.0)
    mean_src = src0.sum(1) / np.maximum(count, 1.0)[:, None]
    mean_dst = dst0.sum(1) / np.maximum(count, 1.0)[:, None]
    z = (src0 - mean_src[:, None]) * weight[..., None]
    w = (dst0 - mean_dst[:, None]) * weight[..., None]
    norm = (z**2).sum((1, 2))
    fitted = (count >= 2) & (norm > 1e-24 * (src0**2).sum((1, 2)))  # points that coincide (to rounding): none
    safe = np.where(fitted, norm, 1.0)
    a = (z[..., 0] * w[..., 0] + z[..., 1] * w[..., 1]).sum(1) / safe
    b = (z[..., 0] * w[..., 1] - z[..., 1] * w[..., 0]).sum(1) / safe
    rot = np.stack([np.stack([a, -b], -1), np.stack([b, a], -1)], -2)  # (V, 2, 2)
    shift = mean_dst - np.einsum("vij,vj->vi", rot, mean_src)
    out = np.concatenate([rot, shift[..., None]], axis=-1)
    fitted &= np.isfinite(out).all((1, 2))
    identity = np.tile(np.eye(2, 3), (len(ok), 1, 1))
    return np.where(fitted[:, None, None], out, identity), fitted


def augment_3d(
    labels: Float[np.ndarray, "views keypoints 2"],
    cams: RigArrays,
    spec: Augment3DSpec,
    rng: np.random.Generator,
    points: Float[np.ndarray, "keypoints 3"] | None = None,
) -> tuple[Float[np.ndarray, "views keypoints 2"], Float[np.ndarray, "views 2 3"], Float[np.ndarray, "keypoints 3"]]:
    """One random 3D scale-and-translate of a labeled instance.

    Args:
        labels: full-frame pixel labels ``(V, K, 2)`` in the rig's cameras, NaN = unlabeled.
        cams: the rig (numpy float64).
        spec: scale range and translation fraction.
        rng: the random source.
        points: the labels' triangulation ``(K, 3)`` when the caller has it already.

    Returns:
        ``(labels', A, X')``: augmented labels ``(V, K, 2)`` (not yet checked against the frame), the
        per-view affine maps ``(V, 2, 3)`` (original -> augmented full-frame pixels; identity for a
        view where fewer than two points project) and the augmented 3D points ``(K, 3)`` (NaN where
        the labels did not triangulate).
    """
    labels = np.asarray(labels, dtype=np.float64)
    n_views = labels.shape[0]
    identity = np.tile(np.eye(2, 3), (n_views, 1, 1))
    if points is None:
        points = triangulate_pairwise(np.swapaxes(labels, 0, 1), cams)  # (K, 3)
    finite = np.isfinite(points).all(-1)
    scale = rng.uniform(*spec.scale)
    shift_fraction = rng.uniform(-spec.translate, spec.translate, size=3)
    if finite.sum() < 2:
        return labels.copy(), identity, points.copy()
    good = points[finite]
    median = nanmedian(good, axis=0)
    extent = good.max(0) - good.min(0)
    moved = (points - median) * scale + median + shift_fraction * extent
    # one projection of both point sets (the camera rotations are built once)
    both = project_points(np.concatenate([good, np.where(finite[:, None], moved, 0.0)]), cams)
    before, after_all = both[: len(good)], both[len(good) :]  # (Kf, V, 2), (K, V, 2)
    after = after_all[finite]
    affines, _ = fit_similarity(np.swapaxes(before, 0, 1), np.swapaxes(after, 0, 1))  # identity where unfitted
    out = apply_affine(affines, labels)  # untriangulated keypoints follow the view's affine
    if spec.labels == "reprojected":
        reproj = np.swapaxes(after_all, 0, 1)  # (V, K, 2)
        use = finite[None, :] & np.isfinite(labels).all(-1)
        out[use] = reproj[use]
    return out, affines, np.where(finite[:, None], moved, np.nan)
