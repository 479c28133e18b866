"""What a network run is and how one is run or reused: `RunSpec`, its key (`network_run_key`: the resolved
config, the dataset's content digest and the code it depends on) and train-or-reuse (`execute_run` for the
ablations, `train_registered` for `bench train`), so both find each other's runs."""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from benchmark.core.code_digest import target_module
from benchmark.core.config import CONF_DIR, registered
from benchmark.core.file_digest import files_digest
from benchmark.core.keyed_folder import folder_lock
from benchmark.core.tracking import RunKey, Tally, Tracker, claim_run, keyed_run
from benchmark.network_run.pretrain import PretrainRequest, check_run_backbone
from benchmark.network_run.scoring import train_and_score

__all__ = ["RunSpec", "NETWORK_CODE", "method_modules", "network_run_key", "execute_run", "train_registered"]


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


# The code a network run depends on: training/prediction (`benchmark.network_run.train`), its scoring and
# its method's module; the sibling methods' modules are left out (`method_modules`).
NETWORK_CODE = ("benchmark.network_run.train", "benchmark.network_run.scoring")


def method_modules() -> dict[str, str]:
    """``{method name: module of its factory}`` over the registered methods (``conf/method``)."""
    # lazy: OmegaConf; the ablation modules import this one without it
    from omegaconf import OmegaConf

    return {n: target_module(OmegaConf.load(CONF_DIR / "method" / f"{n}.yaml")._target_) for n in registered("method")}


def network_run_key(train_cfg, ds=None) -> tuple[RunKey, dict]:
    """The `RunKey` of a composed `train.yaml` config and the resolved config.

    The config part covers the config (`benchmark.core.tracking.run_key`) and the content digest of the dataset
    (`benchmark.loaders.digest.dataset_digest`; ``ds`` loaded when not given); a pseudo-labeled run is keyed by
    the digest its folder records, whatever digest the command line claims; the ``detector:`` block counts on
    cropped datasets only (``ds.bboxes`` set: their videos go through the detector). The code part covers
    :data:`NETWORK_CODE` and the method's own module.
    """
    # lazy: OmegaConf, also through the digest and the loaders: only for a run key
    from omegaconf import OmegaConf

    from benchmark.loaders.digest import dataset_digest
    from benchmark.network_run.shared import load_or_make_dataset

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
    """The digest a pseudo-label folder records (`benchmark.loaders.pseudo_labels`), else that of its label and box
    files (`benchmark.core.file_digest.files_digest`)."""
    record = Path(root) / "pseudo_labels.json"
    if record.exists():
        digest = json.loads(record.read_text()).get("digest")
        if digest:
            return str(digest)
    files = sorted(Path(root).glob("CollectedData_*.csv")) + sorted(Path(root).glob("bboxes_*.csv"))
    if not files:
        raise FileNotFoundError(f"{root}: not a pseudo-label folder (no CollectedData_<view>.csv)")
    return files_digest(files)


def execute_run(
    spec: RunSpec, train_cfg, tracker: Tracker, experiment: str, *, reuse: str, tally: Tally, ds=None
) -> str:
    """Train, predict and score one run unless a finished run with the same key exists in any experiment
    (network runs are shared between ablations; ``reuse``: `benchmark.core.tracking.REUSE_RULES`).

    Returns:
        The ``config_hash`` of the run whose results stand for this one.
    """
    # lazy: the loaders bring OmegaConf; the ablation modules import this one without it
    from benchmark.network_run.shared import load_or_make_dataset, run_backbone

    # an in-domain backbone is refused before the run is claimed
    check_run_backbone(PretrainRequest.from_config(train_cfg), run_backbone(train_cfg))
    ds = ds if ds is not None else load_or_make_dataset(train_cfg.dataset)  # callers pass it when they have it
    key, resolved = _checked_key(train_cfg, spec.seed, ds)
    with claim_run(tracker, None, key, reuse, tally) as found:
        if found is not None:
            return found
        _train_in_folder(spec, train_cfg, tracker, experiment, key=key, resolved=resolved, ds=ds)
    return key.full


def train_registered(train_cfg, tracker: Tracker, experiment: str = "train") -> dict[str, Any]:
    """`bench train`'s run for ``train_cfg.seed``: always train, predict and score, and register the run under
    the key `bench run` looks runs up by (`execute_run`), so an ablation with the same config reuses it.

    Returns:
        The training summary (`benchmark.network_run.train.train_one`).
    """
    # lazy: the loaders bring OmegaConf; the ablation modules import this one without it
    from benchmark.network_run.shared import load_or_make_dataset

    seed = int(train_cfg.seed)
    ds = load_or_make_dataset(train_cfg.dataset)
    key, resolved = _checked_key(train_cfg, seed, ds)
    spec = RunSpec(str(train_cfg.method.name), seed, resolved["n_train"], ())
    with tracker.claim(key.full):  # a `bench run` of the same key waits for this one, then reuses it
        return _train_in_folder(spec, train_cfg, tracker, experiment, key=key, resolved=resolved, ds=ds)


def _checked_key(train_cfg, seed: int, ds) -> tuple[RunKey, dict]:
    """`network_run_key`, after refusing a training size the seed's split cannot hold (before any run starts)."""
    # lazy: the loaders bring OmegaConf; the ablation modules import this one without it
    from benchmark.network_run.shared import split_for_run

    split_for_run(ds, train_cfg, seed, train_cfg.n_train)
    return network_run_key(train_cfg, ds)


def _train_in_folder(spec: RunSpec, train_cfg, tracker: Tracker, experiment: str, *, key: RunKey, resolved, ds) -> dict:
    # lazy: the loaders bring OmegaConf; the ablation modules import this one without it
    from benchmark.network_run.shared import run_dir_for

    # runs of different keys share a run folder only when they differ in code or in box-only detector settings
    # (`benchmark.network_run.shared.run_folder_key`): the folder's lock keeps them from training into it at
    # once (key lock first, then folder lock)
    folder = run_dir_for(train_cfg, str(train_cfg.method.name), spec.seed)
    with folder_lock(folder):
        return train_and_score(spec, train_cfg, tracker, experiment, key=key, resolved=resolved, ds=ds)
