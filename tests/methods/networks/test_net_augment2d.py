"""Per-view 2D augmentation: keypoints follow the pixels; photometric ops keep shape, range and rates."""

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from methods.networks.augment import coarse_mask, emboss, geometric, geometric_with_warp, outside_to_nan, photometric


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


def test_the_warp_maps_the_warped_images_points_back():
    """``Warp.to_source`` inverts the affine exactly and the elastic field to first order: a point found on
    the warped image maps back to where that content was, and the labels' images return to the labels."""
    torch.manual_seed(1)
    n, h, w = 256, 64, 64
    keypoints = torch.rand(n, 5, 2) * torch.tensor([w - 1.0, h - 1.0])
    images = torch.rand(n, 1, h, w)
    _, moved, warp = geometric_with_warp(images, keypoints)
    assert warp.displacement is not None and warp.affine.shape == (n, 2, 3)
    ok = torch.isfinite(moved).all(-1)
    back = warp.to_source(moved)
    assert torch.isnan(back[~ok]).all() and ok.float().mean() > 0.7
    err = (back[ok] - keypoints[ok]).norm(dim=-1)
    assert (moved[ok] - keypoints[ok]).norm(dim=-1).max() > 5  # the warps do move the points
    assert float(err.median()) < 0.05 and float(err.max()) < 0.5  # the elastic label move is first order
    # the affine alone (an oracle: OpenCV's inverse of the same 2x3 matrix) is exact
    bare = type(warp)(warp.affine, None)
    no_elastic = torch.einsum("nij,nkj->nki", warp.affine[:, :, :2], keypoints) + warp.affine[:, None, :, 2]
    inverse = torch.from_numpy(np.stack([cv2.invertAffineTransform(m) for m in warp.affine.double().numpy()]))
    expected = torch.einsum("nij,nkj->nki", inverse[:, :, :2], no_elastic.double()) + inverse[:, None, :, 2]
    torch.testing.assert_close(bare.to_source(no_elastic).double(), expected, atol=1e-3, rtol=0)
    torch.testing.assert_close(expected.float(), keypoints, atol=1e-3, rtol=0)


def test_outside_to_nan():
    kp = torch.tensor([[[-0.6, 3.0], [0.0, 0.0], [31.5, 15.5], [31.6, 2.0]]])
    out = outside_to_nan(kp, (16, 32))
    assert torch.isnan(out[0, :, 0]).tolist() == [True, False, False, True]


def _spy(monkeypatch, owner, name: str) -> list[tuple]:
    """Record the arguments of every call to ``owner.name`` (positional, then keyword in call order), which still
    runs."""
    calls = []
    real = getattr(owner, name)

    def spy(*args, **kwargs):
        calls.append(args + tuple(kwargs.values()))
        return real(*args, **kwargs)

    monkeypatch.setattr(owner, name, spy)
    return calls


def _all_drawn(values: torch.Tensor) -> bool:
    """One draw per entry: (almost) no two equal, where one shared draw would make them all equal."""
    return torch.unique(values).numel() > 0.99 * values.numel()


def _binomial_ok(count: int, n: int, p: float) -> bool:
    """``count`` is within 5 standard deviations of Binomial(n, p)."""
    return abs(count - n * p) < 5 * np.sqrt(n * p * (1 - p))


