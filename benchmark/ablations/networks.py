"""Network ablations: train (or reuse) every (method, seed, n_train) of an ablation and score it.

Each run is one MLflow run keyed by the hash of its resolved training config (paths excluded), so
rerunning reuses finished runs and redoes interrupted ones. A run logs: metrics (mean test pixel
error, ...), the long-format table (docs/design.md §7), its per-entry test errors (`entries.csv`, with the
predicted x, y so the pooled e.s.d. can be computed later) and its prediction CSVs.
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import pandas as pd

from benchmark.ablations.common import (
    concat_artifacts,
    load_csv_artifact,
    paired_claims,
    run_label,
    runs_for,
    write_long_table,
)
from benchmark.ablations.request import AblationRequest
from benchmark.ablations.scaling import size_claims
from benchmark.ablations.view_traces import write_view_traces
from benchmark.core.config import compose, to_plain
from benchmark.core.progress import CommandProgress
from benchmark.core.sentinels import ALL
from benchmark.core.tracking import Tally, Tracker, write_table_atomic
from benchmark.evaluation.entries import (
    MEAN_POSE,
    pooled_esd,
)
from benchmark.evaluation.metrics import error_vs_esd, esd_thresholds
from benchmark.loaders.errors import SplitTooSmallError
from benchmark.network_run.shared import load_or_make_dataset, split_for_run
from benchmark.network_run.spec import RunSpec, execute_run

__all__ = ["plan_runs", "claims_table"]


def plan_runs(
    methods: Sequence[Any], seeds: Sequence[int], n_trains: Sequence[Any], user_overrides: Sequence[str]
) -> list[RunSpec]:
    """Cross methods x n_train x seeds. A method entry is a name or ``{name, label, overrides}``."""
    runs = []
    for entry in methods:
        if isinstance(entry, str):
            name, label, extra = entry, entry, []
        else:
            name, label, extra = entry["name"], entry.get("label", entry["name"]), list(entry.get("overrides", []))
        for n_train in n_trains:
            for seed in seeds:
                overrides = (*user_overrides, f"method={name}", *extra, f"seed={seed}", f"n_train={n_train}")
                runs.append(RunSpec(name, int(seed), n_train, tuple(overrides), label))
    return runs


# --------------------------------------------------------------------------- the runner of `bench run`


def _needs_calibration(train_cfg) -> bool:
    # lazy: Hydra; the ensemble, eks and distillation ablations import this module without it
    from hydra.utils import instantiate

    return bool(instantiate(train_cfg.method, _convert_="all").needs_calibration)


def _seeds_and_sizes(req: AblationRequest) -> tuple[list[int], list[Any]]:
    profile_run = req.profile_run
    seeds = req.default_seeds
    n_train = req.n_train
    if n_train is None:
        sizes = req.settings.get("n_train") or [profile_run.get("n_train", 200)]
    elif isinstance(n_train, (str, int)):
        sizes = [n_train]
    else:
        sizes = list(n_train)
    return [int(s) for s in seeds], list(sizes)


def _method_entries(req: AblationRequest) -> tuple[list[Any], list[str]]:
    """The ablation's method entries (``methods_by_profile.<profile>`` when the ablation lists the run's
    profile there, else ``methods``); `backbones` also adds the user's ``backbone=`` as one more entry."""
    # lazy: OmegaConf; the ensemble ablation imports this module without it
    from omegaconf import OmegaConf

    by_profile = req.settings.get("methods_by_profile") or {}
    chosen = by_profile.get(req.profile_name) if req.profile_name else None
    entries = OmegaConf.to_container(chosen if chosen is not None else req.settings.methods, resolve=True)
    if not req.settings.get("user_backbone_is_entry"):
        return entries, list(req.overrides)

    def key(o: str) -> str:
        return o.split("=", 1)[0].lstrip("+")

    user = [o for o in req.overrides if key(o) == "backbone" or key(o).startswith("backbone.")]
    rest = [o for o in req.overrides if o not in user]
    named = [o.split("=", 1)[1] for o in user if key(o) in ("backbone", "backbone.name")]
    if user:  # `backbone=<name>` (+ `backbone.weights=<file>` ...) is one more entry, not a change to all
        entries.append(
            {
                "name": req.settings.get("user_backbone_method", "svt"),
                "label": named[-1] if named else "user backbone",
                "overrides": user,
            }
        )
    return entries, rest


