"""Pseudo-labeled video frames written as a Lightning Pose layout and read back by the loader."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmark.core.config import compose
from benchmark.loaders import DatasetError, concat_datasets, load_dataset
from benchmark.loaders.dataset import mask_out_of_frame
from benchmark.loaders.pseudo_labels import load_pseudo_labeled, video_frames, write_pseudo_labeled
from methods.contracts import crop_to_full
from methods.networks.topdown import crop_view


@pytest.fixture(scope="module")
def smoke_datasets(tmp_path_factory):
    """The smoke-profile synth-fly (full frames) and synth-chickadee (crops + full-frame videos)."""
    from benchmark.synthetic import make_dataset

    results = tmp_path_factory.mktemp("pseudo")
    out = {}
    for name in ("synth-fly", "synth-chickadee"):
        cfg = compose("run", ["profile=smoke", f"dataset={name}", f"results_dir={results}"]).dataset
        make_dataset(cfg, Path(cfg.root), seed=0, progress=False)
        out[name] = (cfg, load_dataset(cfg))
    return out


def _truth(ds, session="video0"):
    with np.load(Path(ds.root) / "ground_truth" / "videos" / f"{session}.npz") as gt:
        return np.asarray(gt["uv"], float)


def test_full_frame_pseudo_labels_round_trip(smoke_datasets, tmp_path):
    cfg, ds = smoke_datasets["synth-fly"]
    frames = np.array([3, 11, 30])
    xy = _truth(ds)[frames]
    out = write_pseudo_labeled(tmp_path / "pl", ds, {"video0": (frames, xy)}, provenance={"selector": "test"})
    back = load_pseudo_labeled(out, ds)
    assert back.frame_ids == [f"labeled-data/video0/img{f:06d}.png" for f in frames]
    np.testing.assert_allclose(back.labels, mask_out_of_frame(xy, back.image_hw), atol=1e-9)  # out of frame: NaN
    assert back.calibrated and back.rig.names == ds.rig.subset(ds.view_names).names
    video = video_frames(ds.videos["video0"][ds.view_names[2]], frames)
    image = back[1].images[2]  # RGB from the PNG = the video frame as decoded
    assert np.array_equal(image, video[11])
    assert (out / "pseudo_labels.json").exists() and not list(tmp_path.glob(".pl.tmp-*"))

    merged = concat_datasets(ds.select(range(5)), back)
    assert len(merged) == 8 and merged.frame_ids[5:] == back.frame_ids
    np.testing.assert_array_equal(merged.labels[5:], back.labels)
    assert merged.rig_for(6) is not None and merged.test is ds.test


def test_cropped_dataset_gets_crops_around_the_pseudo_labels(smoke_datasets, tmp_path):
    cfg, ds = smoke_datasets["synth-chickadee"]
    frames = np.array([0, 7, 21])
    xy = _truth(ds)[frames]
    crop_hw = tuple(int(s) for s in cfg.image_size)
    out = write_pseudo_labeled(tmp_path / "pl", ds, {"video0": (frames, xy)}, crop=cfg.synthetic.crop, crop_hw=crop_hw)
    back = load_pseudo_labeled(out, ds)
    assert back.bboxes is not None and back.image_hw[0, 0].tolist() == list(crop_hw)
    full = crop_to_full(back.labels, back.bboxes[:, :, None, :], crop_hw)
    np.testing.assert_allclose(full, np.where(np.isfinite(xy), xy, np.nan), atol=1e-6)  # crop px -> video px
    finite = back.labels[np.isfinite(back.labels)]
    assert finite.min() >= 0 and finite.max() <= max(crop_hw)  # the box holds every pseudo-label
    video = video_frames(ds.videos["video0"][ds.view_names[0]], frames)
    assert np.array_equal(back[2].images[0], crop_view(video[21], back.bboxes[2, 0], crop_hw))
    merged = concat_datasets(ds.select(range(4)), back)  # crops mix with the labeled crops
    assert merged.bboxes.shape == (7, len(ds.view_names), 4)


def test_bad_pseudo_label_input_is_refused_and_writes_nothing(smoke_datasets, tmp_path):
    cfg, ds = smoke_datasets["synth-fly"]
    with pytest.raises(DatasetError, match="no video session 'nope'"):
        write_pseudo_labeled(tmp_path / "pl", ds, {"nope": (np.array([0]), _truth(ds)[:1])})
    with pytest.raises(DatasetError, match="readable frames"):
        write_pseudo_labeled(tmp_path / "pl", ds, {"video0": (np.array([10_000]), _truth(ds)[:1])})
    with pytest.raises(ValueError, match="shape"):
        write_pseudo_labeled(tmp_path / "pl", ds, {"video0": (np.array([0, 1]), _truth(ds)[:1])})
    assert not list(tmp_path.iterdir())
    with pytest.raises(DatasetError, match="views/keypoints differ"):
        concat_datasets(ds.select([0]), smoke_datasets["synth-chickadee"][1].select([0]))
    uncropped = smoke_datasets["synth-chickadee"][1].select([0])
    uncropped.bboxes = None
    with pytest.raises(DatasetError, match="cropped"):
        concat_datasets(smoke_datasets["synth-chickadee"][1].select([1]), uncropped)
