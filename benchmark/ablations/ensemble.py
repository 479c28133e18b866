"""The ensemble stage shared by the post-processor ablations (and distillation): M members of one
network method, trained (or reused) as ordinary network runs of the ablation, and their video
predictions read back from the runs' MLflow artifacts; and the variance scale of the post-processors'
intervals, fitted on the labelled frames no member trained on (`heldout_variance_scale`)."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.ablations.common import member_predictions
from benchmark.ablations.networks import plan_runs
from benchmark.ablations.request import AblationRequest
from benchmark.core.config import compose
from benchmark.core.run_layout import RunFolder
from benchmark.core.tracking import Tally, Tracker
from benchmark.network_run.shared import labels_in_original, load_or_make_dataset, split_for_run
from benchmark.network_run.spec import execute_run

__all__ = [
    "Ensemble",
    "ensure_ensemble",
    "heldout_frames",
    "heldout_variance_scale",
    "member_predictions",
    "scale_key",
]


class Ensemble:
    """Members' predictions per video session, ``(M, T, V, K, 2)`` and likelihoods ``(M, T, V, K)``;
    ``train_ids``: each member's training frame ids; ``test_ids``: the test frames among the dataset's own."""

    def __init__(
        self,
        method: str,
        keys: list[str],
        dataset,
        sessions: dict[str, tuple[np.ndarray, np.ndarray]],
        train_ids: list[list[str]] | None = None,
        test_ids: set[str] | None = None,
    ):
        self.method, self.keys, self.dataset, self.sessions = method, keys, dataset, sessions
        self.train_ids, self.test_ids = train_ids or [], test_ids or set()
        self._scale: tuple[np.ndarray | None, str] | None = None

    def variance_scale(self, tracker: Tracker) -> tuple[np.ndarray | None, str]:
        """`heldout_variance_scale` of this ensemble, computed once."""
        if self._scale is None:
            self._scale = heldout_variance_scale(self, tracker)
        return self._scale


def ensure_ensemble(req: AblationRequest, tracker: Tracker, tally: Tally | None = None) -> Ensemble:
    """Train or reuse the ablation's ensemble and load its video predictions.

    ``ablation.ensemble``: ``method`` (calibrated datasets), ``uncalibrated_method``, ``members``.
    The members differ by seed (split and initialization), as in the paper's Appendix. ``tally`` counts how
    the member runs went (trained, reused, stale).
    """
    tally = tally if tally is not None else Tally()
    spec = req.settings.ensemble
    calibrated = bool(req.dataset.get("calibrated"))
    method = spec.method if calibrated else spec.uncalibrated_method
    seeds = list(req.seeds or range(int(spec.members)))
    n_train = req.default_n_train
    ds = load_or_make_dataset(req.dataset)
    keys, train_ids, test_ids = [], [], set()
    for i, run in enumerate(plan_runs([method], seeds, [n_train], req.overrides), 1):
        print(f"[bench run] ensemble member {i}/{len(seeds)}: {method} seed {run.seed}", flush=True)
        train_cfg = compose("train", list(run.overrides))
        keys.append(execute_run(run, train_cfg, tracker, req.name, reuse=req.reuse, tally=tally, ds=ds))
        split = split_for_run(ds, train_cfg, run.seed, train_cfg.n_train)
        train_ids.append(list(split.train))
        test_ids = set(split.test) if ds.test is None else set()  # a `_new` test set is not in ds's frames
    sessions: dict[str, Any] = {}
    for session in sorted(ds.videos):
        members = [member_predictions(tracker, k, f"video_{session}", ds.view_names) for k in keys]
        sessions[session] = (np.stack([m[0] for m in members]), np.stack([m[1] for m in members]))
    return Ensemble(method, keys, ds, sessions, train_ids, test_ids)


def heldout_frames(ds, train_ids: list[list[str]], test_ids: set[str]) -> list[str]:
    """The labelled frames of ``ds`` outside ``test_ids`` that no member trained on, in dataset order."""
    seen = {f for ids in train_ids for f in ids}
    return [f for f in ds.frame_ids if f not in seen and f not in test_ids]


def scale_key(scale: np.ndarray | None) -> list[float] | None:
    """The variance multiplier as it enters a post-processor run's key (rounded, so float noise keeps a run)."""
    return None if scale is None else [round(float(v), 6) for v in scale]


def _member_checkpoint(tracker: Tracker, key: str) -> Path | None:
    """The best checkpoint of a finished network run, if its run folder still holds that run (the folder
    is shared by runs of one dataset, method, backbone, n_train and seed: a later run may have replaced it)."""
    run = tracker.finished_run(None, key)
    with tempfile.TemporaryDirectory() as tmp:
        logged = json.loads(Path(tracker.client.download_artifacts(run.info.run_id, "summary.json", tmp)).read_text())
    checkpoint, local = Path(logged["checkpoint"]), RunFolder(logged["run_dir"]).summary
    if not checkpoint.is_file() or not local.is_file():
        return None
    here = json.loads(local.read_text())
    same = all(here.get(k) == logged.get(k) for k in ("train_seconds", "checkpoint", "seed", "method"))
    return checkpoint if same else None


def heldout_variance_scale(ens: Ensemble, tracker: Tracker, min_entries: int = 50) -> tuple[np.ndarray | None, str]:
    """The variance multiplier ``(K,)`` that calibrates the 90% interval of the ensemble on its held-out
    labelled frames (`heldout_frames`; each member predicts them from its checkpoint), and a line saying
    what it was fitted on; ``(None, why)`` where it cannot be (no such frames, a member's checkpoint gone).
    `methods.postprocess.calibration` says why the scale is needed."""
    # lazy: methods.networks (torch, Lightning) and methods.postprocess (JAX, optax), for the held-out scale
    from methods.networks import load_module, predict_samples
    from methods.postprocess.calibration import CalibrationDataError, fit_variance_scale

    ds = ens.dataset
    frames = heldout_frames(ds, ens.train_ids, ens.test_ids)
    if not frames:
        return None, f"{ds.name}: every labelled frame outside the test split trained some member"
    checkpoints = [_member_checkpoint(tracker, key) for key in ens.keys]
    if any(c is None for c in checkpoints):
        return None, f"{ds.name}: a member's checkpoint is gone or was replaced by another run"
    part = ds.select(frames)
    preds, likelihood = [], []
    for checkpoint in checkpoints:
        pred = predict_samples(load_module(checkpoint), part)
        preds.append(pred.xy)
        likelihood.append(pred.confidence)
    try:
        scale = fit_variance_scale(
            np.stack(preds), labels_in_original(part), np.stack(likelihood), min_entries=min_entries
        )
    except CalibrationDataError as err:
        return None, f"{ds.name}, {len(frames)} held-out frames: {err}"
    return scale, f"{len(frames)} labelled frames no member trained on: variance x {scale[0]:.2f}"
