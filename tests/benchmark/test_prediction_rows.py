"""A run's labeled-frame predictions (``predictions/<train|val|test>_<view>.csv``) list their rows as the label
files do: each split's frames in ``CollectedData_<view>.csv`` (train, val) or ``CollectedData_<view>_new.csv``
(test) row order, not the split's shuffled order, so the two files compare row by row (issue 35, item 4).

`benchmark.network_run.train.train_one` runs for real on the smoke synth-mouse; only the network is stood in
for: training makes nothing and "predicting" a frame returns its own labels, so a row's values say which frame
they are."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from benchmark.core.config import compose
from benchmark.loaders.lp_csv import read_lp_csv
from methods.networks import Predictions, TrainResult


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    """``(cfg, summary)`` of one smoke run whose network predicts every frame's own labels."""
    import methods.networks as networks
    from benchmark.network_run.train import train_one

    def train_network(method, backbone, options, train, val, out, **_):
        return TrainResult(Path(out) / "best.ckpt", Path(out) / "last.ckpt", None, 0.0, 0)

    def predict_samples(module, part, batch_size=16):
        return Predictions(xy=part.labels.copy(), confidence=np.ones(part.labels.shape[:-1]))

    results = tmp_path_factory.mktemp("rows")
    cfg = compose(
        "train",
        ["profile=smoke", "dataset=synth-mouse", "method=svt", "n_train=all", "predict.videos=false",
         "dataset.split.val_fraction=0.25", "dataset.synthetic.n_videos=0", f"results_dir={results}"],
    )  # fmt: skip
    with pytest.MonkeyPatch.context() as patch:
        patch.setattr(networks, "train_network", train_network)
        patch.setattr(networks, "load_module", lambda checkpoint: None)
        patch.setattr(networks, "predict_samples", predict_samples)
        return cfg, train_one(cfg, 0)


def test_prediction_rows_follow_the_label_files(run):
    from benchmark.loaders.splits import split_datasets
    from benchmark.network_run.shared import (
        labels_in_original,
        load_or_make_dataset,
        load_run_predictions,
        split_for_run,
    )

    cfg, summary = run
    ds = load_or_make_dataset(cfg.dataset)
    split = split_for_run(ds, cfg, 0, cfg.n_train)
    pred_dir = Path(summary["run_dir"]) / "predictions"
    for name, ids, label_file in (("train", split.train, ""), ("val", split.val, ""), ("test", split.test, "_new")):
        assert len(ids) > 2, name
        for view in ds.view_names:
            labels = read_lp_csv(ds.root / f"CollectedData_{view}{label_file}.csv")
            written = read_lp_csv(pred_dir / f"{name}_{view}.csv")
            rows = {f: i for i, f in enumerate(ds.frame_ids if name != "test" else ds.test.frame_ids)}
            in_split = sorted(rows[f] for f in ids)  # the split's rows of the label file, in its order
            assert written.index == [labels.index[i] for i in in_split], (name, view)
            shuffled = [labels.index[rows[f]] for f in ids]
            assert written.index != shuffled, (name, view)  # the split's own order differs: not a vacuous check
            truth = labels.select_keypoints(written.keypoints).xy[in_split]
            seen = np.isfinite(written.xy)  # out-of-frame labels are NaN in the dataset, numbers in the file
            assert seen.mean() > 0.5, (name, view)
            np.testing.assert_allclose(written.xy[seen], truth[seen], atol=1e-6, err_msg=f"{name} {view}")
    # the scoring pairs the test predictions with the test labels row by row: the same frames
    _, _, test = split_datasets(ds, split)
    pred, _ = load_run_predictions([summary["run_dir"]], "test", ds.view_names)
    np.testing.assert_array_equal(pred[0], labels_in_original(test))
    assert summary["pixel_error"] == {"train": 0.0, "val": 0.0, "test": 0.0}
