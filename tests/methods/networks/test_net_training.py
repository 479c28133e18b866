"""Training is deterministic on CPU for a fixed seed, learns, and checkpoints reload exactly."""

import dataclasses
import os

import numpy as np
import pandas as pd
import pytest
import torch

from methods.networks import TrainOptions, load_module, predict_samples, train_network
from methods.networks.model import NetworkSpec
from methods.networks.module import PoseModule
from methods.networks.mvt import make_method
from methods.networks.training import CalibrationRequired, schedule_for
from tests.helpers import netdata

BACKBONE = {
    "name": "vit_small_patch16_224.dino",
    "pretrained": False,
    "kwargs": {"embed_dim": 32, "depth": 1, "num_heads": 2, "patch_size": 8},
}


@pytest.fixture(scope="module")
def data():
    return netdata.samples(14, n_views=3, n_keypoints=4, size=(64, 48))


def run(data, tmp, method, iterations=6, seed=0, **extra):
    samples, rig = data
    options = TrainOptions(
        **extra,
        iterations=iterations,
        batch_size=4,
        val_every=3,
        image_size=(32, 48),
        head_channels=8,
        progress=False,
        accelerator="cpu",
    )
    return train_network(
        method, BACKBONE, options, samples[:10], samples[10:12], tmp, seed=seed, rigs_train=rig, rigs_val=rig
    )


def test_deterministic_for_a_fixed_seed_and_checkpoint_reload_is_exact(data, tmp_path):
    method = make_method(
        "mvt_pp",
        patch_mask={"start": 0, "end": 5000, "ratio": [0.1, 0.5]},
        augment_3d={"scale": [0.8, 1.2], "translate": 0.25},
        loss_3d_log_weight=0.3,
    )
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


def test_backbone_frozen_for_the_scaled_warmup(data, tmp_path, monkeypatch):
    """At 25 iterations the 400-of-5000 warm-up is 2 steps: the backbone's weights stay put through
    optimizer steps 0 and 1 while the head learns, and move from step 2 on."""
    from methods.networks.module import PoseModule

    weights = {}  # global step -> (backbone, head, backbone trainable) at the start of that step
    hook = PoseModule.on_train_batch_start

    def record(self, batch, batch_idx):
        hook(self, batch, batch_idx)
        backbone = list(self.net.backbone.parameters())
        weights[int(self.global_step)] = (
            [p.detach().clone() for p in backbone],
            [p.detach().clone() for p in self.net.head.parameters()],
            [p.requires_grad for p in backbone],
        )

    monkeypatch.setattr(PoseModule, "on_train_batch_start", record)
    result = run(data, tmp_path, make_method("mvt"), iterations=25)
    assert result.module.schedule.freeze_backbone == 2
    assert result.module.schedule.milestones == [10, 15, 20]
    assert sorted(weights) == list(range(25))

    def same(a, b):
        return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))

    (b0, h0, t0), (b1, h1, t1), (b2, h2, t2), (b3, h3, t3) = (weights[s] for s in range(4))
    assert not any(t0) and not any(t1) and all(t2) and all(t3)
    assert same(b0, b1) and same(b1, b2)  # steps 0 and 1: frozen
    assert not same(h0, h1) and not same(h1, h2)  # ... while the head trains
    assert not same(b2, b3)  # step 2: the backbone trains
    final = [p.detach() for p in result.module.net.backbone.parameters()]
    assert all(not torch.equal(a, b) for a, b in zip(b2, final))  # every backbone tensor once unfrozen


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


