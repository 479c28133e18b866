"""`train_one` on a cropped dataset (synth-chickadee, profile=smoke) predicts its full-frame videos top-down:
the detector's full frames are an LP layout matching the crop rows and the renderer's ground truth, the
detector is trained once and reused, video predictions are in full-frame pixels and the boxes are written."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmark.core.config import compose


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from benchmark.network_run.train import train_one

    results = tmp_path_factory.mktemp("topdown-results")
    cfg = compose("train", ["dataset=synth-chickadee", "profile=smoke", f"results_dir={results}", "method=mvt"])
    return cfg, train_one(cfg, 0)


def _datasets(cfg):
    from benchmark.loaders import load_dataset
    from benchmark.synthetic.full_frames import DETECTOR_FRAMES

    ds = load_dataset(cfg.dataset)
    frames_cfg = {
        "name": "synth-chickadee-full",
        "kind": "lightning_pose",
        "root": str(ds.root / DETECTOR_FRAMES),
        "views": list(ds.view_names),
        "calibrated": True,
    }
    return ds, load_dataset(frames_cfg)


def test_detector_frames_are_the_crop_rows_in_full_frame(trained):
    cfg, _ = trained
    ds, full = _datasets(cfg)
    assert full.frame_ids == ds.frame_ids and full.keypoint_names == ds.keypoint_names
    assert full.bboxes is None and full.calibrated and full.test is None  # the train/val pool only
    assert (full.image_hw == cfg.dataset.synthetic.frame_size).all()
    with np.load(ds.root / "ground_truth" / "labeled.npz") as gt:
        uv, in_frame = gt["uv"], gt["in_frame"]
    np.testing.assert_allclose(full.labels[in_frame], uv[in_frame], atol=1e-6)
    assert np.isnan(full.labels[~in_frame]).all()
    from methods.contracts import crop_to_full  # the crop labels are the same points

    back = crop_to_full(ds.labels, ds.bboxes[:, :, None, :], ds.image_hw[:, :, None, :])
    np.testing.assert_allclose(back[in_frame], full.labels[in_frame], atol=1e-6)


def test_videos_are_predicted_top_down_in_full_frame_pixels(trained):
    from benchmark.loaders.lp_csv import read_lp_csv
    from benchmark.network_run.topdown import read_video_boxes

    cfg, summary = trained
    ds, _ = _datasets(cfg)
    height, width = cfg.dataset.synthetic.frame_size
    run = Path(summary["run_dir"])
    n = int(cfg.predict.max_video_frames)
    assert summary["video_frames"] == n * len(ds.videos)
    assert Path(summary["detector_checkpoint"]).is_file()
    assert set(summary["video_box_coverage"]) == {"frames", "keypoints"}
    assert cfg.detector.side == "labeled" and cfg.detector.center == "median"  # train.yaml's box defaults
    least = np.maximum(cfg.detector.side_scale * np.median(ds.bboxes[:, :, 2], 0), cfg.dataset.synthetic.crop.min_size)
    np.testing.assert_allclose(summary["box_min_size"], least)
    for session in ds.videos:
        for view in ds.view_names:
            table = read_lp_csv(run / "predictions" / f"video_{session}_{view}.csv")
            assert table.xy.shape == (n, len(ds.keypoint_names), 2) and np.isfinite(table.xy).all()
            assert (table.xy[..., 0] >= 0).all() and (table.xy[..., 0] <= width).all()
            assert (table.xy[..., 1] >= 0).all() and (table.xy[..., 1] <= height).all()
        boxes = read_video_boxes(run, session, ds.view_names)
        assert boxes.shape == (n, len(ds.view_names), 4)
        assert (boxes[..., 2] == boxes[..., 3]).all() and (boxes == np.round(boxes)).all()
        assert (boxes[..., 2] >= np.ceil(least)[None, :] - 1e-9).all()  # at least the labeled crops' scale
        xy = np.stack([read_lp_csv(run / "predictions" / f"video_{session}_{v}.csv").xy for v in ds.view_names], 1)
        lo, hi = boxes[:, :, None, :2], boxes[:, :, None, :2] + boxes[:, :, None, 2:]
        assert ((xy >= lo - 1e-6) & (xy <= hi + 1e-6)).all()  # predicted inside the crop they came from


def test_detector_is_trained_once_and_reused(trained, capsys):
    from benchmark.network_run.topdown import train_or_reuse_detector

    cfg, summary = trained
    ds, _ = _datasets(cfg)
    again = train_or_reuse_detector(cfg, ds)
    assert str(again) == summary["detector_checkpoint"] and "reusing" in capsys.readouterr().out
    entries = sorted(p.name for p in again.parent.parent.iterdir())
    assert entries == sorted(
        [again.parent.name, f".{again.parent.name}.lock"]
    )  # one detector (+ its lock), no temp folder
    from omegaconf import OmegaConf

    boxes_only = OmegaConf.merge(
        cfg,
        {"detector": {"side": "keypoints", "side_scale": 3.0, "center": "extent", "rig": "off", "rig_max_offset": 2}},
    )
    assert train_or_reuse_detector(boxes_only, ds) == again  # how boxes are cut does not retrain the detector


def test_video_boxes_follow_the_detector_keypoints_made_consistent_across_the_rig(trained):
    """The written boxes are the detector's video keypoints, triangulated and reprojected into every view
    (`detector.rig: all`, the default), then boxed and smoothed with the run's settings."""
    from benchmark.network_run.topdown import box_min_sizes, box_rig, box_rule, detector_settings, read_video_boxes
    from methods.networks import load_module, predict_videos
    from methods.networks.topdown import detector_boxes, rig_consistent_keypoints
    from methods.video import video_frame_hw

    cfg, summary = trained
    ds, _ = _datasets(cfg)
    settings = detector_settings(cfg)
    assert settings["rig"] == "all" and summary["box_rig"] == "all" and ds.calibrated
    detector = load_module(Path(summary["detector_checkpoint"]))
    n = int(cfg.predict.max_video_frames)
    for session, videos in sorted(ds.videos.items()):
        paths = [videos[v] for v in ds.view_names]
        found = predict_videos(detector, paths, max_frames=n)
        cams, offset = box_rig(ds.rigs[session], ds.view_names, settings)
        assert offset is None and cams.K.shape == (len(ds.view_names), 3, 3)
        xy, confidence = rig_consistent_keypoints(found.xy, found.confidence, cams, min_confidence=0.1)
        want = detector_boxes(
            xy,
            confidence,
            video_frame_hw(paths),
            margin=box_rule(cfg.dataset, settings)[0],
            min_size=box_min_sizes(ds, cfg.dataset, settings),
            min_confidence=float(settings["min_confidence"]),
            min_keypoints=int(settings["min_keypoints"]),
            center=str(settings["center"]),
            window=int(settings["smooth_window"]),
        )
        np.testing.assert_array_equal(read_video_boxes(summary["run_dir"], session, ds.view_names), want)
    rig = ds.rigs[sorted(ds.videos)[0]]
    assert box_rig(rig, ds.view_names, {**settings, "rig": "outliers"})[1] == float(settings["rig_max_offset"])
    assert box_rig(rig, ds.view_names, {**settings, "rig": "off"}) == (None, None)
    assert box_rig(None, ds.view_names, settings) == (None, None)  # uncalibrated: each view's own keypoints


