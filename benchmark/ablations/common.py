"""Pieces every ablation runner shares: reading back finished runs and their artifacts, and the
datasets an ablation covers."""

from __future__ import annotations

import json
import tempfile
from collections.abc import Mapping, Sequence
from pathlib import Path

import pandas as pd

from benchmark.ablations.request import AblationRequest
from benchmark.core.code_digest import code_digest
from benchmark.core.config import compose
from benchmark.core.sentinels import ALL
from benchmark.core.tracking import Tally, Tracker, claim_run, write_table_atomic

__all__ = [
    "Tally",
    "claim_run",
    "code_current",
    "runs_for",
    "load_csv_artifact",
    "concat_artifacts",
    "run_label",
    "write_long_table",
    "write_run_tables",
    "write_panel_tables",
    "ablation_datasets",
    "log_csv",
    "member_predictions",
    "paired_claims",
]


def code_current(run) -> bool | None:
    """Whether a finished run's code digest is that of today's code (None: recorded without one)."""
    recorded, modules = run.data.tags.get("code_digest"), run.data.tags.get("code_modules")
    if not recorded or not modules:
        return None
    modules = json.loads(modules)
    return code_digest(modules["roots"], modules["exclude"]) == recorded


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


def run_label(run, labels: Mapping[str, str] | None) -> str:
    """What an invocation calls a finished run: its label in ``labels`` (config hash -> name), else the method
    name the run was trained under."""
    return (labels or {}).get(run.data.tags.get("config_hash"), run.data.params.get("method"))


def concat_artifacts(tracker: Tracker, runs: list, name: str, labels: Mapping[str, str] | None = None) -> pd.DataFrame:
    """One CSV artifact of every run, stacked (``method`` renamed by ``labels``, as in `write_long_table`)."""
    frames = [load_csv_artifact(tracker, run, name) for run in runs]
    if labels:
        frames = [f.assign(method=run_label(run, labels)) for f, run in zip(frames, runs)]
    return pd.concat(frames, ignore_index=True)


def write_long_table(tracker: Tracker, runs: list, path, labels: Mapping[str, str] | None = None) -> pd.DataFrame:
    """The runs' long-format metrics tables, written atomically and returned. Every row carries its run's git
    SHA, config hash, code digest, whether that code is today's (``code_current``: False for rows a
    ``reuse=any`` invocation took from runs made by other code) and whether its backbone was pretrained
    on labels of the dataset's own animal (``in_domain``, `benchmark.network_run.pretrain.check_in_domain`). ``labels``
    (config hash -> name) renames a run's ``method`` to what this invocation calls it (a run another ablation or
    `bench train` made)."""
    tables = []
    for run in runs:
        table = tracker.load_table(run).assign(
            git_sha=run.data.tags.get("git_sha"),
            config_hash=run.data.tags.get("config_hash"),
            code_digest=run.data.tags.get("code_digest"),
            code_current=code_current(run),
            in_domain=str(run.data.params.get("in_domain", False)) == "True",
        )
        tables.append(table.assign(method=run_label(run, labels)) if labels else table)
    table = pd.concat(tables, ignore_index=True)
    write_table_atomic(table, path)
    return table


def write_run_tables(tracker: Tracker, keys: list[str], tables_dir, artifacts: tuple[str, ...] = ()) -> list:
    """An ablation's tables from the finished runs of ``keys``: ``metrics.csv`` (the long format) and each
    named CSV artifact stacked over the runs. Writes nothing when no run finished; returns the runs."""
    runs = runs_for(tracker, keys)
    if runs:
        write_long_table(tracker, runs, tables_dir / "metrics.csv")
        for name in artifacts:
            write_table_atomic(concat_artifacts(tracker, runs, name), tables_dir / name)
    return runs