def run(req: AblationRequest, tracker: Tracker) -> dict[str, Any]:
    """Train or reuse every run of a network ablation, printing progress."""
    seeds, sizes = _seeds_and_sizes(req)
    entries, common = _method_entries(req)
    plan = plan_runs(entries, seeds, sizes, common)
    progress = CommandProgress("[bench run]", len(plan))
    tally = Tally()
    keys, skipped, too_big = [], set(), set()
    labels: dict[str, str] = {}  # config hash -> the label this ablation gives the run
    datasets: dict[str, Any] = {}  # loaded once per dataset config, not once per run
    planned_sizes = req.n_train is None  # the sizes come from the ablation (or profile), not the user
    started = time.perf_counter()
    for i, spec in enumerate(plan, 1):
        train_cfg = compose("train", list(spec.overrides))
        if _needs_calibration(train_cfg) and not train_cfg.dataset.get("calibrated"):
            if spec.name not in skipped:
                print(
                    f"[bench run] notice: {spec.name} needs calibration (3D augmentation / 3D loss); "
                    f"{train_cfg.dataset.name} is uncalibrated, so it is left out",
                    flush=True,
                )
                skipped.add(spec.name)
            continue
        ds = _dataset_of(train_cfg, datasets)
        if planned_sizes and not _split_holds(train_cfg, spec, ds):  # the ablation's own list, not the user's ask
            if (spec.n_train, spec.seed) not in too_big:
                print(
                    f"[bench run] notice: n_train={spec.n_train} is more than {train_cfg.dataset.name}'s training "
                    "split holds: left out of this ablation (ask n_train=all for every frame)",
                    flush=True,
                )
                too_big.add((spec.n_train, spec.seed))
            continue
        print(
            f"[bench run] {i}/{len(plan)} {spec.name} seed {spec.seed} n_train {spec.n_train} "
            f"(elapsed {(time.perf_counter() - started) / 60:.1f} min)",
            flush=True,
        )
        with progress.run(i, f"{spec.name} seed {spec.seed} n_train {spec.n_train}"):
            keys.append(execute_run(spec, train_cfg, tracker, req.name, reuse=req.reuse, tally=tally, ds=ds))
        labels[keys[-1]] = spec.name  # a run reused from another ablation or `bench train` gets this one's name
    return {"runs": keys, "labels": labels, "skipped": sorted(skipped), **tally.as_dict()}


def _dataset_of(train_cfg, loaded: dict[str, Any]):
    """The run's dataset, loaded at its first use in this invocation."""
    key = json.dumps(to_plain(train_cfg.dataset), sort_keys=True, default=str)
    if key not in loaded:
        loaded[key] = load_or_make_dataset(train_cfg.dataset)
    return loaded[key]


def _split_holds(train_cfg, spec: RunSpec, ds) -> bool:
    """Whether the run's split has ``n_train`` training frames (``all`` always fits)."""
    try:
        split_for_run(ds, train_cfg, spec.seed, train_cfg.n_train)
    except SplitTooSmallError:
        return False
    return True


