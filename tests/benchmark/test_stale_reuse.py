"""Never reuse what does not match: synthetic datasets checked against the asked config, smoke data kept
apart, runs keyed by the code that made them (`reuse=any` to keep them anyway), n_train honoured."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import benchmark.core.code_digest as code_digest_module
from benchmark.core.config import compose
from benchmark.loaders.errors import DatasetError
from benchmark.network_run.shared import load_or_make_dataset
from benchmark.synthetic.record import DatasetMismatchError


def _run(results_dir, *extra):
    from benchmark.commands.run import main

    overrides = ["profile=smoke", f"results_dir={results_dir}", *extra]
    return main(compose("run", overrides), overrides)


def test_smoke_data_never_shadows_and_a_mismatched_dataset_is_refused(tmp_path):
    data = tmp_path / "data"
    _run(tmp_path / "results", "ablation=latent_dim", "dataset=synth-mouse", f"data_root={data}")
    assert (data / "smoke" / "synth-mouse" / "dataset_summary.json").is_file()
    assert not (data / "synth-mouse").exists()  # the full-size folder is untouched
    # a full-size run pointed at a folder holding the shrunken set stops, naming what differs
    shutil.copytree(data / "smoke" / "synth-mouse", data / "synth-mouse")
    full = compose("train", [f"data_root={data}", "dataset=synth-mouse"])
    with pytest.raises(DatasetMismatchError) as err:
        load_or_make_dataset(full.dataset)
    message = str(err.value)
    assert "\n" not in message and str(data / "synth-mouse") in message
    assert "n_labeled: on disk 24, asked 400" in message and "bench data make dataset=synth-mouse --force" in message
    # another generation seed is another dataset too
    smoke = compose("train", ["profile=smoke", f"data_root={data}", "dataset=synth-mouse"])
    load_or_make_dataset(smoke.dataset)  # the matching one loads
    other_seed = compose("train", ["profile=smoke", f"data_root={data}", "dataset=synth-mouse",
                                   "dataset.synthetic.seed=3"])  # fmt: skip
    with pytest.raises(DatasetMismatchError, match="seed: on disk 0, asked 3.*add dataset.synthetic.seed=0 to use"):
        load_or_make_dataset(other_seed.dataset)


def test_bench_data_make_refuses_to_replace_another_dataset_without_force(tmp_path, capsys):
    """`bench data make` leaves a matching dataset alone and refuses to replace another without --force."""
    from benchmark.commands.cli import main

    args = ["data", "make", "dataset=synth-mouse", f"data_root={tmp_path}", "dataset.synthetic.n_labeled=12",
            "dataset.synthetic.n_test=4", "dataset.synthetic.n_videos=0", "dataset.synthetic.session_frames=60",
            "dataset.synthetic.n_labeled_sessions=2", "dataset.synthetic.supersample=1"]  # fmt: skip
    main(args)
    record = json.loads((tmp_path / "synth-mouse" / "dataset_summary.json").read_text())
    main(args)  # same config and seed: left as it is
    assert "already holds this dataset" in capsys.readouterr().out
    assert json.loads((tmp_path / "synth-mouse" / "dataset_summary.json").read_text()) == record
    with pytest.raises(SystemExit) as err:  # one line on stderr, exit status 2
        main([*args, "dataset.synthetic.n_labeled=16"])
    assert err.value.code == 2
    assert "n_labeled: on disk 12, asked 16" in capsys.readouterr().err
    main([*args, "dataset.synthetic.n_labeled=16", "--force"])
    assert json.loads((tmp_path / "synth-mouse" / "dataset_summary.json").read_text())["n_labeled"] == 16


def test_a_code_change_retrains_that_methods_runs_and_reuses_the_others(tmp_path, monkeypatch):
    results = tmp_path / "results"
    extra = ("ablation=mvt", "ablation.methods=[svt,mvt]", "dataset=synth-mouse")
    first = _run(results, *extra)
    assert (first["trained"], first["reused"], first["stale"]) == (2, 0, 0)

    real = code_digest_module._module_digest
    monkeypatch.setattr(code_digest_module, "_module_digest",
                        lambda name: real(name) + ("-edited" if name == "methods.networks.mvt" else ""))  # fmt: skip
    second = _run(results, *extra)
    assert (second["trained"], second["stale"], second["reused"]) == (1, 1, 1)  # mvt redone, svt reused
    table = pd.read_csv(results / "tables" / "mvt" / "metrics.csv")
    assert table["code_current"].all() and table["code_digest"].notna().all()
    assert {"git_sha", "config_hash"} <= set(table.columns)

    monkeypatch.setattr(code_digest_module, "_module_digest",
                        lambda name: real(name) + ("-again" if name == "methods.networks.mvt" else ""))  # fmt: skip
    kept = _run(results, *extra, "reuse=any")
    assert (kept["trained"], kept["reused"], kept["other_code"]) == (0, 2, 1)
    table = pd.read_csv(results / "tables" / "mvt" / "metrics.csv")
    current = table.groupby("method")["code_current"].all()
    assert not current["mvt"] and current["svt"]  # rows made by other code are marked


def test_n_train_beyond_the_split_is_an_error_and_all_takes_every_frame(tmp_path):
    from benchmark.network_run.train import train_one

    base = ["profile=smoke", f"results_dir={tmp_path}", "method=svt", "predict.videos=false"]
    with pytest.raises(DatasetError, match=r"n_train=500 but only \d+ training frames.*n_train=all"):
        train_one(compose("train", [*base, "n_train=500"]), 0)
    summary = train_one(compose("train", [*base, "n_train=all"]), 0)
    written = json.loads((tmp_path / "networks" / "synth-fly" / "svt").glob("*/nall/seed0-*/summary.json")
                         .__next__().read_text())  # fmt: skip
    assert summary["n_train"] == written["n_train"] > 8 and summary["n_val"] >= 1


def test_bench_run_reuses_what_bench_train_made_and_bench_train_always_trains(tmp_path, capsys):
    """`bench train` registers its runs under the key `bench run` looks up: an ablation of the same config
    reuses them (seeds=[0,1] trained by one command, one key per seed) under its own labels; a second
    `bench train` trains again."""
    from benchmark.commands.train import main as train_main
    from benchmark.core.tracking import Tracker

    results = tmp_path / "results"
    common = ["profile=smoke", f"results_dir={results}", "dataset=synth-mouse", "predict.videos=false"]
    summaries = train_main(compose("train", [*common, "method=svt", "seeds=[0,1]"]))
    assert [s["seed"] for s in summaries] == [0, 1]
    assert "mean pose" in capsys.readouterr().out
    tracker = Tracker(results)
    assert len(tracker.finished_runs("train")) == 2
    reused = _run(results, *common, "ablation=mvt", "ablation.methods=[svt]", "seeds=[0,1]")
    assert (reused["trained"], reused["reused"], reused["stale"]) == (0, 2, 0)
    table = pd.read_csv(results / "tables" / "mvt" / "metrics.csv")
    test_error = table[(table["metric"] == "pixel_error") & (table["view"] == "all") & (table["keypoint"] == "all")]
    by_seed = test_error.groupby("seed")["value"].first()
    assert by_seed.to_dict() == pytest.approx({s["seed"]: s["pixel_error"]["test"] for s in summaries}, rel=1e-6)
    # the tables call a reused run what this ablation calls it (its label), not what it was trained as
    labelled = _run(results, *common, "ablation=mvt", "ablation.methods=[{name:svt,label:single-view}]", "seeds=[0,1]")
    assert (labelled["trained"], labelled["reused"]) == (0, 2)
    for name in ("metrics.csv", "entries.csv", "training.csv"):
        assert set(pd.read_csv(results / "tables" / "mvt" / name)["method"]) == {"single-view"}, name
    again = train_main(compose("train", [*common, "method=svt", "seed=0"]))
    assert again[0]["seed"] == 0 and len(tracker.finished_runs("train")) == 3


def test_two_runs_that_differ_only_in_a_training_setting_keep_their_own_folders(tmp_path):
    """A run folder names what made it: `train.lr` 1e-3 and 5e-4 are two folders, each with its own config,
    predictions and summary, though dataset, method, backbone, n_train and seed are the same."""
    from benchmark.commands.train import main as train_main
    from benchmark.core.tracking import Tracker

    results = tmp_path / "results"
    common = ["profile=smoke", f"results_dir={results}", "dataset=synth-mouse", "predict.videos=false", "method=svt"]
    first = train_main(compose("train", [*common, "train.lr=0.001"]))[0]
    second = train_main(compose("train", [*common, "train.lr=0.0005"]))[0]
    assert first["run_dir"] != second["run_dir"]
    assert len(Tracker(results).finished_runs("train")) == 2
    for summary, lr in ((first, 0.001), (second, 0.0005)):
        folder = Path(summary["run_dir"])
        assert json.loads((folder / "config.json").read_text())["train"]["lr"] == lr
        written = json.loads((folder / "summary.json").read_text())
        assert written["pixel_error"] == summary["pixel_error"]  # not overwritten by the other run
        assert (folder / "best.ckpt").is_file() and len(list((folder / "predictions").glob("test_*.csv"))) == 2
    assert first["pixel_error"]["train"] != second["pixel_error"]["train"]  # two trainings, two results


def test_the_generation_seed_is_one_name_in_every_verb_and_a_run_on_seed_11_trains(tmp_path, capsys):
    """`bench data make dataset.synthetic.seed=11`; `bench train` without it is refused naming the override that
    asks for what is on disk; with it the run trains on the seed-11 data; `seed=` in `bench data make` (the split
    seed elsewhere) is one line pointing at dataset.synthetic.seed (issue 36)."""
    from benchmark.commands.cli import main
    from benchmark.commands.train import main as train_main

    data = tmp_path / "data"
    shrink = ["dataset.synthetic.n_labeled=24", "dataset.synthetic.n_test=4", "dataset.synthetic.n_videos=0",
              "dataset.synthetic.session_frames=120", "dataset.synthetic.n_labeled_sessions=2",
              "dataset.synthetic.supersample=1", "dataset.image_size=[32,64]", "dataset.synthetic.n_test_sessions=1",
              "dataset.synthetic.video_frames=40"]  # fmt: skip
    make = ["data", "make", "dataset=synth-mouse", f"data_root={data}", *shrink]
    with pytest.raises(SystemExit) as exit_info:
        main([*make, "seed=11"])
    assert exit_info.value.code == 2 and "dataset.synthetic.seed=<n>" in capsys.readouterr().err
    main([*make, "dataset.synthetic.seed=11"])
    assert json.loads((data / "synth-mouse" / "dataset_summary.json").read_text())["seed"] == 11
    train = ["profile=smoke", "method=svt", f"data_root={data}", "data_variant=", f"results_dir={tmp_path / 'r'}",
             "dataset=synth-mouse", "predict.videos=false", "n_train=8", *shrink]  # fmt: skip
    with pytest.raises(SystemExit) as exit_info:
        main(["train", *train])
    err = capsys.readouterr().err
    assert exit_info.value.code == 2 and "add dataset.synthetic.seed=11 to use the dataset on disk" in err, err
    (summary,) = train_main(compose("train", [*train, "dataset.synthetic.seed=11"]))
    assert summary["n_train"] == 8 and np.isfinite(summary["pixel_error"]["test"])
