"""The fused mirror-mouse frames split into a 2-view dataset, checked against the raw files."""

from __future__ import annotations

import csv

import cv2
import numpy as np
import pytest
from omegaconf import OmegaConf

from benchmark.loaders import DatasetError, load_dataset, load_lightning_pose, load_mirror_fused, split_for_dataset
from benchmark.loaders.export import export_layout
from benchmark.loaders.paths import repo_root

KEYPOINTS = ["paw1LH", "paw2LF", "paw3RF", "paw4RH", "tailBase", "tailMid", "nose"]


@pytest.fixture(scope="module")
def mirror_ds(sample_data):
    root = OmegaConf.create({"data_root": "datasets", "sample_data": str(sample_data)})
    root.dataset = OmegaConf.load(repo_root() / "benchmark" / "conf" / "dataset" / "mirror-mouse-example.yaml")
    return load_dataset(root.dataset)


def _raw_rows(sample_data):
    with open(sample_data / "mirror-mouse-example" / "CollectedData.csv", newline="") as f:
        rows = list(csv.reader(f))
    header = rows[1]
    return header, rows[3:]


def test_shape_views_keypoints(mirror_ds):
    ds = mirror_ds
    assert len(ds) == 90 and ds.view_names == ["top", "bot"] and ds.keypoint_names == KEYPOINTS
    assert ds.labels.shape == (90, 2, 7, 2) and ds.rig is None and ds.test is None
    sample = ds[0]
    assert [im.shape for im in sample.images] == [(168, 396, 3), (238, 396, 3)]
    assert sample.frame_id == "labeled-data/img01.png"
    assert list(ds.videos) == ["test_vid"] and ds.videos["test_vid"]["top"].name == "test_vid.mp4"


def test_labels_match_raw_csv(mirror_ds, sample_data):
    header, rows = _raw_rows(sample_data)
    for r in (0, 17, 89):
        for v, view in enumerate(["top", "bot"]):
            for k, kp in enumerate(KEYPOINTS):
                col = header.index(f"{kp}_{view}")
                x, y = (float(c) if c else np.nan for c in rows[r][col : col + 2])
                expected = [x, y - (168 if view == "bot" else 0)]
                if not np.isnan(expected[1]) and not 0 <= expected[1] <= (168 if view == "top" else 238):
                    expected = [np.nan, np.nan]
                np.testing.assert_array_equal(mirror_ds.labels[r, v, k], expected)
    col = header.index("nose_bot")
    assert mirror_ds.labels[0, 1, 6, 1] == float(rows[0][col + 1]) - 168  # bot y = raw y - 168


def test_images_are_the_bands_of_the_fused_frame(mirror_ds, sample_data):
    raw = cv2.imread(str(sample_data / "mirror-mouse-example" / "labeled-data" / "img42.png"), cv2.IMREAD_GRAYSCALE)
    sample = mirror_ds[mirror_ds.index_of("labeled-data/img42.png")]
    for img, band in zip(sample.images, (raw[:168], raw[168:])):
        for c in range(3):
            np.testing.assert_array_equal(img[..., c], band)


def test_out_of_band_labels_become_nan(tmp_path, sample_data):
    src = sample_data / "mirror-mouse-example"
    (tmp_path / "labeled-data").symlink_to(src / "labeled-data")
    text = (src / "CollectedData.csv").read_text().splitlines()
    cells = text[3].split(",")
    header = text[1].split(",")
    cells[header.index("nose_top") + 1] = "200.0"  # a top-view label below the mirror line
    (tmp_path / "CollectedData.csv").write_text("\n".join(text[:3] + [",".join(cells)] + text[4:]) + "\n")
    ds = load_mirror_fused(tmp_path, {"split_y": 168})
    assert np.isnan(ds.labels[0, 0, KEYPOINTS.index("nose")]).all()
    assert np.isfinite(ds.labels[0, 1, KEYPOINTS.index("nose")]).all()


def test_bad_mirror_config_names_csv(sample_data):
    root = sample_data / "mirror-mouse-example"
    with pytest.raises(DatasetError, match=r"CollectedData.csv: keypoints \['obs'\] are not labeled in every view"):
        load_mirror_fused(root, {"split_y": 168}, keypoints=["obs"])
    with pytest.raises(DatasetError, match="split_y"):
        load_mirror_fused(root, {"split_y": 500})
    with pytest.raises(DatasetError, match="increasing split_y"):
        load_mirror_fused(root, {"split_y": [100, 200]})


def test_split_of_the_example(mirror_ds):
    split = split_for_dataset(mirror_ds, None, seed=0, n_train="all")
    assert (len(split.train), len(split.val), len(split.test)) == (64, 3, 23)
    assert split_for_dataset(mirror_ds, None, seed=0, n_train=50).train == split.train[:50]


def test_export_to_multiview_layout_round_trips(mirror_ds, tmp_path):
    out = export_layout(mirror_ds, tmp_path / "mouse")
    back = load_lightning_pose(out, views=["top", "bot"], keypoints=KEYPOINTS)
    np.testing.assert_array_equal(back.labels, mirror_ds.labels)
    for i in (0, 45):
        for a, b in zip(back[i].images, mirror_ds[i].images):
            np.testing.assert_array_equal(a, b)
    assert back.frame_ids[0] == "labeled-data/session0/img01.png"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["mouse"]  # temp folder moved into place
    with pytest.raises(FileExistsError):
        export_layout(mirror_ds, out)
