"""The default-backbone choice of issue 33 (docs/results/backbone_choice/RULE.md), from finished `bench train` runs.

    python scripts/backbone_choice.py [--results results] [--out docs/results/backbone_choice]

Reads every ``networks/<preset>/mvt/*/n200/seed0-*/`` run (its ``config.json`` says which pretraining arm made its
backbone, its ``summary.json`` what it scored) and writes

    arms.csv     one row per (preset, arm): validation error / validation mean-pose error (the rule's measure),
                 test error and ratio, smallest per-view test slope, training seconds, backbone, git SHA
    choice.csv   per candidate arm: the mean validation ratio over the presets measured, which presets, the
                 rule's pick, and whether the choice is provisional (a candidate lacks a preset)

The rule reads validation rows only; the test columns are there to be reported, not chosen on.
"""

from __future__ import annotations

import argparse
import json
import subprocess
from pathlib import Path

import pandas as pd

PRESETS = ("synth-fly", "synth-mouse", "synth-chickadee")
CANDIDATES = ("generic", "mae", "leave_target_out")  # the rule's order of preference within 0.02
TIE = 0.02
STAGE_DROP = 1.5  # a candidate more than this times the best on synth-fly is not measured further


def arm_of(config: dict) -> str:
    """Which pretraining arm a run's composed config asks for."""
    backbone, pretrain = config["backbone"], config["pretrain"]
    if not backbone.get("pretrained", True):
        return "random"
    if backbone.get("weights") != "bench-pretrain":
        return f"weights:{Path(str(backbone.get('weights'))).name}"
    if pretrain["objective"] == "mae":
        return "mae"
    if list(pretrain["datasets"]) == ["synth-creatures"]:
        return "generic"
    return "leave_target_out" if pretrain.get("leave_out_target") else "in_domain"


def best_step(curve: list) -> int | None:
    """The step of the lowest validation error of a ``[[step, error], ...]`` curve."""
    return min(curve, key=lambda step_error: step_error[1])[0] if curve else None


def collect(results: Path) -> pd.DataFrame:
    rows = []
    for preset in PRESETS:
        for folder in sorted((results / "networks" / preset / "mvt").glob("*/n200/seed0-*")):
            if not (folder / "summary.json").is_file() or not (folder / "config.json").is_file():
                continue
            summary = json.loads((folder / "summary.json").read_text())
            config = json.loads((folder / "config.json").read_text())
            val, test = summary["mean_pose"]["val"], summary["mean_pose"]["test"]
            rows.append(
                {
                    "preset": preset,
                    "arm": arm_of(config),
                    "val_error": summary["pixel_error"]["val"],
                    "val_mean_pose": val["mean_pose_error"],
                    "val_ratio": val["pose_ratio"],
                    "val_best_step": best_step(summary["val_curve"]),
                    "test_error": summary["pixel_error"]["test"],
                    "test_mean_pose": test["mean_pose_error"],
                    "test_ratio": test["pose_ratio"],
                    "test_min_slope": min(test["pose_slope"].values()),
                    "train_seconds": round(summary["train_seconds"], 1),
                    "backbone_init": summary["backbone_init"],
                    "in_domain": summary.get("in_domain"),
                    "run_dir": str(folder),
                }
            )
    return pd.DataFrame(rows)


def run_sha(results: Path, run_dir: str) -> str:
    """The git SHA the MLflow store records for the run that wrote ``run_dir`` (``unknown`` without a store)."""
    # lazy: mlflow, only where the results hold an MLflow store
    import mlflow

    store = results / "mlflow.db"
    if not store.is_file():
        return "unknown"
    mlflow.set_tracking_uri(f"sqlite:///{store}")
    runs = mlflow.search_runs(experiment_names=["train"], filter_string="attributes.status = 'FINISHED'")
    summary = json.loads((Path(run_dir) / "summary.json").read_text())
    match = runs[runs.get("params.backbone_init", pd.Series(dtype=str)) == summary["backbone_init"]]
    return str(match["tags.git_sha"].iloc[0])[:12] if len(match) else "unknown"


def choose(arms: pd.DataFrame) -> pd.DataFrame:
    cand = arms[arms["arm"].isin(CANDIDATES)]
    fly = cand[cand["preset"] == "synth-fly"].set_index("arm")["val_ratio"]
    dropped = set(fly[fly > STAGE_DROP * fly.min()].index) if len(fly) else set()
    out = []
    for arm in CANDIDATES:
        mine = cand[cand["arm"] == arm]
        out.append(
            {
                "arm": arm,
                "mean_val_ratio": mine["val_ratio"].mean() if len(mine) else float("nan"),
                "presets": " ".join(sorted(mine["preset"])),
                "n_presets": len(mine),
                "dropped_on_fly": arm in dropped,
            }
        )
    table = pd.DataFrame(out)
    live = table[~table["dropped_on_fly"] & (table["n_presets"] > 0)]
    best = live["mean_val_ratio"].min()
    within = [a for a in CANDIDATES if a in set(live[live["mean_val_ratio"] <= best + TIE]["arm"])]
    pick = within[0] if within else None
    table["chosen"] = table["arm"] == pick
    table["provisional"] = bool((live["n_presets"] < len(PRESETS)).any())
    return table


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--results", type=Path, default=Path("results"))
    parser.add_argument("--out", type=Path, default=Path("docs/results/backbone_choice"))
    args = parser.parse_args()
    arms = collect(args.results)
    if arms.empty:
        raise SystemExit(f"{args.results}: no finished mvt seed-0 runs at n_train 200")
    arms["git_sha"] = [run_sha(args.results, d) for d in arms["run_dir"]]
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True)
    arms["table_sha"] = head.stdout.strip()
    args.out.mkdir(parents=True, exist_ok=True)
    arms.drop(columns=["run_dir"]).to_csv(args.out / "arms.csv", index=False, float_format="%.4f")
    table = choose(arms)
    table.to_csv(args.out / "choice.csv", index=False, float_format="%.4f")
    with pd.option_context("display.width", 200, "display.max_columns", 20):
        print(arms.drop(columns=["run_dir", "backbone_init"]).to_string(index=False, float_format="%.3f"))
        print(table.to_string(index=False, float_format="%.3f"))


if __name__ == "__main__":
    main()
