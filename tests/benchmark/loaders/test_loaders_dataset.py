"""MultiViewDataset from the Lightning Pose multiview layout: values, calibration, and every
error path of issue 2 item 7 (each message names the file and the problem)."""

from __future__ import annotations

import shutil
import tomllib

import numpy as np
import pytest
import tomli_w
from omegaconf import OmegaConf

from benchmark.loaders import (
    DATASET_KINDS,
    DatasetError,
    DatasetFileNotFoundError,
    LabelTable,
    load_dataset,
    load_lightning_pose,
    read_lp_csv,
    write_labels,
    write_lp_csv,
)
from benchmark.loaders.paths import repo_root
from methods.geometry import write_calibration


def test_loads_labels_images_and_frame_ids(make_layout, layout_helpers):
    lh = layout_helpers
    layout = make_layout(videos=True)
    ds = load_lightning_pose(layout.root, name="toy", version=2)
    assert ds.view_names == ["camA", "camB"]  # discovered, sorted
    assert ds.keypoint_names == list(layout.keypoints)
    assert ds.frame_ids == layout.frames and ds.sessions == layout.sessions
    assert len(ds) == 6 and ds.test is None and ds.rig is None and not ds.calibrated
    order = [layout.views.index(v) for v in ds.view_names]
    expected = layout.labels[:, order].copy()
    expected[1, order.index(0), 2] = np.nan  # out-of-frame label -> NaN (both coordinates)
    np.testing.assert_array_equal(ds.labels, expected)
    assert np.isnan(ds.labels[0, order.index(0), 1]).all()  # unlabeled stays NaN
    assert ds.videos == {s: {v: layout.root / "videos" / f"{s}_{v}.mp4" for v in ds.view_names} for s in ("s1", "s2")}
    sample = ds[4]
    assert sample.frame_id == "labeled-data/s2/img0001.png" and sample.session == "s2"
    assert sample.view_names == ("camA", "camB") and isinstance(sample.images, tuple)
    for img, name in zip(sample.images, sample.view_names):
        h, w = lh.SIZES[name]
        assert img.shape == (h, w, 3) and img.dtype == np.uint8
        val = lh.pixel_value(4, layout.views.index(name))
        if name == lh.GRAY_VIEW:  # grayscale replicated to 3 channels
            assert (img == val).all()
        else:  # BGR on disk -> RGB in memory
            assert (img[..., 0] == val).all() and (img[..., 1:] == 0).all()
    np.testing.assert_array_equal(sample.labels, ds.labels[4])
    np.testing.assert_array_equal(ds.image_hw[0], [lh.SIZES["camA"], lh.SIZES["camB"]])
    assert ds[-1].frame_id == ds.frame_ids[-1]
    with pytest.raises(IndexError):
        ds[6]


def test_explicit_views_and_keypoints_select_and_order(make_layout, layout_helpers):
    lh = layout_helpers
    layout = make_layout()
    ds = load_lightning_pose(layout.root, views=["camB", "camA"], keypoints=["paw", "nose"])
    np.testing.assert_array_equal(ds.labels[2], layout.labels[2][:, [2, 0]])
    assert ds[0].images[0].shape == (*lh.SIZES["camB"], 3)
    with pytest.raises(DatasetError, match=r"CollectedData_camB\.csv: has no keypoints \['wing'\]"):
        load_lightning_pose(layout.root, views=["camB", "camA"], keypoints=["wing"])


def test_new_rows_ground_truth_bboxes_and_visible(make_layout):
    layout = make_layout(n_new_per=2, bboxes=True, ground_truth=True, visible=True)
    ds = load_lightning_pose(layout.root, views=list(layout.views))
    assert len(ds.test) == 4 and ds.test.frame_ids[0] == "labeled-data/s1/img0050.png"
    np.testing.assert_array_equal(ds.test.labels, layout.new_labels)
    np.testing.assert_array_equal(ds.points3d, layout.points3d)
    np.testing.assert_array_equal(ds.bboxes, layout.bboxes)
    np.testing.assert_array_equal(ds.visible, np.isfinite(layout.labels[..., 0]))
    sample = ds[3]
    np.testing.assert_array_equal(sample.points3d, layout.points3d[3])
    np.testing.assert_array_equal(sample.bboxes, layout.bboxes[3])
    assert ds.summary()["test_frames"] == 4 and ds.summary()["cropped"]


def test_calibration_toml_is_matched_to_views(make_layout, layout_helpers):
    lh = layout_helpers
    layout = make_layout(calibration="single")
    ds = load_lightning_pose(layout.root, calibrated=True)
    assert ds.rig.names == ds.view_names == ["camA", "camB"]  # reordered from the file, camZ dropped
    on_disk = lh.rig_for(layout.views)
    assert ds.rig["camB"].equals(on_disk["camB"]) and ds.rig_for(0) is ds.rig
    assert set(ds.rigs) == {"s1", "s2"}
    assert load_lightning_pose(layout.root, calibrated=False).rig is None


