"""3D loss: zero for perfect predictions, matches an OpenCV pairwise oracle, gradient reaches the heatmaps."""

import itertools

import cv2
import numpy as np
import torch

from methods.geometry import RigArrays, triangulate_pairwise
from methods.networks.heads import soft_argmax
from methods.networks.loss3d import triangulation_loss
from tests.helpers import netdata


def batch_of(rig, n=3, k=5, seed=0):
    pts = netdata.poses(n, k, seed=seed)
    uv = np.stack([np.swapaxes(rig.project(p), 0, 1) for p in pts])  # (B, V, K, 2)
    cams = RigArrays(*(torch.as_tensor(a)[None].expand(n, *a.shape)[:, None] for a in RigArrays.from_rig(rig)))
    truth = torch.as_tensor(triangulate_pairwise(np.swapaxes(uv, 1, 2), RigArrays.from_rig(rig)))
    return torch.as_tensor(uv), truth, cams, pts


def test_zero_for_perfect_predictions():
    rig = netdata.ring_rig(4, size=(320, 240), focal=500.0, dist=(-0.05, 0.01, 0.0, 0.0, 0.0))
    uv, truth, cams, _ = batch_of(rig)
    assert float(triangulation_loss(uv, truth, cams)) < 1e-16


def _opencv_pair_points(rig, uv_bk):
    """Pairwise DLT with OpenCV: undistortPoints then triangulatePoints in normalized coordinates."""
    out = []
    for i, j in itertools.combinations(range(len(rig)), 2):
        pts = []
        for v in (i, j):
            c = rig[v]
            pts.append(cv2.undistortPoints(uv_bk[v][None, None].astype(np.float64), c.matrix, c.dist).reshape(2, 1))
        proj = [np.hstack([cv2.Rodrigues(rig[v].rvec)[0], rig[v].tvec[:, None]]) for v in (i, j)]
        hom = cv2.triangulatePoints(proj[0], proj[1], pts[0], pts[1]).ravel()
        out.append(hom[:3] / hom[3])
    return np.array(out)


def test_matches_opencv_pairwise_oracle():
    rig = netdata.ring_rig(3, size=(320, 240), focal=500.0, dist=(-0.05, 0.01, 0.0, 0.0, 0.0))
    uv, truth, cams, pts = batch_of(rig, n=2, k=3, seed=2)
    noisy = uv + torch.as_tensor(np.random.default_rng(0).normal(0, 2.0, uv.shape))
    loss = float(triangulation_loss(noisy, truth, cams))
    expected = []
    for b in range(2):
        extent = np.ptp(truth[b].numpy(), axis=0).max()
        for k in range(3):
            pairs = _opencv_pair_points(rig, noisy[b, :, k].numpy())
            expected.append(((pairs - truth[b, k].numpy()) ** 2).mean() / extent**2)
    np.testing.assert_allclose(loss, np.mean(expected), rtol=1e-3)


def test_nan_ground_truth_is_excluded_and_samples_without_rig_skipped():
    rig = netdata.ring_rig(3, size=(320, 240), focal=500.0)
    uv, truth, cams, _ = batch_of(rig, n=2, k=4)
    noisy = uv + 1.0
    full = triangulation_loss(noisy, truth, cams)
    truth2 = truth.clone()
    truth2[0, 1] = float("nan")
    partial = triangulation_loss(noisy, truth2, cams)
    assert torch.isfinite(partial) and not torch.isclose(partial, full)
    only_second = triangulation_loss(noisy, truth, cams, has_rig=torch.tensor([False, True]))
    np.testing.assert_allclose(
        float(only_second), float(triangulation_loss(noisy[1:], truth[1:], type(cams)(*(a[1:] for a in cams))))
    )
    assert float(triangulation_loss(noisy, truth, cams, has_rig=torch.tensor([False, False]))) == 0.0


def test_gradient_reaches_the_heatmaps():
    rig = netdata.ring_rig(3, size=(64, 48), focal=160.0)
    uv, truth, cams, _ = batch_of(rig, n=2, k=4)
    logits = torch.randn(2, 3, 4, 12, 16, dtype=torch.float64, requires_grad=True)
    xy, _, _ = soft_argmax(logits, 4)  # network px == original px here (network size = image size)
    loss = triangulation_loss(xy.double(), truth, cams)
    loss.backward()
    assert torch.isfinite(logits.grad).all() and logits.grad.abs().sum() > 0


def test_pairs_holding_an_unlabeled_view_are_left_out():
    rig = netdata.ring_rig(4, size=(320, 240), focal=500.0, dist=(-0.05, 0.01, 0.0, 0.0, 0.0))
    uv, truth, cams, _ = batch_of(rig, n=2, k=3, seed=3)
    noisy = uv + torch.as_tensor(np.random.default_rng(1).normal(0, 1.5, uv.shape))
    wild = noisy.clone()
    wild[0, 3, 1] += 400.0  # view 3's prediction of keypoint 1 in sample 0 is far off ...
    valid = torch.ones(2, 4, 3, dtype=torch.bool)
    valid[0, 3, 1] = False  # ... but its label is missing there: pairs (0,3), (1,3), (2,3) do not count
    assert float(triangulation_loss(wild, truth, cams)) > 10 * float(triangulation_loss(noisy, truth, cams))
    masked = float(triangulation_loss(wild, truth, cams, view_valid=valid))
    expected = []  # the oracle: per point, the mean over the pairs whose views are both labeled
    for b in range(2):
        extent = np.ptp(truth[b].numpy(), axis=0).max()
        for k in range(3):
            pairs = _opencv_pair_points(rig, wild[b, :, k].numpy())
            keep = [
                p for p, (i, j) in enumerate(itertools.combinations(range(4), 2)) if valid[b, i, k] and valid[b, j, k]
            ]
            expected.append(((pairs[keep] - truth[b, k].numpy()) ** 2).mean() / extent**2)
    np.testing.assert_allclose(masked, np.mean(expected), rtol=1e-3)
    none = torch.zeros_like(valid)
    none[:, :1] = True  # one labeled view per point: no pair left, no loss
    assert float(triangulation_loss(wild, truth, cams, view_valid=none)) == 0.0


