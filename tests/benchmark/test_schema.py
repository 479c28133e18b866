"""Structured configs (`benchmark.core.schema`): the root configs are typed, a typo or a wrong type fails when
composed, and the schema's training fields are `TrainOptions`' fields with the same defaults."""

from __future__ import annotations

import dataclasses

import pytest
from hydra.errors import ConfigCompositionException

from benchmark.core.config import compose
from benchmark.core.schema import HARNESS_TRAIN_KEYS, DetectorSection, TrainSection, train_options
from methods.networks import TrainOptions


def test_train_section_holds_train_options_fields_and_defaults():
    ours = {f.name: f for f in dataclasses.fields(TrainSection)}
    for f in dataclasses.fields(TrainOptions):
        assert f.name in ours, f.name
        if f.name != "image_size":  # the harness resolves the size itself (null: from the dataset)
            mine = ours[f.name]
            default = mine.default_factory() if mine.default is dataclasses.MISSING else mine.default
            theirs = list(f.default) if isinstance(f.default, tuple) else f.default  # YAML lists, tuple fields
            assert default == theirs, f.name
    assert set(ours) - {f.name for f in dataclasses.fields(TrainOptions)} == set(HARNESS_TRAIN_KEYS)


@pytest.mark.parametrize(
    "override",
    [
        "train.iterations=abc",
        "train.iteration=5",
        "detector.side_scale=big",
        "predict.videos=maybe",
        "seed=abc",
    ],
)
def test_bad_train_overrides_fail_when_composed(override):
    with pytest.raises(ConfigCompositionException):
        compose("train", ["profile=smoke", override])


def test_bad_smooth_and_run_overrides_fail_when_composed():
    with pytest.raises(ConfigCompositionException):
        compose("smooth", ["postprocess.inflat=true"])
    with pytest.raises(ConfigCompositionException):
        compose("run", ["train.batch_size=many"])


def test_composed_values_are_typed_and_detector_defaults_come_from_the_schema():
    cfg = compose("train", ["profile=smoke", "train.iterations=7", "detector.iterations=3"])
    assert cfg.train.iterations == 7 and isinstance(cfg.train.lr, float)
    assert cfg.detector.iterations == 3
    assert {k: cfg.detector[k] for k in ("side", "side_scale", "center")} == {
        k: getattr(DetectorSection(), k) for k in ("side", "side_scale", "center")
    }
    options = train_options(dict(cfg.train) | {"image_size": [32, 64]})
    assert options.iterations == 7 and options.image_size == (32, 64)


def test_train_options_refuse_unknown_keys():
    with pytest.raises(ValueError, match="iteration"):
        TrainOptions.from_config({"iteration": 5})