def test_per_session_calibrations(make_layout):
    layout = make_layout(calibration="per_session")
    ds = load_lightning_pose(layout.root, calibrated=True)
    assert ds.rigs["s1"]["camA"].matrix[0, 0] == 100.0 and ds.rigs["s2"]["camA"].matrix[0, 0] == 110.0
    assert ds.rig_for(4) is ds.rigs["s2"]
    with pytest.raises(DatasetError, match="one calibration per session"):
        _ = ds.rig


def test_load_dataset_resolves_every_config(sample_data):
    root = OmegaConf.create({"data_root": "datasets", "data_variant": "", "sample_data": str(sample_data)})
    for path in sorted((repo_root() / "benchmark" / "conf" / "dataset").glob("*.yaml")):
        root.dataset = OmegaConf.load(path)
        cfg = OmegaConf.to_container(root.dataset, resolve=True)
        assert cfg["name"] == path.stem, path
        assert isinstance(cfg["version"], int) and cfg["kind"] in DATASET_KINDS, path
        assert isinstance(cfg["calibrated"], bool) and isinstance(cfg["latent_dim"], int), path
        assert len(cfg["image_size"]) == 2 and cfg["fps"] > 0, path
        assert cfg["views"] is None or len(cfg["views"]) >= 2, path
        assert {"val_fraction", "test_fraction", "n_train"} <= set(cfg["split"]), path
        if cfg["kind"] == "mirror_fused":
            assert set(cfg["mirror"]) >= {"split_y", "views", "suffixes", "drop_prefix"}, path


def test_load_dataset_reports_missing_real_data(tmp_path, sample_data):
    root = OmegaConf.create({"data_root": str(tmp_path), "sample_data": str(sample_data)})
    for name in ("mouse", "fly", "chickadee"):
        root.dataset = OmegaConf.load(repo_root() / "benchmark" / "conf" / "dataset" / f"{name}.yaml")
        with pytest.raises(DatasetFileNotFoundError, match=rf"{tmp_path / name}: dataset folder not found"):
            load_dataset(root.dataset)
    (tmp_path / "fly").mkdir()
    (tmp_path / "fly" / "README.md").write_text("get the data from ...")
    with pytest.raises(DatasetFileNotFoundError, match=r"fly: has no labeled data yet; .*README.md says where"):
        load_dataset({"name": "fly", "root": str(tmp_path / "fly")})
    with pytest.raises(DatasetError, match="unknown kind 'zip'"):
        load_dataset({"name": "x", "root": str(tmp_path), "kind": "zip"})
    with pytest.raises(DatasetFileNotFoundError, match="run `bench data make dataset=synth-x`"):
        load_dataset({"name": "synth-x", "root": str(tmp_path / "synth-x"), "kind": "synthetic"})


# --- error paths (issue 2, item 7) ----------------------------------------------------------------


def _rewrite(path, fn):
    table = read_lp_csv(path)
    write_lp_csv(path, fn(table))


def test_wrong_header_names_file(make_layout):
    layout = make_layout()
    csv = layout.root / "CollectedData_camA.csv"
    text = csv.read_text().splitlines()
    text[1] = text[1].replace("bodyparts", "body_parts")
    csv.write_text("\n".join(text) + "\n")
    with pytest.raises(DatasetError, match=rf"{csv}: header row 2 must start with 'bodyparts'"):
        load_lightning_pose(layout.root)


def test_views_disagree_on_row_count(make_layout):
    layout = make_layout()
    csv = layout.root / "CollectedData_camB.csv"
    _rewrite(csv, lambda t: LabelTable(t.index[:-1], t.keypoints, t.xy[:-1]))
    with pytest.raises(DatasetError, match=rf"{csv}: has 5 rows but CollectedData_camA.csv has 6"):
        load_lightning_pose(layout.root)


def test_views_disagree_on_row_order(make_layout):
    layout = make_layout()
    csv = layout.root / "CollectedData_camB.csv"
    _rewrite(csv, lambda t: LabelTable(t.index[1::-1] + t.index[2:], t.keypoints, t.xy))
    with pytest.raises(
        DatasetError,
        match=rf"{csv}: row 4 is 'labeled-data/s1_camB/img0001.png' but row 4 of "
        r"CollectedData_camA.csv is 'labeled-data/s1_camA/img0000.png'",
    ):
        load_lightning_pose(layout.root)


def test_views_disagree_on_keypoints(make_layout):
    layout = make_layout()
    csv = layout.root / "CollectedData_camB.csv"
    _rewrite(csv, lambda t: LabelTable(t.index, ["nose", "tail", "wing"], t.xy))
    with pytest.raises(
        DatasetError,
        match=rf"{csv}: keypoints differ from CollectedData_camA.csv: "
        r"missing \['paw'\], not in CollectedData_camA.csv: \['wing'\]",
    ):
        load_lightning_pose(layout.root)