def test_photometric_shape_range_and_per_image_draws(monkeypatch):
    """Each op hits its own Bernoulli(p) subset and every image draws its own parameters, with the
    probabilities and ranges of the Appendix table (module docstring of `augment`)."""
    import kornia.enhance
    import kornia.filters

    from methods.networks import augment

    blur = _spy(monkeypatch, kornia.filters, "motion_blur")
    equalize = _spy(monkeypatch, kornia.enhance, "equalize")
    embossed = _spy(monkeypatch, augment, "emboss")
    masks = _spy(monkeypatch, augment, "coarse_mask")
    torch.manual_seed(0)
    n = 1000
    images = torch.rand(n, 3, 16, 16)
    before = images.clone()
    out = photometric(images)
    assert out.shape == images.shape and out.dtype == images.dtype
    assert out.min() >= 0 and out.max() <= 1
    assert torch.equal(images, before)  # the input batch is not modified in place

    ((x, kernel, angle, direction, border),) = blur  # MotionBlur(k=5, angle=90), p=0.5
    m = x.shape[0]
    assert _binomial_ok(m, n, 0.5) and kernel == 5 and border == "constant"
    assert angle.shape == direction.shape == (m,) and torch.all(angle == 90.0)
    assert direction.min() >= -1 and direction.max() <= 1 and _all_drawn(direction)
    assert abs(float(direction.std()) - 2 / np.sqrt(12)) < 0.05  # U(-1, 1)

    ((x,),) = equalize  # AllChannelsHistogramEqualization, p=0.1
    assert _binomial_ok(x.shape[0], n, 0.1)

    ((x, alpha, strength),) = embossed  # Emboss(alpha=(0, 0.5), strength=(0.5, 1.5)), p=0.1
    m = x.shape[0]
    assert _binomial_ok(m, n, 0.1)
    assert alpha.shape == (m,) and alpha.min() >= 0 and alpha.max() <= 0.5 and _all_drawn(alpha)
    assert strength.shape == (m,) and strength.min() >= 0.5 and strength.max() <= 1.5 and _all_drawn(strength)
    assert abs(float(alpha.mean()) - 0.25) < 0.05 and abs(float(strength.mean()) - 1.0) < 0.1

    # CoarseDropout(p=0.02, size_percent=0.3, per channel), then CoarseSalt and CoarsePepper
    # (p=0.01, size_percent U(0.05, 0.1) drawn per image, one mask for all channels)
    (dropout, salt, pepper) = masks
    assert dropout[:4] == (n, 16, 16, 0.02) and torch.all(dropout[4] == 0.3) and dropout[5] == 3
    for call in (salt, pepper):
        assert call[:4] == (n, 16, 16, 0.01) and call[5] == 1
        size = call[4]
        assert size.shape == (n,) and size.min() >= 0.05 and size.max() <= 0.1 and _all_drawn(size)
    assert not torch.equal(salt[4], pepper[4])


def test_photometric_masks_have_the_configured_rates(monkeypatch):
    """On a constant gray batch, with blur, equalization and emboss switched off, only the coarse
    masks act: pixels become 0 (dropout, pepper) or 1 (salt) at the configured rates, half the
    dropouts per channel, and copies of one image come out differently (per-image draws)."""
    import kornia.enhance
    import kornia.filters

    from methods.networks import augment

    monkeypatch.setattr(kornia.filters, "motion_blur", lambda x, *args: x)
    monkeypatch.setattr(kornia.enhance, "equalize", lambda x: x)
    monkeypatch.setattr(augment, "emboss", lambda x, alpha, strength: x)
    torch.manual_seed(0)
    n = 2000
    images = torch.full((n, 3, 48, 48), 0.5)
    out = photometric(images)
    assert set(torch.unique(out).tolist()) == {0.0, 0.5, 1.0}
    p_drop, p_salt, p_pepper = 0.5 * 0.02, 0.5 * 0.01, 0.5 * 0.01  # image coin (p=0.5) x mask rate
    salt = float((out == 1).all(1).float().mean())  # salt, unless pepper covered it afterwards
    assert abs(salt / (p_salt * (1 - p_pepper)) - 1) < 0.3
    zero = float((out == 0).float().mean())  # per channel: pepper, or a dropout that salt did not cover
    assert abs(zero / (p_pepper + (1 - p_pepper) * (1 - p_salt) * p_drop) - 1) < 0.15
    mixed = (out.amax(1) != out.amin(1)).flatten(1).any(1).float().mean()  # per-channel dropout: 0.5 x 0.5
    assert abs(float(mixed) - 0.25) < 0.05
    changed = (out != images).flatten(1).any(1)
    distinct = torch.unique(out[changed].flatten(1), dim=0).shape[0]
    assert changed.sum() > n // 4 and distinct > 0.8 * int(changed.sum())  # one draw per batch: all equal


def test_photometric_augmentation_in_the_training_step_moves_no_label():
    """Only the geometric set moves labels: a photometric-only method's step changes images, not keypoints."""
    from types import SimpleNamespace

    from methods.networks.module import PoseModule
    from methods.networks.mvt import make_method

    torch.manual_seed(0)
    method = make_method("mvt")
    assert method.photometric_augment and not method.geometric_augment
    stub = SimpleNamespace(method=method, global_step=0, mask_patch=8, device=torch.device("cpu"))
    keypoints = torch.rand(4, 2, 3, 2) * 40
    keypoints[0, 1, 2] = float("nan")
    batch = {"images": torch.full((4, 2, 3, 48, 48), 128, dtype=torch.uint8), "keypoints": keypoints.clone()}
    augmented, moved, warp = PoseModule._augment(stub, batch)
    assert warp is None
    torch.testing.assert_close(moved, keypoints, rtol=0, atol=0, equal_nan=True)
    assert augmented.shape == (4, 2, 3, 48, 48) and not torch.equal(augmented, batch["images"].float() / 255)


def test_coarse_mask_rate_and_block_size():
    torch.manual_seed(0)
    mask = coarse_mask(200, 40, 40, 0.02, torch.full((200,), 0.3), 1, device="cpu")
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
