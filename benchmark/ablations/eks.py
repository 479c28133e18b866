"""`ablation=eks` (Fig. 3f and the calibrated post-processor figure): individual ensemble members,
ensemble median, linear EKS with and without variance inflation, nonlinear EKS with and without,
pairwise triangulation of the median and Anipose's robust fit, scored on video frames against the renderer's
ground truth (synthetic datasets: every video frame has true 2D). Each post-processor is one MLflow
run keyed by the members' config hashes and its own settings.
"""

from __future__ import annotations

import time

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from benchmark.ablations.common import log_csv, write_panel_tables, write_run_tables
from benchmark.ablations.ensemble import ensure_ensemble, scale_key
from benchmark.ablations.panels import PANEL_METHOD, panel_tables
from benchmark.ablations.request import AblationRequest
from benchmark.core.code_digest import target_module
from benchmark.core.config import compose
from benchmark.core.sentinels import ALL
from benchmark.core.tracking import LONG_COLUMNS, Tally, Tracker, claim_run, keyed_run
from benchmark.evaluation.entries import entry_table, long_rows, video_truth, video_visibility
from benchmark.evaluation.metrics import calibration_metrics, ensemble_std, error_vs_esd, esd_thresholds
from benchmark.smooth import needs_calibration, run_postprocessor

__all__ = ["run", "write_tables", "postprocess_config", "EKS_CODE"]

# The code a post-processor run depends on besides the post-processor's own module: this scoring.
EKS_CODE = ("benchmark.ablations.eks",)


def postprocess_config(entry: dict, dataset_cfg):
    """The ``conf/postprocess/<entry.postprocess>`` node for one ablation entry: its ``inflate`` (when
    given) and, for the linear EKS, the dataset's ``latent_dim`` as ``n_latent``."""
    overrides = [f"postprocess={entry['postprocess']}"]
    if "inflate" in entry:
        overrides.append(f"postprocess.inflate={str(bool(entry['inflate'])).lower()}")
    pp = compose("smooth", overrides).postprocess
    if "n_latent" in pp:
        pp.n_latent = int(dataset_cfg.get("latent_dim", 3))
    return pp


def run(req: AblationRequest, tracker: Tracker) -> dict:
    tally = Tally()
    ensemble = ensure_ensemble(req, tracker, tally)
    ds = ensemble.dataset
    if not any(video_truth(ds.root, s, 1) is not None for s in ensemble.sessions):
        print(
            f"[bench run] notice: {ds.name} has no video ground truth (real data): the eks ablation scores "
            "post-processors against the renderer's truth, so it needs a synthetic dataset",
            flush=True,
        )
        return {"runs": [], **tally.as_dict()}
    rig = ds.rig.subset(ds.view_names) if ds.calibrated else None
    scale, why = ensemble.variance_scale(tracker)
    print(f"[bench run] variance calibration: {why}", flush=True)
    entries = [{"label": f"member {i}", "member": i} for i in range(len(ensemble.keys))]
    entries += OmegaConf.to_container(req.settings.postprocessors, resolve=True)
    keys = []
    for i, entry in enumerate(entries, 1):
        pp = None if "member" in entry else postprocess_config(entry, ds.meta)
        if pp is not None and needs_calibration(pp) and rig is None:
            print(f"[bench run] notice: {entry['label']} needs calibration; {ds.name} is uncalibrated, left out")
            continue
        entry["config"] = pp
        code = [target_module(pp._target_)] if pp is not None else []
        config = {"members": ensemble.keys, "label": entry["label"], "postprocess": pp}
        if pp is not None:
            config["variance_scale"] = scale_key(scale)
        key = keyed_run(config, (*EKS_CODE, *code))
        with claim_run(tracker, req.name, key, req.reuse, tally) as found:
            keys.append(found or key.full)
            if found is not None:
                continue
            print(f"[bench run] post-processor {i}/{len(entries)}: {entry['label']}", flush=True)
            params = {
                "method": entry["label"],
                "dataset": ds.name,
                "seed": 0,
                "n_train": "ensemble",
                "profile": req.profile_name,
                "members": len(ensemble.keys),
            }
            with tracker.run(req.name, f"{entry['label']}-{ds.name}", key, params) as log:
                _score(entry, ensemble, rig, req, log, scale)
    keys.append(_panels(ensemble, req, tracker, tally))
    return {"runs": keys, **tally.as_dict()}