@pytest.mark.parametrize(
    ("override", "key"),
    [("detector.rig=both", "detector.rig"), ("detector.rig_max_offset=-1", "detector.rig_max_offset"),
     ("detector.center=mean", "detector.center"), ("detector.side=box", "detector.side")],
)  # fmt: skip
def test_bad_box_settings_are_refused_before_anything_trains(trained, tmp_path, capsys, override, key):
    from benchmark.commands.cli import main

    cfg, _ = trained
    with pytest.raises(SystemExit) as err:
        main(["train", "dataset=synth-chickadee", "profile=smoke", f"results_dir={tmp_path}", "method=svt", override])
    assert err.value.code == 2
    message = capsys.readouterr().err.strip().splitlines()[-1]
    assert message.startswith("bench train: ") and key in message
    written = [p for p in (tmp_path / "networks").rglob("*") if p.is_file() and not p.name.endswith(".lock")]
    assert written == []  # refused before the training, not after it


def test_labeled_side_is_a_quantile_of_each_views_crop_sides():
    from types import SimpleNamespace

    from benchmark.network_run.topdown import box_min_sizes

    sides = np.array([[10.0, 30.0], [20.0, 40.0], [30.0, np.nan], [40.0, 50.0]])  # (rows, views)
    boxes = np.stack([np.zeros_like(sides)] * 2 + [sides] * 2, -1)  # (x, y, h, w)
    ds = SimpleNamespace(name="toy", view_names=["a", "b"], bboxes=boxes, test=object())  # a separate test set
    crop = {"synthetic": {"crop": {"margin": 0.2, "min_size": 12}}}
    np.testing.assert_allclose(box_min_sizes(ds, crop, {"side": "keypoints"}), [12.0, 12.0])
    np.testing.assert_allclose(
        box_min_sizes(ds, crop, {"side": "labeled", "side_quantile": 0.5, "side_scale": 1.0}), [25.0, 40.0]
    )  # medians; the missing row is skipped
    np.testing.assert_allclose(
        box_min_sizes(ds, crop, {"side": "labeled", "side_quantile": 0.5, "side_scale": 2.0}), [50.0, 80.0]
    )
    np.testing.assert_allclose(
        box_min_sizes(ds, crop, {"side": "labeled", "side_quantile": 0.0, "side_scale": 0.5}), [12.0, 15.0]
    )  # never below the crop rule's min_size
    with pytest.raises(ValueError, match="side"):
        box_min_sizes(ds, crop, {"side": "box"})
    with pytest.raises(ValueError, match="no labeled boxes"):
        box_min_sizes(SimpleNamespace(name="full", view_names=["a"], bboxes=None, test=None), crop, {"side": "labeled"})


