"""Backbone pretraining (`methods.networks.pretrain`): both objectives learn, the weights load through timm."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from methods.networks.backbones import Backbone, BackboneSpec
from methods.networks.pretrain import Corpus, PretrainOptions, patchify, pretrain_backbone, sine_positions

TINY = {"embed_dim": 32, "depth": 2, "num_heads": 2, "patch_size": 8}


def blob_corpus(name: str, n: int, hw: tuple[int, int], n_kp: int, seed: int) -> Corpus:
    """Bright discs on a dark background at random positions: the keypoints are the discs' centres."""
    rng = np.random.default_rng(seed)
    h, w = hw
    yy, xx = np.mgrid[0:h, 0:w]
    images = np.full((n, h, w, 3), 20, np.uint8)
    keypoints = np.stack([rng.uniform(6, w - 7, (n, n_kp)), rng.uniform(6, h - 7, (n, n_kp))], axis=-1)
    for i in range(n):
        for k in range(n_kp):
            disc = (xx - keypoints[i, k, 0]) ** 2 + (yy - keypoints[i, k, 1]) ** 2 <= 9
            images[i, disc, k % 3] = 230
    return Corpus(name, images, keypoints.astype(np.float32))


def testpatchify_matches_a_loop_and_the_sine_code_is_distinct_per_cell():
    images = torch.arange(2 * 3 * 16 * 24, dtype=torch.float32).reshape(2, 3, 16, 24)
    patches = patchify(images, 8)
    assert patches.shape == (2, 6, 8 * 8 * 3)
    for r in range(2):
        for c in range(3):
            block = images[1, :, r * 8 : (r + 1) * 8, c * 8 : (c + 1) * 8].permute(1, 2, 0).reshape(-1)
            torch.testing.assert_close(patches[1, r * 3 + c], block)
    code = sine_positions((4, 5), 32, "cpu")
    assert code.shape == (20, 32)
    assert torch.cdist(code, code).fill_diagonal_(1.0).min() > 1e-3


@pytest.mark.parametrize("objective", ["supervised", "mae"])
def test_the_loss_falls_on_two_corpora_of_different_sizes(objective):
    torch.set_num_threads(1)
    corpora = [blob_corpus("a", 64, (32, 32), 2, 0), blob_corpus("b", 64, (32, 48), 3, 1)]
    options = PretrainOptions(
        objective=objective, iterations=160, batch_size=16, lr=2e-3, head_channels=16, log_every=1
    )
    result = pretrain_backbone(BackboneSpec("vit_small_patch16_224", False, None, TINY), corpora, options, seed=0)
    for name in ("a", "b"):
        losses = [v for _, n, v in result.log if n == name]
        first, last = np.mean(losses[:10]), np.mean(losses[-10:])
        assert last < 0.8 * first, (objective, name, first, last)
    assert set(result.final_loss) == {"a", "b"}
    assert all(np.isfinite(v) for v in result.final_loss.values())
    # even a run shorter than its tail has a final loss for every corpus
    few = PretrainOptions(objective=objective, iterations=3, batch_size=4, head_channels=16)
    short = pretrain_backbone(BackboneSpec("vit_small_patch16_224", False, None, TINY), corpora, few, seed=0)
    assert all(np.isfinite(v) for v in short.final_loss.values()), short.final_loss


def test_the_saved_weights_load_through_timm_at_another_size(tmp_path):
    from safetensors.torch import save_file

    corpora = [blob_corpus("a", 16, (32, 32), 2, 0)]
    options = PretrainOptions(iterations=3, batch_size=4, head_channels=16)
    spec = BackboneSpec("vit_small_patch16_224", False, None, TINY)
    result = pretrain_backbone(spec, corpora, options, seed=0)
    path = tmp_path / "backbone.safetensors"
    save_file(result.state_dict, str(path))
    loaded = Backbone(BackboneSpec("vit_small_patch16_224", True, str(path), TINY), (32, 64))
    state = loaded.model.state_dict()
    for key, value in result.state_dict.items():
        if key == "pos_embed":  # resampled by timm from the 4x4 grid to 4x8
            assert state[key].shape[1] == 1 + 4 * 8
            continue
        torch.testing.assert_close(state[key], value)
    random = Backbone(BackboneSpec("vit_small_patch16_224", False, None, TINY), (32, 64))
    assert not torch.allclose(random.model.state_dict()["blocks.0.attn.qkv.weight"], state["blocks.0.attn.qkv.weight"])


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="objective"):
        PretrainOptions(objective="simclr")
    with pytest.raises(ValueError, match="patch size"):
        pretrain_backbone(
            BackboneSpec("vit_small_patch16_224", False, None, TINY),
            [blob_corpus("odd", 4, (30, 32), 1, 0)],
            PretrainOptions(iterations=1),
        )
    with pytest.raises(ValueError, match="VisionTransformer"):
        pretrain_backbone(
            BackboneSpec("resnet18", False, None, {}),
            [blob_corpus("a", 4, (32, 32), 1, 0)],
            PretrainOptions(iterations=1),
        )


