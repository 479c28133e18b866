"""The default backbones shipped in the package (`benchmark/pretrained/`, issue 33): each loads into the
backbone profile=cpu configures, its provenance is the configured corpus and objective, it holds no labels
of the animal it is the default for, and the main job's preset (synth-fly) has one, so it pretrains nothing."""

from __future__ import annotations

import json

import pytest
import torch
from safetensors.torch import load_file

from benchmark.core.config import compose
from benchmark.network_run.pretrain import (
    SHIPPED_DIR,
    WEIGHTS_FILE,
    PretrainRequest,
    corpus_datasets,
    pretrained_dir,
    target_animal,
)
from benchmark.network_run.shared import resolve_image_size, run_backbone
from methods.networks.backbones import build_backbone

PRESETS = ("synth-fly", "synth-mouse", "synth-chickadee")


def _shipped() -> list:
    return sorted(p for p in SHIPPED_DIR.glob("*") if (p / WEIGHTS_FILE).is_file()) if SHIPPED_DIR.is_dir() else []


def _default_for(cfg) -> object | None:
    """The shipped folder whose provenance is this config's corpus, objective and backbone, if any."""
    for folder in _shipped():
        provenance = json.loads((folder / "provenance.json").read_text())
        if (
            provenance["corpus"]["datasets"] == corpus_datasets(PretrainRequest.from_config(cfg))
            and provenance["objective"] == cfg.pretrain.objective
            and provenance["backbone"]["kwargs"] == dict(cfg.backbone.kwargs)
            and provenance["pretrain"]["seeds"] == list(cfg.pretrain.seeds)
            and provenance["pretrain"]["iterations"] == cfg.pretrain.iterations
        ):
            return folder
    return None


def test_the_main_jobs_preset_has_a_shipped_default():
    cfg = compose("train", ["profile=cpu", "dataset=synth-fly"])
    folder = _default_for(cfg)
    assert folder is not None, f"no shipped backbone in {SHIPPED_DIR} matches profile=cpu's corpus for synth-fly"
    # a key the code no longer asks for is allowed (the suite then rebuilds once, saying which part differs, until
    # `bench pretrain pretrain.ship=true` refreshes it); the folder is named by the key it was made under
    provenance = json.loads((folder / "provenance.json").read_text())
    assert (
        folder.name == f"{pretrained_dir(PretrainRequest.from_config(cfg)).name.rsplit('-', 1)[0]}-{provenance['key']}"
    )


@pytest.mark.parametrize("preset", PRESETS)
def test_a_shipped_default_loads_into_the_configured_backbone_and_saw_no_labels_of_its_animal(preset):
    cfg = compose("train", ["profile=cpu", f"dataset={preset}"])
    folder = _default_for(cfg)
    if folder is None:
        pytest.skip(f"no shipped default for {preset}: profile=cpu pretrains it on first use")
    provenance = json.loads((folder / "provenance.json").read_text())
    assert target_animal(cfg.dataset) not in provenance["corpus"]["labeled_presets"]
    assert provenance["corpus"]["multiview"] is False  # single-view pretraining, as the paper's backbones
    hw = tuple(cfg.dataset.image_size)
    size = resolve_image_size(dict(cfg.train), hw, hw)
    spec = {**run_backbone(cfg), "weights": str(folder / WEIGHTS_FILE)}
    state = build_backbone(spec, size).model.state_dict()
    for key, value in load_file(str(folder / WEIGHTS_FILE)).items():
        if key != "pos_embed":  # resampled to this preset's grid
            torch.testing.assert_close(state[key], value)