def test_real_cropped_dataset_needs_detector_data(trained, tmp_path):
    from benchmark.loaders.errors import DatasetFileNotFoundError
    from benchmark.network_run.topdown import load_detector_frames

    cfg, _ = trained
    ds, _ = _datasets(cfg)
    with pytest.raises(DatasetFileNotFoundError, match="detector_data"):
        load_detector_frames(ds, {"name": "chickadee", "kind": "lightning_pose"})
    with pytest.raises(DatasetFileNotFoundError, match=f"{tmp_path}.*CollectedData_<view>.csv"):
        load_detector_frames(ds, {"name": "chickadee", "kind": "lightning_pose", "detector_data": str(tmp_path)})
    full = load_detector_frames(ds, {"kind": "lightning_pose", "detector_data": str(ds.root / "detector-frames")})
    assert full.frame_ids == ds.frame_ids


def test_full_frames_of_another_seed_are_refused(trained, tmp_path):
    from benchmark.loaders.errors import DatasetError
    from benchmark.synthetic.full_frames import write_full_frames

    cfg, _ = trained
    ds, _ = _datasets(cfg)
    with pytest.raises(DatasetError, match="another config or seed"):
        write_full_frames(cfg.dataset, ds.root, tmp_path / "frames", seed=1)
    assert not (tmp_path / "frames").exists() and not list(tmp_path.iterdir())


def test_box_study_scores_the_pipeline_on_validation_rows_at_each_side(trained):
    """`benchmark.network_run.boxes`: detector -> box -> crop network on validation rows neither network trained on;
    the least side follows side_scale x the labeled crops' median side, and every prediction lands in its box
    (the crop -> full-frame map)."""
    from benchmark.loaders import load_dataset
    from benchmark.network_run.boxes import validation_box_errors

    cfg, summary = trained
    ds = load_dataset(cfg.dataset)
    labeled, *rows = validation_box_errors(cfg, ds, Path(summary["checkpoint"]), 0, [1.0, 2.0], ("off", "all"))
    assert [(r["rig"], r["side_scale"]) for r in rows] == [("off", 1.0), ("off", 2.0), ("all", 1.0), ("all", 2.0)]
    assert [r["side"] for r in rows[2:]] == [r["side"] for r in rows[:2]]  # the rig moves boxes, not their side
    median_side = np.median(np.maximum(np.median(ds.bboxes[:, :, 2], 0), cfg.dataset.synthetic.crop.min_size))
    assert rows[1]["side"] >= rows[0]["side"] >= median_side - 1e-9
    # first the rows' own labeled boxes (no detector), beside the network on the rows' labeled crop images
    from benchmark.loaders.splits import split_for_dataset
    from benchmark.network_run.shared import labels_in_original, split_for_run
    from benchmark.network_run.topdown import load_detector_frames
    from methods.networks import load_module, predict_samples

    have = set(load_detector_frames(ds, cfg.dataset, False).frame_ids)
    detector_rows = set(split_for_dataset(ds, cfg.dataset, int(cfg.detector.seed), "all").train)
    crops = ds.select([f for f in split_for_run(ds, cfg, 0, cfg.n_train).val if f in have and f not in detector_rows])
    on_crops = predict_samples(load_module(Path(summary["checkpoint"])), crops).xy
    assert np.isnan(labeled["side_scale"]) and labeled["n_rows"] == rows[0]["n_rows"] == len(crops)
    assert labeled["side"] == pytest.approx(np.median(crops.bboxes[..., 2]))
    want = np.nanmean(np.linalg.norm(on_crops - labels_in_original(crops), axis=-1))
    assert labeled["rendered_crops_error"] == pytest.approx(want, rel=1e-5)
    assert np.isfinite(labeled["pixel_error"]) and labeled["inside"] == 1.0
    for row in rows:
        assert row["n_rows"] >= 1 and np.isfinite(row["pixel_error"]) and row["pixel_error"] >= 0
        assert row["inside"] == 1.0 and np.isfinite(row["detector_error"])


def test_bench_boxes_prints_each_side_and_names_a_missing_run(trained, capsys):
    from benchmark.commands.cli import main

    cfg, _ = trained
    args = ["boxes", "dataset=synth-chickadee", "profile=smoke", f"results_dir={cfg.results_dir}"]
    main([*args, "method=mvt", "detector.side_scale=1.1"])
    out = capsys.readouterr().out.splitlines()
    lines = [line.split() for line in out if line.startswith("[bench boxes]   rig ")]
    rigs = list(dict.fromkeys(words[3].rstrip(",") for words in lines))
    assert rigs == ["all", "off", "outliers"]  # the configured mode first, then the others
    for rig in rigs:
        scales = [float(words[5]) for words in lines if words[3].rstrip(",") == rig]
        assert scales == [0.0, 0.75, 1.0, 1.1, 1.25, 1.5, 2.0]
    assert sum(line.startswith("[bench boxes]   the labeled crop images of these rows:") for line in out) == 1
    with pytest.raises(SystemExit) as err:
        main([*args, "method=svt"])  # never trained here
    assert err.value.code == 2
    message = capsys.readouterr().err.strip().splitlines()[-1]
    assert message.startswith("bench boxes: ") and "svt" in message and "best.ckpt" in message
