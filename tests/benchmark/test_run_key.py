"""One run key (`benchmark.core.tracking.run_key`): every key of a composed run config changes it, except the
declared `NOT_RESULT_KEYS` (paths, progress, devices), which never do."""

from __future__ import annotations

import pytest
from omegaconf import OmegaConf

from benchmark.core.config import compose, registered
from benchmark.core.tracking import NOT_RESULT_KEYS, run_key
from benchmark.network_run.spec import network_run_key


def _leaves(node, prefix=()):
    if isinstance(node, dict):
        for key, value in node.items():
            yield from _leaves(value, (*prefix, key))
    elif isinstance(node, list) and node:
        for i, value in enumerate(node):
            yield from _leaves(value, (*prefix, i))
    else:
        yield prefix, node


def _perturbed(value):
    if isinstance(value, bool):
        return not value
    if isinstance(value, int):
        return value + 1
    if isinstance(value, float):
        return value * 1.5 + 0.1
    if isinstance(value, str):
        return value + "-other"
    if value is None:
        return 7
    if isinstance(value, list):  # an empty list
        return [1]
    raise TypeError(type(value))


def _set(node, path, value):
    for key in path[:-1]:
        node = node[key]
    node[path[-1]] = value


def _config(dataset: str) -> dict:
    cfg = compose("train", [f"dataset={dataset}", "profile=smoke", "method=mvt_pp"])
    return OmegaConf.to_container(cfg, resolve=True)


@pytest.mark.parametrize("dataset", ["synth-fly", "synth-chickadee"])
def test_every_result_key_changes_the_run_key(dataset):
    config = _config(dataset)
    base = run_key(config)
    checked = 0
    for path, value in _leaves(config):
        changed = OmegaConf.to_container(OmegaConf.create(config))  # deep copy
        _set(changed, path, _perturbed(value))
        declared = any(part in NOT_RESULT_KEYS for part in path if isinstance(part, str))
        if declared:
            assert run_key(changed) == base, f"{'.'.join(map(str, path))} is declared not to change a result"
        else:
            assert run_key(changed) != base, f"changing {'.'.join(map(str, path))} kept the run key"
            checked += 1
    assert checked > 60  # the whole config was walked, not a handful of keys


def test_declared_keys_and_key_order_leave_the_key_alone(tmp_path):
    config = _config("synth-fly")
    moved = dict(reversed(list(config.items())))
    moved["data_root"], moved["results_dir"] = str(tmp_path / "d"), str(tmp_path / "r")
    moved["dataset"] = {**config["dataset"], "root": str(tmp_path / "elsewhere")}
    moved["train"] = {
        **config["train"],
        "progress": not config["train"]["progress"],
        "num_workers": 3,
        "accelerator": "gpu",
    }
    assert run_key(moved) == run_key(config)
    assert run_key(OmegaConf.create(config)) == run_key(config)  # nodes and plain dicts alike


def test_network_key_uses_the_pseudo_label_folders_own_digest(tmp_path):
    folder = tmp_path / "pseudo"
    folder.mkdir()
    (folder / "pseudo_labels.json").write_text('{"digest": "abc123"}')
    claimed = compose("train", ["profile=smoke", f"pseudo_labels.root={folder}", "pseudo_labels.digest=wrong"])
    honest = compose("train", ["profile=smoke", f"pseudo_labels.root={folder}", "pseudo_labels.digest=abc123"])
    ds = _TinyDataset(tmp_path)
    assert network_run_key(claimed, ds)[0] == network_run_key(honest, ds)[0]
    other = compose("train", ["profile=smoke"])
    assert network_run_key(other, ds)[0].config != network_run_key(honest, ds)[0].config


def test_the_detector_block_keys_network_runs_of_cropped_datasets_only(tmp_path):
    import numpy as np

    base, boxed = compose("train", ["profile=smoke"]), compose("train", ["profile=smoke", "detector.side_scale=1.7"])
    plain, cropped = _TinyDataset(tmp_path), _TinyDataset(tmp_path, bboxes=np.ones((3, 1, 4)))
    assert network_run_key(boxed, plain)[0] == network_run_key(base, plain)[0]  # no detector runs for it
    assert network_run_key(boxed, cropped)[0].config != network_run_key(base, cropped)[0].config
    assert network_run_key(boxed, plain)[1]["detector"]["side_scale"] == 1.7  # the logged config keeps it


class _TinyDataset:
    """What `dataset_digest` and `network_run_key` read of a dataset."""

    def __init__(self, root, bboxes=None):
        import numpy as np

        self.root, self.view_names, self.keypoint_names = root, ["a"], ["k"]
        self.image_hw = np.full((3, 1, 2), 32)
        self.bboxes = bboxes

    def __len__(self):
        return 3


def test_every_post_processor_has_its_own_key():
    keys = {run_key(compose("smooth", [f"postprocess={name}"]).postprocess) for name in registered("postprocess")}
    assert len(keys) == len(registered("postprocess")) >= 4