class PeakNetwork(torch.nn.Module):
    """Stand-in for `PoseNetwork`: one sharp logit peak per (view, keypoint) at a heatmap cell that is a
    function of the gray level of the image it is given (so each sample's peaks follow its own image)."""

    def __init__(self, n_keypoints: int, heatmap_hw: tuple[int, int]):
        super().__init__()
        self.height = torch.nn.Parameter(torch.tensor(50.0))  # predict_batches finds the device through it
        self.n_keypoints, self.heatmap_hw = n_keypoints, heatmap_hw
        self.seen = []

    @staticmethod
    def cell(level: int, k: int, heatmap_hw: tuple[int, int]) -> tuple[int, int]:
        h, w = heatmap_hw
        return (level // 7 + k) % h, (level + 3 * k) % w  # (row, column)

    def forward(self, images):
        self.seen.append(images.detach().clone())
        b, v = images.shape[:2]
        logits = torch.zeros(b, v, self.n_keypoints, *self.heatmap_hw)
        levels = (images.float().mean((2, 3, 4)) * 255).round().long()
        for i in range(b):
            for j in range(v):
                for k in range(self.n_keypoints):
                    logits[i, j, k][self.cell(int(levels[i, j]), k, self.heatmap_hw)] = self.height
        return logits


def test_predictions_map_back_to_original_pixels():
    """Predicting through `predict_samples` (resize to the network, decode, map back) puts a network whose
    heatmaps peak at known cells at the matching full-frame pixels, for a resized full frame and for a
    crop that was resized after cropping (crop box offsets differ per sample)."""
    import dataclasses

    from methods.contracts import MultiViewSample
    from methods.networks.model import NetworkSpec
    from methods.networks.module import PoseModule, Schedule

    net_hw, stride, n_kp = (16, 24), 4, 3
    spec = NetworkSpec(
        "mvt", BACKBONE, n_views=2, n_keypoints=n_kp, image_size=net_hw, heatmap_stride=stride, head_channels=8
    )
    module = PoseModule(spec.to_dict(), make_method("mvt").to_dict(), dataclasses.asdict(Schedule()))
    heatmap_hw = (net_hw[0] // stride, net_hw[1] // stride)
    module.net = PeakNetwork(n_kp, heatmap_hw)
    full_hw, crop_hw = (40, 60), (30, 20)  # view 0: the full frame; view 1: a 60 x 40 box resized to 30 x 20
    samples, boxes = [], []
    for i in range(5):
        box = np.array([[0.0, 0.0, *full_hw], [100.0 + 7 * i, 50.0 - 3 * i, 60.0, 40.0]])  # (x, y, h, w)
        images = tuple(np.full((*hw, 3), 20 * i + 10 * v + 5, np.uint8) for v, hw in enumerate((full_hw, crop_hw)))
        samples.append(
            MultiViewSample(
                images=images,
                labels=np.full((2, n_kp, 2), np.nan),
                view_names=("a", "b"),
                keypoint_names=("k0", "k1", "k2"),
                frame_id=f"f{i}",
                bboxes=box,
            )
        )
        boxes.append(box)

    pred = predict_samples(module, samples, batch_size=2)

    seen = torch.cat(module.net.seen)
    assert seen.shape == (5, 2, 3, *net_hw) and seen.dtype == torch.float32 and seen.max() <= 1
    expected = np.zeros((5, 2, n_kp, 2))
    for i, box in enumerate(boxes):
        for v, view_hw in enumerate((full_hw, crop_hw)):
            for k in range(n_kp):
                row, col = PeakNetwork.cell(20 * i + 10 * v + 5, k, heatmap_hw)
                net_xy = np.array([col, row]) * stride + (stride - 1) / 2  # heatmap cell center, network px
                # network -> view: x_view = (x_net + 0.5) W_view / W - 0.5; view -> full: x_box + x_view w_box / W_view
                view_xy = (net_xy + 0.5) * np.array(view_hw[::-1]) / np.array(net_hw[::-1]) - 0.5
                expected[i, v, k] = box[v, :2] + view_xy * box[v, [3, 2]] / np.array(view_hw[::-1])
    assert pred.xy.shape == (5, 2, n_kp, 2) and pred.confidence.shape == (5, 2, n_kp)
    np.testing.assert_allclose(pred.xy, expected, rtol=0, atol=1e-4)
    np.testing.assert_allclose(pred.confidence, 1.0, atol=1e-6)
    assert expected[:, 1, :, 0].min() >= 100 and np.ptp(expected[:, 1, 0, 0]) > 20  # the crop boxes moved them


def test_dataset_keypoints_map_back_to_the_labels(data):
    """The dataset's ``orig_from_net`` is the inverse of the resize its keypoints went through."""
    samples, _ = data
    from methods.networks.data import PoseDataset

    item = PoseDataset(samples[:1], (32, 48))[0]
    a = item["orig_from_net"].numpy()  # (V, 2, 3)
    # network pixel (x, y) -> original: x_o = (x + 0.5) * 64 / 48 - 0.5 , y_o = (y + 0.5) * 48 / 32 - 0.5
    np.testing.assert_allclose(a[0], [[64 / 48, 0, 0.5 * 64 / 48 - 0.5], [0, 48 / 32, 0.5 * 48 / 32 - 0.5]])
    kp = item["keypoints"].numpy()
    back = np.einsum("vij,vkj->vki", a[:, :, :2], kp) + a[:, None, :, 2]
    np.testing.assert_allclose(back, samples[0].labels, atol=1e-4)


def test_schedule_halves_at_the_milestone_fractions_of_the_iterations():
    paper = schedule_for(TrainOptions(iterations=5000))
    assert paper.milestones == [2000, 3000, 4000] and paper.freeze_backbone == 400  # the paper's recipe
    short = schedule_for(TrainOptions(iterations=300))
    assert short.milestones == [120, 180, 240] and short.freeze_backbone == 24
    late = schedule_for(TrainOptions.from_config({"iterations": 300, "lr_milestones": [0.75]}))
    assert late.milestones == [225]
    assert schedule_for(TrainOptions.from_config({"iterations": 300, "lr_milestones": []})).milestones == []
    with pytest.raises(ValueError, match="lr_milestones"):
        TrainOptions.from_config({"lr_milestones": [1.5]})


def test_loader_workers_augment_as_the_step_does(data):
    """`LoaderAugment` (the collate of CPU loaders with workers) draws exactly what the training step would
    from the same RNG state, and the step then takes its batch as it is (masking only)."""
    from torch.utils.data import default_collate

    from methods.networks import augment
    from methods.networks.data import PoseDataset

    samples, rig = data
    items = [PoseDataset(samples[:4], (32, 48), rig)[i] for i in range(4)]
    torch.manual_seed(5)
    plain = default_collate(items)
    images, keypoints, warp = augment.augment_views(plain["images"], plain["keypoints"], True, True)
    torch.manual_seed(5)
    batch = augment.LoaderAugment(True, True)(items)
    assert torch.equal(batch["images"], images) and batch["images"].dtype == torch.float32
    assert torch.equal(batch["keypoints"].nan_to_num(-1), keypoints.nan_to_num(-1))
    assert not torch.equal(images, plain["images"].float() / 255.0)  # it augmented
    rebuilt = augment.warp_of_batch(batch)
    assert torch.equal(rebuilt.affine, warp.affine) and torch.equal(rebuilt.displacement, warp.displacement)
    module = PoseModule(NetworkSpec("mvt", BACKBONE, 3, 4, (32, 48), 4, 8).to_dict(), make_method("mvt").to_dict(), {})
    stepped, kp, step_warp = module._augment(batch)  # no masking in this method: the batch as the worker left it
    assert torch.equal(stepped, batch["images"]) and step_warp.affine is batch["warp_affine"]
    assert augment.warp_of_batch(default_collate(items)) is None


def test_auto_workers_use_the_cores_torch_leaves_free_and_train(data, tmp_path, monkeypatch):
    from methods.networks.augment import LoaderAugment
    from methods.networks.data import PoseDataset
    from methods.networks.training import TrainOptionsError, resolve_workers, train_loader

    monkeypatch.setattr(os, "sched_getaffinity", lambda pid: {0, 1, 2}, raising=False)
    monkeypatch.setattr(torch, "get_num_threads", lambda: 2)
    assert resolve_workers("auto", "cpu") == 1 and resolve_workers(3, "cpu") == 3
    monkeypatch.setattr(torch, "get_num_threads", lambda: 3)
    assert resolve_workers("auto", "cpu") == 0
    with pytest.raises(TrainOptionsError, match="num_workers"):
        TrainOptions.from_config({"num_workers": "many"})
    samples, rig = data
    method = make_method("mvt_pp", augment_3d={"scale": [0.8, 1.2], "translate": 0.25}, loss_3d_log_weight=0.3)
    dataset = PoseDataset(samples[:8], (32, 48), rig, augment_3d=method.augment_3d)
    options = TrainOptions(batch_size=4, image_size=(32, 48), num_workers=1, accelerator="cpu")
    assert isinstance(train_loader(dataset, method, options, 0).collate_fn, LoaderAugment)
    in_process = train_loader(dataset, method, dataclasses.replace(options, num_workers=0), 0)
    assert not isinstance(in_process.collate_fn, LoaderAugment)
    monkeypatch.undo()
    result = run(data, tmp_path / "a", method, iterations=4, num_workers=1)  # one worker process augments
    assert result.steps == 4 and result.last_checkpoint.is_file()
    again = run(data, tmp_path / "b", method, iterations=4, num_workers=1)  # the worker's draws are seeded
    test = data[0][12:]
    assert np.array_equal(predict_samples(result.module, test).xy, predict_samples(again.module, test).xy)
    losses = pd.read_csv(result.metrics_csv)[["train/loss", "train/loss_3d"]].dropna(how="all")
    assert len(losses) > 0 and np.isfinite(losses.to_numpy()).all()


def test_augmentation_in_the_step_is_full_precision_under_bf16_autocast(data, tmp_path):
    """Without loader workers (CUDA, or CPU at num_workers=0) the step augments the batch itself, inside the
    trainer's autocast: it must draw in float32 exactly what it draws without autocast, and bf16-mixed trains."""
    from torch.utils.data import default_collate

    from methods.networks.data import PoseDataset

    samples, rig = data
    method = make_method("mvt", patch_mask={"start": 0, "end": 0, "ratio": [0.5, 0.5]})
    module = PoseModule(NetworkSpec("mvt", BACKBONE, 3, 4, (32, 48), 4, 8).to_dict(), method.to_dict(), {})
    batch = default_collate([PoseDataset(samples[:4], (32, 48), rig)[i] for i in range(4)])
    torch.manual_seed(3)
    plain, kp_plain, warp_plain = module._augment(batch)
    torch.manual_seed(3)
    with torch.autocast("cpu", dtype=torch.bfloat16):
        mixed, kp_mixed, warp_mixed = module._augment(batch)
    assert mixed.dtype == torch.float32 and torch.equal(mixed, plain)
    assert torch.equal(kp_mixed.nan_to_num(-1), kp_plain.nan_to_num(-1))
    assert (warp_mixed is None) == (warp_plain is None)
    if warp_plain is not None:
        assert torch.equal(warp_mixed.affine, warp_plain.affine)
    result = run(data, tmp_path, method, iterations=3, precision="bf16-mixed", num_workers=0)
    losses = pd.read_csv(result.metrics_csv)["train/loss"].dropna()
    assert result.steps == 3 and len(losses) > 0 and np.isfinite(losses.to_numpy()).all()
