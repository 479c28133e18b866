"""Top-down prediction: boxes from keypoints (the crops' rule), box filling and smoothing, cutting a view
at its box, and the detector -> crop -> pose -> full-frame chain on a synthetic video with a known blob."""

from __future__ import annotations

from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import torch

from benchmark.loaders.boxes import crop_boxes
from methods.contracts import full_to_crop
from methods.geometry import Camera, CameraRig, RigArrays
from methods.networks.topdown import (
    crop_view,
    detector_boxes,
    keypoint_boxes,
    predict_videos_topdown,
    rig_consistent_keypoints,
    smooth_boxes,
)
from tests.helpers.rigs import MILD, look_at_rvec, points_in_view, ring_rig


def test_box_holds_the_keypoints_with_the_margin():
    xy = np.array([[10.0, 20.0], [30.0, 26.0], [18.0, 22.0]])
    box = keypoint_boxes(xy, margin=0.2, min_size=12)
    # extent 20 (x) -> side 20 * 1.4 = 28, centered on the extent's middle (20, 23)
    np.testing.assert_allclose(box, [6.0, 9.0, 28.0, 28.0])
    x, y, h, w = box
    assert (xy[:, 0] - x >= 0.2 * 20 - 1e-9).all() and (x + w - xy[:, 0] >= 0.2 * 20 - 1e-9).all()
    assert (xy[:, 1] >= y).all() and (xy[:, 1] <= y + h).all()
    tiny = keypoint_boxes(np.array([[50.0, 50.0], [52.0, 51.0]]), margin=0.2, min_size=12)
    np.testing.assert_allclose(tiny, [45.0, 44.5, 12.0, 12.0])  # min_size wins over 2 * 1.4


def test_low_confidence_keypoints_are_ignored_and_too_few_give_no_box():
    xy = np.array([[10.0, 20.0], [30.0, 26.0], [200.0, 5.0]])  # the third is a stray detection
    conf = np.array([0.9, 0.8, 0.05])
    np.testing.assert_allclose(keypoint_boxes(xy, conf, min_confidence=0.1), [6.0, 9.0, 28.0, 28.0])
    assert np.isnan(keypoint_boxes(xy, conf, min_confidence=0.1, min_keypoints=3)).all()


def test_rounded_boxes_are_the_labeled_crops_rule():
    rng = np.random.default_rng(0)
    uv = rng.uniform([40, 30], [200, 90], size=(20, 3, 18, 2)) * rng.uniform(0.05, 0.3, (20, 3, 1, 1)) + 60
    ours = smooth_boxes(keypoint_boxes(uv, margin=0.2, min_size=12), [(120, 240)] * 3, window=1)
    np.testing.assert_array_equal(ours, crop_boxes(uv, 0.2, 12))


def test_missing_frames_carry_the_previous_box_and_the_median_removes_a_jump():
    base = np.array([40.0, 30.0, 20.0, 20.0])
    boxes = np.tile(base, (9, 1, 1))
    boxes[0] = np.nan  # before the first box: the first box
    boxes[3] = np.nan  # not confident: the previous box
    boxes[5] = [150.0, 80.0, 20.0, 20.0]  # one-frame jump
    out = smooth_boxes(boxes, [(120, 240)], window=3)
    np.testing.assert_array_equal(out[:, 0], np.tile(base, (9, 1)))
    none = smooth_boxes(np.full((4, 1, 4), np.nan), [(120, 240)])
    np.testing.assert_array_equal(none[:, 0], np.tile([0.0, -60.0, 240.0, 240.0], (4, 1)))  # the whole frame
    edge = smooth_boxes(np.array([[[-50.0, 10.0, 20.0, 20.0]]]), [(120, 240)])
    assert edge[0, 0, 0] + edge[0, 0, 3] / 2 == 0.0  # center kept inside the frame


def test_detector_never_confident_uses_all_its_keypoints():
    xy = np.tile(np.array([[100.0, 50.0], [120.0, 60.0], [110.0, 55.0]]), (4, 1, 1, 1))
    boxes = detector_boxes(xy, np.zeros((4, 1, 3)), [(120, 240)], margin=0.2, min_size=12, window=1)
    np.testing.assert_array_equal(boxes[:, 0], np.tile([96.0, 41.0, 28.0, 28.0], (4, 1)))