def claims_table(req: AblationRequest, metrics: pd.DataFrame) -> pd.DataFrame:
    """The paired test-error differences by seed of the ablation's ``claims`` (``[method, baseline]`` pairs
    of the tables' method names; default: every method against the first), with 95% t intervals
    (`benchmark.ablations.common.paired_claims`); with ``size_claims: true``, also each method's consecutive
    training-set sizes (`benchmark.ablations.scaling`)."""
    claims = req.settings.get("claims")
    if claims is None:
        rows = metrics[(metrics["metric"] == "pixel_error") & (metrics["view"] == ALL)]
        names = list(dict.fromkeys(rows["method"]))
        claims = [(m, names[0]) for m in names[1:]]
    table = paired_claims(metrics, [(str(m), str(b)) for m, b in claims])
    if req.settings.get("size_claims"):  # data_scaling: each method at one n_train against the next smaller
        table = pd.concat([table, size_claims(metrics)], ignore_index=True)
    return table


def write_tables(
    req: AblationRequest, tracker: Tracker, tables_dir: Path, keys: list[str], labels: dict | None = None
) -> None:
    """Rebuild the ablation's tables from the finished runs of this invocation (`keys`; ``labels``: config
    hash -> the name this ablation gives the run, for runs another ablation or `bench train` made).

    Writes ``metrics.csv`` (long format), ``claims.csv`` (`claims_table`), ``entries.csv`` (per test entry,
    with the e.s.d. pooled over every model and seed of the same dataset and n_train), ``curves.csv``
    (error versus e.s.d.) and ``training.csv`` (each run's logged curves, with its method, seed, dataset and
    n_train).
    """
    runs = runs_for(tracker, keys)
    if not runs:
        return
    metrics = write_long_table(tracker, runs, tables_dir / "metrics.csv", labels)
    claims = claims_table(req, metrics)
    if len(claims):
        write_table_atomic(claims, tables_dir / "claims.csv")
    else:
        (tables_dir / "claims.csv").unlink(missing_ok=True)
    entries = concat_artifacts(tracker, runs, "entries.csv", labels)
    entries["esd"] = pooled_esd(entries)
    write_table_atomic(entries, tables_dir / "entries.csv")
    curves = []
    for (dataset, n_train), group in entries.groupby(["dataset", "n_train"]):
        thresholds = esd_thresholds(group["esd"])
        for seed, by_seed in group.groupby("seed"):  # every method scored on the same entries
            wide = by_seed.pivot_table(
                index=["frame", "view", "keypoint"], columns="method", values="error", aggfunc="first", dropna=False
            )
            esd = by_seed.groupby(["frame", "view", "keypoint"])["esd"].first().reindex(wide.index)
            errors = {method: wide[method].to_numpy() for method in dict.fromkeys(by_seed["method"])}
            if "mean_pose_error" in by_seed:  # the floor: one split per seed, so one mean pose for all methods
                floor = by_seed.groupby(["frame", "view", "keypoint"])["mean_pose_error"].first()
                errors[MEAN_POSE] = floor.reindex(wide.index).to_numpy()
            for row in error_vs_esd(errors, esd.to_numpy(), thresholds):
                curves.append({"dataset": dataset, "n_train": n_train, "seed": seed, **row})
    write_table_atomic(pd.DataFrame(curves), tables_dir / "curves.csv")
    training = [load_csv_artifact(tracker, run, "metrics.csv", required=False) for run in runs]
    n_trains = metrics.groupby("config_hash")["n_train"].first()  # the labeled frames each run trained on
    training = [
        t.assign(
            method=run_label(r, labels),
            seed=int(r.data.params["seed"]),
            dataset=r.data.params["dataset"],
            n_train=n_trains.get(r.data.tags.get("config_hash")),
        )
        for t, r in zip(training, runs)
        if t is not None
    ]
    if training:
        write_table_atomic(pd.concat(training, ignore_index=True), tables_dir / "training.csv")
    if req.name == "mvt":  # Fig. 2a-b: SVT and MVT++ on a video, beside the tables
        write_view_traces(req, tracker, runs, tables_dir)
    if req.name == "aug3d":  # the Appendix's example 3D augmentations, beside the tables
        # lazy: the 3D augmentation examples bring torch, only for ablation=aug3d
        from benchmark.ablations.aug_examples import write_examples

        write_examples(req, tables_dir)
