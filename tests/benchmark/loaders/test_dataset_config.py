"""The dataset schema (`benchmark.loaders.dataset_config`): every shipped dataset config fits it, and a misspelt
key, a value of the wrong type or out of range, or an unknown kind is refused with one line naming the dataset
and the key: by the schema, by the loader and the renderer that read through it, and by `bench` (exit 2)."""

from __future__ import annotations

import dataclasses

import pytest
from omegaconf import OmegaConf

from benchmark.commands.cli import main
from benchmark.core.config import CONF_DIR, compose, registered, to_plain
from benchmark.loaders import DatasetError, load_dataset
from benchmark.loaders.dataset_config import (
    DATASET_KINDS,
    DatasetConfigError,
    DatasetSection,
    SplitSection,
    dataset_section,
)
from benchmark.synthetic.presets import SynthConfigError, parse_config

DATASETS = registered("dataset")


def refused(cfg) -> str:
    """The one-line message `dataset_section` refuses ``cfg`` with."""
    with pytest.raises(DatasetConfigError) as err:
        dataset_section(cfg)
    message = str(err.value)
    assert "\n" not in message, message
    return message


@pytest.mark.parametrize("name", DATASETS)
def test_every_shipped_dataset_config_fits_the_schema(name):
    cfg = compose("train", [f"dataset={name}"]).dataset
    section = dataset_section(cfg)
    plain = to_plain(cfg)
    assert section.name == name and section.kind in DATASET_KINDS
    assert dataclasses.asdict(section.split) == {**dataclasses.asdict(SplitSection()), **plain["split"]}
    for key, value in plain.items():
        if key not in ("split", "mirror"):
            assert getattr(section, key) == value, key
    assert to_plain(cfg) == plain  # checked, never rewritten: the resolved config keys runs and records
    fields = {f.name for f in dataclasses.fields(DatasetSection)}
    assert set(OmegaConf.load(CONF_DIR / "dataset" / f"{name}.yaml")) <= fields
    assert dataset_section(OmegaConf.load(CONF_DIR / "dataset" / f"{name}.yaml")).name == name  # read alone


@pytest.mark.parametrize(
    ("name", "overrides", "message"),
    [
        ("synth-fly", ["+dataset.fsp=300"], "fsp: Key 'fsp' not in 'DatasetSection'; did you mean 'fps'?"),
        (
            "fly",
            ["+dataset.split.val_fracton=0.1"],
            "split.val_fracton: Key 'val_fracton' not in 'SplitSection'; did you mean 'split.val_fraction'?",
        ),
        ("mouse", ["dataset.fps=fast"], "fps: Value 'fast' of type 'str' could not be converted to Float"),
        ("mouse", ["dataset.version=1.5"], "version: Value '1.5' of type 'float' could not be converted to Integer"),
        (
            "chickadee",
            ["dataset.kind=zip"],
            "kind: unknown kind 'zip'; expected one of ['lightning_pose', 'mirror_fused', 'synthetic']",
        ),
        ("synth-mouse", ["dataset.views=[]"], "views: [] must be distinct names, at least one"),
        ("mouse", ["dataset.keypoints=[nose,nose]"], "keypoints: ['nose', 'nose'] must be distinct names"),
        ("fly", ["dataset.split.val_fraction=1.0"], "split.val_fraction: must be in [0, 1), got 1.0"),
        ("fly", ["dataset.split.test_fraction=-0.1"], "split.test_fraction: must be in [0, 1), got -0.1"),
        ("fly", ["dataset.split.n_train=[100,al]"], "split.n_train: ['al']: each must be a positive integer or 'all'"),
        ("synth-fly", ["dataset.latent_dim=0"], "latent_dim: must be an integer >= 1, got 0"),
        ("synth-fly", ["dataset.fps=0"], "fps: must be positive, got 0.0"),
        ("synth-fly", ["dataset.image_size=[64]"], "image_size: must be [height, width], both >= 1, got [64]"),
        ("fly", ["dataset.distill_keep_fraction=1.5"], "distill_keep_fraction: must be in (0, 1], got 1.5"),
        ("fly", ["dataset.kind=mirror_fused"], "mirror: kind mirror_fused needs a 'mirror' block"),
        (
            "mirror-mouse-example",
            ["dataset.mirror.views=[side,bottom]"],
            "mirror.views: ['side', 'bottom'] != views ['top', 'bot']",
        ),
        ("mirror-mouse-example", ["dataset.mirror.split_y=middle"], "mirror.split_y: must be a row or a list of rows"),
        ("synth-fly", ["dataset.synthetic=3"], "synthetic: Cannot assign int to Dict[str, Any]"),
    ],
)
def test_a_bad_key_or_value_is_refused_with_one_line_naming_dataset_and_key(name, overrides, message):
    line = refused(compose("train", [f"dataset={name}", *overrides]).dataset)
    assert line.startswith(f"dataset {name!r}: {message}"), line


def test_name_and_root_are_required():
    assert refused({"root": "x"}) == "dataset '?': name: Missing mandatory value: name"
    assert refused({"name": "toy"}) == "dataset 'toy': root: Missing mandatory value: root"
    assert refused({"name": "toy", "root": " "}) == "dataset 'toy': root: empty"


def test_the_loader_and_the_renderer_read_through_the_schema(tmp_path):
    with pytest.raises(DatasetError, match=r"^dataset 'toy': fsp: Key 'fsp' not in 'DatasetSection'"):
        load_dataset({"name": "toy", "root": str(tmp_path), "fsp": 30})
    cfg = compose("train", ["dataset=synth-fly", "+dataset.split.n_trian=[5]"]).dataset
    with pytest.raises(SynthConfigError, match=r"^dataset 'synth-fly': split\.n_trian: Key 'n_trian' not in"):
        parse_config(cfg)
    missing = {k: v for k, v in to_plain(compose("train", ["dataset=synth-fly"]).dataset).items() if k != "fps"}
    with pytest.raises(SynthConfigError, match=r"^dataset 'synth-fly': fps: a synthetic dataset config needs it$"):
        parse_config(missing)


def one_line_error(argv: list[str], capsys) -> str:
    """Run `bench` in-process; assert exit status 2 and exactly one line on stderr; return it."""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.startswith(f"bench {argv[0]}: "), err
    return err.removeprefix(f"bench {argv[0]}: ").rstrip("\n")


def test_bench_refuses_a_bad_dataset_key_with_one_line_and_exit_2_before_anything_is_made(tmp_path, capsys):
    line = one_line_error(["train", f"results_dir={tmp_path}", "+dataset.fsp=300"], capsys)
    assert line == "dataset 'synth-fly': fsp: Key 'fsp' not in 'DatasetSection'; did you mean 'fps'?"
    line = one_line_error(["data", "show", "dataset=mouse", "dataset.split.val_fraction=1.5"], capsys)
    assert line == "dataset 'mouse': split.val_fraction: must be in [0, 1), got 1.5"
    assert list(tmp_path.iterdir()) == []
    run = ["run", "ablation=mvt", "profile=smoke", f"results_dir={tmp_path}", f"data_root={tmp_path}"]
    line = one_line_error([*run, "dataset.kind=zip"], capsys)
    assert line.startswith("dataset 'synth-fly': kind: unknown kind 'zip'; expected one of"), line
    assert [p.name for p in tmp_path.iterdir()] == ["hydra"]  # the Hydra app's own folder: no store, no data
