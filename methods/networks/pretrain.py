"""Pretraining a backbone on labeled corpora of other animals, views and rigs (``bench pretrain``).

The paper fine-tunes a backbone pretrained on millions of images (ImageNet, MAE / DINO). A 2-core machine
cannot download or afford one, so the CPU profile makes its own from a large rendered corpus kept apart from
every benchmark split (other dataset seeds, hence other rigs, sessions and lighting). Two objectives:

* ``supervised``: heatmap regression of every corpus's keypoints, one light `HeatmapHead` per corpus on the
  shared backbone (the corpora's keypoint sets differ), with the geometric and photometric augmentation of
  the single-view models; only the backbone is kept. A share ``multiview_fraction`` of the steps on
  multi-view corpora encodes all views of each instant as one token sequence, as the multi-view transformer
  does (`methods.networks.mvt.encode_views`, with a view embedding per corpus that is not kept), the rest
  encodes each image on its own as the single-view models do; so one file serves both architectures.
  (Why it exists: fine-tuned from a backbone pretrained on single views, the MVT sits on the mean pose for
  hundreds of steps on v2 synth-fly while the single-view model leaves it; with attention kept within each
  view it leaves sooner (600 steps: 5.25 px against 6.21 joint, SVT 4.05). Pretraining with half the steps
  joint did not close the gap (MVT 5.94, SVT 4.28 px), so the profiles keep 0; issue 12.)
* ``mae``: masked autoencoding (He et al. 2022, the family of the paper's ViT-B/16 MAE): a random
  ``mask_ratio`` of every image's patches is dropped, the encoder sees the rest, a one-block decoder
  predicts the per-patch-normalized pixels of the dropped ones; the loss is their MSE.

Batches come from one corpus at a time, in turn (the corpora's image sizes differ; the backbone is built
with ``dynamic_img_size`` so one set of weights serves every size, and its saved position embedding is
resampled from its recorded token grid when a run loads it at another size, `save_vit_weights`).
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import torch
import torch.nn.functional as F
from jaxtyping import Float, UInt8
from torch import nn

from methods.networks import augment
from methods.networks.backbones import Backbone, BackboneSpec
from methods.networks.heads import HeatmapHead, gaussian_targets, heatmap_loss, soft_argmax
from methods.networks.mvt import encode_views

__all__ = [
    "Corpus",
    "PretrainOptions",
    "PretrainResult",
    "pretrain_backbone",
    "describe",
    "patchify",
    "sine_positions",
    "OBJECTIVES",
]

OBJECTIVES = ("supervised", "mae")


@dataclasses.dataclass(frozen=True, eq=False)
class Corpus:
    """Single-view training images of one source, at the size the backbone sees them.

    Attributes:
        name: where it comes from (e.g. ``synth-fly@seed1000``).
        images: ``(N, H, W, 3)`` uint8.
        keypoints: ``(N, K, 2)`` pixel coordinates in those images, NaN = not visible (unused by ``mae``).
        views: images per instant: images ``i * views ... (i + 1) * views - 1`` are the views of instant ``i``
            (1: unrelated single images).
    """

    name: str
    images: UInt8[np.ndarray, "N H W 3"]
    keypoints: Float[np.ndarray, "N K 2"]
    views: int = 1

    def __post_init__(self) -> None:
        if self.images.ndim != 4 or self.images.shape[-1] != 3 or self.images.dtype != np.uint8:
            raise ValueError(f"corpus {self.name!r}: images must be (N, H, W, 3) uint8, got {self.images.shape}")
        if self.keypoints.shape[:1] != self.images.shape[:1] or self.keypoints.shape[-1] != 2:
            raise ValueError(f"corpus {self.name!r}: keypoints {self.keypoints.shape} do not match the images")
        if self.views < 1 or len(self.images) % self.views:
            raise ValueError(f"corpus {self.name!r}: {len(self.images)} images are not instants of {self.views} views")


@dataclasses.dataclass
class PretrainOptions:
    """How to pretrain.

    Attributes:
        objective: ``supervised`` or ``mae``.
        iterations: optimizer steps (each draws one batch from the next corpus in turn).
        batch_size: images per batch.
        lr: AdamW peak learning rate (linear warm-up over the first 5%, cosine decay to 5% of it).
        weight_decay: AdamW weight decay.
        heatmap_stride, heatmap_sigma, head_channels, heatmap_logit_scale: the supervised heads (as in the pose
            networks).
        multiview_fraction: share of the ``supervised`` steps on a multi-view corpus that encode all views of an
            instant as one sequence (``batch_size // views`` instants, at least one).
        mask_ratio: share of patches dropped (``mae``).
        decoder_dim: width of the MAE decoder block.
        log_every: steps between loss records.
    """

    objective: str = "supervised"
    iterations: int = 3000
    batch_size: int = 64
    lr: float = 1e-3
    weight_decay: float = 0.05
    heatmap_stride: int = 4
    heatmap_sigma: float = 1.25
    head_channels: int = 64
    heatmap_logit_scale: float = 10.0
    multiview_fraction: float = 0.0
    mask_ratio: float = 0.75
    decoder_dim: int = 64
    log_every: int = 50

    def __post_init__(self) -> None:
        if self.objective not in OBJECTIVES:
            raise ValueError(f"pretrain.objective must be one of {OBJECTIVES}, got {self.objective!r}")
        if self.iterations < 1 or self.batch_size < 1:
            raise ValueError("pretrain.iterations and pretrain.batch_size must be >= 1")
        if not 0.0 < self.mask_ratio < 1.0:
            raise ValueError(f"pretrain.mask_ratio must be in (0, 1), got {self.mask_ratio}")
        if not 0.0 <= self.multiview_fraction <= 1.0:
            raise ValueError(f"pretrain.multiview_fraction must be in [0, 1], got {self.multiview_fraction}")


@dataclasses.dataclass(frozen=True)
class PretrainResult:
    """The pretrained backbone's timm state dict and what happened.

    Attributes:
        state_dict: the timm model's weights (keys as timm names them; classifier none).
        log: ``(step, corpus, loss)`` records every ``log_every`` steps.
        seconds: wall time of the optimization.
        final_loss: per corpus, the mean loss of its last 10% of steps.
        grid: the token grid (rows, columns) of the saved position embedding (the first corpus's image size over
            the patch); `methods.networks.backbones.save_vit_weights` records it.
    """

    state_dict: dict[str, torch.Tensor]
    log: list[tuple[int, str, float]]
    seconds: float
    final_loss: dict[str, float]
    grid: tuple[int, int] = (0, 0)


class _MAEDecoder(nn.Module):
    """One transformer block over [visible tokens + mask tokens] with a fixed sine position code, then a
    linear map to the patch's pixels."""

    def __init__(self, embed_dim: int, dim: int, patch: int) -> None:
        super().__init__()
        # lazy: timm (on top of torch), only for the MAE decoder
        from timm.models.vision_transformer import Block

        self.embed = nn.Linear(embed_dim, dim)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, dim))
        nn.init.normal_(self.mask_token, std=0.02)
        self.block = Block(dim, num_heads=max(1, dim // 32), mlp_ratio=2.0)
        self.norm = nn.LayerNorm(dim)
        self.out = nn.Linear(dim, patch * patch * 3)
        self.dim = dim

    def forward(self, visible: torch.Tensor, keep: torch.Tensor, grid: tuple[int, int]) -> torch.Tensor:
        n, length = visible.shape[0], grid[0] * grid[1]
        tokens = self.mask_token.expand(n, length, self.dim).clone()
        tokens.scatter_(1, keep[..., None].expand(-1, -1, self.dim), self.embed(visible))
        tokens = tokens + sine_positions(grid, self.dim, tokens.device)[None]
        return self.out(self.norm(self.block(tokens)))


def sine_positions(grid: tuple[int, int], dim: int, device) -> torch.Tensor:
    """2D sine-cosine position code ``(h w, dim)`` (MAE's fixed decoder embedding)."""
    h, w = grid
    quarter = dim // 4
    freq = 1.0 / (10000 ** (torch.arange(quarter, device=device, dtype=torch.float32) / max(quarter, 1)))
    ys, xs = torch.meshgrid(torch.arange(h, device=device), torch.arange(w, device=device), indexing="ij")
    parts = []
    for coord in (ys.reshape(-1).float(), xs.reshape(-1).float()):
        angle = coord[:, None] * freq[None]
        parts += [torch.sin(angle), torch.cos(angle)]
    code = torch.cat(parts, dim=1)
    return F.pad(code, (0, dim - code.shape[1]))


def patchify(images: torch.Tensor, patch: int) -> torch.Tensor:
    """``(N, 3, H, W)`` -> ``(N, h w, p p 3)`` row-major patches."""
    n, c, h, w = images.shape
    x = images.reshape(n, c, h // patch, patch, w // patch, patch)
    return x.permute(0, 2, 4, 3, 5, 1).reshape(n, (h // patch) * (w // patch), patch * patch * c)


def _mae_loss(backbone: Backbone, decoder: _MAEDecoder, images: torch.Tensor, ratio: float) -> torch.Tensor:
    """MSE on the dropped patches' per-patch-normalized pixels (MAE's ``norm_pix_loss``)."""
    patch = backbone.patch_size
    grid = (images.shape[-2] // patch, images.shape[-1] // patch)
    prefix, patches = backbone.embed(backbone.normalize(images))
    n, length, _ = patches.shape
    n_keep = max(1, int(round(length * (1.0 - ratio))))
    order = torch.rand(n, length, device=images.device).argsort(dim=1)
    keep, drop = order[:, :n_keep], order[:, n_keep:]
    visible = patches.gather(1, keep[..., None].expand(-1, -1, patches.shape[-1]))
    encoded = backbone.encode(torch.cat([prefix, visible], dim=1))[:, prefix.shape[1] :]
    pred = decoder(encoded, keep, grid)
    target = patchify(images, patch)
    target = (target - target.mean(-1, keepdim=True)) / (target.var(-1, keepdim=True) + 1e-6).sqrt()
    idx = drop[..., None].expand(-1, -1, target.shape[-1])
    return F.mse_loss(pred.gather(1, idx), target.gather(1, idx))


def _supervised_loss(
    backbone: Backbone,
    head: HeatmapHead,
    images: torch.Tensor,
    keypoints: torch.Tensor,
    sigma: float,
    view_embed: torch.Tensor | None = None,
) -> torch.Tensor:
    """Heatmap loss of images ``(N, 3, H, W)``; with ``view_embed (V, D)`` the N images are N / V instants of V
    views (instant-major) encoded jointly, as the multi-view transformer does."""
    grid = (images.shape[-2] // backbone.patch_size, images.shape[-1] // backbone.patch_size)
    if view_embed is None:
        prefix, patches = backbone.embed(backbone.normalize(images))
        tokens = backbone.encode(torch.cat([prefix, patches], dim=1))[:, prefix.shape[1] :]
        features = tokens.transpose(1, 2).reshape(images.shape[0], -1, *grid)  # this batch's own grid
    else:
        views = view_embed.shape[0]
        joint = images.reshape(images.shape[0] // views, views, *images.shape[1:])
        features = encode_views(backbone, view_embed, joint)
    logits = head(features)
    _, _, prob = soft_argmax(logits, head.out_stride, confidence=False)
    target, valid = gaussian_targets(keypoints, logits.shape[-2:], head.out_stride, sigma)
    return heatmap_loss(prob, target, valid)


def _lr_factor(step: int, total: int) -> float:
    warm = max(1, int(0.05 * total))
    if step < warm:
        return (step + 1) / warm
    progress = (step - warm) / max(1, total - warm)
    return 0.05 + 0.95 * 0.5 * (1.0 + math.cos(math.pi * progress))


def pretrain_backbone(
    spec: BackboneSpec,
    corpora: Sequence[Corpus],
    options: PretrainOptions,
    seed: int = 0,
    progress: Callable[[int, str, float], None] | None = None,
) -> PretrainResult:
    """Pretrain a ViT backbone on the corpora; returns its timm state dict.

    Args:
        spec: the backbone (a timm ViT; random init: ``pretrained`` and ``weights`` are ignored).
        corpora: one or more sources; every image's sides must be multiples of the patch size.
        options: objective and schedule.
        seed: seeds init, batch draws, masks and augmentation.
        progress: called ``(step, corpus name, loss)`` every ``log_every`` steps.

    Raises:
        ValueError: no corpora, a non-ViT backbone, or an image size that is not a multiple of the patch.
    """
    if not corpora:
        raise ValueError("pretrain_backbone: no corpora")
    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    first = corpora[0].images.shape[1:3]
    backbone = _random_vit(spec, corpora)
    heads = _heads(backbone, corpora, options)
    view_embeds = nn.ParameterList(nn.Parameter(torch.zeros(c.views, backbone.channels)) for c in corpora)
    for embed in view_embeds:
        nn.init.trunc_normal_(embed, std=0.02)
    params = list(backbone.parameters()) + list(heads.parameters()) + list(view_embeds.parameters())
    optimizer = torch.optim.AdamW(params, lr=options.lr, weight_decay=options.weight_decay)
    images_t = [torch.from_numpy(c.images).permute(0, 3, 1, 2) for c in corpora]
    keypoints_t = [torch.from_numpy(c.keypoints.astype(np.float32)) for c in corpora]
    log: list[tuple[int, str, float]] = []
    recent: dict[str, list[float]] = {c.name: [] for c in corpora}
    tail_from = max(0, min(int(0.9 * options.iterations), options.iterations - len(corpora)))  # >= 1 step each
    backbone.train()
    heads.train()
    start = time.perf_counter()
    for step in range(options.iterations):
        c = step % len(corpora)
        joint, idx = _draw_batch(rng, corpora[c], options)
        images = images_t[c][idx].float() / 255.0
        keypoints = keypoints_t[c][idx]
        for group in optimizer.param_groups:
            group["lr"] = options.lr * _lr_factor(step, options.iterations)
        if options.objective == "supervised":
            images, keypoints = augment.geometric(images, keypoints)
            images = augment.photometric(images)
            embed = view_embeds[c] if joint else None
            loss = _supervised_loss(backbone, heads[c], images, keypoints, options.heatmap_sigma, embed)
        else:
            loss = _mae_loss(backbone, heads[0], images, options.mask_ratio)
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(params, 5.0)
        optimizer.step()
        value = float(loss.detach())
        if step >= tail_from:
            recent[corpora[c].name].append(value)
        if step % options.log_every == 0 or step == options.iterations - 1:
            log.append((step, corpora[c].name, value))
            if progress is not None:
                progress(step, corpora[c].name, value)
    seconds = time.perf_counter() - start
    state = {k: v.detach().clone().contiguous() for k, v in backbone.model.state_dict().items()}
    final = {name: float(np.mean(v)) if v else float("nan") for name, v in recent.items()}
    grid = (int(first[0]) // backbone.patch_size, int(first[1]) // backbone.patch_size)
    return PretrainResult(state, log, seconds, final, grid)


def _random_vit(spec: BackboneSpec, corpora: Sequence[Corpus]) -> Backbone:
    """The backbone at random init, with a position embedding resampled to each corpus's grid (``dynamic_img_size``).

    Raises:
        ValueError: a non-ViT backbone, or a corpus whose image sides are not multiples of the patch size.
    """
    random_init = dataclasses.replace(
        spec, pretrained=False, weights=None, kwargs={**spec.kwargs, "dynamic_img_size": True}
    )
    backbone = Backbone(random_init, tuple(corpora[0].images.shape[1:3]))
    if not backbone.is_vit:
        raise ValueError(f"pretrain_backbone: {spec.name!r} is not a timm VisionTransformer")
    for corpus in corpora:
        h, w = corpus.images.shape[1:3]
        if h % backbone.patch_size or w % backbone.patch_size:
            raise ValueError(f"corpus {corpus.name!r}: image size {(h, w)} is not a multiple of the patch size")
    return backbone


def _heads(backbone: Backbone, corpora: Sequence[Corpus], options: PretrainOptions) -> nn.ModuleList:
    """The objective's heads: one heatmap head per corpus (supervised), or one MAE pixel decoder."""
    if options.objective != "supervised":
        return nn.ModuleList([_MAEDecoder(backbone.channels, options.decoder_dim, backbone.patch_size)])
    return nn.ModuleList(
        HeatmapHead(
            backbone.channels,
            c.keypoints.shape[1],
            backbone.stride,
            options.heatmap_stride,
            options.head_channels,
            logit_scale=options.heatmap_logit_scale,
        )
        for c in corpora
    )


def _draw_batch(rng: np.random.Generator, corpus: Corpus, options: PretrainOptions) -> tuple[bool, torch.Tensor]:
    """One step's image indices into ``corpus``: with probability ``multiview_fraction`` (supervised, several
    views) whole instants with their views contiguous, the views then encoded jointly; else single images.

    Returns:
        Whether the batch is joint, and the indices.
    """
    views = corpus.views
    joint = (  # (no draw at fraction 0: the batches stay those of a single-view run)
        options.objective == "supervised"
        and views > 1
        and options.multiview_fraction > 0
        and rng.random() < options.multiview_fraction
    )
    if joint:
        instants = rng.integers(0, len(corpus.images) // views, max(1, options.batch_size // views))
        return True, torch.from_numpy((instants[:, None] * views + np.arange(views)).reshape(-1))
    return False, torch.from_numpy(rng.integers(0, len(corpus.images), options.batch_size))


def describe(result: PretrainResult) -> dict[str, Any]:
    """A JSON-able summary of a result (for provenance records)."""
    return {
        "seconds": round(result.seconds, 1),
        "final_loss": result.final_loss,
        "n_tensors": len(result.state_dict),
        "n_parameters": int(sum(v.numel() for v in result.state_dict.values())),
    }
