"""Patch and view masking (paper Appendix "Patch and view masking"), vectorized over samples and views.

Patch masking zeroes whole ``p x p`` pixel patches of the input images before patchifying (an extreme
occlusion augmentation that makes the MVT read occluded parts from other views). Curriculum:

    ratio(t) = 0                                         t <  start
    ratio(t) = r0 + (r1 - r0) (t - start) / (end - start)  start <= t < end
    ratio(t) = r1                                        t >= end

with (start, end, r0, r1) = (700, 5000, 0.1, 0.5) in the paper's 5000-iteration recipe. Each view of
each sample masks exactly ``round(ratio * n_patches)`` patches chosen uniformly without replacement
(the ranks of i.i.d. uniform scores). View masking zeroes whole views: one random view per sample
from iteration 800, two from 2900 when V > 2 (never all views). Both are training-only: callers skip
them at validation and test.
"""

from __future__ import annotations

import torch
from jaxtyping import Float

from methods.networks.method import PatchMaskSpec, ViewMaskSpec

__all__ = ["patch_mask_ratio", "views_to_mask", "mask_patches", "mask_views"]


def patch_mask_ratio(step: int, spec: PatchMaskSpec | None) -> float:
    """Fraction of patches masked per view at training iteration ``step`` (0-based)."""
    if spec is None or step < spec.start:
        return 0.0
    r0, r1 = spec.ratio
    if step >= spec.end or spec.end <= spec.start:
        return float(r1)
    return float(r0 + (r1 - r0) * (step - spec.start) / (spec.end - spec.start))


def views_to_mask(step: int, n_views: int, spec: ViewMaskSpec | None) -> int:
    """Number of views masked per sample at iteration ``step``: 0, 1, or 2 (2 only when V > 2)."""
    if spec is None or n_views < 2 or step < spec.one_from:
        return 0
    return 2 if (step >= spec.two_from and n_views > 2) else 1


def _lowest_ranks(scores: torch.Tensor, count: int) -> torch.Tensor:
    """Boolean mask of the ``count`` smallest entries along the last axis (exactly ``count`` per row)."""
    order = scores.argsort(dim=-1)
    ranks = order.argsort(dim=-1)
    return ranks < count


def mask_patches(
    images: Float[torch.Tensor, "B V C H W"], ratio: float, patch: int, generator: torch.Generator | None = None
) -> tuple[Float[torch.Tensor, "B V C H W"], torch.Tensor]:
    """Zero ``round(ratio * n)`` random ``patch x patch`` patches in every view of every sample.

    Returns:
        ``(masked images, mask)`` with mask ``(B, V, H / patch, W / patch)`` True where zeroed.
    """
    b, v, _, h, w = images.shape
    gh, gw = h // patch, w // patch
    if gh * patch != h or gw * patch != w:
        raise ValueError(f"patch masking: image size {(h, w)} is not a multiple of the mask patch {patch}")
    count = int(round(ratio * gh * gw))
    if count <= 0:
        return images, torch.zeros(b, v, gh, gw, dtype=torch.bool, device=images.device)
    scores = torch.rand(b, v, gh * gw, device=images.device, generator=generator)
    mask = _lowest_ranks(scores, count).reshape(b, v, gh, gw)
    pixel = mask.repeat_interleave(patch, dim=-2).repeat_interleave(patch, dim=-1)
    return images * (~pixel)[:, :, None].to(images.dtype), mask


def mask_views(
    images: Float[torch.Tensor, "B V C H W"], count: int, generator: torch.Generator | None = None
) -> tuple[Float[torch.Tensor, "B V C H W"], torch.Tensor]:
    """Zero ``count`` random views of every sample. Returns ``(images, mask (B, V))``."""
    b, v = images.shape[:2]
    if count <= 0:
        return images, torch.zeros(b, v, dtype=torch.bool, device=images.device)
    if count >= v:
        raise ValueError(f"view masking: cannot mask {count} of {v} views")
    mask = _lowest_ranks(torch.rand(b, v, device=images.device, generator=generator), count)
    return images * (~mask)[:, :, None, None, None].to(images.dtype), mask
