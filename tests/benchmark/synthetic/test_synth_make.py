"""`make_dataset` on tiny variants of every preset: layout, labels vs calibration, determinism, atomicity."""

from __future__ import annotations

import json

import cv2
import numpy as np
import pytest

from benchmark.loaders.boxes import read_bboxes
from benchmark.loaders.lightning_pose import load_lightning_pose
from benchmark.loaders.lp_csv import read_lp_csv
from benchmark.synthetic import make_dataset, occluded_visible_elsewhere, simulate
from benchmark.synthetic import writer as writer_module
from benchmark.synthetic.sessions import stratified_frames
from methods.geometry import RigArrays, project_points, read_calibration
from tests.helpers.synth_configs import load_config


@pytest.fixture(scope="module")
def made(tmp_path_factory):
    """Each preset's tiny dataset, made once for the module: name -> (cfg, out_dir, summary)."""
    out = {}
    for name in ("synth-mouse", "synth-fly", "synth-chickadee"):
        cfg = load_config(name)
        root = tmp_path_factory.mktemp(name) / name
        out[name] = (cfg, root, make_dataset(cfg, root, seed=5, progress=False))
    return out


def _labels(root, views, suffix=""):
    tables = [read_lp_csv(root / f"CollectedData_{v}{suffix}.csv") for v in views]
    return tables, np.stack([t.xy for t in tables], axis=1), np.stack([t.visible for t in tables], axis=1)


def test_layout_is_complete_and_the_loader_reads_it_back(made, preset_name):
    cfg, root, summary = made[preset_name]
    views, syn = list(cfg.views), cfg.synthetic
    assert (root / "calibration.toml").exists() == bool(cfg.calibrated)
    assert all((root / f"bboxes_{v}.csv").exists() == ("crop" in syn) for v in views)
    assert not list(root.parent.glob(f".{root.name}.*"))  # no temporary folders left
    ds = load_lightning_pose(root, views=views, calibrated=cfg.calibrated)
    assert len(ds) == syn.n_labeled and len(ds.test) == syn.n_test
    assert ds.view_names == views and ds.keypoint_names == summary.keypoints
    sample = ds[0]
    images = sample.images
    h, w = cfg.image_size
    assert [np.asarray(im).shape[:2] for im in images] == [(h, w)] * len(views)
    frame_h, frame_w = syn.get("frame_size", cfg.image_size)
    for v in views:
        video = cv2.VideoCapture(str(root / "videos" / f"video0_{v}.mp4"))
        assert int(video.get(cv2.CAP_PROP_FRAME_COUNT)) == syn.video_frames
        ok, frame = video.read()
        assert ok and frame.shape[:2] == (frame_h, frame_w)
    record = json.loads((root / "dataset_summary.json").read_text())
    assert record["occluded_visible_elsewhere"] == summary.occluded_visible_elsewhere
    assert record["preset_version"] == syn.preset_version and record["seed"] == 5
    text = str(summary)
    assert "occluded in a view but visible" in text and preset_name in text and " s" in text


def test_labels_are_the_projection_of_the_3d_ground_truth_through_the_written_calibration(made, preset_name):
    cfg, root, summary = made[preset_name]
    views = list(cfg.views)
    gt = np.load(root / "ground_truth" / "labeled.npz")
    if cfg.calibrated:
        rig = read_calibration(root / "calibration.toml", views=views)
    else:  # uncalibrated: no file, but the rig is still a pure function of (config, seed)
        rig = simulate(cfg, seed=5, n_frames=2).rig
    for suffix, key in (("", ""), ("_new", "_new")):
        _, xy, visible = _labels(root, views, suffix)
        uv = np.swapaxes(project_points(gt[f"points3d{key}"], RigArrays.from_rig(rig)), 1, 2)  # (N, V, K, 2)
        if "crop" in cfg.synthetic:
            for v, view in enumerate(views):
                tables = read_lp_csv(root / f"CollectedData_{view}{suffix}.csv")
                x, y, h, w = read_bboxes(root / f"bboxes_{view}{suffix}.csv", tables.index).T
                scale = np.stack([w / cfg.image_size[1], h / cfg.image_size[0]], -1)[:, None]
                uv[:, v] = (uv[:, v] - np.stack([x, y], -1)[:, None]) / scale
        in_frame = gt[f"in_frame{key}"]
        assert np.array_equal(np.isnan(xy).any(-1), ~in_frame)
        np.testing.assert_allclose(xy[in_frame], uv[in_frame], atol=1e-6, rtol=0)
        np.testing.assert_array_equal(visible, gt[f"visible{key}"])
    assert summary.occluded_visible_elsewhere == occluded_visible_elsewhere(gt["visible"], gt["in_frame"])


def test_video_ground_truth_is_what_simulate_returns(made, preset_name):
    cfg, root, _ = made[preset_name]
    gt = np.load(root / "ground_truth" / "videos" / "video0.npz")
    sim = simulate(cfg, seed=5, n_frames=cfg.synthetic.video_frames, session="video0")
    for key in ("points3d", "uv", "visible", "in_frame"):
        np.testing.assert_array_equal(gt[key], getattr(sim, key))
    assert list(gt["view_names"]) == sim.view_names and list(gt["keypoint_names"]) == sim.keypoint_names


