"""`ablation=latent_dim`: how many PCA dimensions the multi-view observations need (Appendix figure
"Multi-view observations are low-dimensional"). No network: the labeled 2D poses of each dataset,
per keypoint the 2V-vector of every frame labeled in all views, in full-frame pixels (crops mapped
back), PCA, cumulative variance explained by the first d components.
"""

from __future__ import annotations

import numpy as np
import pandas as pd

from benchmark.ablations.common import ablation_datasets, log_csv, write_run_tables
from benchmark.ablations.request import AblationRequest
from benchmark.core.sentinels import ALL
from benchmark.core.tracking import LONG_COLUMNS, Tally, Tracker, claim_run, keyed_run
from benchmark.loaders.digest import dataset_digest
from benchmark.network_run.shared import labels_in_original, load_or_make_dataset
from methods.pca import fit_pca

__all__ = ["variance_explained", "run", "write_tables"]


def variance_explained(labels: np.ndarray, max_dim: int | None = None) -> np.ndarray:
    """Cumulative PCA variance explained per keypoint.

    Args:
        labels: ``(N, V, K, 2)`` 2D poses in full-frame pixels, NaN where unlabeled.
        max_dim: largest dimension reported (default ``2V - 1``).

    Returns:
        ``(K, max_dim)``: entry ``[k, d-1]`` is the fraction of keypoint k's variance captured by d components
        (NaN for keypoints with fewer complete frames than dimensions).
    """
    n, v, k, _ = labels.shape
    max_dim = max_dim or 2 * v - 1
    out = np.full((k, max_dim), np.nan)
    for kp in range(k):
        x = labels[:, :, kp].reshape(n, 2 * v)
        if np.all(np.isfinite(x), axis=1).sum() <= max_dim:
            continue
        var = fit_pca(x).explained_variance  # the fit uses the complete frames only
        out[kp] = np.cumsum(var)[:max_dim] / var.sum()
    return out


def _dataset_labels(ds) -> tuple[np.ndarray, list[str]]:
    return labels_in_original(ds), list(ds.keypoint_names)


def run(req: AblationRequest, tracker: Tracker) -> dict:
    datasets = ablation_datasets(req)
    tally = Tally()
    keys = []
    for i, dataset_cfg in enumerate(datasets, 1):
        name = str(dataset_cfg.name)
        ds = load_or_make_dataset(dataset_cfg)
        key = keyed_run(
            {"ablation": "latent_dim", "dataset": dataset_cfg, "dataset_digest": dataset_digest(ds)},
            ("benchmark.ablations.latent_dim",),
        )
        with claim_run(tracker, req.name, key, req.reuse, tally) as found:
            keys.append(found or key.full)
            if found is not None:
                continue
            print(f"[bench run] {i}/{len(datasets)} PCA of {name}'s labeled poses", flush=True)
            params = {"method": "pca", "dataset": name, "seed": 0, "n_train": ALL, "profile": req.profile_name}
            with tracker.run(req.name, f"pca-{name}", key, params) as log:
                labels, keypoints = _dataset_labels(ds)
                explained = variance_explained(labels)
                rows = [
                    {"dataset": name, "keypoint": kp, "n_components": d + 1, "variance_explained": explained[k, d]}
                    for k, kp in enumerate(keypoints)
                    for d in range(explained.shape[1])
                ]
                table = pd.DataFrame(rows)
                needed = [int(np.argmax(e >= 0.99)) + 1 if np.nanmax(e) >= 0.99 else np.nan for e in explained]
                long = pd.DataFrame(
                    {
                        "method": "pca",
                        "dataset": name,
                        "seed": 0,
                        "n_train": len(labels),
                        "view": ALL,
                        "keypoint": keypoints,
                        "metric": "n_components_99",
                        "value": needed,
                    }
                )[LONG_COLUMNS]
                log.metrics(
                    {
                        f"variance_explained_d{d + 1}": float(np.nanmean(explained[:, d]))
                        for d in range(min(6, explained.shape[1]))
                    }
                )
                log.table(long)
                log_csv(log, table, "variance.csv")
    return {"runs": keys, **tally.as_dict()}


def write_tables(req: AblationRequest, tracker: Tracker, tables_dir, keys: list[str]) -> None:
    write_run_tables(tracker, keys, tables_dir, ("variance.csv",))
