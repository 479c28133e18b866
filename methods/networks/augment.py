"""Per-view 2D augmentation on batches, on the training device (paper Appendix "3D augmentations").

The paper used imgaug (unmaintained, broken with numpy 2). Here kornia provides the motion blur,
histogram equalization, Gaussian smoothing and the affine warp; the imgaug-specific ones (coarse
dropout / salt / pepper, emboss) are a few lines of torch with imgaug's semantics. Every view of
every sample draws its own parameters.

Photometric (every model), with imgaug's parameters and probabilities p:
    MotionBlur(k=5, angle=90)                          p=0.5
    CoarseDropout(p=0.02, size_percent=0.3, per_channel=0.5)   p=0.5
    CoarseSalt(p=0.01, size_percent=(0.05, 0.1))       p=0.5
    CoarsePepper(p=0.01, size_percent=(0.05, 0.1))     p=0.5
    AllChannelsHistogramEqualization()                 p=0.1
    Emboss(alpha=(0, 0.5), strength=(0.5, 1.5))        p=0.1
Geometric (single-view models), moving the keypoints with the pixels:
    Affine(rotation=(-25, 25))                         p=0.4
    ElasticTransformation(alpha=(0, 10), sigma=5)      p=0.5
    CropAndPad(percent=(-0.15, 0.15), keep_size=False) p=0.4  (then resized back to the network size)
Rotation and crop-and-pad compose into one affine warp per image; a keypoint that leaves the image
becomes NaN. Images are float in [0, 1], ``(N, 3, H, W)``; keypoints ``(N, K, 2)`` network pixels.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from jaxtyping import Float

__all__ = [
    "Warp",
    "photometric",
    "geometric",
    "geometric_with_warp",
    "augment_views",
    "LoaderAugment",
    "warp_of_batch",
    "emboss",
    "coarse_mask",
    "outside_to_nan",
]


def _coin(n: int, p: float, device) -> torch.Tensor:
    return torch.rand(n, device=device) < p


def coarse_mask(
    n: int, h: int, w: int, p: float, size_percent: torch.Tensor, channels: int, *, device
) -> Float[torch.Tensor, "n channels h w"]:
    """imgaug's coarse mask: Bernoulli(p) drawn on a grid of ``size_percent`` of the image size, upsampled
    by nearest neighbour (so masked blocks are about ``1 / size_percent`` pixels wide).

    Args:
        size_percent: ``(n,)`` relative grid size per image (vectorized: each image its own grid).
        channels: 1 (shared by all channels) or C (per channel).
    """
    gh = torch.clamp((size_percent * h).round(), min=1).long()  # (n,)
    gw = torch.clamp((size_percent * w).round(), min=1).long()
    max_h, max_w = int(gh.max()), int(gw.max())
    grid = (torch.rand(n, channels, max_h, max_w, device=device) < p).float()
    rows = (torch.arange(h, device=device)[None] * gh[:, None] // h).clamp(max=max_h - 1)  # (n, h)
    cols = (torch.arange(w, device=device)[None] * gw[:, None] // w).clamp(max=max_w - 1)  # (n, w)
    grid = torch.gather(grid, 2, rows[:, None, :, None].expand(n, channels, h, max_w))
    return torch.gather(grid, 3, cols[:, None, None, :].expand(n, channels, h, w))


def emboss(images: Float[torch.Tensor, "N C H W"], alpha: torch.Tensor, strength: torch.Tensor) -> torch.Tensor:
    """imgaug's Emboss: kernel ``[[-1-s, -s, 0], [-s, 1, s], [0, s, 1+s]]``, blended with weight alpha."""
    n, c, h, w = images.shape
    s = strength.view(n, 1, 1)
    base = torch.tensor([[-1.0, -1.0, 0.0], [-1.0, 0.0, 1.0], [0.0, 1.0, 1.0]], device=images.device)
    centre = torch.zeros(3, 3, device=images.device)
    centre[1, 1] = 1.0
    kernel = centre[None] + s * base[None]  # (n, 3, 3)
    weight = kernel[:, None].repeat_interleave(c, dim=0)  # (n*c, 1, 3, 3)
    out = F.conv2d(F.pad(images.reshape(1, n * c, h, w), (1, 1, 1, 1), mode="replicate"), weight, groups=n * c)
    out = out.reshape(n, c, h, w).clamp(0.0, 1.0)
    a = alpha.view(n, 1, 1, 1)
    return (1.0 - a) * images + a * out