def test_images_show_the_animal_where_the_labels_are(made):
    """Pixels at visible labels differ from the empty room seen at the same place in another frame."""
    cfg, root, _ = made["synth-fly"]
    tables, xy, visible = _labels(root, list(cfg.views))
    diffs = []
    for v, table in enumerate(tables):
        ims = [cv2.imread(str(root / p)).astype(float) for p in table.index]
        for i in range(len(ims)):
            for k in np.flatnonzero(visible[i, v]):
                u, w = np.round(xy[i, v, k]).astype(int)
                diffs.append(np.abs(ims[i][w, u] - ims[(i + 1) % len(ims)][w, u]).sum())
    assert np.median(diffs) > 20  # the legs move between frames; a static image would give noise only


def test_same_seed_gives_identical_files_and_another_seed_differs(tmp_path):
    cfg = load_config("synth-fly", n_labeled=4, n_test=2, n_videos=0)
    a = make_dataset(cfg, tmp_path / "a", seed=1, progress=False)
    make_dataset(cfg, tmp_path / "b", seed=1, progress=False)
    make_dataset(cfg, tmp_path / "c", seed=2, progress=False)
    files = sorted(p.relative_to(tmp_path / "a") for p in (tmp_path / "a").rglob("*") if p.is_file())
    assert len(files) > 10
    for rel in files:
        if rel.name != "dataset_summary.json":  # holds the time taken
            assert (tmp_path / "a" / rel).read_bytes() == (tmp_path / "b" / rel).read_bytes(), rel
    csv_a, csv_c = (tmp_path / run / "CollectedData_Cam-A.csv" for run in ("a", "c"))
    assert csv_a.read_bytes() != csv_c.read_bytes()
    assert a.n_labeled == 4


def test_a_failure_midway_leaves_no_dataset_and_keeps_an_old_one(tmp_path, monkeypatch):
    cfg = load_config("synth-mouse", n_labeled=4, n_test=2)

    def boom(self, i):
        raise RuntimeError("disk full")

    monkeypatch.setattr(writer_module._Job, "video", boom)
    with pytest.raises(RuntimeError, match="disk full"):
        make_dataset(cfg, tmp_path / "new", seed=0, progress=False)
    assert list(tmp_path.iterdir()) == []
    old = tmp_path / "old"
    old.mkdir()
    (old / "keep.txt").write_text("previous dataset")
    with pytest.raises(RuntimeError):
        make_dataset(cfg, old, seed=0, progress=False)
    assert [p.name for p in tmp_path.iterdir()] == ["old"] and (old / "keep.txt").read_text() == "previous dataset"
    monkeypatch.undo()
    make_dataset(cfg, old, seed=0, progress=False)  # success replaces it whole
    assert not (old / "keep.txt").exists() and (old / "CollectedData_top.csv").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["old"]


def test_a_keypoint_subset_and_progress_lines(tmp_path, capsys):
    cfg = load_config("synth-fly", n_labeled=2, n_test=1, n_videos=0)
    cfg.keypoints = ["R3E", "L1A"]
    summary = make_dataset(cfg, tmp_path / "sub", seed=0, progress=True)
    assert summary.keypoints == ["R3E", "L1A"]
    assert read_lp_csv(tmp_path / "sub" / "CollectedData_Cam-A.csv").keypoints == ["R3E", "L1A"]
    err = capsys.readouterr().err  # a tqdm bar of the frames rendered
    assert "[synth-fly] rendered" in err and "100%" in err and f"{(2 + 1) * 6}/{(2 + 1) * 6}" in err
    make_dataset(cfg, tmp_path / "quiet", seed=0, progress=False)
    assert capsys.readouterr() == ("", "")


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"synthetic": {"preset": "horse"}}, "unknown synthetic preset 'horse'"),
        ({"synthetic": {"preset_version": 9}}, "version 9"),
        ({"synthetic": {"n_cameras": 5}}, "must be 5 distinct names"),
        ({"keypoints": ["L1A", "wing"]}, "not distinct keypoints of preset 'fly'"),
        ({"image_size": [4, 64]}, "image_size must be"),
        ({"synthetic": {"n_labeled": 5000}}, "session_frames"),
    ],
)
def test_bad_configs_are_refused_with_the_dataset_and_key_named(tmp_path, change, message):
    from omegaconf import OmegaConf

    cfg = OmegaConf.merge(load_config("synth-fly"), change)
    with pytest.raises(ValueError, match=message) as err:
        make_dataset(cfg, tmp_path / "x", progress=False)
    assert "synth-fly" in str(err.value)
    assert list(tmp_path.iterdir()) == []


def test_labeled_frames_are_distinct_and_spread_over_the_session():
    rng = np.random.default_rng(0)
    for n_frames, k in [(3000, 50), (120, 4), (100, 50), (7, 3)]:
        frames = stratified_frames(rng, n_frames, k)
        assert len(frames) == k and np.all(np.diff(frames) > 0) and 0 <= frames[0] and frames[-1] < n_frames
        bins = np.floor(frames * k / n_frames)  # one frame in each k-th of the session (up to rounding)
        assert len(np.unique(bins)) >= k - 1
