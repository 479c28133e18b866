"""Soft argmax, heatmap targets and the resize coordinate map, against direct computations and OpenCV."""

import cv2
import numpy as np
import pytest
import torch

from methods.networks.data import resize_matrix
from methods.networks.heads import HeatmapHead, cell_centers, gaussian_targets, heatmap_loss, soft_argmax


def test_soft_argmax_of_a_sharp_peak_is_the_cell_center():
    logits = torch.full((1, 8, 12), -50.0)
    logits[0, 5, 7] = 50.0
    xy, conf, _ = soft_argmax(logits, stride=4)
    np.testing.assert_allclose(xy[0].numpy(), [7 * 4 + 1.5, 5 * 4 + 1.5], atol=1e-4)
    assert conf[0] > 0.999


def test_soft_argmax_of_the_gaussian_target_recovers_the_keypoint():
    kp = torch.tensor([[13.3, 17.8], [25.1, 21.2]])  # interior: near a border the truncated map is biased
    target, valid = gaussian_targets(kp, (12, 10), stride=4, sigma=1.25)
    assert valid.all() and torch.allclose(target.sum((-1, -2)), torch.ones(2))
    xy, conf, _ = soft_argmax(torch.log(target.clamp_min(1e-30)), stride=4)
    np.testing.assert_allclose(xy.numpy(), kp.numpy(), atol=0.05)
    assert (conf < 0.9).all()  # a spread-out map is less confident than a sharp peak


def test_nan_keypoints_have_no_target_and_no_loss():
    kp = torch.tensor([[float("nan"), 3.0], [5.0, 5.0]])
    target, valid = gaussian_targets(kp, (8, 8), stride=4, sigma=1.0)
    assert valid.tolist() == [False, True] and target[0].abs().sum() == 0
    prob = torch.full((2, 8, 8), 1 / 64)
    loss = heatmap_loss(prob, target, valid)
    np.testing.assert_allclose(float(loss), float(((prob[1] - target[1]) ** 2).sum()), rtol=1e-6)


def test_cell_centers_match_average_pooling_of_pixels():
    # a cell of stride r averages network pixels j r .. j r + r - 1: its center is j r + (r - 1) / 2
    np.testing.assert_allclose(cell_centers(3, 4).numpy(), [1.5, 5.5, 9.5])


def test_resize_matrix_matches_opencv_resize():
    img = np.zeros((48, 64), np.float32)
    img[20, 36] = 1.0
    img = cv2.GaussianBlur(img, (7, 7), 1.5)
    small = cv2.resize(img, (32, 24), interpolation=cv2.INTER_LINEAR)
    ys, xs = np.mgrid[:24, :32]
    found = [(small * xs).sum() / small.sum(), (small * ys).sum() / small.sum()]
    expected = resize_matrix((48, 64), (24, 32)) @ [36, 20, 1]
    np.testing.assert_allclose(found, expected[:2], atol=0.05)


@pytest.mark.parametrize("in_stride", [16, 32, 4])
def test_head_upsamples_to_the_heatmap_stride(in_stride):
    head = HeatmapHead(7, 5, in_stride, 4, channels=8)
    grid = torch.rand(2, 7, 64 // in_stride, 96 // in_stride)
    assert head(grid).shape == (2, 5, 16, 24)


def test_logit_scale_multiplies_the_logits_and_old_specs_load_at_scale_one():
    from methods.networks.model import NetworkSpec

    torch.manual_seed(0)
    plain = HeatmapHead(8, 3, in_stride=8, out_stride=4, channels=4)
    scaled = HeatmapHead(8, 3, in_stride=8, out_stride=4, channels=4, logit_scale=10.0)
    scaled.load_state_dict(plain.state_dict())  # the factor is not a weight: same parameters, same state
    plain.eval(), scaled.eval()
    features = torch.randn(2, 8, 4, 4)
    torch.testing.assert_close(scaled(features), 10.0 * plain(features))
    old = {"architecture": "mvt", "backbone": {}, "n_views": 2, "n_keypoints": 3, "image_size": [32, 32]}
    assert NetworkSpec.from_dict(old).logit_scale == 1.0  # a checkpoint made before the factor