@pytest.mark.parametrize("fraction", [0.0, 0.5, 1.0])
def test_joint_steps_encode_whole_instants_in_their_share(monkeypatch, fraction):
    """A joint step hands `encode_views` the views of whole instants in view order; single-view corpora and
    ``multiview_fraction=0`` never take that path; the share of joint steps follows the fraction."""
    import methods.networks.pretrain as pretrain

    n_instants, views = 10, 3
    images = np.zeros((n_instants * views, 32, 48, 3), np.uint8)
    for i in range(n_instants):
        for v in range(views):
            images[i * views + v, 0, 0] = (i, v, 7)  # instant and view written into one pixel
    keypoints = np.full((n_instants * views, 2, 2), 16.0, np.float32)
    corpora = [Corpus("joint", images, keypoints, views=views), blob_corpus("single", 12, (32, 32), 2, 0)]
    seen: list[torch.Tensor] = []
    original = pretrain.encode_views

    def spy(backbone, view_embed, batch):
        seen.append(batch.detach().clone())
        assert view_embed.shape == (views, backbone.channels)
        return original(backbone, view_embed, batch)

    monkeypatch.setattr(pretrain, "encode_views", spy)
    monkeypatch.setattr(pretrain.augment, "geometric", lambda im, kp: (im, kp))  # keep the marker pixel in place
    monkeypatch.setattr(pretrain.augment, "photometric", lambda im: im)
    options = PretrainOptions(iterations=40, batch_size=7, head_channels=8, multiview_fraction=fraction)
    pretrain_backbone(BackboneSpec("vit_small_patch16_224", False, None, TINY), corpora, options, seed=0)
    joint_steps = 20  # every other step is on the joint corpus
    if fraction == 0.0:
        assert not seen
    elif fraction == 1.0:
        assert len(seen) == joint_steps
    else:
        assert 0.2 * joint_steps <= len(seen) <= 0.8 * joint_steps
    for batch in seen:
        assert batch.shape == (7 // views, views, 3, 32, 48)
        marker = torch.round(batch[:, :, :, 0, 0] * 255)  # (instants, views, rgb)
        assert torch.all(marker[:, :, 2] == 7)
        assert torch.all(marker[:, :, 1] == torch.arange(views))  # view order kept
        assert torch.all(marker[:, :, 0] == marker[:, :1, 0])  # one instant per row


def test_a_corpus_must_hold_whole_instants():
    with pytest.raises(ValueError, match="instants of 4 views"):
        Corpus("x", np.zeros((6, 8, 8, 3), np.uint8), np.zeros((6, 1, 2), np.float32), views=4)
    with pytest.raises(ValueError, match="multiview_fraction"):
        PretrainOptions(multiview_fraction=1.5)


def test_weights_pretrained_on_a_non_square_grid_load_into_every_preset_grid(tmp_path):
    """The leave-target-out corpus of synth-fly starts with synth-mouse (64x96 input: an 8x12 token grid at patch
    8). The file records that grid and loads into the grids the suite trains at (fly and chickadee crops 8x8,
    mouse 8x12, the chickadee detector's frames 8x16), its position embedding resampled from 8x12: at 8x12 it is
    the saved one exactly, elsewhere the bicubic resampling of the 8x12 grid (an independent F.interpolate).
    Without the recorded grid timm would read 96 tokens as a 9x9 square; such a file is refused, naming it."""
    import torch.nn.functional as F
    from safetensors.torch import save_file

    from methods.networks.backbones import BackboneWeightsError, save_vit_weights

    corpora = [blob_corpus("mouse-like", 16, (64, 96), 2, 0), blob_corpus("fly-like", 16, (64, 64), 2, 1)]
    options = PretrainOptions(iterations=2, batch_size=4, head_channels=16)
    spec = BackboneSpec("vit_small_patch16_224", False, None, TINY)
    result = pretrain_backbone(spec, corpora, options, seed=0)
    assert result.grid == (8, 12)
    path = tmp_path / "backbone.safetensors"
    save_vit_weights(path, result.state_dict, result.grid, {"key": "test"})
    saved = result.state_dict["pos_embed"]  # (1, 1 + 96, D): the class token, then the 8x12 grid row-major
    patches = saved[:, 1:].reshape(1, 8, 12, -1).permute(0, 3, 1, 2)
    for hw in [(64, 64), (64, 96), (64, 128)]:
        loaded = Backbone(BackboneSpec("vit_small_patch16_224", True, str(path), TINY), hw).model.state_dict()
        grid = (hw[0] // 8, hw[1] // 8)
        expected = F.interpolate(patches, size=grid, mode="bicubic", antialias=True, align_corners=False)
        expected = torch.cat([saved[:, :1], expected.permute(0, 2, 3, 1).reshape(1, grid[0] * grid[1], -1)], dim=1)
        torch.testing.assert_close(loaded["pos_embed"], expected, rtol=1e-4, atol=1e-5)
        torch.testing.assert_close(loaded["blocks.1.mlp.fc2.weight"], result.state_dict["blocks.1.mlp.fc2.weight"])
    torch.testing.assert_close(
        Backbone(BackboneSpec("vit_small_patch16_224", True, str(path), TINY), (64, 96)).model.pos_embed.detach(), saved
    )
    bare = tmp_path / "no-grid.safetensors"
    save_file(result.state_dict, str(bare))
    with pytest.raises(BackboneWeightsError, match="no-grid.safetensors.*not square"):
        Backbone(BackboneSpec("vit_small_patch16_224", True, str(bare), TINY), (64, 64))
