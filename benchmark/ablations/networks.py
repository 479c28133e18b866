"""Network ablations: train (or reuse) every (method, seed, n_train) of an ablation and score it.

Each run is one MLflow run keyed by the hash of its resolved training config (paths excluded), so
rerunning reuses finished runs and redoes interrupted ones. A run logs: metrics (mean test pixel
error, ...), the long-format table (DESIGN §7), its per-entry test errors (`entries.csv`, with the
predicted x, y so the pooled e.s.d. can be computed later) and its prediction CSVs.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from benchmark.ablations.common import (
    Tally,
    claim_run,
    concat_artifacts,
    load_csv_artifact,
    paired_claims,
    run_label,
    runs_for,
    write_long_table,
)
from benchmark.evaluation.entries import (
    MEAN_POSE,
    pooled_esd,
)
from benchmark.evaluation.network_scoring import train_and_score
from benchmark.progress import CommandProgress
from benchmark.tracking import RunKey, Tracker, keyed_run

__all__ = ["RunSpec", "plan_runs", "execute_run", "train_registered", "network_run_key", "claims_table"]


@dataclass(frozen=True)
class RunSpec:
    """One training run of an ablation and the overrides that compose its `train.yaml` config."""

    method: str
    seed: int
    n_train: Any
    overrides: tuple[str, ...]
    label: str = ""  # display name in tables (defaults to the method)

    @property
    def name(self) -> str:
        return self.label or self.method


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


# The code a network run depends on: training/prediction (`benchmark.train`), its scoring and
# its method's module; the sibling methods' modules are left out (`method_modules`).
NETWORK_CODE = ("benchmark.train", "benchmark.evaluation.network_scoring")


def method_modules() -> dict[str, str]:
    """``{method name: module of its factory}`` over the registered methods (``conf/method``)."""
    from omegaconf import OmegaConf

    from benchmark.code_digest import target_module
    from benchmark.config import CONF_DIR, registered

    return {n: target_module(OmegaConf.load(CONF_DIR / "method" / f"{n}.yaml")._target_) for n in registered("method")}


def network_run_key(train_cfg, ds=None) -> tuple[RunKey, dict]:
    """The `RunKey` of a composed `train.yaml` config and the resolved config.

    The config part covers the config (`benchmark.tracking.run_key`) and the content digest of the dataset
    (`benchmark.loaders.digest.dataset_digest`; ``ds`` loaded when not given); a pseudo-labeled run is keyed by
    the digest its folder records, whatever digest the command line claims; the ``detector:`` block counts on
    cropped datasets only (``ds.bboxes`` set: their videos go through the detector). The code part covers
    :data:`NETWORK_CODE` and the method's own module.
    """
    from omegaconf import OmegaConf

    from benchmark.code_digest import target_module
    from benchmark.loaders.digest import dataset_digest
    from benchmark.runs import load_or_make_dataset

    resolved = OmegaConf.to_container(train_cfg, resolve=True)
    pseudo_root = (resolved.get("pseudo_labels") or {}).get("root")
    if pseudo_root:
        resolved["pseudo_labels"]["digest"] = _pseudo_digest(pseudo_root)
    ds = ds if ds is not None else load_or_make_dataset(train_cfg.dataset)
    own = target_module(resolved["method"]["_target_"])
    others = [m for m in method_modules().values() if m != own]
    keyed = {**resolved, "dataset_digest": dataset_digest(ds)}
    if getattr(ds, "bboxes", None) is None:  # not cropped: no detector runs, so its settings change nothing here
        keyed.pop("detector", None)
    key = keyed_run(keyed, (*NETWORK_CODE, own), others)
    return key, resolved


def _pseudo_digest(root) -> str:
    """The digest a pseudo-label folder records (`benchmark.loaders.pseudo_labels`), else a hash of its label files."""
    import hashlib
    import json

    record = Path(root) / "pseudo_labels.json"
    if record.exists():
        digest = json.loads(record.read_text()).get("digest")
        if digest:
            return str(digest)
    files = sorted(Path(root).glob("CollectedData_*.csv")) + sorted(Path(root).glob("bboxes_*.csv"))
    if not files:
        raise FileNotFoundError(f"{root}: not a pseudo-label folder (no CollectedData_<view>.csv)")
    return hashlib.sha256(b"".join(f.name.encode() + f.read_bytes() for f in files)).hexdigest()[:16]


def execute_run(spec: RunSpec, train_cfg, tracker: Tracker, experiment: str, reuse: str, tally: Tally, ds=None) -> str:
    """Train, predict and score one run unless a finished run with the same key exists in any experiment
    (network runs are shared between ablations; ``reuse``: `benchmark.tracking.REUSE_RULES`).

    Returns:
        The ``config_hash`` of the run whose results stand for this one.
    """
    from benchmark.pretrain import check_run_backbone
    from benchmark.runs import load_or_make_dataset

    check_run_backbone(train_cfg)  # an in-domain backbone is refused before the run is claimed
    ds = ds if ds is not None else load_or_make_dataset(train_cfg.dataset)  # callers pass it when they have it
    key, resolved = _checked_key(train_cfg, spec.seed, ds)
    with claim_run(tracker, None, key, reuse, tally) as found:
        if found is not None:
            return found
        _train_in_folder(spec, train_cfg, tracker, experiment, key, resolved, ds)
    return key.full


def train_registered(train_cfg, tracker: Tracker, experiment: str = "train") -> dict[str, Any]:
    """`bench train`'s run for ``train_cfg.seed``: always train, predict and score, and register the run under
    the key `bench run` looks runs up by (`execute_run`), so an ablation with the same config reuses it.

    Returns:
        The training summary (`benchmark.train.train_one`).
    """
    from benchmark.runs import load_or_make_dataset

    seed = int(train_cfg.seed)
    ds = load_or_make_dataset(train_cfg.dataset)
    key, resolved = _checked_key(train_cfg, seed, ds)
    spec = RunSpec(str(train_cfg.method.name), seed, resolved["n_train"], ())
    with tracker.claim(key.full):  # a `bench run` of the same key waits for this one, then reuses it
        return _train_in_folder(spec, train_cfg, tracker, experiment, key, resolved, ds)


def _checked_key(train_cfg, seed: int, ds) -> tuple[RunKey, dict]:
    """`network_run_key`, after refusing a training size the seed's split cannot hold (before any run starts)."""
    from benchmark.runs import split_for_run

    split_for_run(ds, train_cfg, seed, train_cfg.n_train)
    return network_run_key(train_cfg, ds)


