"""`PoseNetwork`: backbone + (MVT view embedding) + shared heatmap head, images -> heatmap logits.

Input: images ``(B, V, 3, H, W)`` in [0, 1] at the network size; output: logits ``(B, V, K, h, w)``
with ``h = H / r``, ``w = W / r`` (r = heatmap stride, 4 by default). The network is rebuilt from its
:class:`NetworkSpec` (a plain dict in checkpoints), so a checkpoint loads without the harness.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import torch
from jaxtyping import Float
from torch import nn

from methods.networks import mvt, svt
from methods.networks.backbones import BackboneSpec, build_backbone
from methods.networks.heads import HeatmapHead

__all__ = ["NetworkSpec", "PoseNetwork"]


@dataclass
class NetworkSpec:
    """Everything that determines the network's shapes.

    Attributes:
        architecture: ``svt`` or ``mvt``.
        backbone: backbone config (:class:`BackboneSpec` fields).
        n_views, n_keypoints: V and K.
        image_size: network input ``(H, W)``.
        heatmap_stride: output stride r of the heatmaps.
        head_channels: width of the head's upsampling blocks.
        logit_scale: the head's fixed factor on its logits (`HeatmapHead`); 1 for checkpoints made before it.
        decode_window: the soft argmax's window radius in heatmap cells (`heads.soft_argmax`); None: the whole
            map (the paper's rule; checkpoints made before it).
    """

    architecture: str
    backbone: dict[str, Any]
    n_views: int
    n_keypoints: int
    image_size: tuple[int, int]
    heatmap_stride: int = 4
    head_channels: int = 256
    logit_scale: float = 1.0
    decode_window: int | None = None
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> NetworkSpec:
        d = dict(d)
        d["image_size"] = tuple(int(s) for s in d["image_size"])
        return cls(**d)


class PoseNetwork(nn.Module):
    """Heatmap pose network of either architecture."""

    def __init__(self, spec: NetworkSpec) -> None:
        super().__init__()
        self.spec = spec
        self.backbone = build_backbone(BackboneSpec.from_config(spec.backbone), spec.image_size)
        self.multiview = spec.architecture == "mvt"
        if self.multiview:
            if not self.backbone.is_vit:
                raise TypeError(
                    f"the multi-view transformer needs a timm VisionTransformer backbone; "
                    f"{self.backbone.spec.name!r} is not one (use it with the single-view method `svt`)"
                )
            self.view_embed = nn.Parameter(torch.zeros(spec.n_views, self.backbone.channels))
            nn.init.trunc_normal_(self.view_embed, std=0.02)
        self.head = HeatmapHead(
            self.backbone.channels,
            spec.n_keypoints,
            self.backbone.stride,
            spec.heatmap_stride,
            spec.head_channels,
            logit_scale=spec.logit_scale,
        )

    @property
    def heatmap_size(self) -> tuple[int, int]:
        r = self.spec.heatmap_stride
        return (self.spec.image_size[0] // r, self.spec.image_size[1] // r)

    def forward(self, images: Float[torch.Tensor, "B V 3 H W"]) -> Float[torch.Tensor, "B V K h w"]:
        b, v = images.shape[:2]
        if tuple(images.shape[-2:]) != tuple(self.spec.image_size):
            raise ValueError(f"network built for images {self.spec.image_size}, got {tuple(images.shape[-2:])}")
        if self.multiview:
            grids = mvt.encode_views(self.backbone, self.view_embed, images)
        else:
            grids = svt.encode_views(self.backbone, images)
        logits = self.head(grids)
        return logits.reshape(b, v, *logits.shape[1:])
