"""Backbones: any timm name at non-224 sizes, local weight files, the offline error (nothing downloads)."""

import time

import pytest
import torch
from safetensors.torch import save_file

from methods.networks import backbones
from methods.networks.backbones import BackboneWeightsError, build_backbone

TINY = {"embed_dim": 32, "depth": 1, "num_heads": 2}


def tiny_vit(**extra):
    return {"name": "vit_small_patch16_224.dino", "pretrained": False, "kwargs": dict(TINY), **extra}


@pytest.mark.parametrize("size", [(32, 64), (48, 80)])
def test_vit_at_other_input_sizes(size):
    bb = build_backbone(tiny_vit(), size)
    out = bb.features(torch.rand(2, 3, *size))
    assert out.shape == (2, 32, size[0] // 16, size[1] // 16)
    assert bb.is_vit and bb.stride == 16


def test_resnet50_feature_grid():
    bb = build_backbone({"name": "resnet50", "pretrained": False, "kwargs": TINY}, (64, 96))  # ViT kwargs ignored
    assert not bb.is_vit and bb.channels == 2048 and bb.stride == 32
    assert bb.features(torch.rand(1, 3, 64, 96)).shape == (1, 2048, 2, 3)


def test_resnet50_at_output_stride_16_as_profile_cpu_builds_it():
    """profile=cpu's resnet_kwargs (timm's dilated last stage): a 4x6 map of a 64x96 view, and the pose
    network's head upsamples it by 4 (two deconvolutions) to the same stride-4 heatmap as stride 32's three."""
    from benchmark.core.config import compose
    from benchmark.network_run.shared import run_backbone
    from methods.networks.model import NetworkSpec, PoseNetwork

    backbone = run_backbone(compose("train", ["profile=cpu", "method=resnet50"]))
    assert backbone["name"] == "resnet50" and backbone["resnet_kwargs"] == {"output_stride": 16}
    assert backbone["pretrained"] is False and backbone["weights"] is None  # random init: nothing to load
    bb = build_backbone(backbone, (64, 96))
    assert bb.stride == 16 and bb.features(torch.rand(1, 3, 64, 96)).shape == (1, 2048, 4, 6)
    net = PoseNetwork(NetworkSpec("svt", backbone, 1, 3, (64, 96)))
    assert sum(isinstance(m, torch.nn.ConvTranspose2d) for m in net.modules()) == 2
    heatmaps = net(torch.rand(1, 1, 3, 64, 96))
    assert heatmaps.shape[-2:] == (16, 24)


def test_segment_anything_encoder_at_a_small_size():
    bb = build_backbone({"name": "samvit_base_patch16.sa1b", "pretrained": False}, (64, 96))
    assert not bb.is_vit and bb.stride == 16 and bb.channels == 256  # SAM's neck output
    assert bb.features(torch.rand(1, 3, 64, 96)).shape == (1, 256, 4, 6)


def test_size_not_multiple_of_patch_is_refused():
    with pytest.raises(ValueError, match="multiple of the patch size"):
        build_backbone(tiny_vit(), (40, 64))


def test_unknown_name_suggests_timm_names():
    with pytest.raises(ValueError, match="vit_small_patch16_224"):
        build_backbone({"name": "vit_smal_patch16_224", "pretrained": False}, (32, 32))


def _assert_same_weights(a, b):
    sa, sb = a.model.state_dict(), b.model.state_dict()
    assert sa.keys() == sb.keys()
    for k in sa:
        assert torch.equal(sa[k], sb[k]), k


@pytest.mark.parametrize("fmt", ["pth", "pth_wrapped", "safetensors"])
def test_local_weights_file(tmp_path, fmt):
    torch.manual_seed(0)
    source = build_backbone(tiny_vit(), (32, 32))
    state = {k: v.clone() for k, v in source.model.state_dict().items()}
    path = tmp_path / f"weights.{'safetensors' if fmt == 'safetensors' else 'pth'}"
    if fmt == "safetensors":
        save_file(state, str(path))
    else:
        torch.save({"state_dict": state} if fmt == "pth_wrapped" else state, path)
    torch.manual_seed(1)  # a different random init, overwritten by the file
    loaded = build_backbone(tiny_vit(pretrained=True, weights=str(path)), (32, 32))
    _assert_same_weights(source, loaded)


def test_local_weights_resample_position_embedding(tmp_path):
    source = build_backbone(tiny_vit(), (32, 32))
    path = tmp_path / "w.pth"
    torch.save(source.model.state_dict(), path)
    loaded = build_backbone(tiny_vit(weights=str(path)), (64, 48))  # 2x2 grid -> 4x3 grid
    assert loaded.model.pos_embed.shape == (1, 1 + 12, 32)
    assert torch.equal(loaded.model.blocks[0].attn.qkv.weight, source.model.blocks[0].attn.qkv.weight)


def test_missing_weights_file_is_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="nope.pth"):
        build_backbone(tiny_vit(weights=str(tmp_path / "nope.pth")), (32, 32))


def test_offline_pretrained_fails_at_once_naming_both_ways_out(monkeypatch):
    calls = []
    monkeypatch.setattr(backbones, "hub_reachable", lambda timeout=2.0: calls.append(1) or False)
    monkeypatch.setattr(backbones, "_cached_on_disk", lambda name: False)
    start = time.perf_counter()
    with pytest.raises(BackboneWeightsError) as info:
        build_backbone({"name": "vit_small_patch16_224.dino", "pretrained": True}, (32, 32))
    assert time.perf_counter() - start < 5.0 and calls == [1]
    assert "backbone.weights=" in str(info.value) and "backbone.pretrained=false" in str(info.value)


def test_hf_offline_switch_means_unreachable(monkeypatch):
    monkeypatch.setenv("HF_HUB_OFFLINE", "1")
    assert backbones.hub_reachable() is False
