"""3D augmentation keeps labels consistent with the warped images and across views."""

import numpy as np
import pytest
import torch

from methods.geometry import RigArrays
from methods.networks.augment3d import apply_affine, augment_3d
from methods.networks.data import PoseDataset
from methods.networks.method import Augment3DSpec
from tests.helpers import netdata


def test_reprojected_labels_within_half_pixel_of_affine_image():
    # distant cameras (weak perspective): a similarity warp then follows the 3D move to well under a pixel
    rig = netdata.ring_rig(4, size=(320, 240), distance=30.0, focal=1750.0, dist=(-0.02, 0.0, 0.0, 0.0, 0.0))
    cams = RigArrays.from_rig(rig)
    pts = netdata.poses(20, n_keypoints=8, spread=0.5, seed=3)
    rng = np.random.default_rng(0)
    scales = []
    for p in pts:
        labels = np.swapaxes(rig.project(p), 0, 1)
        new, affines, moved = augment_3d(labels, cams, Augment3DSpec(labels="reprojected"), rng)
        err = np.linalg.norm(new - apply_affine(affines, labels), axis=-1)
        assert err.max() < 0.5, err.max()
        np.testing.assert_allclose(np.swapaxes(rig.project(moved), 0, 1), new, atol=1e-6)  # labels = reprojection
        scales.append(np.ptp(moved, axis=0).max() / np.ptp(p, axis=0).max())
        shift = np.median(moved, 0) - np.median(p, 0)
        assert (np.abs(shift) <= 0.25 * np.ptp(p, axis=0) * 1.2 + 1e-9).all()
    assert 0.8 <= min(scales) and max(scales) <= 1.2 and max(scales) - min(scales) > 0.15


def test_affine_labels_are_the_affine_image_exactly():
    rig = netdata.ring_rig(4, size=(320, 240), distance=12.0, focal=700.0, dist=(-0.02, 0.0, 0.0, 0.0, 0.0))
    labels = np.swapaxes(rig.project(netdata.poses(1, 6, 0.5)[0]), 0, 1)
    new, affines, _ = augment_3d(labels, RigArrays.from_rig(rig), Augment3DSpec(), np.random.default_rng(2))
    np.testing.assert_allclose(new, apply_affine(affines, labels), atol=1e-9)
    assert np.abs(new - labels).max() > 1.0  # it did move


def test_untriangulated_keypoint_follows_the_view_affine():
    rig = netdata.ring_rig(3, size=(320, 240), distance=12.0, focal=700.0)
    labels = np.swapaxes(rig.project(netdata.poses(1, 5, 0.5)[0]), 0, 1)
    labels[1:, 4] = np.nan  # keypoint 4 labeled in view 0 only: no 3D point
    new, affines, moved = augment_3d(labels, RigArrays.from_rig(rig), Augment3DSpec(), np.random.default_rng(1))
    assert np.isnan(moved[4]).all() and np.isnan(new[1:, 4]).all()
    np.testing.assert_allclose(new[0, 4], apply_affine(affines[0], labels[0, 4:5])[0])


def _centroids(images, labels, radius=3):
    """Intensity-weighted centroid of each keypoint's colored blob (channel of its color); NaN for blobs
    near another keypoint or the border, where the centroid is not a clean measurement."""
    out = np.full(labels.shape, np.nan)
    h, w = images.shape[1:3]
    for v in range(images.shape[0]):
        for k in range(labels.shape[1]):
            x, y = labels[v, k]
            others = np.delete(labels[v], k, axis=0)
            crowded = np.nanmin(np.linalg.norm(others - labels[v, k], axis=-1), initial=np.inf) < 12
            if not np.isfinite(x) or crowded or min(x, y, w - 1 - x, h - 1 - y) < 7:
                continue
            channel = netdata.COLORS[k].argmax()
            xs, ys = np.meshgrid(np.arange(images.shape[2]), np.arange(images.shape[1]))
            near = (np.abs(xs - x) <= radius + 2) & (np.abs(ys - y) <= radius + 2)
            weight = images[v, :, :, channel].astype(float) * near
            if weight.sum() > 0:
                out[v, k] = [(weight * xs).sum() / weight.sum(), (weight * ys).sum() / weight.sum()]
    return out


