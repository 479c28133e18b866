"""Masking curricula follow the Appendix exactly; masks are exact in count and vectorized."""

import pytest
import torch

from methods.networks.masking import mask_patches, mask_views, patch_mask_ratio, views_to_mask
from methods.networks.method import MethodSpec, PatchMaskSpec, ViewMaskSpec

PAPER = PatchMaskSpec()


@pytest.mark.parametrize(
    "step,ratio", [(0, 0.0), (699, 0.0), (700, 0.1), (2850, 0.3), (5000, 0.5), (9000, 0.5), (700 + 4300 // 4, 0.2)]
)
def test_patch_ratio_curriculum(step, ratio):
    assert patch_mask_ratio(step, PAPER) == pytest.approx(ratio, abs=1e-12)


@pytest.mark.parametrize(
    "step,n_views,count",
    [
        (0, 6, 0),
        (799, 6, 0),
        (800, 6, 1),
        (2899, 6, 1),
        (2900, 6, 2),
        (4999, 6, 2),
        (2900, 2, 1),
        (5000, 2, 1),
        (5000, 3, 2),
    ],
)
def test_view_mask_curriculum(step, n_views, count):
    assert views_to_mask(step, n_views, ViewMaskSpec()) == count


def test_curricula_scale_with_the_profile():
    spec = MethodSpec("m", "mvt", patch_mask=PAPER, view_mask=ViewMaskSpec()).scaled(500)
    assert (spec.patch_mask.start, spec.patch_mask.end) == (70, 500)
    assert (spec.view_mask.one_from, spec.view_mask.two_from) == (80, 290)
    assert patch_mask_ratio(69, spec.patch_mask) == 0.0 and patch_mask_ratio(70, spec.patch_mask) == 0.1


@pytest.mark.parametrize("ratio", [0.1, 0.3, 0.5])
def test_patch_masks_exact_count_per_view(ratio):
    torch.manual_seed(0)
    images = torch.rand(4, 3, 3, 64, 80) + 0.1  # no zero pixels before masking
    out, mask = mask_patches(images, ratio, 16)
    assert mask.shape == (4, 3, 4, 5)
    assert (mask.sum((-1, -2)) == round(ratio * 20)).all()
    pixel = mask.repeat_interleave(16, -2).repeat_interleave(16, -1)[:, :, None].expand_as(out)
    assert (out[pixel] == 0).all() and torch.equal(out[~pixel], images[~pixel])
    # different views and samples draw different patches
    flat = mask.reshape(12, -1)
    assert len({tuple(r.tolist()) for r in flat}) > 1


def test_view_masks_exact_count():
    torch.manual_seed(0)
    images = torch.rand(16, 6, 3, 8, 8) + 0.1
    out, mask = mask_views(images, 2)
    assert (mask.sum(-1) == 2).all()
    assert (out[mask] == 0).all() and torch.equal(out[~mask], images[~mask])
    with pytest.raises(ValueError):
        mask_views(images[:, :2], 2)


def test_zero_ratio_is_identity():
    images = torch.rand(2, 2, 3, 32, 32)
    out, mask = mask_patches(images, 0.0, 16)
    assert out is images and not mask.any()
