"""3D loss (paper Appendix "3D loss"): pairwise triangulation of the predictions against the
triangulated ground truth.

For every sample b and keypoint k, the ground truth ``X_bk`` is the pairwise-DLT triangulation of the
labels with the median over camera pairs, computed in the data pipeline (`methods.networks.data`,
numpy, once per frame; after 3D augmentation it is the augmented 3D pose itself). The soft-argmax
predictions are triangulated for *every* camera pair p (differentiable, through the shared torch
geometry), and

    L_3D = mean_{b, k, p : X_bk finite, both views of p labeled} |X^p_bk - X_bk|^2 / (3 e_b^2)

with ``e_b`` the extent of sample b's ground-truth pose (its largest max - min over the axes). Dividing
by the pose extent measures the error in units of the animal's size, so one weight (e^0.3 in the
paper) suits rigs calibrated in mm or m alike. Keypoints whose ground truth is NaN (fewer than two
labeled views, e.g. after augmentation moved them out of frame) are excluded, and so is every camera pair
that holds a view whose label is NaN or outside the (augmented) frame: the paper excludes such points "from
triangulation and loss computation". Samples without a rig contribute nothing.

Under per-view geometric augmentation (``calibrated_augment=per_view``) each view's image was warped on its
own, which the rig's camera models do not express; the module maps each view's predictions back through its
warp (`augment.Warp.to_source`) before they are triangulated here against the un-augmented labels' 3D pose.

With ``normalize=False`` and no cap (the method's ``loss_3d: paper``) it is the paper's loss exactly: the
plain mean over keypoints and camera pairs of the pair's MSE to the ground truth, in the calibration's units²
(``L = mean_{b, k, p} |X^p_bk - X_bk|^2 / 3``). The pose-extent normalisation and the per-pair cap are this
suite's additions (``loss_3d: suite``, the default).

``cap`` (the method's ``loss_3d_cap``) truncates the quadratic per camera pair: a pair whose squared
error exceeds ``cap`` extents² adds ``cap`` and no gradient. Without it (the paper's rule) a pair of
nearly parallel rays, or one view's grossly wrong peak, gives a 3D error of many pose extents whose gradient
outweighs the heatmap loss's whatever the weight (Adam normalizes the step, so the weight does not tame a
dominant term): at profile=cpu, MVT + 3D loss then leaves the pose (val error 8.5 px at step 100 for MVT,
16 px with the 3D loss at weight e^0.3, 10 px at e^-6, and 22-27 px from step 500 at any weight). With the
cap at 0.05 the validation curve follows MVT's.
"""

from __future__ import annotations

import itertools

import torch
from jaxtyping import Float

from methods.geometry import RigArrays, triangulate_pairwise

__all__ = ["rig_from_batch", "to_original", "triangulation_loss"]


def rig_from_batch(batch: dict[str, torch.Tensor], dtype=torch.float64) -> RigArrays:
    """Per-sample rigs shaped ``(B, 1, V, ...)`` so they broadcast against points ``(B, K, ...)``."""
    return RigArrays(*(batch[k][:, None].to(dtype) for k in ("cam_K", "cam_dist", "cam_rvec", "cam_tvec")))


def to_original(
    xy_net: Float[torch.Tensor, "B V K 2"], orig_from_net: Float[torch.Tensor, "B V 2 3"]
) -> Float[torch.Tensor, "B V K 2"]:
    """Network pixels -> original (full-frame) pixels with the per-view affine maps."""
    a = orig_from_net.to(xy_net.dtype)
    return torch.einsum("bvij,bvkj->bvki", a[..., :2], xy_net) + a[..., None, :, 2]