def test_clumped_keypoints_get_the_labeled_side_centered_on_the_median_keypoint():
    # an undertrained detector: its keypoints clump (extent 4 px -> crop rule side 5.6), lopsided
    clump = np.array([[100.0, 50.0], [100.0, 50.0], [100.0, 50.0], [101.0, 51.0], [104.0, 54.0]])
    box = keypoint_boxes(clump, margin=0.2, min_size=20.0, center="median")  # 20 = e.g. the labeled median side
    np.testing.assert_allclose(box, [100.0 - 10.0, 50.0 - 10.0, 20.0, 20.0])  # median keypoint (100, 50)
    np.testing.assert_allclose(keypoint_boxes(clump, margin=0.2, min_size=20.0), [92.0, 42.0, 20.0, 20.0])  # (102, 52)
    stray = np.concatenate([clump, [[130.0, 58.0]]])  # a confident stray point widens the box, not its center
    np.testing.assert_allclose(
        keypoint_boxes(stray, margin=0.2, min_size=20.0, center="median"), [100.5 - 21.0, 50.5 - 21.0, 42.0, 42.0]
    )  # extent 30 -> side 42, median (100.5, 50.5)
    with pytest.raises(ValueError, match="center"):
        keypoint_boxes(clump, center="mean")
    # one least side per view (e.g. 2x each view's labeled median side), then filled, smoothed and rounded
    xy = np.tile(clump, (5, 2, 1, 1)) + np.array([[0.0, 0.0], [30.0, 0.0]])[None, :, None, :]
    boxes = detector_boxes(
        xy, np.ones((5, 2, 5)), [(120, 240)] * 2, margin=0.2, min_size=[34.0, 40.0], center="median", window=3
    )
    np.testing.assert_array_equal(boxes[:, 0], np.tile([100.0 - 17, 50.0 - 17, 34.0, 34.0], (5, 1)))
    np.testing.assert_array_equal(boxes[:, 1], np.tile([130.0 - 20, 50.0 - 20, 40.0, 40.0], (5, 1)))
    never = detector_boxes(
        xy, np.zeros((5, 2, 5)), [(120, 240)] * 2, min_size=[34.0, 40.0], center="median", window=1
    )  # never confident: all its keypoints, the view's own least side
    np.testing.assert_array_equal(never, boxes)


def _projected(rig: CameraRig, points: np.ndarray) -> np.ndarray:
    """``(N, V, K, 2)`` pixels of ``(N, K, 3)`` points through OpenCV (the oracle)."""
    out = [
        cv2.projectPoints(points.reshape(-1, 3), c.rvec, c.tvec, c.matrix, c.dist)[0].reshape(*points.shape[:2], 2)
        for c in rig.cameras
    ]
    return np.stack(out, axis=1)


def test_rig_consistent_keypoints_replace_stray_and_unsure_views_by_the_triangulated_projection():
    rig = ring_rig(6, MILD)
    cams = RigArrays.from_rig(rig)
    truth = _projected(rig, points_in_view(12).reshape(3, 4, 3))  # (3 frames, 6 views, 4 keypoints, 2)
    xy = truth + np.random.default_rng(0).normal(0, 0.3, truth.shape)  # a detector's small noise
    xy[:, 2, 1] += [25.0, -18.0]  # one view strays on keypoint 1
    confidence = np.full(truth.shape[:-1], 0.9)
    confidence[0, 4, 3] = 0.02  # one view is unsure of keypoint 3 in frame 0
    xy[0, 4, 3] += 40.0
    confidence[1, 1:, 0] = 0.0  # keypoint 0 of frame 1: confident in one view only
    fixed, conf = rig_consistent_keypoints(xy, confidence, cams, min_confidence=0.1, max_offset=3.0)
    replaced = np.zeros(truth.shape[:-1], bool)
    replaced[:, 2, 1] = replaced[0, 4, 3] = True
    np.testing.assert_allclose(fixed[replaced], truth[replaced], atol=1.0)  # the stray and unsure views mended
    keep = ~replaced
    keep[1, :, 0] = False
    np.testing.assert_array_equal(fixed[keep], xy[keep])  # views within 3 px keep their own keypoints
    np.testing.assert_array_equal(fixed[1, :, 0], xy[1, :, 0])  # too few confident views: left as detected
    np.testing.assert_array_equal(conf[replaced], 1.0)
    np.testing.assert_array_equal(conf[~replaced], confidence[~replaced])
    every, _ = rig_consistent_keypoints(xy, confidence, cams, min_confidence=0.1)  # max_offset None: all views
    np.testing.assert_allclose(every[keep], truth[keep], atol=1.0)
    assert np.abs(every[keep] - truth[keep]).mean() < np.abs(xy[keep] - truth[keep]).mean()  # noise averaged


