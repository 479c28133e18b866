"""`bench data make dataset=<name> [data_root=datasets] [dataset.synthetic.seed=0] [--force]`: render a synthetic
dataset in the Lightning Pose layout under ``<data_root>/<name>/`` and print its summary (an existing folder of
another config or seed is never replaced without ``--force``).

`bench data show dataset=<name>`: load a dataset, real or synthetic, and print its summary."""

from __future__ import annotations

from pathlib import Path

from benchmark.commands.choices import CHOICES, check_choices
from benchmark.core.config import compose, registered


def main(args: list[str]) -> None:
    """`bench data make|show dataset=<name> ...`."""
    if not args or args[0] not in ("make", "show"):
        raise SystemExit("usage: bench data make|show dataset=<name> [data_root=<dir>] [seed=<int>] [--force]")
    action, overrides = args[0], [a for a in args[1:] if a != "--force"]
    force = "--force" in args[1:]
    check_choices(overrides, CHOICES["data"])
    cfg = compose("config", overrides)
    # lazy: the dataset schema brings OmegaConf and the loaders (numpy); the CLI imports this module at start
    from benchmark.commands.checks import check_composed

    check_composed(cfg, ["data_root"] if action == "make" else [])
    if action == "make":
        if cfg.dataset.kind != "synthetic":
            raise SystemExit(
                f"dataset {cfg.dataset.name!r} is real data, not generated: lay it out as "
                f"datasets/{cfg.dataset.name}/README.md describes (synthetic ones: {_synthetic_names()})"
            )
        # lazy: the generator and loaders bring OpenCV and jaxtyping; the CLI imports this at start
        from benchmark.network_run.shared import dataset_lock, synthetic_seed
        from benchmark.synthetic import make_dataset
        from benchmark.synthetic.record import check_synthetic_dataset

        # one name, one meaning in every verb: the generation seed is `dataset.synthetic.seed`; `seed=` is a
        # run's split and model seed (bench train, bench run)
        if any(o.split("=", 1)[0] == "seed" for o in overrides):
            raise SystemExit(
                "seed=: the dataset's generation seed is dataset.synthetic.seed=<n> (in every verb; seed= is the "
                "split and model seed of bench train and bench run)"
            )
        given = cfg.dataset.synthetic.get("seed", 0)
        if isinstance(given, bool) or not isinstance(given, int):
            raise SystemExit(f"dataset.synthetic.seed={given}: the generation seed must be an integer")
        seed = synthetic_seed(cfg.dataset)
        root = Path(str(cfg.dataset.root)).expanduser().absolute()
        with dataset_lock(root):
            if root.exists() and not force:  # never replaces a dataset silently
                check_synthetic_dataset(cfg.dataset, root, seed)
                print(f"bench data make: {root} already holds this dataset (same config and seed); --force regenerates")
                return
            summary = make_dataset(cfg.dataset, root, seed=seed, progress=True)
        print(summary)
    else:
        # lazy: the loaders bring numpy and jaxtyping; the CLI imports this module at start
        from benchmark.loaders import load_dataset

        dataset = load_dataset(cfg.dataset)
        print(dataset.describe() if hasattr(dataset, "describe") else dataset)


def _synthetic_names() -> list[str]:
    return [n for n in registered("dataset") if n.startswith("synth-")]