def triangulation_loss(
    pred_uv: Float[torch.Tensor, "B V K 2"],
    truth: Float[torch.Tensor, "B K 3"],
    cams: RigArrays,
    has_rig: torch.Tensor | None = None,
    view_valid: torch.Tensor | None = None,
    cap: float | None = None,
    *,
    normalize: bool = True,
) -> Float[torch.Tensor, ""]:
    """The extent-normalized pairwise 3D MSE above (``normalize=False``: in the calibration's units).

    Args:
        pred_uv: predicted original-frame pixels (finite; gradients flow back to them).
        truth: ground-truth 3D points (the labels' pairwise triangulation), NaN = excluded.
        cams: per-sample rigs ``(B, 1, V, ...)`` (:func:`rig_from_batch`), float64 recommended.
        has_rig: ``(B,)`` bool, samples without calibration are skipped.
        view_valid: ``(B, V, K)`` bool, the views whose label of the keypoint is finite and inside the
            (augmented) frame; a camera pair counts only where both of its views are valid (None: all pairs).
        cap: truncate each pair's normalized squared error here (no gradient above); None: no cap.
        normalize: divide by the squared pose extent (False with ``cap=None``: the paper's plain MSE).

    Returns:
        A scalar; exactly 0 (still attached to the graph) when no keypoint has a finite ground truth.
    """
    dtype = cams.K.dtype
    if has_rig is not None:
        keep = has_rig.to(torch.bool)
        if not bool(keep.any()):
            return pred_uv.sum() * 0.0
        if not bool(keep.all()):
            pred_uv, truth = pred_uv[keep], truth[keep]
            cams = RigArrays(*(a[keep] for a in cams))
            view_valid = view_valid[keep] if view_valid is not None else None
    truth = truth.to(dtype)
    # two Newton steps from the w = 1 solution already land on the homogeneous DLT point to well below a
    # pixel for noisy predictions (all pairs in one batched solve); more steps cost time, not accuracy here
    pairs = triangulate_pairwise(pred_uv.transpose(1, 2).to(dtype), cams, reduce=False, refine_steps=2)  # (B, K, P, 3)
    n_views = pred_uv.shape[1]
    pair_views = torch.tensor(list(itertools.combinations(range(n_views), 2)), device=pred_uv.device)  # (P, 2)
    if view_valid is None:
        pair_ok = torch.ones(pairs.shape[:-1], dtype=torch.bool, device=pred_uv.device)  # (B, K, P)
    else:
        valid = view_valid.to(torch.bool).transpose(1, 2)  # (B, K, V)
        pair_ok = valid[..., pair_views[:, 0]] & valid[..., pair_views[:, 1]]
    finite = torch.isfinite(truth).all(-1) & pair_ok.any(-1)  # (B, K)
    filled = torch.where(finite[..., None], truth, torch.zeros_like(truth))
    high = filled.masked_fill(~finite[..., None], -torch.inf).amax(1)
    low = filled.masked_fill(~finite[..., None], torch.inf).amin(1)
    extent = (high - low).amax(-1)  # (B,)
    ok_sample = torch.isfinite(extent) & (extent > 0)
    weight = (finite & ok_sample[:, None]).to(dtype)  # (B, K)
    scale = torch.where(ok_sample, extent, torch.ones_like(extent)) ** 2
    if not normalize:
        weight = finite.to(dtype)  # any sample with a finite ground truth counts, whatever its extent
        scale = torch.ones_like(scale)
    sq = (pairs - filled[:, :, None, :]) ** 2
    sq = torch.where(pair_ok[..., None], sq, torch.zeros_like(sq))  # a pair with an unlabeled view: no loss
    n_pairs = pair_ok.sum(-1).clamp_min(1).to(dtype)
    per_pair = sq.mean(-1) / scale[:, None, None]  # (B, K, P): mean over xyz, in pose extents²
    if cap is not None:
        per_pair = torch.where(per_pair <= cap, per_pair, torch.full_like(per_pair, float(cap)))
    per_point = per_pair.sum(-1) / n_pairs  # (B, K): mean over the valid pairs
    per_point = torch.where(weight > 0, per_point, torch.zeros_like(per_point))
    total = per_point.sum() / weight.sum().clamp_min(1.0)
    return total.to(pred_uv.dtype)
