"""Every registered method config trains a few smoke iterations on a tiny synthetic dataset through
`bench train`'s main, predicts labeled frames and videos, and writes well-formed Lightning Pose CSVs."""

import dataclasses
import json
import shutil
from pathlib import Path

import numpy as np
import pytest
import yaml

from benchmark.core.config import compose, registered
from benchmark.loaders.lp_csv import read_lp_csv

TINY = [
    "dataset.image_size=[32,32]",
    "dataset.synthetic.n_labeled=12",
    "dataset.synthetic.n_test=3",
    "dataset.synthetic.n_labeled_sessions=2",
    "dataset.synthetic.n_test_sessions=1",
    "dataset.synthetic.session_frames=40",
    "dataset.synthetic.n_videos=1",
    "dataset.synthetic.video_frames=5",
    "dataset.synthetic.supersample=1",
]


def tiny_cfg(root: Path, dataset: str, method: str, *extra: str):
    return compose(
        "train",
        [
            f"dataset={dataset}",
            f"method={method}",
            "profile=smoke",
            f"data_root={root}",
            f"results_dir={root / 'results'}",
            "n_train=8",
            *TINY,
            *extra,
        ],
    )


@pytest.fixture(scope="module")
def tiny_root(tmp_path_factory):
    from benchmark.synthetic import make_dataset

    root = tmp_path_factory.mktemp("nets")
    for name in ("synth-fly", "synth-mouse"):
        cfg = tiny_cfg(root, name, "mvt")
        make_dataset(cfg.dataset, Path(cfg.dataset.root), seed=0, progress=False)
    return root


METHODS = registered("method")
METHOD_CONFIGS = sorted((Path(__file__).resolve().parents[3] / "benchmark" / "conf" / "method").glob("*.yaml"))


def test_the_method_registry_is_the_config_folder():
    assert METHODS == [p.stem for p in METHOD_CONFIGS] and len(METHODS) >= 2


@pytest.mark.parametrize("path", METHOD_CONFIGS, ids=lambda p: p.stem)
def test_every_method_config_instantiates_its_method(path):
    """``bench train method=<name>``'s config builds, through its ``_target_``, the method its yaml
    describes: the name, the architecture of the factory's module, and every option."""
    import math

    from hydra.utils import instantiate
    from omegaconf import OmegaConf

    from methods.networks.method import MethodSpec

    raw = OmegaConf.to_container(OmegaConf.load(path))
    cfg = compose("train", [f"method={path.stem}"])
    method = instantiate(cfg.method, _convert_="all")
    assert isinstance(method, MethodSpec)
    assert method.name == raw["name"] == path.stem
    module, factory = raw["_target_"].rsplit(".", 1)
    assert factory == "make_method" and module in ("methods.networks.svt", "methods.networks.mvt")
    assert method.architecture == module.rsplit(".", 1)[1]
    # the paper's recipe: per-view geometric augmentation for the single-view models only
    assert method.geometric_augment == raw.get("geometric_augment", False) == (method.architecture == "svt")
    assert method.photometric_augment == raw.get("photometric_augment", True)
    for key in ("patch_mask", "view_mask", "augment_3d"):
        spec = getattr(method, key)
        assert (spec is None) == (key not in raw), key
        for field, value in (raw.get(key) or {}).items():
            got = getattr(spec, field)
            assert (list(got) if isinstance(got, tuple) else got) == value, (key, field)
    # a method whose 3D augmentation applies only where the dataset is calibrated runs on every dataset
    needs_rig = ("augment_3d" in raw and not raw.get("augment_3d_if_calibrated")) or "loss_3d_log_weight" in raw
    assert method.needs_calibration == needs_rig
    if "loss_3d_log_weight" in raw:
        # a 3D-loss method takes the profile's weight (train.loss_3d_log_weight) unless it names its own
        weight = raw["loss_3d_log_weight"]
        expected = cfg.train.loss_3d_log_weight if weight == "${train.loss_3d_log_weight}" else weight
        assert method.loss_3d_weight == pytest.approx(math.exp(expected))
    else:
        assert method.loss_3d_log_weight is None and method.loss_3d_weight == 0.0
    assert method.extra.get("backbone") == raw.get("backbone")  # a method that fixes its backbone (resnet50)
    assert MethodSpec.from_dict(method.to_dict()) == method  # what a checkpoint stores rebuilds it