def _train_in_folder(spec: RunSpec, train_cfg, tracker: Tracker, experiment: str, key: RunKey, resolved, ds) -> dict:
    from filelock import FileLock

    from benchmark.runs import run_dir_for

    # runs of different keys share a run folder only when they differ in code or in box-only detector settings
    # (`benchmark.runs.run_folder_key`): the folder's lock keeps them from training into it at once (key lock
    # first, then folder lock)
    folder = run_dir_for(train_cfg, str(train_cfg.method.name), spec.seed)
    folder.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(folder.parent / f".{folder.name}.lock"):
        return train_and_score(spec, train_cfg, tracker, experiment, key, resolved, ds)


# --------------------------------------------------------------------------- the runner of `bench run`


def _needs_calibration(train_cfg) -> bool:
    from hydra.utils import instantiate

    return bool(instantiate(train_cfg.method, _convert_="all").needs_calibration)


def _seeds_and_sizes(cfg) -> tuple[list[int], list[Any]]:
    profile_run = cfg.get("run") or {}
    seeds = cfg.get("seeds") or profile_run.get("seeds") or [0]
    n_train = cfg.get("n_train")
    if n_train is None:
        sizes = cfg.ablation.get("n_train") or [profile_run.get("n_train", 200)]
    elif isinstance(n_train, (str, int)):
        sizes = [n_train]
    else:
        sizes = list(n_train)
    return [int(s) for s in seeds], list(sizes)


def _method_entries(cfg, overrides: list[str]) -> tuple[list[Any], list[str]]:
    """The ablation's method entries (``methods_by_profile.<profile>`` when the ablation lists the run's
    profile there, else ``methods``); `backbones` also adds the user's ``backbone=`` as one more entry."""
    from omegaconf import OmegaConf

    by_profile = cfg.ablation.get("methods_by_profile") or {}
    chosen = by_profile.get(cfg.get("profile_name")) if cfg.get("profile_name") else None
    entries = OmegaConf.to_container(chosen if chosen is not None else cfg.ablation.methods, resolve=True)
    if not cfg.ablation.get("user_backbone_is_entry"):
        return entries, overrides

    def key(o: str) -> str:
        return o.split("=", 1)[0].lstrip("+")

    user = [o for o in overrides if key(o) == "backbone" or key(o).startswith("backbone.")]
    rest = [o for o in overrides if o not in user]
    named = [o.split("=", 1)[1] for o in user if key(o) in ("backbone", "backbone.name")]
    if user:  # `backbone=<name>` (+ `backbone.weights=<file>` ...) is one more entry, not a change to all
        entries.append(
            {
                "name": cfg.ablation.get("user_backbone_method", "svt"),
                "label": named[-1] if named else "user backbone",
                "overrides": user,
            }
        )
    return entries, rest