def _panels(ensemble, req: AblationRequest, tracker: Tracker, tally: Tally) -> str:
    """The run that logs the qualitative panels' tables (`benchmark.ablations.panels`) for the first video
    session with ground truth; returns its config hash."""
    ds = ensemble.dataset
    pp = postprocess_config({"postprocess": "eks_linear"}, ds.meta)
    session = next(s for s in ensemble.sessions if video_truth(ds.root, s, 1) is not None)
    config = {"members": ensemble.keys, "label": PANEL_METHOD, "postprocess": pp, "session": session}
    key = keyed_run(config, (*EKS_CODE, "benchmark.ablations.panels", target_module(pp._target_)))
    with claim_run(tracker, req.name, key, req.reuse, tally) as found:
        if found is not None:
            return found
        print(f"[bench run] panel tables: {session} (median, mvEKS with and without inflation)", flush=True)
        preds, likelihood = ensemble.sessions[session]
        truth = video_truth(ds.root, session, preds.shape[1])
        visible = video_visibility(ds.root, session, len(truth))
        preds, likelihood = preds[:, : len(truth)], likelihood[:, : len(truth)]
        tables = panel_tables(
            preds,
            likelihood,
            postprocess=pp,
            dataset=ds.name,
            session=session,
            view_names=ds.view_names,
            keypoint_names=ds.keypoint_names,
            truth=truth,
            visible=visible,
            threshold=float(pp.threshold),
            videos={v: str(p) for v, p in ds.videos.get(session, {}).items()},
        )
        params = {"method": PANEL_METHOD, "dataset": ds.name, "seed": 0, "n_train": "ensemble", "session": session}
        with tracker.run(req.name, f"{PANEL_METHOD}-{ds.name}", key, params) as log:
            for name, table in tables.items():
                log_csv(log, table, f"{name}.csv")
    return key.full


def _score(entry, ensemble, rig, req: AblationRequest, log, scale=None) -> None:
    """Score one entry on every video session with truth; with ``scale`` (the held-out variance calibration,
    `benchmark.ablations.ensemble.heldout_variance_scale`) also the ``calibrated_`` coverage of its intervals."""
    # lazy: methods.postprocess (JAX, optax), only when variances are scaled
    from methods.postprocess.calibration import scale_variance

    ds = ensemble.dataset
    frames, curves, calib, seconds = [], [], [], 0.0
    for session, (preds, likelihood) in ensemble.sessions.items():
        truth = video_truth(ds.root, session, preds.shape[1])
        if truth is None:
            continue
        preds, likelihood = preds[:, : len(truth)], likelihood[:, : len(truth)]
        esd = ensemble_std(preds)
        started = time.perf_counter()
        result = None
        if "member" in entry:
            mean, var = preds[entry["member"]], None
        else:
            result = run_postprocessor(entry["config"], preds, likelihood, rig)
            mean, var = result.mean, result.var
        seconds += time.perf_counter() - started
        frames.append(
            entry_table(
                mean,
                truth,
                method=entry["label"],
                dataset=ds.name,
                seed=0,
                n_train=0,
                frames=[f"{session}/{i}" for i in range(len(mean))],
                views=ds.view_names,
                keypoints=ds.keypoint_names,
                esd=esd,
            )
        )
        if var is not None:
            row = calibration_metrics(mean, var, truth)
            if scale is not None:
                scaled = calibration_metrics(mean, scale_variance(result, scale).var, truth)
                row |= {f"calibrated_{k}": v for k, v in scaled.items() if k.startswith("coverage")}
            calib.append(row)
    table = pd.concat(frames, ignore_index=True)
    esd = table["esd"].to_numpy()
    for row in error_vs_esd({entry["label"]: table["error"].to_numpy()}, esd, esd_thresholds(esd)):
        curves.append({"dataset": ds.name, "n_train": 0, "seed": 0, **row})
    long = long_rows(table, "video_pixel_error")
    if calib:
        calib = pd.DataFrame(calib)
        weights = calib["n_entries"] / calib["n_entries"].sum()
        pooled = calib.drop(columns="n_entries").mul(weights, axis=0).sum() if weights.notna().all() else calib.mean()
        long = pd.concat(
            [
                long,
                pd.DataFrame(
                    [
                        {
                            "method": entry["label"],
                            "dataset": ds.name,
                            "seed": 0,
                            "n_train": 0,
                            "view": ALL,
                            "keypoint": ALL,
                            "metric": name,
                            "value": value,
                        }
                        for name, value in pooled.items()
                    ]
                ),
            ],
            ignore_index=True,
        )
        log.metrics({k: v for k, v in pooled.items() if np.isfinite(v)})
    log.metrics({"video_pixel_error": float(np.nanmean(table["error"])), "seconds": seconds})
    log.table(long[LONG_COLUMNS])
    log_csv(log, pd.DataFrame(curves), "curves.csv")


def write_tables(req: AblationRequest, tracker: Tracker, tables_dir, keys: list[str]) -> None:
    """``metrics.csv`` and ``curves.csv`` of the post-processor runs (the ensemble members are network runs of
    their own ablations) and the panel tables of the panel runs."""
    write_run_tables(tracker, write_panel_tables(tracker, keys, tables_dir), tables_dir, ("curves.csv",))
