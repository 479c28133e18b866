"""The shared sample contract and the crop-box convention."""

from __future__ import annotations

import numpy as np
import pytest

from methods.contracts import MultiViewSample, crop_to_full, full_to_crop


def test_crop_to_full_known_values_and_inverse():
    box = np.array([100.0, 50.0, 200.0, 400.0])  # x, y, h, w in full-frame pixels
    # a 320 x 320 crop: x scales by w / 320 = 1.25, y by h / 320 = 0.625
    full = crop_to_full(np.array([[0.0, 0.0], [320.0, 320.0], [160.0, 32.0]]), box, (320, 320))
    np.testing.assert_allclose(full, [[100.0, 50.0], [500.0, 250.0], [300.0, 70.0]])
    rng = np.random.default_rng(0)
    xy = rng.uniform(0, 320, (5, 6, 2))
    boxes = rng.uniform(10, 300, (5, 6, 4))
    np.testing.assert_allclose(full_to_crop(crop_to_full(xy, boxes, (320, 240)), boxes, (320, 240)), xy, rtol=1e-12)
    assert np.isnan(crop_to_full(np.array([np.nan, 1.0]), box, (320, 320))[0])


def test_sample_checks_shapes():
    images = np.zeros((2, 4, 5, 3), np.uint8)
    sample = MultiViewSample(images, np.zeros((2, 3, 2)), ("a", "b"), ("k1", "k2", "k3"), "f0")
    assert sample.image_hw == [(4, 5), (4, 5)]
    with pytest.raises(ValueError, match=r"labels have shape \(2, 2, 2\), expected \(2, 3, 2\)"):
        MultiViewSample(images, np.zeros((2, 2, 2)), ("a", "b"), ("k1", "k2", "k3"), "f0")
    with pytest.raises(ValueError, match="1 images for 2 views"):
        MultiViewSample(images[:1], np.zeros((2, 3, 2)), ("a", "b"), ("k1", "k2", "k3"), "f0")
    with pytest.raises(ValueError, match="bboxes has shape"):
        MultiViewSample(images, np.zeros((2, 3, 2)), ("a", "b"), ("k1", "k2", "k3"), "f0", bboxes=np.zeros((3, 4)))
