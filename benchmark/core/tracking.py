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
import socket
import subprocess
import tempfile
from collections import Counter
from collections.abc import Iterator, Mapping, Sequence
from pathlib import Path
from typing import Any, NamedTuple

import pandas as pd
from filelock import FileLock

from benchmark.core.code_digest import code_digest
from benchmark.core.config import to_plain
from methods.fsutil import atomic_open

os.environ.setdefault("MLFLOW_DISABLE_TELEMETRY", "true")
os.environ.setdefault("MLFLOW_ENABLE_ARTIFACTS_PROGRESS_BAR", "false")

__all__ = [
    "Tracker",
    "Tally",
    "claim_run",
    "RunKey",
    "config_hash",
    "run_key",
    "keyed_run",
    "NOT_RESULT_KEYS",
    "REUSE_RULES",
    "git_sha",
    "write_table_atomic",
    "LONG_COLUMNS",
]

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
        "sample_data",
        "run_dir",
        "root",
        "input_dir",
        "out_dir",
        "jax_cache_dir",
        "cache_dir",
        "ship",  # `bench pretrain pretrain.ship=true` copies the file into the package; the file is the same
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
    return config_hash(_result_keys(to_plain(config)))


class RunKey(NamedTuple):
    """What a run is found by: its config (:func:`run_key`) and the code it ran (`benchmark.core.code_digest`).

    Attributes:
        config: the config part, 16 hex digits.
        code: the code digest of ``roots`` without ``exclude``.
        roots, exclude: the modules the code digest was taken over (recorded, so tables can tell whether a
            run's code is still the current code).
    """

    config: str
    code: str
    roots: tuple[str, ...] = ()
    exclude: tuple[str, ...] = ()

    @property
    def full(self) -> str:
        """The ``config_hash`` tag: config and code together."""
        return config_hash({"config": self.config, "code": self.code})


def keyed_run(config: Any, roots: Sequence[str], exclude: Sequence[str] = ()) -> RunKey:
    """The `RunKey` of a run: :func:`run_key` of its config and the digest of the code it depends on."""
    return RunKey(run_key(config), code_digest(roots, exclude), tuple(roots), tuple(sorted(set(exclude))))


# `reuse=code` (default): reuse a finished run only if config and code match; a run made by other code is
# stale and redone. `reuse=any`: reuse a finished run with the same config whatever code made it (the tables
# then mark its rows `code_current=False`).
REUSE_RULES = ("code", "any")


def git_sha(repo: Path | None = None) -> str:
    """The checkout's commit (with ``-dirty`` when the work tree has changes); ``unknown`` outside git."""
    repo = repo or Path(__file__).resolve().parents[2]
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


def _process_alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # alive, another user's
        return True
    return True


