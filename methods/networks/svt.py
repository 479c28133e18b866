"""Single-view transformer (ViTPose-style) and ResNet-50 baseline: every view goes through the
backbone on its own (views folded into the batch), then the shared heatmap head.

Configs: ``benchmark/conf/method/svt.yaml`` (ViT backbone) and ``resnet50.yaml`` (ResNet-50 backbone
with the deconvolution head); both add the per-view geometric augmentation of the paper's Appendix.
"""

from __future__ import annotations

from typing import Any

import torch
from jaxtyping import Float

from methods.networks.backbones import Backbone
from methods.networks.method import MethodSpec, build_spec

__all__ = ["make_method", "encode_views"]


def make_method(name: str = "svt", **options: Any) -> MethodSpec:
    """Factory of single-view methods (``_target_`` of ``svt.yaml`` and ``resnet50.yaml``).

    Args:
        name: registered method name.
        **options: :class:`MethodSpec` fields (``geometric_augment``, ``photometric_augment``,
            ``head_channels``, ...). ``backbone`` (a backbone config the method insists on, e.g.
            ResNet-50) is kept in ``extra``.
    """
    extra = dict(options.pop("extra", None) or {})
    if "backbone" in options:
        extra["backbone"] = dict(options.pop("backbone"))
    options.setdefault("geometric_augment", True)
    return build_spec(name, "svt", extra=extra, **options)


def encode_views(backbone: Backbone, images: Float[torch.Tensor, "B V 3 H W"]) -> Float[torch.Tensor, "BV C h w"]:
    """Feature grids of every view, each view on its own: ``(B*V, C, h, w)``."""
    b, v = images.shape[:2]
    return backbone.features(backbone.normalize(images.reshape(b * v, *images.shape[2:])))
