"""`ablation=smoothing` (Appendix "Automatic smoothing for mvEKS"): the filter's negative
log-likelihood against the smoothing parameter s, per keypoint, with the s chosen by Adam on log s;
and the chosen s per keypoint (how much each body part moves). Sources: the ablation's trained
ensemble (first video session) and, by default, the real mirror-mouse ensemble in `sample_data`.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from benchmark.ablations.common import Tally, claim_run, log_csv, write_run_tables
from benchmark.tracking import LONG_COLUMNS, Tracker, keyed_run

__all__ = ["nll_curve", "run", "write_tables"]


def nll_curve(preds, likelihood, n_latent: int, grid_width: float = 4.0, n_grid: int = 21):
    """Chosen s and NLL per keypoint, plus the NLL on a grid of log s around each keypoint's choice.

    Returns:
        (chosen s ``(K,)``, chosen NLL ``(K,)``, rows of ``{keypoint index, log_s, nll}``).
    """
    from methods.postprocess import eks_linear

    fit = eks_linear(preds, likelihood, n_latent=n_latent)
    log_s = np.log(fit.s)
    offsets = np.linspace(-grid_width, grid_width, n_grid)
    rows = []
    for offset in offsets:
        res = eks_linear(preds, likelihood, n_latent=n_latent, smooth_param=np.exp(log_s + offset))
        rows += [
            {"keypoint": k, "log_s": float(log_s[k] + offset), "nll": float(res.nll[k])} for k in range(len(log_s))
        ]
    return fit.s, fit.nll, rows


def _sources(cfg, overrides, tracker, tally):
    """(name, preds, likelihood, keypoints, latent_dim, key-material) for each source."""
    from benchmark.ablations.ensemble import ensure_ensemble
    from benchmark.predictions import discover_files, load_ensemble

    for source in OmegaConf.to_container(cfg.ablation.sources, resolve=True):
        if source["kind"] == "trained":
            ens = ensure_ensemble(cfg, overrides, tracker, tally)
            session = sorted(ens.sessions)[0]
            preds, lik = ens.sessions[session]
            yield (
                f"{ens.dataset.name} {ens.method} ({session})",
                preds,
                lik,
                list(ens.dataset.keypoint_names),
                int(ens.dataset.meta.get("latent_dim", 3)),
                ens.keys,
                float(ens.dataset.meta.get("fps") or "nan"),
            )
        else:
            folder = Path(source["dir"])
            if not folder.is_dir():
                print(f"[bench run] notice: smoothing source {source['name']} not found at {folder}; skipped")
                continue
            loaded = load_ensemble(discover_files(folder, list(source["views"])), list(source["views"]))
            preds, lik, keypoints = loaded[0], loaded[1], loaded[3]
            yield (
                source["name"],
                preds,
                lik,
                list(keypoints),
                int(source.get("latent_dim", 3)),
                _files_digest(folder),  # the files' content, not where they sit
                float(source.get("fps") or "nan"),
            )


def _files_digest(folder: Path) -> str:
    """A digest of a folder's prediction CSVs (names and bytes)."""
    import hashlib

    h = hashlib.sha256()
    for path in sorted(folder.glob("*.csv")):
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    return h.hexdigest()[:16]


def run(cfg, overrides: list[str], tracker: Tracker) -> dict:
    tally = Tally()
    keys = []
    for name, preds, lik, keypoints, n_latent, material, fps in _sources(cfg, overrides, tracker, tally):
        key = keyed_run(
            {"ablation": "smoothing", "source": name, "material": material, "n_latent": n_latent},
            ("benchmark.ablations.smoothing", "methods.postprocess.linear_eks"),
        )
        with claim_run(tracker, cfg.ablation.name, key, cfg.get("reuse", "code"), tally) as found:
            keys.append(found or key.full)
            if found is not None:
                continue
            print(
                f"[bench run] NLL versus s on {name} ({preds.shape[1]} frames, {len(keypoints)} keypoints)", flush=True
            )
            params = {
                "method": "eks_linear",
                "dataset": name,
                "seed": 0,
                "n_train": "ensemble",
                "profile": cfg.get("profile_name"),
            }
            with tracker.run(cfg.ablation.name, f"smoothing-{name}", key, params) as log:
                s, nll, rows = nll_curve(preds, lik, n_latent)
                grid = pd.DataFrame(rows).assign(source=name)
                grid["keypoint"] = np.asarray(keypoints)[grid["keypoint"]]
                chosen = pd.DataFrame({"source": name, "keypoint": keypoints, "s": s, "nll": nll, "fps": fps})
                long = pd.concat(
                    [
                        pd.DataFrame(
                            {
                                "method": "eks_linear",
                                "dataset": name,
                                "seed": 0,
                                "n_train": 0,
                                "view": "all",
                                "keypoint": keypoints,
                                "metric": metric,
                                "value": values,
                            }
                        )
                        for metric, values in (("smoothing_s", s), ("nll", nll))
                    ],
                    ignore_index=True,
                )
                log.table(long[LONG_COLUMNS])
                log_csv(log, grid, "nll_grid.csv")
                log_csv(log, chosen, "chosen_s.csv")
    return {"runs": keys, **tally.as_dict()}


def write_tables(cfg, tracker: Tracker, tables_dir, keys: list[str]) -> None:
    write_run_tables(tracker, keys, tables_dir, ("nll_grid.csv", "chosen_s.csv"))
