"""MLflow tracking: one MLflow run per (method, dataset, seed, n_train), keyed by a config hash.

The store defaults to SQLite at ``<results_dir>/mlflow.db`` (no server; telemetry off); any
``MLFLOW_TRACKING_URI`` in the environment wins, so a lab can point the suite at a shared server.
A run already FINISHED with the same config hash is reused; a run that died (status RUNNING with
no live process, FAILED or KILLED) never counts as finished and is redone.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import subprocess
import tempfile
from collections.abc import Iterator, Mapping
from pathlib import Path
from typing import Any

import pandas as pd

from methods.fsutil import atomic_open

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")

__all__ = ["Tracker", "config_hash", "run_key", "NOT_RESULT_KEYS", "git_sha", "write_table_atomic", "LONG_COLUMNS"]

LONG_COLUMNS = ["method", "dataset", "seed", "n_train", "view", "keypoint", "metric", "value"]
_TABLE_ARTIFACT = "metrics_long.csv"


def config_hash(config: Mapping[str, Any]) -> str:
    """A stable 16-hex-digit hash of a (resolved, JSON-serializable) config: key order does not matter."""
    canonical = json.dumps(config, sort_keys=True, default=str, separators=(",", ":"))
    return hashlib.sha256(canonical.encode()).hexdigest()[:16]


# The keys that cannot change a result: where things are read and written, how progress is shown, which
# devices do the work. `run_key` drops them at any depth; every other key of a run's config is in its key
# (tests/benchmark/test_run_key.py changes each one and checks that the key changes).
NOT_RESULT_KEYS = frozenset(
    {
        "data_root",
        "results_dir",
        "shared_data",
        "run_dir",
        "root",
        "input_dir",
        "out_dir",
        "jax_cache_dir",
        "hydra",
        "progress",
        "num_workers",
        "accelerator",
        "devices",
        "strategy",
        "num_nodes",
        "distill_keep_fraction",  # a dataset's distillation share: distillation keys its N_f itself
    }
)


def _result_keys(node: Any) -> Any:
    if isinstance(node, Mapping):
        return {k: _result_keys(v) for k, v in node.items() if k not in NOT_RESULT_KEYS}
    if isinstance(node, (list, tuple)):
        return [_result_keys(v) for v in node]
    return node


def run_key(config: Any) -> str:
    """The key a run is found by: :func:`config_hash` of its composed config (an OmegaConf node or plain
    mapping, resolved) without :data:`NOT_RESULT_KEYS`. Every runner derives its keys here."""
    from benchmark.config import to_plain

    return config_hash(_result_keys(to_plain(config)))


def git_sha(repo: Path | None = None) -> str:
    """The checkout's commit (with ``-dirty`` when the work tree has changes); ``unknown`` outside git."""
    repo = repo or Path(__file__).resolve().parents[1]
    try:
        sha = subprocess.run(["git", "rev-parse", "HEAD"], cwd=repo, capture_output=True, text=True, check=True)
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=repo,
            capture_output=True,
            text=True,
            check=True,
        )
        return sha.stdout.strip() + ("-dirty" if dirty.stdout.strip() else "")
    except (OSError, subprocess.CalledProcessError):
        return "unknown"


def write_table_atomic(frame: pd.DataFrame, path: Path) -> Path:
    """Write a CSV via a temporary file in the same folder and `os.replace`: readers never see half a table."""
    path = Path(path)
    with atomic_open(path, "w", encoding="utf-8", newline="") as handle:
        frame.to_csv(handle, index=False)
    return path


class Tracker:
    """Thin wrapper over `mlflow.MlflowClient` for the suite's run bookkeeping."""

    def __init__(self, results_dir: str | os.PathLike, tracking_uri: str | None = None):
        import mlflow

        self.results_dir = Path(results_dir)
        self.results_dir.mkdir(parents=True, exist_ok=True)
        self.tracking_uri = (
            tracking_uri
            or os.environ.get("MLFLOW_TRACKING_URI")
            or (f"sqlite:///{(self.results_dir / 'mlflow.db').resolve()}")
        )
        self.client = mlflow.MlflowClient(tracking_uri=self.tracking_uri)

    def experiment_id(self, name: str) -> str:
        experiment = self.client.get_experiment_by_name(name)
        if experiment is not None:
            return experiment.experiment_id
        artifacts = (self.results_dir / "artifacts" / name).resolve()
        location = artifacts.as_uri() if self.tracking_uri.startswith("sqlite") else None
        return self.client.create_experiment(name, artifact_location=location)

    def finished_run(self, experiment: str | None, key: str):
        """The newest FINISHED run of `experiment` (None: of any experiment) whose ``config_hash`` is `key`."""
        ids = (
            [self.experiment_id(experiment)]
            if experiment is not None
            else [e.experiment_id for e in self.client.search_experiments()]
        )
        if not ids:
            return None
        runs = self.client.search_runs(
            ids,
            filter_string=f"tags.config_hash = '{key}' and attributes.status = 'FINISHED'",
            order_by=["attributes.start_time DESC"],
            max_results=1,
        )
        return runs[0] if runs else None

    def finished_runs(self, experiment: str) -> list:
        experiment_obj = self.client.get_experiment_by_name(experiment)
        if experiment_obj is None:
            return []
        return self.client.search_runs(
            [experiment_obj.experiment_id], filter_string="attributes.status = 'FINISHED'", max_results=50000
        )

    @contextlib.contextmanager
    def run(self, experiment: str, name: str, key: str, params: Mapping[str, Any]) -> Iterator[RunLog]:
        """Open a run tagged with the config hash and git SHA; FINISHED only if the body completes.

        An exception (or Ctrl-C) marks it FAILED / KILLED, so it is never reused as finished.
        """
        run = self.client.create_run(
            self.experiment_id(experiment),
            run_name=name,
            tags={"config_hash": key, "git_sha": git_sha(), "mlflow.runName": name},
        )
        run_id = run.info.run_id
        for item, value in params.items():
            self.client.log_param(run_id, item, str(value)[:6000])
        try:
            yield RunLog(self.client, run_id)
        except KeyboardInterrupt:
            self.client.set_terminated(run_id, "KILLED")
            raise
        except BaseException:
            self.client.set_terminated(run_id, "FAILED")
            raise
        self.client.set_terminated(run_id, "FINISHED")

    def load_table(self, run) -> pd.DataFrame:
        """The long-format metrics table a finished run logged."""
        with tempfile.TemporaryDirectory() as tmp:
            local = self.client.download_artifacts(run.info.run_id, _TABLE_ARTIFACT, tmp)
            return pd.read_csv(local)


class RunLog:
    """What a run body logs: metrics, the long table, files."""

    def __init__(self, client, run_id: str):
        self.client, self.run_id = client, run_id

    def metrics(self, values: Mapping[str, float], step: int | None = None) -> None:
        for name, value in values.items():
            self.client.log_metric(self.run_id, name, float(value), step=step or 0)

    def table(self, frame: pd.DataFrame) -> None:
        missing = [c for c in LONG_COLUMNS if c not in frame.columns]
        if missing:
            raise ValueError(f"long metrics table lacks columns {missing}")
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / _TABLE_ARTIFACT
            frame.to_csv(path, index=False)
            self.client.log_artifact(self.run_id, str(path))

    def files(self, paths, artifact_path: str | None = None) -> None:
        for path in paths:
            self.client.log_artifact(self.run_id, str(path), artifact_path)
