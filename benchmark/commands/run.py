"""`bench run ablation=<name>`: one ablation end to end (a Hydra app, so `--multirun` works).

Composes ``conf/run.yaml`` (dataset, backbone, profile, ablation), runs the ablation's runner
(train / reuse every run, predict, post-process, evaluate, log to MLflow), rebuilds the ablation's
tidy tables from the finished MLflow runs (atomically; reruns never duplicate rows) and renders its
figure from those tables.
"""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path
from typing import Any

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from benchmark.ablations.request import AblationRequest
from benchmark.commands.checks import check_composed
from benchmark.core.config import CONF_DIR, register_resolvers
from benchmark.smooth import enable_compilation_cache
from figures import render_ablation

__all__ = ["main", "hydra_main", "train_overrides", "cli"]

_NOT_FOR_TRAINING = ("ablation", "seeds", "n_train", "hydra", "extra_backbones", "reuse", "jax_cache_dir")


def train_overrides(task_overrides: list[str]) -> list[str]:
    """The user's overrides that also apply to each training run (ablation-level keys removed)."""
    out = []
    for item in task_overrides:
        key = item.split("=", 1)[0].lstrip("+~")
        if key.split(".")[0].split("@")[0] in _NOT_FOR_TRAINING or key.startswith("hydra/"):
            continue
        out.append(item)
    return out


def main(cfg: DictConfig, task_overrides: list[str] | None = None) -> dict[str, Any]:
    """Run one ablation. Returns ``{"runs": [...], "tables": path, "figures": [paths]}``."""
    # lazy: the tracker brings pandas; `bench run --help` runs without
    from benchmark.core.tracking import REUSE_RULES, Tracker

    ablation = cfg.ablation
    if cfg.get("reuse", "code") not in REUSE_RULES:
        raise SystemExit(f"reuse={cfg.reuse!r}: expected one of {list(REUSE_RULES)}")
    check_composed(cfg)  # results_dir, data_root, jax_cache_dir, dataset: a bad setting is one line
    tracker = Tracker(cfg.results_dir)
    enable_compilation_cache(cfg.get("jax_cache_dir"))  # the smoothers compile once per shape, not once per run
    runner = importlib.import_module(f"benchmark.ablations.{ablation.kind}")
    overrides = train_overrides(list(task_overrides or []))
    started = time.perf_counter()
    print(
        f"[bench run] ablation {ablation.name} on {cfg.dataset.name} (profile {cfg.get('profile_name')}), "
        f"MLflow: {tracker.tracking_uri}",
        flush=True,
    )
    request = AblationRequest.from_config(cfg, overrides)  # what the runner reads; it never sees the config
    result = runner.run(request, tracker)
    tables_dir = Path(cfg.results_dir) / "tables" / ablation.name
    labels = {"labels": result["labels"]} if "labels" in result else {}  # network runs: this ablation's names
    runner.write_tables(request, tracker, tables_dir, result["runs"], **labels)
    figures = render_ablation(ablation.name, Path(cfg.results_dir))
    minutes = (time.perf_counter() - started) / 60
    print(
        f"[bench run] {ablation.name}: {result.get('trained', 0)} trained ({result.get('stale', 0)} of them stale: "
        f"made by other code, redone), {result.get('reused', 0)} reused "
        f"({result.get('other_code', 0)} made by other code, kept by reuse=any), "
        f"{minutes:.1f} min; tables in {tables_dir}; figures: {[str(f) for f in figures]}",
        flush=True,
    )
    return result | {"tables": tables_dir, "figures": figures}


@hydra.main(config_path=str(CONF_DIR), config_name="run", version_base=None)
def hydra_main(cfg: DictConfig) -> None:
    main(cfg, list(HydraConfig.get().overrides.task))


def cli(args: list[str]) -> None:
    """`bench run ...`: hand the arguments to the Hydra app (keeps `--multirun`, launchers, sweeps)."""
    register_resolvers()
    hydra_args = list(args)
    if not any(a.startswith("hydra.run.dir=") for a in hydra_args):
        hydra_args += [
            "hydra.run.dir=${results_dir}/hydra/${now:%Y-%m-%d_%H-%M-%S}",
            "hydra.sweep.dir=${results_dir}/hydra/multirun-${now:%Y-%m-%d_%H-%M-%S}",
        ]
    sys.argv = ["bench run", *hydra_args]
    hydra_main()
