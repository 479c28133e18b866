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


@pytest.mark.parametrize("window", [None, 2])
def test_soft_argmax_without_confidence_gives_the_same_estimate_and_map(window):
    logits = torch.randn(3, 5, 8, 12) * 4.0
    xy, conf, prob = soft_argmax(logits, stride=4, window=window)
    xy2, none, prob2 = soft_argmax(logits, stride=4, window=window, confidence=False)
    assert none is None and conf.shape == (3, 5)
    assert torch.equal(xy, xy2) and torch.equal(prob, prob2)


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


def test_windowed_soft_argmax_removes_the_tail_pull_towards_the_centre():
    """A sharp peak at a known sub-cell position plus a flat tail over a 16x16 map: the whole-map expectation
    is pulled towards the map centre by the tail's mass (its shift matches the closed form), the windowed one
    is the peak's own local mean; gradients reach only the window's logits."""
    from methods.networks.heads import cell_centers, soft_argmax

    h = w = 16
    stride = 4
    centres = cell_centers(w, stride)
    logits = torch.full((h, w), 0.0)
    # peak: cells (3, 2) and (3, 3) in (row, col), equal weight -> x between their centres
    logits[3, 2] = logits[3, 3] = 6.0
    logits.requires_grad_(True)
    full, _, prob = soft_argmax(logits, stride)
    local, _, _ = soft_argmax(logits, stride, window=2)
    peak_x, peak_y = (centres[2] + centres[3]) / 2, centres[3]
    # the whole-map expectation: peak mass m at the peak, 1 - m spread evenly over the other cells
    p = prob.detach()
    m = float(2 * p[3, 2])
    expected_x = float((p.sum(0) * centres).sum())
    assert abs(float(full[0]) - expected_x) < 1e-4 and m < 0.9
    assert float(full[0]) > peak_x + 1.0  # pulled right, towards the centre at 31.5
    window_cells = torch.zeros(h, w, dtype=torch.bool)
    window_cells[1:6, 0:5] = True  # rows 3 +- 2, cols 2 +- 2 around the first maximum (col 2)
    wp = torch.softmax(torch.where(window_cells, logits.detach(), torch.tensor(-float("inf"))).reshape(-1), 0)
    wp = wp.reshape(h, w)
    torch.testing.assert_close(local[0], (wp.sum(0) * centres).sum())
    torch.testing.assert_close(local[1], (wp.sum(1) * centres).sum())
    assert abs(float(local[0]) - float(peak_x)) < abs(float(full[0]) - float(peak_x)) / 3
    assert abs(float(local[1]) - float(peak_y)) < 1.5
    local.sum().backward()
    grad = logits.grad
    assert torch.count_nonzero(grad[~window_cells]) == 0 and torch.count_nonzero(grad[window_cells]) > 0


def test_decode_window_is_a_network_setting_and_old_specs_decode_the_whole_map():
    from methods.networks import TrainOptions
    from methods.networks.model import NetworkSpec
    from methods.networks.training import TrainOptionsError

    assert TrainOptions().heatmap_decode_window == 2
    spec = NetworkSpec.from_dict({"architecture": "svt", "backbone": {"name": "x"}, "n_views": 1, "n_keypoints": 1,
                                  "image_size": [32, 32]})  # fmt: skip
    assert spec.decode_window is None
    with pytest.raises(TrainOptionsError, match="heatmap_decode_window"):
        TrainOptions.from_config({"heatmap_decode_window": -1})
    assert TrainOptions.from_config({"heatmap_decode_window": None}).heatmap_decode_window is None