def paired_claims(
    metrics: pd.DataFrame,
    pairs: Sequence[tuple[str, str]],
    metric_names: Sequence[str] = ("pixel_error",),
    shared: Sequence[str] = (),
) -> pd.DataFrame:
    """The paired differences by seed, ``method - baseline``, of each metric's overall rows (all views, all
    keypoints) of a long metrics table, with 95% t intervals (`benchmark.evaluation.metrics.paired_differences`);
    one row per (claim, metric, dataset, n_train), the metric in a ``metric`` column.

    ``shared``: methods with one value for the whole comparison rather than one per seed (the ensemble's EKS
    output, made from every member). Each is paired with every seed of the method it is compared with, so the
    interval then spans that side's seeds only.
    """
    # lazy: benchmark.evaluation brings scipy and jaxtyping; only claim tables need it
    from benchmark.evaluation.metrics import paired_differences

    overall = metrics[(metrics["view"] == ALL) & (metrics["keypoint"] == ALL)]
    tables = []
    for metric in metric_names:
        rows = overall[overall["metric"] == metric]
        for method, baseline in pairs:
            part = rows[rows["method"].isin([method, baseline])]
            for name, other in ((method, baseline), (baseline, method)):
                if name in shared and other not in shared:
                    one = part[part["method"] == name]
                    seeds = part.loc[part["method"] == other, "seed"].unique()
                    part = pd.concat([part[part["method"] != name], *(one.assign(seed=s) for s in seeds)])
            table = paired_differences(part, [(method, baseline)])
            if len(table):
                tables.append(table.assign(metric=metric))
    if not tables:
        return paired_differences(overall.iloc[:0], []).assign(metric=pd.Series(dtype=str))
    return pd.concat(tables, ignore_index=True)


PANEL_TABLES = ("panel_traces.csv", "panel_frames.csv", "panel_s_traces.csv")  # `benchmark.ablations.panels`


def write_panel_tables(tracker: Tracker, keys: list[str], tables_dir) -> list[str]:
    """The qualitative panels' tables (`benchmark.ablations.panels`) of the finished panel runs among ``keys``
    (the runs whose ``method`` param is ``panels``); returns the other keys."""
    # lazy: benchmark.ablations.panels brings scipy and jaxtyping; only panel tables need it
    from benchmark.ablations.panels import PANEL_METHOD

    runs = [r for r in runs_for(tracker, keys) if r.data.params.get("method") == PANEL_METHOD]
    if runs:
        for name in PANEL_TABLES:
            write_table_atomic(concat_artifacts(tracker, runs, name), tables_dir / name)
    panels = {r.data.tags["config_hash"] for r in runs}
    return [k for k in keys if k not in panels]


def member_predictions(tracker: Tracker, key: str, part: str, views: list[str]):
    """A finished network run's predictions of ``part`` (``test``, ``video_<session>``, ...) from its
    MLflow artifacts: ``(N, V, K, 2)`` coordinates and ``(N, V, K)`` likelihoods."""
    # lazy: the prediction loaders bring jaxtyping; the smoothing and scaling ablations never load it
    from benchmark.loaders.predictions import load_ensemble

    run = tracker.finished_run(None, key)
    with tempfile.TemporaryDirectory() as tmp:
        files = {
            v: tracker.client.download_artifacts(run.info.run_id, f"predictions/{part}_{v}.csv", tmp) for v in views
        }
        xy, likelihood, _, _ = load_ensemble({key: files}, views, rows_by_view=True)
    return xy[0], likelihood[0]


def log_csv(log, frame: pd.DataFrame, name: str) -> None:
    """Log a DataFrame as a CSV artifact of the open run."""
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / name
        frame.to_csv(path, index=False)
        log.files([path])


def ablation_datasets(req: AblationRequest) -> list:
    """Dataset configs the ablation covers: its own `datasets` list, unless the user named `dataset=`.

    Each is composed through ``run.yaml`` with the user's other overrides, so the profile's settings
    (e.g. the smoke profile's tiny synthetic sizes and data root) apply to every dataset alike.
    """
    named = any(o.split("=", 1)[0].lstrip("+") == "dataset" for o in req.overrides)
    if named or not req.settings.get("datasets"):
        return [req.dataset]
    rest = [o for o in req.overrides if not o.split("=", 1)[0].lstrip("+").startswith("dataset")]
    profile = req.profile_name
    if profile and not any(o.startswith("profile=") for o in rest):
        rest.append(f"profile={profile}")
    return [compose("run", [*rest, f"dataset={name}"]).dataset for name in req.settings.datasets]
