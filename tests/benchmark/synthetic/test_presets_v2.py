"""Synthetic presets version 2: animals that move like the real ones (issue 12).

The measure is the one every network result is read beside: the mean pose of the training labels scored
on held-out frames. Here it is computed from ground truth alone (`simulate`, no pixels): labeled-like
instants of training sessions give the mean, a held-out session's visible keypoints are scored.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from benchmark.loaders.boxes import crop_boxes
from benchmark.synthetic import parse_config, simulate
from benchmark.synthetic.presets import preset_module
from methods.contracts import full_to_crop
from tests.helpers.synth_configs import load_config


def _labels(cfg, sim):
    """Labels as the dataset writes them: visible keypoints, in crop pixels for a cropped preset."""
    uv, visible = sim.uv[::10], sim.visible[::10]
    if cfg.synthetic.get("crop"):
        boxes = crop_boxes(np.where(sim.in_frame[::10, ..., None], uv, np.nan), 0.2, 12)
        size = tuple(cfg.image_size)
        uv = np.stack([full_to_crop(uv[:, v], boxes[:, v, None, :], size) for v in range(uv.shape[1])], axis=1)
    return np.where(visible[..., None], uv, np.nan)


def mean_pose_share(cfg, seed: int = 0) -> float:
    """Mean-pose error on a held-out session / the image's shorter side."""
    train = np.concatenate([_labels(cfg, simulate(cfg, seed, 2000, session=f"train{i}")) for i in range(3)])
    test = _labels(cfg, simulate(cfg, seed, 2000, session="test0"))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # keypoint-views never visible in training
        mean = np.nanmean(train, axis=0)
    err = np.linalg.norm(test - mean, axis=-1)
    return float(np.nanmean(err) / min(cfg.image_size))


@pytest.mark.parametrize("name", ["synth-fly", "synth-mouse", "synth-chickadee"])
def test_mean_pose_error_is_at_least_ten_percent_of_the_short_side(name):
    cfg = load_config(name, tiny=False)
    share = mean_pose_share(cfg)
    assert share >= 0.10, f"{name}: mean pose scores {100 * share:.1f}% of the short side"


@pytest.mark.parametrize("name", ["synth-fly", "synth-mouse"])
def test_the_configs_use_version_2_and_version_1_stays_loadable_and_still_barely_moves(name):
    cfg = load_config(name, tiny=False)
    assert parse_config(cfg).preset_version == 2 and preset_module(parse_config(cfg)).VERSION == 2
    old = load_config(name, tiny=False, preset_version=1)
    assert preset_module(parse_config(old)).VERSION == 1
    # version 1 is the data the issue measured: its mean pose scored a few percent of the side
    assert mean_pose_share(old) < 0.07 < mean_pose_share(cfg)


def test_fly_v2_rig_overrides_cameras_distortion_and_size():
    cfg = load_config("synth-fly", tiny=False, n_cameras=4, distortion={"k1": -0.05, "k2": 0.0})
    cfg.views = ["A", "B", "C", "D"]
    cfg.image_size = [96, 96]
    sim = simulate(cfg, 0, 300, session="train0")
    assert sim.uv.shape[1] == 4 and [c.size for c in sim.rig] == [(96, 96)] * 4
    np.testing.assert_allclose([c.dist[0] for c in sim.rig], -0.05, rtol=0.8)  # base x (1 + jitter N(0, 1))
    assert mean_pose_share(cfg) >= 0.10


def test_mouse_v2_moves_the_whole_mouse_and_leaves_the_treadmill_in_place():
    cfg = parse_config(load_config("synth-mouse", tiny=False))
    from benchmark.synthetic.simulate import session_scene

    scene = session_scene(cfg, 0, "train0", 1000)
    nose = scene.keypoints[:, list(preset_module(cfg).KEYPOINTS).index("nose")]
    assert np.ptp(nose[:, 0]) > 30.0  # mm along the belt (version 1: the head is fixed)
    rim = scene.ellipsoids.center[:, -1]  # the treadmill rim: the last ellipsoid, added after the move
    np.testing.assert_array_equal(rim, np.broadcast_to(rim[0], rim.shape))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"n_labled": 5}, r"synthetic\.n_labled: Key 'n_labled' not in 'SyntheticSection'"),
        ({"n_labeled": "many"}, r"synthetic\.n_labeled: Value 'many' of type 'str' could not be converted to Integer"),
        ({"n_labeled": 2.5}, r"synthetic\.n_labeled: .*could not be converted to Integer"),
        ({"noise_std": "x"}, r"synthetic\.noise_std: .*could not be converted to Float"),
    ],
)
def test_a_misspelt_or_mistyped_synthetic_key_is_refused_naming_it(change, message):
    from omegaconf import OmegaConf

    from benchmark.synthetic.presets import SynthConfigError

    cfg = OmegaConf.to_container(load_config("synth-fly"), resolve=False)
    cfg["synthetic"] = {**cfg["synthetic"], **change}
    with pytest.raises(SynthConfigError, match=message) as err:
        parse_config(cfg)
    assert str(err.value).startswith("dataset 'synth-fly': ")


def test_the_section_schema_takes_its_defaults_from_synth_config():
    import dataclasses

    from benchmark.synthetic.presets import SynthConfig, SyntheticSection

    ours = {f.name: f.default for f in dataclasses.fields(SyntheticSection)}
    for f in dataclasses.fields(SynthConfig):
        if f.name in ours and f.default is not dataclasses.MISSING:
            assert ours[f.name] == f.default, f.name
    assert {"preset", "preset_version", "seed", "n_cameras", "frame_size"} <= set(ours)
