"""The example 3D augmentations (`benchmark.ablations.aug_examples`): on blob images with exact labels, each
drawn example's labels sit on the warped blobs, its 3D pose is a scaled and shifted copy of the original, and
the figure draws the table's labels."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd

from benchmark.ablations.aug_examples import augmentation_examples
from methods.geometry import RigArrays, triangulate_pairwise
from methods.networks.method import Augment3DSpec
from tests.helpers.netdata import COLORS, samples


def _blob_centres(image: np.ndarray, n_keypoints: int) -> np.ndarray:
    """Centroid of each keypoint's colour in one RGB image (NaN where absent)."""
    out = np.full((n_keypoints, 2), np.nan)
    for k in range(n_keypoints):
        mask = np.all(np.abs(image.astype(int) - COLORS[k]) < 60, axis=-1)
        if mask.sum() >= 3:
            ys, xs = np.nonzero(mask)
            out[k] = xs.mean(), ys.mean()
    return out


def test_examples_move_labels_with_the_blobs_and_keep_the_3d_shape():
    data, rig = samples(n=2, n_views=3, n_keypoints=4, size=(64, 48), seed=1)
    spec = Augment3DSpec(scale=(0.8, 1.2), translate=0.2, labels="affine")
    images, keypoints = augmentation_examples(data, (48, 64), rig, spec, n=3, seed=0)
    assert images.shape == (4, 3, 48, 64, 3) and keypoints.shape == (4, 3, 4, 2)
    np.testing.assert_allclose(keypoints[0], data[0].labels, atol=1e-4)  # same size: the original labels
    assert not np.allclose(keypoints[1], keypoints[2], equal_nan=True)  # different draws
    cams = RigArrays.from_rig(rig)
    original = triangulate_pairwise(np.swapaxes(keypoints[0].astype(float), 0, 1), cams)
    for e in range(1, 4):
        for v in range(3):
            found = _blob_centres(images[e, v], 4)
            both = np.isfinite(found).all(-1) & np.isfinite(keypoints[e, v]).all(-1)
            assert both.sum() >= 2
            assert np.max(np.linalg.norm(found[both] - keypoints[e, v][both], axis=-1)) < 0.8
        moved = triangulate_pairwise(np.swapaxes(keypoints[e].astype(float), 0, 1), cams)
        ok = np.isfinite(moved).all(-1) & np.isfinite(original).all(-1)
        d0 = np.linalg.norm(original[ok][:, None] - original[ok][None], axis=-1)
        d1 = np.linalg.norm(moved[ok][:, None] - moved[ok][None], axis=-1)
        ratio = d1[d0 > 0.2] / d0[d0 > 0.2]
        assert 0.78 < ratio.mean() < 1.22 and ratio.std() < 0.05 * ratio.mean()  # one scale for the whole pose


def test_the_figure_draws_the_table(tmp_path):
    from figures import aug_examples

    data, rig = samples(n=1, n_views=2, n_keypoints=3, size=(32, 32), seed=2)
    images, keypoints = augmentation_examples(data, (32, 32), rig, Augment3DSpec(), n=1, seed=0)
    np.savez(tmp_path / "aug_examples.npz", images=images)
    e, v, k = np.meshgrid(*(np.arange(n) for n in keypoints.shape[:3]), indexing="ij")
    columns = {"dataset": "d", "example": e.ravel(), "view": np.array(["cam0", "cam1"])[v.ravel()]}
    columns |= {"keypoint": k.ravel(), "x": keypoints[..., 0].ravel(), "y": keypoints[..., 1].ravel()}
    table = pd.DataFrame(columns)
    table.to_csv(tmp_path / "aug_examples.csv", index=False)
    assert aug_examples.available(tmp_path)
    fig = aug_examples.plot(tmp_path)
    assert len(fig.axes) == 4
    for ax, (ex, view) in zip(fig.axes, [(0, 0), (0, 1), (1, 0), (1, 1)]):
        dots = ax.get_lines()[0]
        np.testing.assert_allclose(dots.get_xdata(), keypoints[ex, view, :, 0])
        np.testing.assert_allclose(dots.get_ydata(), keypoints[ex, view, :, 1])
        np.testing.assert_array_equal(ax.get_images()[0].get_array(), images[ex, view])