def _subset(images: torch.Tensor, p: float, fn) -> torch.Tensor:
    """Apply ``fn(images[chosen], chosen_count)`` to a Bernoulli(p) subset of the batch."""
    chosen = torch.nonzero(_coin(images.shape[0], p, images.device)).flatten()
    if chosen.numel() == 0:
        return images
    out = images.clone()
    out[chosen] = fn(images[chosen], chosen.numel())
    return out


def photometric(images: Float[torch.Tensor, "N C H W"]) -> Float[torch.Tensor, "N C H W"]:
    """The Appendix's photometric set, each image its own draw (see module docstring).

    kornia's functional ops are applied to the drawn subset directly (its augmentation containers cost
    more than the ops at these image sizes).
    """
    # lazy: kornia (on top of torch), only for the photometric augmentations
    from kornia.enhance import equalize
    from kornia.filters import motion_blur

    n, c, h, w = images.shape
    dev = images.device

    def blur(x: torch.Tensor, m: int) -> torch.Tensor:  # MotionBlur(k=5, angle=90), direction U(-1, 1)
        return motion_blur(x, 5, torch.full((m,), 90.0, device=dev), torch.rand(m, device=dev) * 2 - 1, "constant")

    x = _subset(images, 0.5, blur)
    # CoarseDropout(p=0.02, size_percent=0.3, per_channel=0.5): half the images drop per channel
    drop = coarse_mask(n, h, w, 0.02, torch.full((n,), 0.3, device=dev), c, device=dev)
    shared = ~_coin(n, 0.5, dev)
    drop = torch.where(shared.view(n, 1, 1, 1), drop[:, :1].expand_as(drop), drop)
    x = x * (1.0 - _coin(n, 0.5, dev).float().view(n, 1, 1, 1) * drop)
    for value in (1.0, 0.0):  # CoarseSalt, then CoarsePepper: p=0.01, size_percent U(0.05, 0.1)
        hit = _coin(n, 0.5, dev).float().view(n, 1, 1, 1) * coarse_mask(
            n, h, w, 0.01, 0.05 + 0.05 * torch.rand(n, device=dev), 1, device=dev
        )
        x = x * (1.0 - hit) + value * hit
    x = _subset(x.clamp(0.0, 1.0), 0.1, lambda z, m: equalize(z))  # AllChannelsHistogramEqualization
    x = _subset(x, 0.1, lambda z, m: emboss(z, 0.5 * torch.rand(m, device=dev), 0.5 + torch.rand(m, device=dev)))
    return x.clamp(0.0, 1.0)


def outside_to_nan(keypoints: Float[torch.Tensor, "*B K 2"], hw: tuple[int, int]) -> Float[torch.Tensor, "*B K 2"]:
    """NaN for keypoints outside the image ``[-0.5, W - 0.5] x [-0.5, H - 0.5]``."""
    h, w = hw
    x, y = keypoints[..., 0], keypoints[..., 1]
    inside = (x >= -0.5) & (x <= w - 0.5) & (y >= -0.5) & (y <= h - 0.5)
    return torch.where(inside[..., None], keypoints, torch.full_like(keypoints, float("nan")))


def _affine_matrices(n: int, h: int, w: int, device) -> torch.Tensor:
    """Random rotation (p=0.4) composed with crop-and-pad + resize (p=0.4): ``(n, 2, 3)`` output <- input."""
    eye = torch.eye(3, device=device).repeat(n, 1, 1)
    # crop-and-pad: each side moves by U(-15%, 15%) of its dimension (negative crops, positive pads);
    # the padded/cropped canvas [-left, W - 1 + right] is resized back to [0, W - 1].
    sides = (torch.rand(n, 4, device=device) * 0.3 - 0.15) * _coin(n, 0.4, device).float()[:, None]
    top, right, bottom, left = (sides[:, i] for i in range(4))
    pad_l, pad_r, pad_t, pad_b = left * w, right * w, top * h, bottom * h
    sx = (w - 1) / (w - 1 + pad_l + pad_r)
    sy = (h - 1) / (h - 1 + pad_t + pad_b)
    crop = eye.clone()
    crop[:, 0, 0], crop[:, 0, 2] = sx, sx * pad_l
    crop[:, 1, 1], crop[:, 1, 2] = sy, sy * pad_t
    # rotation by U(-25, 25) degrees about the image center
    angle = (torch.rand(n, device=device) * 50.0 - 25.0) * _coin(n, 0.4, device).float() * math.pi / 180.0
    cx, cy = (w - 1) / 2.0, (h - 1) / 2.0
    cos, sin = torch.cos(angle), torch.sin(angle)
    rot = eye.clone()
    rot[:, 0, 0], rot[:, 0, 1], rot[:, 0, 2] = cos, -sin, cx - cos * cx + sin * cy
    rot[:, 1, 0], rot[:, 1, 1], rot[:, 1, 2] = sin, cos, cy - sin * cx - cos * cy
    return (crop @ rot)[:, :2]


