"""The evaluation stage (`benchmark.evaluation.entries`): entry tables, the pooled e.s.d., long rows, the
video ground-truth reader and the mean-pose floor, checked against direct numpy computations."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from benchmark.evaluation.entries import entry_table, long_rows, mean_pose, pooled_esd, video_truth
from benchmark.evaluation.metrics import ensemble_std

VIEWS, KEYPOINTS = ["a", "b"], ["k0", "k1", "k2"]


def _table(rng, method, seed, pred, truth, frames):
    return entry_table(
        pred, truth, method=method, dataset="d", seed=seed, n_train=10, frames=frames, views=VIEWS, keypoints=KEYPOINTS
    )


def test_entry_table_rows_are_the_entries_in_order():
    rng = np.random.default_rng(0)
    pred, truth = rng.normal(size=(4, 2, 3, 2)), rng.normal(size=(4, 2, 3, 2))
    truth[1, 0, 2] = np.nan
    table = _table(rng, "m", 0, pred, truth, [f"f{i}" for i in range(4)])
    assert len(table) == 24
    row = table.iloc[1 * 6 + 1 * 3 + 2]  # frame 1, view b, keypoint k2
    assert (row.frame, row.view, row.keypoint) == ("f1", "b", "k2")
    assert (row.x, row.y) == (pred[1, 1, 2, 0], pred[1, 1, 2, 1])
    np.testing.assert_allclose(row.error, np.hypot(*(pred[1, 1, 2] - truth[1, 1, 2])))
    assert np.isnan(table.iloc[1 * 6 + 0 * 3 + 2].error)


def test_pooled_esd_equals_ensemble_std_over_the_runs():
    rng = np.random.default_rng(1)
    truth = rng.normal(size=(5, 2, 3, 2))
    preds = truth + rng.normal(scale=[[[[0.1]], [[2.0]]]], size=(3, 5, 2, 3, 2))  # view b harder
    preds[2, 0, 0, 0] = np.nan  # one run misses an entry: the others still pool
    frames = [f"f{i}" for i in range(5)]
    tables = [
        _table(rng, method, seed, preds[i], truth, frames)
        for i, (method, seed) in enumerate([("svt", 0), ("svt", 1), ("mvt", 0)])
    ]
    entries = pd.concat(tables[::-1], ignore_index=True)  # any row order
    entries["esd"] = pooled_esd(entries)
    expected = ensemble_std(preds)
    for got in np.split(entries["esd"].to_numpy(), 3):
        np.testing.assert_allclose(got, expected.ravel(), rtol=1e-12)
    assert np.nanmean(expected[:, 1]) > 5 * np.nanmean(expected[:, 0])


def test_long_rows_average_per_view_keypoint_and_overall():
    rng = np.random.default_rng(2)
    pred, truth = rng.normal(size=(6, 2, 3, 2)), rng.normal(size=(6, 2, 3, 2))
    table = _table(rng, "m", 0, pred, truth, [str(i) for i in range(6)])
    err = np.linalg.norm(pred - truth, axis=-1)
    long = long_rows(table, "pixel_error").set_index(["view", "keypoint"])["value"]
    np.testing.assert_allclose(long[("b", "k1")], err[:, 1, 1].mean())
    np.testing.assert_allclose(long[("a", "all")], err[:, 0].mean())
    np.testing.assert_allclose(long[("all", "k2")], err[:, :, 2].mean())
    np.testing.assert_allclose(long[("all", "all")], err.mean())


def test_video_truth_reads_the_renderer_file(tmp_path):
    uv = np.random.default_rng(3).normal(size=(7, 2, 3, 2))
    (tmp_path / "ground_truth" / "videos").mkdir(parents=True)
    np.savez(tmp_path / "ground_truth" / "videos" / "s0.npz", uv=uv)
    np.testing.assert_array_equal(video_truth(tmp_path, "s0"), uv)
    np.testing.assert_array_equal(video_truth(tmp_path, "s0", 4), uv[:4])
    assert video_truth(tmp_path, "s1") is None


def test_mean_pose_is_the_per_view_keypoint_mean_without_nan():
    labels = np.random.default_rng(4).normal(size=(9, 2, 3, 2))
    labels[0, 1, 2] = np.nan
    labels[:, 0, 1] = np.nan  # never labeled in view a
    mean = mean_pose(labels)
    np.testing.assert_allclose(mean[1, 2], labels[1:, 1, 2].mean(axis=0))
    np.testing.assert_allclose(mean[0, 0], labels[:, 0, 0].mean(axis=0))
    assert np.all(np.isnan(mean[0, 1]))


def test_pose_slopes_and_floor_rows_against_a_known_shrinkage():
    from benchmark.evaluation.entries import pose_floor_rows, pose_slopes

    rng = np.random.default_rng(5)
    truth = rng.normal(size=(40, 2, 3, 2)) * 5 + 20
    mean = truth.mean(axis=0)
    pred = mean + np.stack([0.5, 1.0])[None, :, None, None] * (truth - mean)  # view a half-tracks, view b tracks
    np.testing.assert_allclose(pose_slopes(pred, truth, mean), [0.5, 1.0], rtol=1e-12)
    np.testing.assert_allclose(pose_slopes(np.broadcast_to(mean, truth.shape), truth, mean), [0.0, 0.0], atol=1e-12)
    table = _table(rng, "m", 0, pred, truth, [str(i) for i in range(40)])
    rows = pose_floor_rows(table, pred, truth, mean).set_index(["metric", "view", "keypoint"])["value"]
    floor = np.linalg.norm(mean - truth, axis=-1)
    np.testing.assert_allclose(rows[("mean_pose_error", "all", "all")], floor.mean())
    np.testing.assert_allclose(rows[("mean_pose_error", "a", "k1")], floor[:, 0, 1].mean())
    err = np.linalg.norm(pred - truth, axis=-1)
    np.testing.assert_allclose(rows[("pose_ratio", "a", "all")], err[:, 0].mean() / floor[:, 0].mean())
    np.testing.assert_allclose(rows[("pose_ratio", "b", "all")], 0.0, atol=1e-12)  # view b is exact
    np.testing.assert_allclose(rows[("pose_slope", "all", "all")], 0.5)  # the smallest view's


def test_floor_summary_matches_the_rows():
    from benchmark.evaluation.entries import floor_summary

    rng = np.random.default_rng(6)
    truth = rng.normal(size=(30, 2, 3, 2)) * 4
    mean = truth.mean(axis=0)
    pred = mean + 0.25 * (truth - mean)
    summary = floor_summary(pred, truth, mean, VIEWS)
    floor = np.linalg.norm(mean - truth, axis=-1).mean()
    np.testing.assert_allclose(summary["mean_pose_error"], floor)
    np.testing.assert_allclose(summary["pose_ratio"], np.linalg.norm(pred - truth, axis=-1).mean() / floor)
    assert summary["pose_slope"] == pytest.approx({"a": 0.25, "b": 0.25})


@pytest.mark.parametrize("ratio, warned", [(0.53, True), (0.34, False)])
def test_the_floor_warning_names_the_run_its_ratio_and_smallest_slope(ratio, warned, capsys):
    from types import SimpleNamespace

    from benchmark.network_run.scoring import warn_below_floor

    rows = [("all", "pose_ratio", ratio), ("Cam-A", "pose_slope", 0.87), ("Cam-B", "pose_slope", 0.80)]
    table = pd.DataFrame([{"view": v, "keypoint": "all", "metric": m, "value": x} for v, m, x in rows])
    warn_below_floor(SimpleNamespace(name="mvt_patchmask", seed=0), table)
    out = capsys.readouterr().out
    if warned:
        assert "mvt_patchmask seed 0" in out and f"= {ratio:.2f}" in out and "smallest per-view slope 0.80" in out
    else:
        assert out == ""


def test_mean_pose_of_a_cropped_split_sits_in_each_frames_box():
    """Cropped data: the floor is the mean position as a fraction of the box, placed in every frame's own box
    (equal to `crop_to_full` of the crop-pixel mean when all crops have one size); a bird that moves around
    the arena with a fixed pose inside its box scores 0 px against it, where the full-frame mean is far off.
    Uncropped data: the plain per-view, per-keypoint mean, broadcast."""
    from types import SimpleNamespace

    from benchmark.network_run.shared import labels_in_original, mean_pose_of
    from methods.contracts import crop_to_full

    rng = np.random.default_rng(0)
    n, v, k = 40, 3, 5
    pose = rng.uniform(10, 54, size=(1, v, k, 2))  # crop pixels of a 64x64 crop, the same every frame
    boxes = np.concatenate([rng.uniform(0, 900, size=(n, v, 2)), np.full((n, v, 2), 128.0)], axis=-1)
    split = SimpleNamespace(labels=np.repeat(pose, n, axis=0), bboxes=boxes, image_hw=np.full((n, v, 2), 64.0))
    split.labels[0, 1, 2] = np.nan  # left out of the mean
    floor = mean_pose_of(split)
    assert floor.in_box
    full = labels_in_original(split)
    np.testing.assert_allclose(floor.predict(split), crop_to_full(pose, boxes[:, :, None], split.image_hw[:, :, None]))
    assert np.nanmax(np.abs(floor.predict(split) - full)) < 1e-9
    assert np.nanmean(np.linalg.norm(mean_pose(full) - full, axis=-1)) > 100  # the full-frame mean: far off
    video_boxes = boxes[:7] + np.array([3.0, -2.0, 0.0, 0.0])  # the same boxes moved by (3, -2) px
    np.testing.assert_allclose(floor.for_frames(7, video_boxes), floor.predict(split)[:7] + np.array([3.0, -2.0]))
    plain = SimpleNamespace(labels=full, bboxes=None, image_hw=None)
    np.testing.assert_array_equal(mean_pose_of(plain).predict(plain), np.broadcast_to(mean_pose(full), full.shape))
