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
    bench smooth input_dir=... views=[...] method=... out_dir=...
                                                 post-process ensemble prediction CSVs
    bench perf                                   speed benchmarks

Every verb accepts `data_root=` and `results_dir=` and any other `key=value` Hydra override.
"""

from __future__ import annotations

import importlib
import os
import sys
from pathlib import Path

CONF_DIR = Path(__file__).resolve().parent / "conf"
REPO_ROOT = Path(__file__).resolve().parents[1]
REGISTRY_GROUPS = {"datasets": "dataset", "methods": "method", "backbones": "backbone", "ablations": "ablation"}
# verb -> (config name, "module:function", plain keys); the config group folders are the registry
# (STYLE 1). A plain key shares its name with a config group (`bench smooth method=eks_linear` is not
# a `conf/method/` network), so it is set after composing instead of being read as a group choice.
VERBS = {
    "train": ("train", "benchmark.train:main", ()),
    "figures": ("figures", "figures:main", ()),
    "smooth": ("smooth", "benchmark.smooth:main", ("method",)),
    "perf": ("perf", "benchmark.perf:main", ()),
}

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")


def registered(group: str) -> list[str]:
    """Names of a config group: the yaml files in `benchmark/conf/<group>/`."""
    folder = CONF_DIR / group
    return sorted(p.stem for p in folder.glob("*.yaml")) if folder.is_dir() else []


def register_resolvers() -> None:
    """``${repo_root:}``: the checkout's root, so default paths work from any working directory."""
    from omegaconf import OmegaConf

    if not OmegaConf.has_resolver("repo_root"):
        OmegaConf.register_new_resolver("repo_root", lambda: str(REPO_ROOT))


def compose(config_name: str, overrides: list[str], plain: tuple[str, ...] = ()):
    """Compose `conf/<config_name>.yaml` with command-line overrides (Hydra compose API).

    Args:
        config_name: the root config.
        overrides: ``key=value`` Hydra overrides.
        plain: keys set as ordinary values after composing (see `VERBS`).
    """
    from hydra import compose as hydra_compose
    from hydra import initialize_config_dir
    from hydra.core.global_hydra import GlobalHydra
    from omegaconf import OmegaConf

    register_resolvers()
    late = [o for o in overrides if o.split("=", 1)[0] in plain]
    overrides = [o for o in overrides if o not in late]
    if GlobalHydra.instance().is_initialized():  # inside a Hydra app (`bench run`): same config folder
        cfg = hydra_compose(config_name=config_name, overrides=overrides)
    else:
        with initialize_config_dir(config_dir=str(CONF_DIR), version_base=None):
            cfg = hydra_compose(config_name=config_name, overrides=overrides)
    for item in late:
        key, value = item.split("=", 1)
        OmegaConf.update(cfg, key, value, merge=False)
    return cfg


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
    _check_choice(overrides, "dataset")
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


def _check_choice(overrides: list[str], group: str) -> None:
    """Refuse an unknown `group=<name>` with the closest registered names (before Hydra's longer error)."""
    import difflib

    for item in overrides:
        key, _, value = item.partition("=")
        if key.lstrip("+~") == group and value:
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
        for group in ("dataset", "ablation", "profile", "backbone"):
            _check_choice(args, group)
        from benchmark.run import cli

        cli(args)
    elif verb in VERBS:
        config_name, target, plain = VERBS[verb]
        module_name, function = target.split(":")
        for group in ("dataset", "method", "ablation", "profile"):
            if group not in plain:
                _check_choice(args, group)
        cfg = compose(config_name, args, plain)
        getattr(importlib.import_module(module_name), function)(cfg)
    else:
        raise SystemExit(f"unknown verb {verb!r}; verbs: list, data, run, {', '.join(VERBS)}")


if __name__ == "__main__":
    main()
