"""Pieces every ablation runner shares: reading back finished runs and their artifacts, and the
datasets an ablation covers."""

from __future__ import annotations

import tempfile

import pandas as pd

from benchmark.tracking import Tracker

__all__ = [
    "runs_for",
    "load_csv_artifact",
    "concat_artifacts",
    "write_long_table",
    "write_run_tables",
    "ablation_datasets",
    "log_csv",
]


def runs_for(tracker: Tracker, keys: list[str]) -> list:
    """The finished runs of these config hashes (from any experiment), in the order given.

    An ablation's tables hold exactly the runs of its latest `bench run`: older runs with other
    settings stay in MLflow but never mix into the tables as extra "seeds".
    """
    runs = [tracker.finished_run(None, key) for key in dict.fromkeys(keys)]
    return [run for run in runs if run is not None]


def load_csv_artifact(tracker: Tracker, run, name: str, required: bool = True) -> pd.DataFrame | None:
    """A CSV a run logged as an artifact (None if absent and not `required`)."""
    with tempfile.TemporaryDirectory() as tmp:
        try:
            return pd.read_csv(tracker.client.download_artifacts(run.info.run_id, name, tmp))
        except Exception:
            if required:
                raise
            return None


def concat_artifacts(tracker: Tracker, runs: list, name: str) -> pd.DataFrame:
    """One CSV artifact of every run, stacked."""
    return pd.concat([load_csv_artifact(tracker, run, name) for run in runs], ignore_index=True)


def write_long_table(tracker: Tracker, runs: list, path) -> None:
    """The runs' long-format metrics tables, with each run's git SHA and config hash, written atomically."""
    from benchmark.tracking import write_table_atomic

    tables = [
        tracker.load_table(run).assign(
            git_sha=run.data.tags.get("git_sha"), config_hash=run.data.tags.get("config_hash")
        )
        for run in runs
    ]
    write_table_atomic(pd.concat(tables, ignore_index=True), path)


def write_run_tables(tracker: Tracker, keys: list[str], tables_dir, artifacts: tuple[str, ...] = ()) -> list:
    """An ablation's tables from the finished runs of ``keys``: ``metrics.csv`` (the long format) and each
    named CSV artifact stacked over the runs. Writes nothing when no run finished; returns the runs."""
    from benchmark.tracking import write_table_atomic

    runs = runs_for(tracker, keys)
    if runs:
        write_long_table(tracker, runs, tables_dir / "metrics.csv")
        for name in artifacts:
            write_table_atomic(concat_artifacts(tracker, runs, name), tables_dir / name)
    return runs


def log_csv(log, frame: pd.DataFrame, name: str) -> None:
    """Log a DataFrame as a CSV artifact of the open run."""
    from pathlib import Path

    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        frame.to_csv(path, index=False)
        log.files([path])


def ablation_datasets(cfg, overrides: list[str]) -> list:
    """Dataset configs the ablation covers: its own `datasets` list, unless the user named `dataset=`.

    Each is composed through ``run.yaml`` with the user's other overrides, so the profile's settings
    (e.g. the smoke profile's tiny synthetic sizes and data root) apply to every dataset alike.
    """
    from benchmark.config import compose

    named = any(o.split("=", 1)[0].lstrip("+") == "dataset" for o in overrides)
    if named or not cfg.ablation.get("datasets"):
        return [cfg.dataset]
    rest = [o for o in overrides if not o.split("=", 1)[0].lstrip("+").startswith("dataset")]
    profile = cfg.get("profile_name")
    if profile and not any(o.startswith("profile=") for o in rest):
        rest.append(f"profile={profile}")
    return [compose("run", [*rest, f"dataset={name}"]).dataset for name in cfg.ablation.datasets]
