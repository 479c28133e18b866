"""Per-view 2D augmentation: keypoints follow the pixels; photometric ops keep shape, range and rates."""

import numpy as np
import torch
import torch.nn.functional as F

from methods.networks.augment import coarse_mask, emboss, geometric, outside_to_nan, photometric


def test_geometric_keypoints_follow_the_pixels():
    torch.manual_seed(0)
    n = 64
    images = torch.zeros(n, 1, 64, 64)
    images[:, 0, 30, 22] = 1.0
    images = F.conv2d(images, torch.ones(1, 1, 3, 3) / 9, padding=1)
    keypoints = torch.tensor([[22.0, 30.0]]).repeat(n, 1, 1)
    warped, moved = geometric(images, keypoints)
    ys, xs = torch.meshgrid(torch.arange(64.0), torch.arange(64.0), indexing="ij")
    mass = warped[:, 0].sum((-1, -2))
    centroid = torch.stack([(warped[:, 0] * xs).sum((-1, -2)), (warped[:, 0] * ys).sum((-1, -2))], -1) / mass[:, None]
    ok = torch.isfinite(moved[:, 0, 0])
    assert ok.sum() > n // 2
    moved_any = (moved[ok, 0] - keypoints[ok, 0]).norm(dim=-1) > 1.0
    assert moved_any.sum() > 5  # the augmentation does move things
    assert (centroid[ok] - moved[ok, 0]).abs().max() < 0.2


def test_outside_to_nan():
    kp = torch.tensor([[[-0.6, 3.0], [0.0, 0.0], [31.5, 15.5], [31.6, 2.0]]])
    out = outside_to_nan(kp, (16, 32))
    assert torch.isnan(out[0, :, 0]).tolist() == [True, False, False, True]


def test_photometric_shape_range_and_per_image_draws():
    torch.manual_seed(0)
    images = torch.rand(32, 3, 32, 32)
    out = photometric(images)
    assert out.shape == images.shape and out.min() >= 0 and out.max() <= 1
    changed = (out - images).abs().flatten(1).amax(-1) > 1e-6
    assert 0 < changed.sum() < 32 or changed.all()


def test_coarse_mask_rate_and_block_size():
    torch.manual_seed(0)
    mask = coarse_mask(200, 40, 40, 0.02, torch.full((200,), 0.3), 1, "cpu")
    assert abs(float(mask.mean()) - 0.02) < 0.005
    cell = np.arange(40) * 12 // 40  # a 12x12 grid on 40 px: constant over ~3.3 px blocks
    same = np.flatnonzero(cell[1:] == cell[:-1])
    assert torch.equal(mask[:, 0, same], mask[:, 0, same + 1])
    assert torch.equal(mask[:, 0, :, same], mask[:, 0, :, same + 1])


def test_emboss_identity_at_zero_alpha_and_kernel_at_one():
    images = torch.rand(2, 3, 8, 8)
    assert torch.allclose(emboss(images, torch.zeros(2), torch.ones(2)), images)
    flat = torch.full((1, 1, 8, 8), 0.3)
    np.testing.assert_allclose(emboss(flat, torch.ones(1), torch.ones(1)).numpy(), 0.3, atol=1e-6)  # kernel sums to 1