def test_cap_truncates_each_pair_and_stops_its_gradient():
    """One view grossly wrong on one keypoint: its pairs pass the cap and add exactly ``cap`` with no
    gradient; every other pair keeps its plain squared error (OpenCV pairwise oracle) and its gradient."""
    rig = netdata.ring_rig(4, size=(320, 240), focal=500.0, dist=(-0.05, 0.01, 0.0, 0.0, 0.0))
    uv, truth, cams, _ = batch_of(rig, n=1, k=3, seed=3)
    noisy = uv + torch.as_tensor(np.random.default_rng(1).normal(0, 0.5, uv.shape))
    noisy[0, 0, 0] += torch.tensor([80.0, -60.0], dtype=noisy.dtype)  # view 0, keypoint 0 far off
    scale = np.ptp(truth[0].numpy(), axis=0).max() ** 2
    per_pair = np.stack(
        [
            ((_opencv_pair_points(rig, noisy[0, :, k].numpy()) - truth[0, k].numpy()) ** 2).mean(-1) / scale
            for k in range(3)
        ]
    )  # (K, P)
    bad = np.zeros_like(per_pair, dtype=bool)
    bad[0] = [0 in p for p in itertools.combinations(range(4), 2)]
    cap = float(per_pair[~bad].max() * 2)
    assert np.all(per_pair[bad] > cap)
    pred = noisy.clone().requires_grad_(True)
    loss = triangulation_loss(pred, truth, cams, cap=cap)
    np.testing.assert_allclose(float(loss), np.where(bad, cap, per_pair).mean(), rtol=1e-3)
    loss.backward()
    assert float(pred.grad[0, 0, 0].abs().sum()) == 0.0  # every pair holding view 0 of keypoint 0 is capped
    assert float(pred.grad[0, 1:, 0].abs().sum()) > 0 and float(pred.grad[0, :, 1:].abs().sum()) > 0
    np.testing.assert_allclose(float(triangulation_loss(noisy, truth, cams)), per_pair.mean(), rtol=1e-3)


def test_per_view_warped_predictions_are_triangulated_where_the_cameras_saw_them():
    """With per-view geometric augmentation the labels move with each view's own warp: triangulated as they
    are, they disagree between views; mapped back through the warp (what the module does before the 3D
    loss), the exact labels score ~0 again."""
    from methods.networks.augment import geometric_with_warp

    torch.manual_seed(0)
    rig = netdata.ring_rig(4, size=(96, 64), focal=160.0)
    uv, truth, cams, _ = batch_of(rig, n=16, k=5)
    b, v, k, _ = uv.shape
    images = torch.rand(b * v, 1, 64, 96)
    _, moved, warp = geometric_with_warp(images, uv.float().reshape(b * v, k, 2))
    valid = torch.isfinite(moved).all(-1).reshape(b, v, k)
    assert valid.float().mean() > 0.7
    as_seen = torch.where(valid[..., None], moved.reshape(b, v, k, 2), uv.float()).double()
    back = torch.where(valid[..., None], warp.to_source(moved).reshape(b, v, k, 2), uv.float()).double()
    raw = float(triangulation_loss(as_seen, truth, cams, view_valid=valid))
    unwarped = float(triangulation_loss(back, truth, cams, view_valid=valid))
    assert raw > 1e-3 and unwarped < 1e-3 * raw


def test_the_paper_form_is_the_plain_mse_in_calibration_units_against_opencv():
    """``normalize=False`` with no cap (``loss_3d: paper``): the mean over keypoints and camera pairs of each
    pair's MSE to the ground truth, in the rig's units² (OpenCV pairwise oracle), with no division by the pose
    extent; a pair far off counts in full (no cap), so the suite's capped form is lower there."""
    rig = netdata.ring_rig(3, size=(320, 240), focal=500.0, dist=(-0.05, 0.01, 0.0, 0.0, 0.0))
    uv, truth, cams, _ = batch_of(rig, n=2, k=3, seed=4)
    noisy = uv + torch.as_tensor(np.random.default_rng(1).normal(0, 2.0, uv.shape))
    paper = float(triangulation_loss(noisy, truth, cams, cap=None, normalize=False))
    expected = [
        ((_opencv_pair_points(rig, noisy[b, :, k].numpy()) - truth[b, k].numpy()) ** 2).mean()
        for b in range(2)
        for k in range(3)
    ]
    np.testing.assert_allclose(paper, np.mean(expected), rtol=1e-3)
    extent2 = np.mean([np.ptp(truth[b].numpy(), axis=0).max() ** 2 for b in range(2)])
    assert abs(paper - float(triangulation_loss(noisy, truth, cams)) * extent2) > 1e-6 * paper  # not a rescaling
    noisy[0, 1, 2] += 60.0  # one view's grossly wrong peak: the paper's form counts it in full
    far = float(triangulation_loss(noisy, truth, cams, cap=None, normalize=False))
    assert far > 5 * paper
    capped = float(triangulation_loss(noisy, truth, cams, cap=1e-4))
    assert capped < float(triangulation_loss(noisy, truth, cams, cap=None))