class Tracker:
    """Thin wrapper over `mlflow.MlflowClient` for the suite's run bookkeeping.

    Safe for several processes on one results folder (parallel `bench run`, Hydra multirun jobs): the store
    is created under a file lock, each run key is claimed under its own lock (:meth:`claim`: the same key is
    never run twice at once; the second waits and then finds the finished run), and runs left RUNNING by a
    process of this machine that is gone are marked KILLED when a tracker opens the store.
    """

    def __init__(self, results_dir: str | os.PathLike, tracking_uri: str | None = None):
        # lazy: mlflow; the ablations import this module for tables and keys alone
        import mlflow

        self.results_dir = Path(results_dir)
        self.results_dir.mkdir(parents=True, exist_ok=True)
        self.tracking_uri = (
            tracking_uri
            or os.environ.get("MLFLOW_TRACKING_URI")
            or (f"sqlite:///{(self.results_dir / 'mlflow.db').resolve()}")
        )
        with FileLock(self._lock_path("store")):  # a new SQLite store's schema migrations run once
            self.client = mlflow.MlflowClient(tracking_uri=self.tracking_uri)
            self.client.search_experiments(max_results=1)
            self.killed = self.mark_dead_runs_killed()

    def _lock_path(self, name: str) -> Path:
        folder = self.results_dir / "locks"
        folder.mkdir(parents=True, exist_ok=True)
        return folder / f"{name}.lock"

    @contextlib.contextmanager
    def claim(self, key: str) -> Iterator[None]:
        """Hold the lock of one run key (`RunKey.full`) while it is looked up and, if missing, run."""

        with FileLock(self._lock_path(f"run-{key}")):
            yield

    def mark_dead_runs_killed(self) -> int:
        """Runs left RUNNING by a process of this host that is gone: marked KILLED. Returns how many."""
        experiments = [e.experiment_id for e in self.client.search_experiments()]
        if not experiments:
            return 0
        count = 0
        host = socket.gethostname()
        for run in self.client.search_runs(experiments, "attributes.status = 'RUNNING'", max_results=50000):
            tags = run.data.tags
            if tags.get("host") == host and tags.get("pid", "").isdigit() and not _process_alive(int(tags["pid"])):
                self.client.set_terminated(run.info.run_id, "KILLED")
                count += 1
        return count

    def experiment_id(self, name: str) -> str:
        experiment = self.client.get_experiment_by_name(name)
        if experiment is not None:
            return experiment.experiment_id

        with FileLock(self._lock_path("experiments")):  # two processes creating the same experiment
            experiment = self.client.get_experiment_by_name(name)
            if experiment is not None:
                return experiment.experiment_id
            artifacts = (self.results_dir / "artifacts" / name).resolve()
            location = artifacts.as_uri() if self.tracking_uri.startswith("sqlite") else None
            return self.client.create_experiment(name, artifact_location=location)

    def finished_run(self, experiment: str | None, key: str, tag: str = "config_hash"):
        """The newest FINISHED run of `experiment` (None: of any experiment) whose ``tag`` is `key`."""
        ids = (
            [self.experiment_id(experiment)]
            if experiment is not None
            else [e.experiment_id for e in self.client.search_experiments()]
        )
        if not ids:
            return None
        runs = self.client.search_runs(
            ids,
            filter_string=f"tags.{tag} = '{key}' and attributes.status = 'FINISHED'",
            order_by=["attributes.start_time DESC"],
            max_results=1,
        )
        return runs[0] if runs else None

    def lookup(self, experiment: str | None, key: RunKey, reuse: str = "code") -> tuple[Any, str]:
        """The finished run to reuse for ``key`` and why: ``(run, "reused")``, ``(run, "other-code")`` (same
        config, other code, ``reuse=any``), ``(None, "stale")`` (same config, other code: redo it) or
        ``(None, "new")``."""
        if reuse not in REUSE_RULES:
            raise ValueError(f"reuse={reuse!r}: expected one of {list(REUSE_RULES)}")
        run = self.finished_run(experiment, key.full)
        if run is not None:
            return run, "reused"
        other = self.finished_run(experiment, key.config, tag="config_key")
        if other is None:
            return None, "new"
        return (other, "other-code") if reuse == "any" else (None, "stale")

    def finished_runs(self, experiment: str) -> list:
        experiment_obj = self.client.get_experiment_by_name(experiment)
        if experiment_obj is None:
            return []
        return self.client.search_runs(
            [experiment_obj.experiment_id], filter_string="attributes.status = 'FINISHED'", max_results=50000
        )

    @contextlib.contextmanager
    def run(self, experiment: str, name: str, key: RunKey, params: Mapping[str, Any]) -> Iterator[RunLog]:
        """Open a run tagged with its key (config and code) and the git SHA; FINISHED only if the body completes.

        An exception (or Ctrl-C) marks it FAILED / KILLED, so it is never reused as finished.
        """
        tags = {
            "config_hash": key.full,
            "config_key": key.config,
            "code_digest": key.code,
            "code_modules": json.dumps({"roots": list(key.roots), "exclude": list(key.exclude)}),
            "git_sha": git_sha(),
            "mlflow.runName": name,
            "host": socket.gethostname(),
            "pid": str(os.getpid()),
        }
        run = self.client.create_run(self.experiment_id(experiment), run_name=name, tags=tags)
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

    def csv(self, frame: pd.DataFrame, name: str) -> None:
        """Log a DataFrame as the CSV artifact ``name``."""
        with tempfile.TemporaryDirectory() as tmp:
            path = Path(tmp) / name
            frame.to_csv(path, index=False)
            self.client.log_artifact(self.run_id, str(path))

    def params(self, values: Mapping[str, Any]) -> None:
        for name, value in values.items():
            self.client.log_param(self.run_id, name, str(value)[:6000])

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


class Tally:
    """How an ablation's runs went: trained (``new``), ``stale`` (a finished run of the same config was made by
    other code: redone), ``reused`` and ``other-code`` (reused under ``reuse=any``)."""

    def __init__(self):
        self.counts: Counter = Counter()

    def add(self, status: str) -> None:
        self.counts[status] += 1

    def as_dict(self) -> dict:
        c = self.counts
        return {"trained": c["new"] + c["stale"], "reused": c["reused"] + c["other-code"], "stale": c["stale"],
                "other_code": c["other-code"]}  # fmt: skip


@contextlib.contextmanager
def claim_run(tracker: Tracker, experiment: str | None, key: RunKey, reuse: str, tally: Tally) -> Iterator[str | None]:
    """Hold ``key``'s lock and yield the ``config_hash`` of the finished run to reuse, or None: then the body
    runs it while the lock is held, so concurrent invocations never run the same key twice (the second waits,
    then reuses). Counted in ``tally``; a stale run (same config, other code) is announced and redone, and
    reused under ``reuse=any``."""
    with tracker.claim(key.full):
        run, status = tracker.lookup(experiment, key, reuse)
        tally.add(status)
        if status == "stale":
            print("[bench run] stale: a finished run of this config was made by other code; redoing it", flush=True)
        yield run.data.tags["config_hash"] if run is not None else None