@pytest.mark.parametrize("method", METHODS)
def test_method_trains_and_predicts_at_smoke(tiny_root, method):
    from benchmark.commands.train import main

    cfg = tiny_cfg(tiny_root, "synth-fly", method)
    (summary,) = main(cfg)
    run = Path(summary["run_dir"])
    assert (run / "best.ckpt").is_file() and (run / "metrics.csv").is_file()
    assert summary["iterations"] == 4
    assert json.loads((run / "summary.json").read_text())["method"] == method
    views = list(cfg.dataset.views)
    h, w = cfg.dataset.image_size
    for part, n in (
        ("train", summary["n_train"]),
        ("val", summary["n_val"]),
        ("test", summary["n_test"]),
        ("video_video0", 5),
    ):
        for view in views:
            table = read_lp_csv(run / "predictions" / f"{part}_{view}.csv")
            assert table.xy.shape == (n, 30, 2) and table.likelihood.shape == (n, 30)
            assert np.isfinite(table.xy).all()
            assert (table.xy >= -0.5).all()
            assert (table.xy[..., 0] <= w - 0.5).all() and (table.xy[..., 1] <= h - 0.5).all()
            assert ((table.likelihood >= 0) & (table.likelihood <= 1)).all()
    shutil.rmtree(run)


@pytest.mark.parametrize("method", ["mvt_3d", "mvt_pp"])
def test_3d_methods_refuse_an_uncalibrated_dataset(tiny_root, method):
    from benchmark.commands.train import main
    from benchmark.core.tracking import Tracker
    from methods.networks import CalibrationRequired

    cfg = tiny_cfg(tiny_root, "synth-mouse", method)
    client = Tracker(cfg.results_dir).client

    def runs() -> int:
        return len(client.search_runs([e.experiment_id for e in client.search_experiments()]))

    before = runs()
    with pytest.raises(CalibrationRequired, match="uncalibrated"):
        main(cfg)
    assert runs() == before  # refused before any run was opened (no FAILED run left in the store)


def test_seeds_make_an_ensemble(tiny_root):
    from benchmark.commands.train import main
    from benchmark.network_run.shared import load_run_predictions

    cfg = tiny_cfg(tiny_root, "synth-fly", "mvt", "seeds=[0,1]", "predict.videos=false")
    summaries = main(cfg)
    assert [s["seed"] for s in summaries] == [0, 1]
    xy, likelihood = load_run_predictions([s["run_dir"] for s in summaries], "test", list(cfg.dataset.views))
    assert xy.shape == (2, summaries[0]["n_test"], 6, 30, 2) and likelihood.shape == xy.shape[:-1]
    assert not np.array_equal(xy[0], xy[1])  # different seeds, different members