def test_duplicate_rows(make_layout):
    layout = make_layout()
    for view in layout.views:
        _rewrite(
            layout.root / f"CollectedData_{view}.csv",
            lambda t: LabelTable([t.index[0]] + t.index[:-1], t.keypoints, t.xy),
        )
    with pytest.raises(DatasetError, match="rows 4 and 5 are the same frame"):
        load_lightning_pose(layout.root)


def test_missing_image(make_layout):
    layout = make_layout()
    (layout.root / "labeled-data" / "s2_camB" / "img0002.png").unlink()
    csv = layout.root / "CollectedData_camB.csv"
    with pytest.raises(
        DatasetFileNotFoundError,
        match=rf"{csv}: 1 of 6 listed images are missing under .*'labeled-data/s2_camB/img0002.png'",
    ):
        load_lightning_pose(layout.root)


def test_calibration_missing_a_view(make_layout, layout_helpers):
    lh = layout_helpers
    layout = make_layout()
    rig = lh.rig_for(layout.views, extra_camera=False).subset(["camA"])
    toml = layout.root / "calibration.toml"
    write_calibration(rig, toml)
    with pytest.raises(DatasetError, match=rf"{toml}: .*\['camB'\]"):
        load_lightning_pose(layout.root, calibrated=True)


def test_calibration_missing_a_key(make_layout):
    layout = make_layout(calibration="single")
    toml = layout.root / "calibration.toml"
    data = tomllib.loads(toml.read_text())
    del data["cam_0"]["translation"]
    toml.write_text(tomli_w.dumps(data))
    with pytest.raises(DatasetError, match=rf"{toml}: section \[cam_0\] lacks key\(s\) \['translation'\]"):
        load_lightning_pose(layout.root)


def test_calibrated_without_calibration_and_missing_session(make_layout):
    layout = make_layout(calibration="per_session")
    (layout.root / "calibrations" / "s2.toml").unlink()
    with pytest.raises(DatasetFileNotFoundError, match=r"calibrations: no calibration for sessions \['s2'\]"):
        load_lightning_pose(layout.root, calibrated=True)
    shutil.rmtree(layout.root / "calibrations")
    with pytest.raises(DatasetFileNotFoundError, match="configured as calibrated but has neither"):
        load_lightning_pose(layout.root, calibrated=True)
    assert load_lightning_pose(layout.root).rig is None  # calibrated=None: optional


def test_partial_test_set_and_bboxes(make_layout):
    layout = make_layout(n_new_per=1, bboxes=True)
    (layout.root / "bboxes_camA.csv").unlink()
    with pytest.raises(DatasetError, match=r"has crop boxes for some views but not \['bboxes_camA.csv'\]"):
        load_lightning_pose(layout.root)
    (layout.root / "bboxes_camB.csv").unlink()
    (layout.root / "CollectedData_camA_new.csv").unlink()
    with pytest.raises(
        DatasetFileNotFoundError, match=r"_new CSV\) for some views but not \['CollectedData_camA_new.csv'\]"
    ):
        load_lightning_pose(layout.root)


def test_bboxes_rows_must_match(make_layout):
    layout = make_layout(bboxes=True)
    path = layout.root / "bboxes_camA.csv"
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:1] + lines[2:3] + lines[1:2] + lines[3:]) + "\n")
    with pytest.raises(DatasetError, match=rf"{path}: row 2 is 'labeled-data/s1_camA/img0001.png'"):
        load_lightning_pose(layout.root)


def test_ground_truth_shape_is_checked(make_layout):
    layout = make_layout(ground_truth=True)
    gt = layout.root / "ground_truth" / "labeled.npz"
    np.savez(gt, points3d=np.zeros((6, 2, 3)))
    with pytest.raises(DatasetError, match=rf"{gt}: points3d has shape \(6, 2, 3\), expected \(6, 3, 3\)"):
        load_lightning_pose(layout.root)


def test_no_views_and_no_folder(tmp_path):
    with pytest.raises(DatasetFileNotFoundError, match="has no CollectedData_<view>.csv"):
        load_lightning_pose(tmp_path)
    with pytest.raises(DatasetFileNotFoundError, match="CollectedData_top.csv: label CSV not found"):
        load_lightning_pose(tmp_path, views=["top"])


def test_write_labels_checks_before_writing(tmp_path):
    a = LabelTable(["labeled-data/s_a/i0.png", "labeled-data/s_a/i1.png"], ["k"], np.zeros((2, 1, 2)))
    b = LabelTable(["labeled-data/s_b/i0.png"], ["k"], np.zeros((1, 1, 2)))
    with pytest.raises(ValueError, match="has 1 rows but CollectedData_a.csv has 2"):
        write_labels(tmp_path / "x", ["a", "b"], {"a": a, "b": b})
    assert not (tmp_path / "x").exists()
    with pytest.raises(ValueError, match="points3d has shape"):
        write_labels(tmp_path / "x", ["a"], [a], points3d=np.zeros((3, 1, 3)))
    assert not (tmp_path / "x").exists()