def _small_rig(n_cameras: int = 6, size: tuple[int, int] = (120, 60)) -> CameraRig:
    """Cameras on a ring 4 units out, looking at the origin, with 120x60 sensors."""
    cameras = []
    for i in range(n_cameras):
        angle = 2 * np.pi * i / n_cameras
        rvec, tvec = look_at_rvec(np.array([4 * np.cos(angle), 4 * np.sin(angle), 0.5]))
        matrix = [[60.0, 0, size[0] / 2], [0, 60.0, size[1] / 2], [0, 0, 1]]
        cameras.append(Camera(f"cam{i}", size, matrix, np.zeros(5), rvec, tvec))
    return CameraRig(tuple(cameras), {})


def test_topdown_on_a_rig_mends_a_view_whose_detector_is_drawn_off(tmp_path):
    """A bright distractor in one view pulls that view's centroid detector away; the rig puts its box back."""
    rig = _small_rig()
    t = np.arange(6)
    points = np.stack([0.3 * np.sin(t / 2), 0.2 * np.cos(t / 2), 0.1 * t - 0.2], -1)[:, None]  # (T, 1, 3)
    centers = _projected(rig, points)[:, :, 0]  # (T, V, 2)
    distractor = {0: (110.0, 8.0)}
    paths = _blob_videos(tmp_path, centers, hw=(60, 120), extra=distractor)
    detector, pose = Centroid(6, 3, (30, 60)), Centroid(6, 3, (32, 32))
    kwargs = dict(box_margin=0.2, box_min_size=24, crop_hw=(64, 64), smooth_window=1, batch_size=4)
    plain, _ = predict_videos_topdown(detector, pose, paths, **kwargs)
    cams = RigArrays.from_rig(rig)
    mended, boxes = predict_videos_topdown(detector, pose, paths, rig=cams, rig_max_offset=3.0, **kwargs)
    truth = np.broadcast_to(centers[:, :, None], mended.xy.shape)
    assert np.linalg.norm(plain.xy - truth, axis=-1)[:, 0].mean() > 5.0  # the distractor pulled view 0 off
    np.testing.assert_allclose(mended.xy, truth, atol=0.3)
    inside = full_to_crop(centers, boxes, (64, 64))
    assert ((inside > 16) & (inside < 48)).all()


def test_crop_samples_the_frame_at_the_crop_to_full_map_and_pads_black():
    height, width = 60, 100
    frame = np.zeros((height, width, 3), np.uint8)
    frame[..., 0] = np.arange(width)[None, :]  # red = x, green = y: a linear ramp is sampled exactly
    frame[..., 1] = np.arange(height)[:, None] + 100
    box = np.array([20.0, 10.0, 40.0, 40.0])
    crop = crop_view(frame, box, (80, 80)).astype(float)
    j, i = np.meshgrid(np.arange(80), np.arange(80))
    inside = (20 + j * 0.5 <= width - 1) & (10 + i * 0.5 <= height - 1)
    assert np.abs(crop[..., 0] - (20 + j * 0.5))[inside].max() <= 0.51
    assert np.abs(crop[..., 1] - (110 + i * 0.5))[inside].max() <= 0.51
    left = crop_view(frame, np.array([-20.0, 0.0, 40.0, 40.0]), (40, 40))
    assert (left[:, :19] == 0).all() and (left[:, 21:, 0] > 0).all()  # outside the sensor: black
    shrunk = crop_view(frame, np.array([0.0, 0.0, 60.0, 60.0]), (20, 20)).astype(float)  # low-passed, unbiased
    j, i = np.meshgrid(np.arange(20), np.arange(20))
    assert np.abs(shrunk[2:-2, 2:-2, 0] - 3.0 * j[2:-2, 2:-2]).max() <= 1.0


