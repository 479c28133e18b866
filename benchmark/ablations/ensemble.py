"""The ensemble stage shared by the post-processor ablations (and distillation): M members of one
network method, trained (or reused) as ordinary network runs of the ablation, and their video
predictions read back from the runs' MLflow artifacts."""

from __future__ import annotations

from typing import Any

import numpy as np

from benchmark.ablations.common import Tally, member_predictions
from benchmark.ablations.networks import execute_run, plan_runs
from benchmark.config import compose
from benchmark.runs import load_or_make_dataset
from benchmark.tracking import Tracker

__all__ = ["Ensemble", "ensure_ensemble", "member_predictions"]


class Ensemble:
    """Members' predictions per video session, ``(M, T, V, K, 2)`` and likelihoods ``(M, T, V, K)``."""

    def __init__(self, method: str, keys: list[str], dataset, sessions: dict[str, tuple[np.ndarray, np.ndarray]]):
        self.method, self.keys, self.dataset, self.sessions = method, keys, dataset, sessions


def ensure_ensemble(cfg, overrides: list[str], tracker: Tracker, tally: Tally | None = None) -> Ensemble:
    """Train or reuse the ablation's ensemble and load its video predictions.

    ``ablation.ensemble``: ``method`` (calibrated datasets), ``uncalibrated_method``, ``members``.
    The members differ by seed (split and initialization), as in the paper's Appendix. ``tally`` counts how
    the member runs went (trained, reused, stale).
    """
    tally = tally if tally is not None else Tally()
    spec = cfg.ablation.ensemble
    calibrated = bool(cfg.dataset.get("calibrated"))
    method = spec.method if calibrated else spec.uncalibrated_method
    seeds = list(cfg.get("seeds") or range(int(spec.members)))
    n_train = cfg.get("n_train") or (cfg.get("run") or {}).get("n_train", 200)
    ds = load_or_make_dataset(cfg.dataset)
    keys = []
    for i, run in enumerate(plan_runs([method], seeds, [n_train], overrides), 1):
        print(f"[bench run] ensemble member {i}/{len(seeds)}: {method} seed {run.seed}", flush=True)
        train_cfg = compose("train", list(run.overrides))
        keys.append(execute_run(run, train_cfg, tracker, cfg.ablation.name, cfg.get("reuse", "code"), tally, ds))
    sessions: dict[str, Any] = {}
    for session in sorted(ds.videos):
        members = [member_predictions(tracker, k, f"video_{session}", ds.view_names) for k in keys]
        sessions[session] = (np.stack([m[0] for m in members]), np.stack([m[1] for m in members]))
    return Ensemble(method, keys, ds, sessions)