def _elastic(
    images: torch.Tensor, keypoints: torch.Tensor, p: float = 0.5, alpha_max: float = 10.0, sigma: float = 5.0
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor | None]:
    """imgaug's ElasticTransformation: displacement ``alpha * G_sigma * U(-1, 1)`` pixels per axis.

    ``out(q) = in(q + d(q))``, so a keypoint at ``x`` moves to ``x - d(x)`` (first order in d). Returns the
    images, the keypoints and the field ``d`` ``(n, 2, h, w)`` (None when no image drew one).
    """
    # lazy: kornia (on top of torch), only for elastic warps
    from kornia.filters import gaussian_blur2d

    n, _, h, w = images.shape
    dev = images.device
    alpha = alpha_max * torch.rand(n, device=dev) * _coin(n, p, dev).float()
    if not bool((alpha > 0).any()):
        return images, keypoints, None
    ksize = int(2 * math.ceil(3 * sigma) + 1)
    noise = torch.rand(n, 2, h, w, device=dev) * 2.0 - 1.0
    disp = gaussian_blur2d(noise, (ksize, ksize), (sigma, sigma), border_type="constant") * alpha.view(n, 1, 1, 1)
    ys, xs = torch.meshgrid(torch.arange(h, device=dev), torch.arange(w, device=dev), indexing="ij")
    src_x = xs[None].float() + disp[:, 0]
    src_y = ys[None].float() + disp[:, 1]
    grid = torch.stack([2.0 * src_x / (w - 1) - 1.0, 2.0 * src_y / (h - 1) - 1.0], dim=-1)
    warped = F.grid_sample(images, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    return warped, keypoints - _sample_field(disp, keypoints), disp


def _sample_field(field: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """A ``(n, 2, h, w)`` field read bilinearly at ``(n, K, 2)`` pixel points (zeros outside); NaN stays NaN."""
    h, w = field.shape[-2:]
    finite = torch.isfinite(points).all(-1, keepdim=True)
    at = torch.where(finite, points, torch.zeros_like(points)).to(field.dtype)
    at = torch.stack([2.0 * at[..., 0] / (w - 1) - 1.0, 2.0 * at[..., 1] / (h - 1) - 1.0], dim=-1)
    d = F.grid_sample(field, at[:, :, None, :], mode="bilinear", align_corners=True)[..., 0].transpose(1, 2)
    return torch.where(finite, d.to(points.dtype), torch.full_like(points, float("nan")))


@dataclass(frozen=True)
class Warp:
    """What :func:`geometric_with_warp` did to each image: the affine ``affine @ [x, 1]`` (output <- input
    pixels), then the elastic field (the output at ``q`` shows the affine-warped image at ``q + d(q)``)."""

    affine: Float[torch.Tensor, "N 2 3"]
    displacement: Float[torch.Tensor, "N 2 H W"] | None

    def to_source(self, points: Float[torch.Tensor, "N K 2"]) -> Float[torch.Tensor, "N K 2"]:
        """Points of the warped images -> the same image content's pixels before the warp (exact up to the
        bilinear reading of the elastic field; differentiable in the points)."""
        q = points if self.displacement is None else points + _sample_field(self.displacement, points)
        a = self.affine.to(q.dtype)
        return torch.einsum("nij,nkj->nki", torch.linalg.inv(a[:, :, :2]), q - a[:, None, :, 2])


def geometric_with_warp(
    images: Float[torch.Tensor, "N C H W"], keypoints: Float[torch.Tensor, "N K 2"]
) -> tuple[Float[torch.Tensor, "N C H W"], Float[torch.Tensor, "N K 2"], Warp]:
    """Per-image rotation, crop-and-pad and elastic warp; keypoints follow, and NaN when they leave. The
    :class:`Warp` maps the network's points on the warped images back (the 3D loss of per-view-augmented
    multi-view models: a view's warp changes its camera, so its points are triangulated where they were)."""
    # lazy: kornia (on top of torch), only for warped views
    from kornia.geometry.transform import warp_affine

    n, _, h, w = images.shape
    m = _affine_matrices(n, h, w, images.device)
    warped = warp_affine(images, m, (h, w), mode="bilinear", padding_mode="zeros", align_corners=True)
    kp = torch.einsum("nij,nkj->nki", m[:, :, :2], keypoints) + m[:, None, :, 2]
    warped, kp, displacement = _elastic(warped, kp)
    return warped, outside_to_nan(kp, (h, w)), Warp(m, displacement)


def geometric(
    images: Float[torch.Tensor, "N C H W"], keypoints: Float[torch.Tensor, "N K 2"]
) -> tuple[Float[torch.Tensor, "N C H W"], Float[torch.Tensor, "N K 2"]]:
    """Per-image rotation, crop-and-pad and elastic warp; keypoints follow, and NaN when they leave."""
    warped, kp, _ = geometric_with_warp(images, keypoints)
    return warped, kp


def augment_views(
    images: torch.Tensor, keypoints: Float[torch.Tensor, "B V K 2"], warp: bool, colour: bool
) -> tuple[Float[torch.Tensor, "B V C H W"], Float[torch.Tensor, "B V K 2"], Warp | None]:
    """A training batch's per-view augmentation: ``images`` ``(B, V, C, H, W)`` uint8 (or float in [0, 1]) ->
    float in [0, 1]; with ``warp`` the geometric warp (keypoints follow; the :class:`Warp` over the ``B * V``
    views, None without it), then with ``colour`` the photometric set. The same in the training step and in
    loader workers (:class:`LoaderAugment`)."""
    images = images.float() / 255.0 if images.dtype == torch.uint8 else images.float()
    keypoints = keypoints.float()
    b, v, c, h, w = images.shape
    flat, kp = images.reshape(b * v, c, h, w), keypoints.reshape(b * v, *keypoints.shape[2:])
    geometry = None
    if warp:
        flat, kp, geometry = geometric_with_warp(flat, kp)
    if colour:
        flat = photometric(flat)
    return flat.reshape(b, v, c, h, w), kp.reshape(keypoints.shape), geometry


class LoaderAugment:
    """A ``collate_fn`` that stacks a training batch and applies :func:`augment_views` to it, so a loader's
    worker processes do the augmentation while the main process trains (on CPU, where the step and the
    augmentation would otherwise share the cores in turn; on CUDA the step augments on the GPU instead).

    The batch gains ``augmented`` (True) and, with the geometric warp, ``warp_affine`` ``(B*V, 2, 3)`` and
    ``warp_displacement`` ``(B*V, 2, H, W)``; :func:`warp_of_batch` rebuilds the :class:`Warp`. Patch and view
    masking stay in the step: their curricula follow the global step, which workers do not see.
    """

    def __init__(self, geometric: bool, photometric: bool) -> None:
        self.geometric = bool(geometric)
        self.photometric = bool(photometric)

    def __call__(self, items: list[dict]) -> dict:
        # kept here: this module's syntax tree is hashed into the shipped pretrained backbone's key
        from torch.utils.data import default_collate

        batch = default_collate(items)
        images, keypoints, warp = augment_views(batch["images"], batch["keypoints"], self.geometric, self.photometric)
        batch.update(images=images, keypoints=keypoints, augmented=torch.tensor(True))
        if warp is not None:
            batch["warp_affine"] = warp.affine
            if warp.displacement is not None:
                batch["warp_displacement"] = warp.displacement
        return batch


def warp_of_batch(batch: dict) -> Warp | None:
    """The :class:`Warp` a :class:`LoaderAugment` stored in ``batch`` (None when it warped nothing)."""
    if "warp_affine" not in batch:
        return None
    return Warp(batch["warp_affine"], batch.get("warp_displacement"))