@pytest.mark.parametrize("labels", ["affine", "reprojected"])
def test_dataset_warps_images_consistently_with_labels(labels):
    size = (96, 96)
    rig = netdata.ring_rig(3, size=size, distance=12.0, focal=300.0, dist=(-0.03, 0.0, 0.0, 0.0, 0.0))
    samples, _ = netdata.samples(10, n_views=3, n_keypoints=3, size=size, rig=rig, seed=4)
    torch.manual_seed(0)
    ds = PoseDataset(samples, (96, 96), rig, augment_3d=Augment3DSpec(labels=labels))
    errors = []
    for i in range(len(ds)):
        item = ds[i]
        images = item["images"].numpy().transpose(0, 2, 3, 1)
        kp = item["keypoints"].numpy().astype(float)
        found = _centroids(images, kp)
        errors.append(np.linalg.norm(found - kp, axis=-1))
        # the 3D ground truth is the augmented pose: it reprojects onto the labels (exactly for reprojected
        # labels, within the similarity fit for affine ones)
        points = item["points3d"].numpy()
        ok = np.isfinite(points).all(-1)
        assert ok.sum() >= 2
        reproj = np.swapaxes(rig.project(points[ok]), 0, 1)
        np.testing.assert_allclose(reproj, kp[:, ok], atol=1e-4 if labels == "reprojected" else 1.0)
    errors = np.concatenate([e.ravel() for e in errors])
    assert np.isfinite(errors).sum() > 30
    assert np.nanmax(errors) < 0.5, np.nanmax(errors)


def test_labels_leaving_the_frame_become_nan():
    size = (64, 48)
    rig = netdata.ring_rig(3, size=size, distance=10.0, focal=160.0)
    samples, _ = netdata.samples(30, n_views=3, n_keypoints=4, size=size, rig=rig)
    torch.manual_seed(0)
    ds = PoseDataset(samples, (48, 64), rig, augment_3d=Augment3DSpec(scale=(1.6, 1.6), translate=0.25))
    kp = torch.stack([ds[i]["keypoints"] for i in range(len(ds))])
    finite = torch.isfinite(kp).all(-1)
    assert (~finite).any()
    inside = kp[finite]
    assert (inside[:, 0] >= -0.5).all() and (inside[:, 0] <= 63.5).all() and (inside[:, 1] <= 47.5).all()


def test_3d_augmentation_refuses_an_uncalibrated_dataset():
    samples, _ = netdata.samples(2)
    with pytest.raises(ValueError, match="calibrated"):
        PoseDataset(samples, (32, 32), None, augment_3d=Augment3DSpec())


def test_similarity_fit_is_opencv_refined_fit_and_exact_on_a_similarity():
    import cv2

    from methods.networks.augment3d import fit_similarity

    rng = np.random.default_rng(0)
    src = rng.uniform(0, 500, (5, 30, 2))
    theta, scale, shift = rng.uniform(-1, 1, 5), rng.uniform(0.8, 1.2, 5), rng.uniform(-50, 50, (5, 2))
    rot = scale[:, None, None] * np.stack(
        [np.stack([np.cos(theta), -np.sin(theta)], -1), np.stack([np.sin(theta), np.cos(theta)], -1)], -2
    )
    dst = np.einsum("vij,vkj->vki", rot, src) + shift[:, None]
    a, fitted = fit_similarity(src, dst)
    assert fitted.all()
    np.testing.assert_allclose(a[..., :2], rot, atol=1e-12)
    np.testing.assert_allclose(a[..., 2], shift, atol=1e-9)
    noisy = dst + rng.normal(0, 0.5, dst.shape)  # every point an inlier of OpenCV's RANSAC (3 px)
    noisy[1, 4] = np.nan  # an unusable point is left out of its view's fit only
    a, fitted = fit_similarity(src, noisy)
    for v in range(5):
        ok = np.isfinite(noisy[v]).all(-1)
        expected, _ = cv2.estimateAffinePartial2D(src[v, ok], noisy[v, ok])
        np.testing.assert_allclose(a[v], expected, atol=1e-4)
    # fewer than two usable points, or coincident ones: the identity, not fitted
    few = src[:3].copy()
    few[0, 1:] = np.nan
    few[1] = few[1, :1]
    a, fitted = fit_similarity(few, dst[:3])
    assert fitted.tolist() == [False, False, True]
    np.testing.assert_array_equal(a[:2], np.tile(np.eye(2, 3), (2, 1, 1)))