@pytest.mark.parametrize("name", ["mvt", "mvt_patchmask", "mvt_viewmask", "mvt_3d", "mvt_pp"])
def test_mvt_augmentation_follows_the_calibration_and_the_profile(name):
    from hydra.utils import instantiate

    profiles = ("paper", "cpu", "smoke")
    specs = {p: instantiate(compose("train", [f"method={name}", f"profile={p}"]).method) for p in profiles}
    assert {p: s.calibrated_augment for p, s in specs.items()} == {"paper": "3d", "cpu": "per_view", "smoke": "3d"}
    paper, cpu = specs["paper"], specs["cpu"]
    # the paper's rule: the 3D augmentation where the data are calibrated
    assert paper.for_data(calibrated=True) == paper and paper.augment_3d is not None
    # uncalibrated: MVT and MVT + patch masking drop it (no geometric augmentation); the 3D-loss methods keep
    # their spec, and training refuses the data (test_3d_methods_refuse_an_uncalibrated_dataset)
    for spec in (paper, cpu):
        bare = spec.for_data(calibrated=False)
        assert bare == spec if spec.needs_calibration else (bare.augment_3d is None and not bare.geometric_augment)
    # per_view: the per-view geometric augmentation in the 3D augmentation's place, on calibrated data
    on_rig = cpu.for_data(calibrated=True)
    assert on_rig.augment_3d is None and on_rig.geometric_augment
    assert on_rig.loss_3d_log_weight == cpu.loss_3d_log_weight  # the 3D loss stays (it un-warps the views)
    assert dataclasses.replace(on_rig, augment_3d=paper.augment_3d, geometric_augment=False) == cpu
    with pytest.raises(ValueError, match="calibrated_augment"):
        dataclasses.replace(cpu, calibrated_augment="2d")
    with pytest.raises(ValueError, match="both warp"):
        dataclasses.replace(cpu, geometric_augment=True)
    # every multi-view model augments as MVT does (view masking had none on calibrated data until issue 33)
    mvt = instantiate(compose("train", ["method=mvt", "profile=cpu"]).method)
    for calibrated in (True, False):
        ours, theirs = cpu.for_data(calibrated=calibrated), mvt.for_data(calibrated=calibrated)
        if not cpu.needs_calibration or calibrated:
            assert (ours.augment_3d, ours.geometric_augment) == (theirs.augment_3d, theirs.geometric_augment)


def test_training_runs_the_resolved_augmentation(tiny_root):
    """What the trained module holds (its checkpoint's hparams) is the spec resolved for the dataset."""
    from benchmark.commands.train import main

    def trained(dataset, *overrides, method="mvt"):
        (summary,) = main(tiny_cfg(tiny_root, dataset, method, "predict.videos=false", *overrides))
        hparams = yaml.safe_load((Path(summary["run_dir"]) / "hparams.yaml").read_text())["method"]
        shutil.rmtree(summary["run_dir"])
        return hparams["augment_3d"] is not None, hparams["geometric_augment"]

    assert trained("synth-fly") == (True, False)
    assert trained("synth-fly", "train.mvt_calibrated_augment=per_view") == (False, True)
    assert trained("synth-mouse", "train.mvt_calibrated_augment=per_view") == (False, False)
    assert trained("synth-fly", "train.mvt_calibrated_augment=per_view", method="mvt_pp") == (False, True)


@pytest.mark.parametrize("name", ["mvt_3d", "mvt_pp"])
def test_the_3d_loss_weight_is_the_profiles_and_an_override_wins(name):
    from hydra.utils import instantiate

    weights = {p: instantiate(compose("train", [f"method={name}", f"profile={p}"]).method).loss_3d_log_weight
               for p in ("paper", "cpu", "smoke")}  # fmt: skip
    assert weights == {"paper": 0.3, "cpu": -2.0, "smoke": 0.3}
    own = compose("train", [f"method={name}", "profile=cpu", "method.loss_3d_log_weight=1.0"])
    assert instantiate(own.method).loss_3d_log_weight == 1.0
    other = compose("train", [f"method={name}", "profile=cpu", "train.loss_3d_log_weight=0.3"])
    assert instantiate(other.method).loss_3d_log_weight == 0.3
    # the loss's form: the suite's normalised, capped loss by default; the paper's plain MSE on request
    assert instantiate(own.method).loss_3d == "suite"
    paper = compose("train", [f"method={name}", "profile=cpu", "method.loss_3d=paper"])
    assert instantiate(paper.method).loss_3d == "paper"
    with pytest.raises(Exception, match="loss_3d must be"):  # hydra wraps the MethodSettingError
        instantiate(compose("train", [f"method={name}", "method.loss_3d=plain"]).method)
    assert compose("train", ["method=mvt", "profile=cpu"]).method.get("loss_3d_log_weight") is None
