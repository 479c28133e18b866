"""`bench train`: train a network method on a dataset (one model per seed), predict, and register each run.

    bench train [dataset=synth-fly] [method=mvt_pp] [backbone=...] [profile=smoke|cpu|paper]
                [seed=0 | seeds=[0,1,2]] [n_train=200] [data_root=...] [results_dir=...]

Each seed is one run of `benchmark.network_run.train.train_one` (its folder layout is documented there), scored against
the mean-pose floor and logged to the results' MLflow store (experiment ``train``) under the key `bench run`
finds runs by (`benchmark.network_run.spec.train_registered`): an ablation whose run has the same config
reuses it instead of training it again. `bench train` itself always trains.
"""

from __future__ import annotations

import copy
from typing import Any

from hydra.utils import instantiate
from omegaconf import open_dict

from benchmark.core.config import to_plain
from benchmark.core.progress import CommandProgress
from benchmark.core.schema import train_options
from benchmark.core.tracking import Tracker
from benchmark.network_run.pretrain import PretrainRequest, check_run_backbone
from benchmark.network_run.shared import run_backbone
from benchmark.network_run.spec import train_registered
from methods.networks import CalibrationRequired

__all__ = ["main", "for_seed"]


def for_seed(cfg: Any, seed: int) -> Any:
    """``cfg`` as `bench run` composes it for one seed: ``seed`` set and no ``seeds`` list (the run's key)."""
    one = copy.deepcopy(cfg)
    with open_dict(one):
        one.seed, one.seeds = seed, None
    return one


def main(cfg: Any) -> list[dict[str, Any]]:
    """Entry point of `bench train` (composed from ``benchmark/conf/train.yaml``): one registered run per seed."""
    seeds = list(cfg.seeds) if cfg.get("seeds") else [int(cfg.seed)]
    if cfg.get("run_dir") and len(seeds) > 1:
        raise SystemExit("bench train: run_dir names one folder; with several seeds leave it null")
    train_options(to_plain(cfg.train))  # a bad training option or method setting is refused before any data
    method = instantiate(cfg.method, _convert_="all")  # or tracking store is made
    if method.needs_calibration and cfg.dataset.get("calibrated") is False:
        raise CalibrationRequired(
            f"method {method.name!r} needs camera calibration (3D augmentation / 3D loss) but dataset "
            f"{cfg.dataset.name!r} is uncalibrated; pick svt, mvt, mvt_patchmask, mvt_viewmask or resnet50"
        )
    # an in-domain backbone is refused before anything is made
    check_run_backbone(PretrainRequest.from_config(cfg), run_backbone(cfg))
    tracker = Tracker(cfg.results_dir)
    summaries = []
    progress = CommandProgress("[bench train]", len(seeds))
    for i, seed in enumerate(seeds, 1):
        with progress.run(i, f"{cfg.method.name} seed {seed}"):
            summary = train_registered(for_seed(cfg, int(seed)), tracker)
        errs = ", ".join(f"{k} {v:.2f} px" for k, v in summary["pixel_error"].items())
        print(
            f"[bench train] {summary['method']} seed {seed}: {summary['iterations']} steps in "
            f"{summary['train_seconds']:.1f} s ({summary['seconds_per_step']:.3f} s/step); {errs}; "
            f"-> {summary['run_dir']}"
        )
        if summary["val_plateau_step"] is not None:
            curve = dict(summary["val_curve"])
            print(
                f"[bench train]   validation error {curve[min(curve)]:.2f} px at step {min(curve)} -> "
                f"{min(curve.values()):.2f} px best; flat (within 10% of its fall) from step "
                f"{summary['val_plateau_step']} of {summary['iterations']}"
            )
        test_floor = summary["mean_pose"].get("test")
        if test_floor:
            slopes = ", ".join(f"{v} {s:.2f}" for v, s in test_floor["pose_slope"].items())
            verdict = "" if test_floor["pose_ratio"] <= 0.5 else "; warning: does not beat the mean pose by 2x"
            print(
                f"[bench train]   mean pose {test_floor['mean_pose_error']:.2f} px on the test frames; error / mean "
                f"pose {test_floor['pose_ratio']:.2f}; slope per view {slopes}{verdict}"
            )
        summaries.append(summary)
    return summaries