def run(cfg, overrides: list[str], tracker: Tracker) -> dict[str, Any]:
    """Train or reuse every run of a network ablation, printing progress."""
    import time

    from benchmark.config import compose

    seeds, sizes = _seeds_and_sizes(cfg)
    entries, common = _method_entries(cfg, overrides)
    plan = plan_runs(entries, seeds, sizes, common)
    progress = CommandProgress("[bench run]", len(plan))
    tally = Tally()
    keys, skipped, too_big = [], set(), set()
    labels: dict[str, str] = {}  # config hash -> the label this ablation gives the run
    datasets: dict[str, Any] = {}  # loaded once per dataset config, not once per run
    planned_sizes = cfg.get("n_train") is None  # the sizes come from the ablation (or profile), not the user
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
            keys.append(execute_run(spec, train_cfg, tracker, cfg.ablation.name, cfg.get("reuse", "code"), tally, ds))
        labels[keys[-1]] = spec.name  # a run reused from another ablation or `bench train` gets this one's name
    return {"runs": keys, "labels": labels, "skipped": sorted(skipped), **tally.as_dict()}


def _dataset_of(train_cfg, loaded: dict[str, Any]):
    """The run's dataset, loaded at its first use in this invocation."""
    import json

    from benchmark.config import to_plain
    from benchmark.runs import load_or_make_dataset

    key = json.dumps(to_plain(train_cfg.dataset), sort_keys=True, default=str)
    if key not in loaded:
        loaded[key] = load_or_make_dataset(train_cfg.dataset)
    return loaded[key]


def _split_holds(train_cfg, spec: RunSpec, ds) -> bool:
    """Whether the run's split has ``n_train`` training frames (``all`` always fits)."""
    from benchmark.loaders.errors import SplitTooSmallError
    from benchmark.runs import split_for_run

    try:
        split_for_run(ds, train_cfg, spec.seed, train_cfg.n_train)
    except SplitTooSmallError:
        return False
    return True


def claims_table(cfg, metrics: pd.DataFrame) -> pd.DataFrame:
    """The paired test-error differences by seed of the ablation's ``claims`` (``[method, baseline]`` pairs
    of the tables' method names; default: every method against the first), with 95% t intervals
    (`benchmark.ablations.common.paired_claims`)."""
    claims = cfg.ablation.get("claims")
    if claims is None:
        rows = metrics[(metrics["metric"] == "pixel_error") & (metrics["view"] == "all")]
        names = list(dict.fromkeys(rows["method"]))
        claims = [(m, names[0]) for m in names[1:]]
    return paired_claims(metrics, [(str(m), str(b)) for m, b in claims])


def write_tables(cfg, tracker: Tracker, tables_dir: Path, keys: list[str], labels: dict | None = None) -> None:
    """Rebuild the ablation's tables from the finished runs of this invocation (`keys`; ``labels``: config
    hash -> the name this ablation gives the run, for runs another ablation or `bench train` made).

    Writes ``metrics.csv`` (long format), ``claims.csv`` (`claims_table`), ``entries.csv`` (per test entry,
    with the e.s.d. pooled over every model and seed of the same dataset and n_train) and ``curves.csv``
    (error versus e.s.d.).
    """
    from benchmark.evaluation.metrics import error_vs_esd, esd_thresholds
    from benchmark.tracking import write_table_atomic

    runs = runs_for(tracker, keys)
    if not runs:
        return
    claims = claims_table(cfg, write_long_table(tracker, runs, tables_dir / "metrics.csv", labels))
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
    training = [
        t.assign(method=run_label(r, labels), seed=int(r.data.params["seed"]), dataset=r.data.params["dataset"])
        for t, r in zip(training, runs)
        if t is not None
    ]
    if training:
        write_table_atomic(pd.concat(training, ignore_index=True), tables_dir / "training.csv")
    if cfg.ablation.name == "mvt":  # Fig. 2a-b: SVT and MVT++ on a video, beside the tables
        from benchmark.ablations.view_traces import write_view_traces

        write_view_traces(cfg, tracker, runs, tables_dir)
    if cfg.ablation.name == "aug3d":  # the Appendix's example 3D augmentations, beside the tables
        from benchmark.ablations.aug_examples import write_examples

        write_examples(cfg, tables_dir)