class Centroid(torch.nn.Module):
    """A stand-in network: every keypoint at the centroid of the bright pixels of its view."""

    def __init__(self, n_views: int, n_keypoints: int, image_size: tuple[int, int]):
        super().__init__()
        self.weight = torch.nn.Parameter(torch.zeros(1))
        self.network_spec = SimpleNamespace(n_views=n_views, n_keypoints=n_keypoints, image_size=image_size)

    def predict_batch(self, batch):
        img = batch["images"].float().mean(2)  # (B, V, H, W)
        wts = (img > 128).float()
        h, w = img.shape[-2:]
        ys, xs = torch.meshgrid(torch.arange(h).float(), torch.arange(w).float(), indexing="ij")
        total = wts.sum((-1, -2)).clamp(min=1)
        net = torch.stack([(wts * xs).sum((-1, -2)) / total, (wts * ys).sum((-1, -2)) / total], -1).double()
        a = batch["orig_from_net"].double()
        xy = torch.einsum("bvij,bvj->bvi", a[..., :2], net) + a[..., 2]
        k = self.network_spec.n_keypoints
        return {"xy": xy[:, :, None].expand(-1, -1, k, -1), "confidence": torch.ones(*xy.shape[:2], k)}


def _blob_videos(tmp_path, centers: np.ndarray, hw=(60, 120), extra: dict | None = None) -> list:
    """One video per view of a white disc (radius 4) at ``centers[t, v]``; ``extra``: a second disc per view."""
    paths = []
    for v in range(centers.shape[1]):
        path = tmp_path / f"blob_{v}.mp4"
        writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), 30, (hw[1], hw[0]))
        for t in range(centers.shape[0]):
            frame = np.full((*hw, 3), 40, np.uint8)
            cx, cy = centers[t, v]
            cv2.circle(
                frame,
                (int(round(cx * 16)), int(round(cy * 16))),
                4 * 16,
                (255, 255, 255),
                -1,
                lineType=cv2.LINE_AA,
                shift=4,
            )
            if extra and v in extra:
                cv2.circle(frame, tuple(int(round(c)) for c in extra[v]), 4, (255, 255, 255), -1)
            writer.write(frame)
        writer.release()
        paths.append(path)
    return paths


def test_topdown_returns_full_frame_coordinates(tmp_path):
    t = np.arange(8)
    centers = np.stack([np.stack([30 + 6 * t, 20 + 2 * t], -1), np.stack([90 - 5 * t, 35 - t], -1)], 1).astype(float)
    paths = _blob_videos(tmp_path, centers)
    detector = Centroid(2, 3, (30, 60))  # coarse: half resolution
    pose = Centroid(2, 3, (32, 32))
    pred, boxes = predict_videos_topdown(
        detector, pose, paths, box_margin=0.2, box_min_size=24, crop_hw=(64, 64), smooth_window=1, batch_size=3
    )
    assert pred.xy.shape == (8, 2, 3, 2) and boxes.shape == (8, 2, 4)
    np.testing.assert_allclose(pred.xy, np.broadcast_to(centers[:, :, None], pred.xy.shape), atol=0.15)
    assert (boxes[..., 2] == 24).all() and (boxes[..., 3] == 24).all()
    inside = full_to_crop(centers, boxes, (64, 64))
    assert ((inside > 16) & (inside < 48)).all()  # the blob is near the middle of every crop
    first, _ = predict_videos_topdown(detector, pose, paths, box_min_size=24, crop_hw=(64, 64), max_frames=3)
    assert first.xy.shape[0] == 3
    with pytest.raises(ValueError, match="views"):
        predict_videos_topdown(detector, Centroid(3, 3, (32, 32)), paths)
