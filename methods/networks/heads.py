"""Heatmap heads, heatmap targets, soft argmax and the heatmap loss.

Coordinates: pixel centers sit at integer coordinates (OpenCV's convention). A heatmap cell ``j`` of a
head with output stride ``r`` covers network-input pixels ``[j r - 0.5, (j + 1) r - 0.5)``, so its center
is ``c_j = j r + (r - 1) / 2``.

Heatmap model (Lightning Pose style): the head gives logits ``L``; the spatial softmax
``P = softmax_{h,w}(L)`` is a distribution over cells; the keypoint estimate is its expectation
``x = sum_j P_j c_j`` (soft argmax, differentiable, used by the 3D loss), optionally over a window of cells
around the most likely one (`soft_argmax`'s ``window``), and the loss is
``sum_j (P_j - T_j)^2`` against a Gaussian target ``T`` normalized to sum 1, averaged over labeled
(sample, view, keypoint) entries.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from jaxtyping import Float
from torch import nn

__all__ = ["HeatmapHead", "cell_centers", "soft_argmax", "gaussian_targets", "heatmap_loss"]


class HeatmapHead(nn.Module):
    """A light upsampling head shared by all views (ViTPose's classic decoder; the deconvolution head
    of SimpleBaseline for ResNets): ``n_up`` blocks of [ConvTranspose 4x4 stride 2, BatchNorm, ReLU]
    then a 1x1 convolution to one logit map per keypoint.

    Args:
        in_channels: feature channels C.
        n_keypoints: K.
        in_stride: feature stride (16 for ViT-/16, 32 for ResNet-50).
        out_stride: heatmap stride (4 by default): ``n_up = log2(in_stride / out_stride)``.
        channels: width of the upsampling blocks.
        logit_scale: fixed factor on the 1x1 convolution's output (the inverse temperature of the spatial
            softmax). With the decoder's small init (std 0.001) and Adam's bounded steps, the logits at scale 1
            need hundreds of steps to grow sharp enough for a peak, and a soft argmax over a flat map sits near
            the image centre: on 8 synth-fly frames at profile=cpu, 100 steps reach 8.3 px at scale 1 and
            2.9 px at scale 10 (issue 12).
    """

    def __init__(
        self,
        in_channels: int,
        n_keypoints: int,
        in_stride: int,
        out_stride: int = 4,
        channels: int = 256,
        logit_scale: float = 1.0,
    ):
        super().__init__()
        ratio = in_stride / out_stride
        n_up = int(round(math.log2(ratio))) if ratio >= 1 else -1
        if n_up < 0 or 2**n_up != ratio:
            raise ValueError(
                f"heatmap head: feature stride {in_stride} / heatmap stride {out_stride} must be a power of two >= 1"
            )
        layers: list[nn.Module] = []
        width = in_channels
        for _ in range(n_up):
            layers += [
                nn.ConvTranspose2d(width, channels, kernel_size=4, stride=2, padding=1, bias=False),
                nn.BatchNorm2d(channels),
                nn.ReLU(inplace=True),
            ]
            width = channels
        self.upsample = nn.Sequential(*layers)
        self.final = nn.Conv2d(width, n_keypoints, kernel_size=1)
        self.out_stride = out_stride
        self.logit_scale = float(logit_scale)
        for m in self.modules():
            if isinstance(m, nn.ConvTranspose2d):
                nn.init.normal_(m.weight, std=0.001)
            elif isinstance(m, nn.Conv2d):
                nn.init.normal_(m.weight, std=0.001)
                nn.init.zeros_(m.bias)

    def forward(self, features: Float[torch.Tensor, "N C h w"]) -> Float[torch.Tensor, "N K H4 W4"]:
        return self.final(self.upsample(features)) * self.logit_scale


def cell_centers(n: int, stride: int, device=None, dtype=torch.float32) -> Float[torch.Tensor, " n"]:
    """Network-pixel coordinates of the centers of ``n`` heatmap cells of stride ``stride``."""
    return torch.arange(n, device=device, dtype=dtype) * stride + (stride - 1) / 2.0


def soft_argmax(
    logits: Float[torch.Tensor, "*B h w"], stride: int, window: int | None = None, confidence: bool = True
) -> tuple[Float[torch.Tensor, "*B 2"], Float[torch.Tensor, "*B"] | None, Float[torch.Tensor, "*B h w"]]:
    """Expected (x, y) under the spatial softmax, and a confidence in [0, 1].

    Args:
        logits: heatmap logits.
        stride: heatmap stride (cell centres in network pixels).
        window: None: the expectation over the whole map (the paper's soft argmax). An integer r: over the
            (2r + 1)^2 cells around the most likely cell only (the softmax renormalized there; still
            differentiable). The whole map's tail mass pulls every estimate towards the image centre, so
            predictions shrink towards the mean pose: on v2 synth-fly at profile=cpu (SVT, 600 steps, seed 0)
            r = 2 took the validation error from 4.23 to 3.56 px and the per-view slopes from 0.45-0.52 to
            0.64-0.75 (r = 1: 3.81, r = 3: 3.63, r = 4: 3.79 px; chosen on validation; issue 12).

    The confidence is the probability mass of the 3x3 cells around the most likely cell: near 1 for a
    sharp single peak, low for a flat or multi-modal map. ``confidence=False`` skips it (None in its place):
    training needs only the estimate and the map, and the 3x3 pooling over every map was ~14 ms of an MVT++
    step at the CPU size (issue 13).

    Returns:
        ``(xy, confidence, P)``: network-pixel coordinates ``(*B, 2)``, confidence ``(*B,)`` and the
        softmax heatmap ``(*B, h, w)`` over the whole map.
    """
    h, w = logits.shape[-2:]
    lead = logits.shape[:-2]
    flat = logits.reshape(*lead, h * w).float()
    prob = torch.softmax(flat, dim=-1).reshape(*lead, h, w)
    xs = cell_centers(w, stride, logits.device)
    ys = cell_centers(h, stride, logits.device)
    weights = prob
    if window is not None:
        peak = flat.argmax(-1)  # the first most likely cell
        py, px = (peak // w)[..., None, None], (peak % w)[..., None, None]
        near = ((torch.arange(h, device=logits.device)[:, None] - py).abs() <= window) & (
            (torch.arange(w, device=logits.device)[None, :] - px).abs() <= window
        )
        local = torch.where(near.reshape(*lead, h * w), flat, torch.full_like(flat, float("-inf")))
        weights = torch.softmax(local, dim=-1).reshape(*lead, h, w)
    x = (weights.sum(-2) * xs).sum(-1)
    y = (weights.sum(-1) * ys).sum(-1)
    if not confidence:
        return torch.stack([x, y], dim=-1), None, prob
    local = F.avg_pool2d(prob.reshape(-1, 1, h, w), 3, stride=1, padding=1, count_include_pad=True) * 9.0
    confidence = local.reshape(*lead, h * w).amax(-1).clamp(0.0, 1.0)
    return torch.stack([x, y], dim=-1), confidence, prob


def gaussian_targets(
    keypoints: Float[torch.Tensor, "*B 2"], shape: tuple[int, int], stride: int, sigma: float
) -> tuple[Float[torch.Tensor, "*B h w"], torch.Tensor]:
    """Gaussian heatmaps ``T_j ∝ exp(-|c_j - x|^2 / (2 (sigma r)^2))`` normalized to sum 1.

    Args:
        keypoints: network-pixel coordinates, NaN = unlabeled.
        shape: heatmap ``(h, w)``.
        stride: heatmap stride r.
        sigma: Gaussian width in heatmap cells.

    Returns:
        ``(targets, valid)``: targets ``(*B, h, w)`` (zero where invalid) and the labeled mask ``(*B,)``.
        A keypoint whose Gaussian has no mass on the grid counts as invalid.
    """
    h, w = shape
    valid = torch.isfinite(keypoints).all(-1)
    kp = torch.where(valid[..., None], keypoints, torch.zeros_like(keypoints)).float()
    xs = cell_centers(w, stride, keypoints.device)
    ys = cell_centers(h, stride, keypoints.device)
    s2 = 2.0 * (sigma * stride) ** 2
    gx = torch.exp(-((xs - kp[..., 0:1]) ** 2) / s2)  # (*B, w)
    gy = torch.exp(-((ys - kp[..., 1:2]) ** 2) / s2)  # (*B, h)
    target = gy[..., :, None] * gx[..., None, :]
    total = target.sum((-2, -1), keepdim=True)
    valid = valid & (total[..., 0, 0] > 1e-12)
    target = torch.where(valid[..., None, None], target / total.clamp_min(1e-12), torch.zeros_like(target))
    return target, valid


def heatmap_loss(
    prob: Float[torch.Tensor, "*B h w"], target: Float[torch.Tensor, "*B h w"], valid: torch.Tensor
) -> Float[torch.Tensor, ""]:
    """``mean over valid entries of sum_j (P_j - T_j)^2``; zero (with a graph) when nothing is labeled."""
    per_entry = ((prob - target) ** 2).sum((-2, -1))
    weight = valid.to(per_entry.dtype)
    return (per_entry * weight).sum() / weight.sum().clamp_min(1.0)
