"""The MVT's view embedding is what makes it depend on view order; the SVT processes views alone."""

import pytest
import torch

from methods.networks import mvt, svt
from methods.networks.model import NetworkSpec, PoseNetwork

BACKBONE = {
    "name": "vit_small_patch16_224.dino",
    "pretrained": False,
    "kwargs": {"embed_dim": 32, "depth": 2, "num_heads": 2},
}


def network(arch, n_views=3):
    torch.manual_seed(0)
    net = PoseNetwork(NetworkSpec(arch, BACKBONE, n_views, 4, (32, 48), head_channels=8))
    return net.eval()


def test_output_shapes():
    net = network("mvt")
    assert net(torch.rand(2, 3, 3, 32, 48)).shape == (2, 3, 4, 8, 12)


def test_view_embedding_makes_mvt_depend_on_view_order():
    net = network("mvt")
    x = torch.rand(2, 3, 3, 32, 48)
    perm = [2, 0, 1]
    with torch.no_grad():
        grids = mvt.encode_views(net.backbone, net.view_embed, x).reshape(2, 3, 32, 2, 3)
        permuted = mvt.encode_views(net.backbone, net.view_embed, x[:, perm]).reshape(2, 3, 32, 2, 3)
        assert (permuted - grids[:, perm]).abs().max() > 1e-2  # order matters
        net.view_embed.zero_()  # without view embedding, joint attention is permutation-equivariant
        grids = mvt.encode_views(net.backbone, net.view_embed, x).reshape(2, 3, 32, 2, 3)
        permuted = mvt.encode_views(net.backbone, net.view_embed, x[:, perm]).reshape(2, 3, 32, 2, 3)
        assert torch.allclose(permuted, grids[:, perm], atol=1e-5)


def test_mvt_attends_across_views_svt_does_not():
    x = torch.rand(1, 3, 3, 32, 48)
    y = x.clone()
    y[:, 1] = torch.rand(3, 32, 48)  # change view 1 only
    for arch, changes_view0 in (("mvt", True), ("svt", False)):
        net = network(arch)
        with torch.no_grad():
            encode = (
                (lambda z: mvt.encode_views(net.backbone, net.view_embed, z))
                if arch == "mvt"
                else (lambda z: svt.encode_views(net.backbone, z))
            )
            delta = (encode(x)[0] - encode(y)[0]).abs().max()
        assert (delta > 1e-3) == changes_view0


def test_mvt_refuses_a_cnn_backbone():
    with pytest.raises(TypeError, match="VisionTransformer"):
        PoseNetwork(NetworkSpec("mvt", {"name": "resnet50", "pretrained": False}, 2, 3, (64, 64)))
