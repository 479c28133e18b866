"""`bench`: the suite's command line. Each verb composes a Hydra config and hands it to one function.

    bench list                                   registered names, grouped by kind
    bench data make dataset=<name> [seed=0]      generate a synthetic dataset under data_root
    bench data show dataset=<name>               load a dataset and print its summary
    bench train method=<name> [dataset=...] [profile=smoke|cpu|paper] [seeds=[0,1,2]]
                                                 train a network method, predict labeled frames and videos
    bench run ablation=<name> [profile=...] [dataset=...] [--multirun ...]
                                                 one paper figure's ablation end to end (MLflow, tables, figure)
    bench figures [ablation=<name>] [results_dir=results]
                                                 re-render figures and summary tables from logged tables only
    bench smooth input_dir=... views=[...] postprocess=<name> out_dir=...
                                                 post-process ensemble prediction CSVs
    bench perf                                   speed benchmarks

Every verb accepts `data_root=` and `results_dir=` and any other `key=value` Hydra override.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path

from benchmark.config import REGISTRY_GROUPS, compose, registered

# verb -> (root config, "module:function"); the config group folders are the registry (STYLE 1)
VERBS = {
    "train": ("train", "benchmark.train:main"),
    "figures": ("figures", "figures:main"),
    "smooth": ("smooth", "benchmark.smooth:main"),
    "perf": ("perf", "benchmark.perf:main"),
}
# groups whose `group=<name>` choice each verb checks against the registry before composing
CHOICES = {
    "data": ("dataset",),
    "run": ("dataset", "ablation", "profile", "backbone"),
    "train": ("dataset", "method", "profile", "backbone"),
    "figures": ("ablation",),
    "smooth": ("postprocess",),
    "perf": (),
}

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")


def _cmd_list(args: list[str]) -> None:
    if args:
        raise SystemExit(f"bench list takes no arguments, got {args}")
    for kind, group in REGISTRY_GROUPS.items():
        names = registered(group)
        if names:
            print(f"{kind}:")
            for name in names:
                print(f"  {name}")


def _cmd_data(args: list[str]) -> None:
    if not args or args[0] not in ("make", "show"):
        raise SystemExit("usage: bench data make|show dataset=<name> [data_root=<dir>] [seed=<int>]")
    action, overrides = args[0], args[1:]
    _check_choices(overrides, CHOICES["data"])
    cfg = compose("config", overrides)
    if action == "make":
        if cfg.dataset.kind != "synthetic":
            raise SystemExit(
                f"dataset {cfg.dataset.name!r} is real data, not generated: lay it out as "
                f"datasets/{cfg.dataset.name}/README.md describes (synthetic ones: {_synthetic_names()})"
            )
        from benchmark.synthetic import make_dataset

        summary = make_dataset(cfg.dataset, Path(cfg.dataset.root), seed=int(cfg.seed), progress=True)
        print(summary)
    else:
        from benchmark.loaders import load_dataset

        dataset = load_dataset(cfg.dataset)
        print(dataset.describe() if hasattr(dataset, "describe") else dataset)


def _synthetic_names() -> list[str]:
    return [n for n in registered("dataset") if n.startswith("synth-")]


def _check_choices(overrides: list[str], groups: tuple[str, ...]) -> None:
    """Refuse an unknown `group=<name>` with the closest registered names (before Hydra's longer error)."""
    import difflib

    for item in overrides:
        key, _, value = item.partition("=")
        group = key.lstrip("+~")
        if group in groups and value:
            names = registered(group)
            if value not in names:
                close = difflib.get_close_matches(value, names, n=3) or names
                raise SystemExit(f"unknown {group} {value!r}; did you mean {close}?")


def main(argv: list[str] | None = None) -> None:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help", "help"):
        print(__doc__)
        return
    verb, args = argv[0], argv[1:]
    if verb == "list":
        _cmd_list(args)
    elif verb == "data":
        _cmd_data(args)
    elif verb == "run":
        _check_choices(args, CHOICES["run"])
        from benchmark.run import cli

        cli(args)
    elif verb in VERBS:
        config_name, target = VERBS[verb]
        module_name, function = target.split(":")
        _check_choices(args, CHOICES[verb])
        cfg = compose(config_name, args)
        getattr(importlib.import_module(module_name), function)(cfg)
    else:
        raise SystemExit(f"unknown verb {verb!r}; verbs: list, data, run, {', '.join(VERBS)}")


if __name__ == "__main__":
    main()
