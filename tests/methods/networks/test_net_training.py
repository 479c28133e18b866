"""Training is deterministic on CPU for a fixed seed, learns, and checkpoints reload exactly."""

import numpy as np
import pytest
import torch

import netdata
from methods.networks import TrainOptions, load_module, predict_samples, train_network
from methods.networks.mvt import make_method
from methods.networks.training import CalibrationRequired

BACKBONE = {"name": "vit_small_patch16_224.dino", "pretrained": False,
            "kwargs": {"embed_dim": 32, "depth": 1, "num_heads": 2, "patch_size": 8}}


@pytest.fixture(scope="module")
def data():
    return netdata.samples(14, n_views=3, n_keypoints=4, size=(64, 48))


def run(data, tmp, method, iterations=6, seed=0):
    samples, rig = data
    options = TrainOptions(iterations=iterations, batch_size=4, val_every=3, image_size=(32, 48), head_channels=8,
                           progress=False, accelerator="cpu")
    return train_network(method, BACKBONE, options, samples[:10], samples[10:12], tmp, seed=seed,
                         rigs_train=rig, rigs_val=rig)


def test_deterministic_for_a_fixed_seed_and_checkpoint_reload_is_exact(data, tmp_path):
    method = make_method("mvt_pp", patch_mask={"start": 0, "end": 5000, "ratio": [0.1, 0.5]},
                         augment_3d={"scale": [0.8, 1.2], "translate": 0.25}, loss_3d_log_weight=0.3)
    a = run(data, tmp_path / "a", method)
    b = run(data, tmp_path / "b", method)
    c = run(data, tmp_path / "c", method, seed=1)
    test = data[0][12:]
    pa, pb, pc = (predict_samples(load_module(r.last_checkpoint), test) for r in (a, b, c))
    assert np.array_equal(pa.xy, pb.xy) and np.array_equal(pa.confidence, pb.confidence)
    assert not np.array_equal(pa.xy, pc.xy)
    in_memory = predict_samples(a.module, test)
    assert np.array_equal(in_memory.xy, pa.xy) and np.array_equal(in_memory.confidence, pa.confidence)
    assert a.best_checkpoint.name == "best.ckpt" and a.best_checkpoint.is_file()


def test_backbone_frozen_for_the_scaled_warmup(data, tmp_path):
    method = make_method("mvt")
    iterations = 25  # freeze 400 of 5000 -> 2 of 25
    samples, rig = data
    torch.manual_seed(0)
    result = run(data, tmp_path, method, iterations=iterations)
    assert result.module.schedule.freeze_backbone == 2
    assert result.module.schedule.milestones == [10, 15, 20]


def test_frozen_backbone_gets_no_gradient_and_unfreezes(data, tmp_path):
    module = run(data, tmp_path, make_method("mvt"), iterations=1).module.train()
    images = torch.rand(2, module.network_spec.n_views, 3, 32, 48)

    def grads_after_backward():
        module.zero_grad(set_to_none=True)
        module(images).square().mean().backward()
        backbone = [p.grad for p in module.net.backbone.parameters()]
        head = [p.grad for p in module.net.head.parameters()]
        return backbone, head

    module._set_backbone_frozen(True)
    backbone, head = grads_after_backward()
    assert all(g is None for g in backbone)  # Adam skips parameters without gradient: the weights stay put
    assert any(g is not None and g.abs().sum() > 0 for g in head)
    module._set_backbone_frozen(False)
    backbone, _ = grads_after_backward()
    assert any(g is not None and g.abs().sum() > 0 for g in backbone)


def test_3d_method_without_rig_is_refused(data, tmp_path):
    samples, _ = data
    method = make_method("mvt_3d", augment_3d={"scale": [0.8, 1.2], "translate": 0.25}, loss_3d_log_weight=0.3)
    with pytest.raises(CalibrationRequired, match="calibration"):
        train_network(method, BACKBONE, TrainOptions(iterations=1, image_size=(32, 48)), samples[:4], [], tmp_path)


def test_predictions_map_back_to_original_pixels(data):
    """A network whose heatmaps peak at known network pixels predicts the matching original pixels."""
    samples, _ = data
    from methods.networks.data import PoseDataset

    item = PoseDataset(samples[:1], (32, 48))[0]
    a = item["orig_from_net"].numpy()  # (V, 2, 3)
    # network pixel (x, y) -> original: x_o = (x + 0.5) * 64 / 48 - 0.5 , y_o = (y + 0.5) * 48 / 32 - 0.5
    np.testing.assert_allclose(a[0], [[64 / 48, 0, 0.5 * 64 / 48 - 0.5], [0, 48 / 32, 0.5 * 48 / 32 - 0.5]])
    kp = item["keypoints"].numpy()
    back = np.einsum("vij,vkj->vki", a[:, :, :2], kp) + a[:, None, :, 2]
    np.testing.assert_allclose(back, samples[0].labels, atol=1e-4)
