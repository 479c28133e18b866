"""Copy an ablation's tables, summary and figures from a results folder into the committed evidence.

    python scripts/publish_results.py <ablation> [--results results] [--out docs/results] [--name <folder>]

Writes ``<out>/<name>/`` (default name: the ablation's) with every CSV of ``<results>/tables/<ablation>/``, the
rendered ``<ablation>*`` figures and summary of ``<results>/figures/``, and ``runs.csv``: each run's method,
dataset, seed, n_train, git SHA and config hash (from ``metrics.csv``), so every number the README cites can
be traced to the code that made it. `bench figures results_dir=docs/results` re-renders the folder.
"""

from __future__ import annotations

import argparse
import shutil
from pathlib import Path

import pandas as pd


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("ablation")
    parser.add_argument("--results", type=Path, default=Path("results"))
    parser.add_argument("--out", type=Path, default=Path("docs/results"))
    parser.add_argument("--name", default=None, help="folder name under --out (default: the ablation's)")
    args = parser.parse_args()
    tables = args.results / "tables" / args.ablation
    if not (tables / "metrics.csv").is_file():
        raise SystemExit(f"{tables}: no metrics.csv (run `bench run ablation={args.ablation}` first)")
    out = args.out / (args.name or args.ablation)
    out.mkdir(parents=True, exist_ok=True)
    for csv in sorted(tables.glob("*.csv")):
        shutil.copy2(csv, out / csv.name)
    for figure in sorted((args.results / "figures").glob(f"{args.ablation}*")):
        if figure.is_file():
            # the summary under the folder's name, as `bench figures results_dir=docs/results` re-renders it
            name = f"{out.name}_summary.md" if figure.name == f"{args.ablation}_summary.md" else figure.name
            shutil.copy2(figure, out / name)
    metrics = pd.read_csv(tables / "metrics.csv")
    keys = [c for c in ("method", "dataset", "seed", "n_train", "git_sha", "config_hash", "in_domain") if c in metrics]
    metrics[keys].drop_duplicates().to_csv(out / "runs.csv", index=False)
    print(f"{out}: " + ", ".join(sorted(p.name for p in out.iterdir())))


if __name__ == "__main__":
    main()
