"""Multi-view transformer (paper Methods 3.1, Appendix "Multi-view transformer").

Every view's patches go through the same patch embedding and fixed position encoding, plus a learnable
view encoding ``v_v``: ``z~_i^(v) = W_proj x^(v,i) + b_proj + p_i + v_v``. The ``N V`` patch tokens of
all views form one sequence ``Z_0`` (after one shared set of class/register tokens), the ViT encoder
runs on it, and the output is regrouped by view into ``V`` patch grids for the shared heatmap head.
So self-attention pools information within and across views; without ``v_v`` the network would be
equivariant to permuting the views (the view embedding is what tells views apart).

Configs: ``mvt``, ``mvt_patchmask``, ``mvt_viewmask``, ``mvt_3d`` and ``mvt_pp`` (patch masking +
3D augmentation + 3D loss) in ``benchmark/conf/method/``.
"""

from __future__ import annotations

from typing import Any

import torch
from jaxtyping import Float

from methods.networks.backbones import Backbone
from methods.networks.method import MethodSpec, build_spec

__all__ = ["make_method", "encode_views"]


def make_method(name: str = "mvt", **options: Any) -> MethodSpec:
    """Factory of multi-view methods (``_target_`` of every ``mvt*.yaml``).

    Args:
        name: registered method name.
        **options: :class:`MethodSpec` fields: ``patch_mask``, ``view_mask``, ``augment_3d``,
            ``loss_3d_log_weight``, ``photometric_augment``, ``head_channels``.
    """
    options.setdefault("geometric_augment", False)
    return build_spec(name, "mvt", **options)


def encode_views(
    backbone: Backbone, view_embed: Float[torch.Tensor, "V D"], images: Float[torch.Tensor, "B V 3 H W"]
) -> Float[torch.Tensor, "BV D h w"]:
    """Joint encoding of all views' patch tokens; returns per-view grids ``(B*V, D, h, w)``."""
    if not backbone.is_vit:
        raise TypeError(
            f"the multi-view transformer needs a timm VisionTransformer backbone; {backbone.spec.name!r} is not one "
            f"(use it with the single-view method `svt`)"
        )
    b, v = images.shape[:2]
    if view_embed.shape[0] != v:
        raise ValueError(f"multi-view transformer built for {view_embed.shape[0]} views got {v}")
    prefix, patches = backbone.embed(backbone.normalize(images.reshape(b * v, *images.shape[2:])))
    n, d = patches.shape[1:]
    tokens = patches.reshape(b, v, n, d) + view_embed[None, :, None, :]
    sequence = torch.cat([prefix.reshape(b, v, -1, d)[:, 0], tokens.reshape(b, v * n, d)], dim=1)
    n_prefix = prefix.shape[1]
    encoded = backbone.encode(sequence)[:, n_prefix:]  # (B, V*N, D)
    h = images.shape[-2] // backbone.patch_size  # this batch's own grid (a dynamic-size ViT takes any size)
    w = n // h
    return encoded.reshape(b * v, n, d).transpose(1, 2).reshape(b * v, d, h, w)
