"""`ablation=smoothing` (Appendix "Automatic smoothing for mvEKS"): the filter's negative
log-likelihood against the smoothing parameter s, per keypoint, with the s chosen by Adam on log s;
and the chosen s per keypoint (how much each body part moves). Sources: the ablation's trained
ensemble (first video session) and, by default, the real mirror-mouse ensemble in `sample_data`.

Sources of kind ``synthetic`` are the s study against ground truth (issue 15): for each case of
`benchmark.synthetic.ensembles.CASES` and each smoother (linear, nonlinear, with inflation), the
error against the truth and the total NLL at one fixed s on a grid (``s_curve.csv``), and the s each
rule of `methods.postprocess.s_rules` chooses with its error, coverage and time (``s_rules.csv``).
The ``trained`` source gets the same study on its first video session where the dataset has the
renderer's ground truth (``s_study: false`` in the source turns it off): the trained ensemble's own
errors, not the generator's.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

from benchmark.ablations.common import load_csv_artifact, log_csv, write_panel_tables, write_run_tables
from benchmark.ablations.request import AblationRequest
from benchmark.core.file_digest import files_digest
from benchmark.core.tracking import LONG_COLUMNS, Tally, Tracker, claim_run, keyed_run, write_table_atomic

__all__ = ["nll_curve", "run", "write_tables"]


def nll_curve(preds, likelihood, n_latent: int, grid_width: float = 4.0, n_grid: int = 21):
    """Chosen s and NLL per keypoint, plus the NLL on a grid of log s around each keypoint's choice.

    Returns:
        (chosen s ``(K,)``, chosen NLL ``(K,)``, rows of ``{keypoint index, log_s, nll}``).
    """
    # lazy: methods.postprocess (JAX, optax), only when a source is smoothed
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


SMOOTHERS = ("eks_linear", "eks_nonlinear")


def _smoother(name: str, truth):
    # lazy: methods.postprocess (JAX, optax), only when a source is smoothed
    from methods import postprocess as pp

    if name == "eks_linear":
        return pp.eks_linear, {}
    return pp.eks_nonlinear, {"rig": truth.rig}


def s_study(truth, ens, smoothers, rules, offsets=np.arange(-7.0, 2.01, 0.5), variance_scale=None):
    """Error and NLL against a fixed s, and each rule's choice, on one ensemble with ground truth.

    Args:
        truth: a `benchmark.synthetic.ensembles.Truth` (``uv``, ``visible``; ``rig`` for the nonlinear
            smoother): a synthetic case's, or a trained ensemble's video ground truth.
        ens: its ensemble (``preds``, ``likelihood``).
        smoothers: names of `SMOOTHERS`; rules: names of `s_rules.S_RULES`.
        offsets: the fixed-s grid, in log s relative to the geometric mean of the ``paper`` choice.
        variance_scale: ``(K,)`` multipliers of the variance fitted on held-out labelled frames
            (`benchmark.ablations.ensemble.heldout_variance_scale`) or None; with it each rule's row also has
            ``coverage_50/90/95_calibrated``, its coverage with the scaled variance.

    Returns:
        ``(curve, picks)`` DataFrames: one row per (smoother, grid s) with ``error``, ``nll`` (summed
        over keypoints) and ``coverage_90``; one row per (smoother, rule) with the geometric-mean s,
        `scores` and ``time_s`` (the post-processor call, warm).
    """
    # lazy: the synthetic cases bring OpenCV, and methods.postprocess (JAX, optax): only for the s study
    from benchmark.synthetic.ensembles import scores
    from methods.postprocess.calibration import scale_variance

    curve, picks = [], []
    for name in smoothers:
        fn, extra = _smoother(name, truth)
        for rule in dict.fromkeys(["paper", *rules]):  # paper first: the grid is centred on its s
            fn(ens.preds, ens.likelihood, inflate=True, s_rule=rule, **extra)  # compile
            start = time.perf_counter()
            res = fn(ens.preds, ens.likelihood, inflate=True, s_rule=rule, **extra)
            elapsed = time.perf_counter() - start
            if rule == "paper":
                center = float(np.exp(np.mean(np.log(res.s))))
            row = {
                "smoother": name,
                "rule": rule,
                "s": float(np.exp(np.mean(np.log(res.s)))),
                "nll": float(res.nll.sum()),
            }
            row |= scores(res.mean, res.var, truth) | {"time_s": elapsed}
            if variance_scale is not None:
                calibrated = scores(res.mean, scale_variance(res, variance_scale).var, truth)
                row |= {f"{k}_calibrated": v for k, v in calibrated.items() if k.startswith("coverage")}
            picks.append(row)
        for offset in offsets:
            res = fn(ens.preds, ens.likelihood, inflate=True, smooth_param=center * np.exp(offset), **extra)
            sc = scores(res.mean, res.var, truth)
            curve.append(
                {
                    "smoother": name,
                    "s": center * np.exp(offset),
                    "error": sc["error"],
                    "nll": float(res.nll.sum()),
                    "coverage_90": sc["coverage_90"],
                }
            )
    curve, picks = pd.DataFrame(curve), pd.DataFrame(picks)
    best = curve.loc[curve.groupby("smoother")["error"].idxmin()].set_index("smoother")
    picks["best_fixed_s"] = picks["smoother"].map(best["s"])
    picks["best_fixed_error"] = picks["smoother"].map(best["error"])
    picks["error_ratio"] = picks["error"] / picks["best_fixed_error"]
    return curve, picks


def _synthetic_runs(req: AblationRequest, source, tracker, tally, keys):
    """One tracked run per synthetic case (`s_study`); profile=smoke: the first case, short, linear."""
    # lazy: the synthetic cases bring OpenCV, and methods.postprocess (JAX, optax): only for synthetic sources
    from benchmark.synthetic.ensembles import network_like_case
    from methods.postprocess.s_rules import DEFAULT_S_RULE, S_RULES

    smoke = req.profile_name == "smoke"
    cases = list(source["cases"])[:1] if smoke else list(source["cases"])
    n_frames = 150 if smoke else int(source.get("n_frames", 600))
    smoothers = list(source.get("smoothers", SMOOTHERS))[:1] if smoke else list(source.get("smoothers", SMOOTHERS))
    rules = list(dict.fromkeys([*source.get("rules", S_RULES), DEFAULT_S_RULE]))
    for case in cases:
        study = _Study(
            material={"ablation": "smoothing", "source": "synthetic", "case": case, "n_frames": n_frames},
            run_name=f"smoothing-synthetic-{case}",
            params={"method": "eks", "dataset": f"synthetic-{case}", "seed": 0, "n_train": "ensemble"},
            label=f"synthetic case {case}",
            source=case,
            make=lambda case=case: network_like_case(case, n_frames=n_frames),
            smoothers=smoothers,
            rules=rules,
        )
        _study_run(req, tracker, tally, keys, study)


@dataclass(frozen=True)
class _Study:
    """One s-study run (`s_study` on ``make() -> (truth, ensemble)``): its key holds ``material`` with the
    smoothers and rules; ``params`` are its MLflow params (the tables name ``params["dataset"]``), ``label`` names
    it in the progress line and ``source`` in the tables' ``source`` column."""

    material: dict
    run_name: str
    params: dict
    label: str
    source: str
    make: Callable[[], tuple]
    smoothers: list[str]
    rules: list[str]
    variance_scale: np.ndarray | None = None


def _study_run(req: AblationRequest, tracker, tally, keys, study: _Study) -> None:
    """Run ``study`` and append its run key to ``keys``, or only append the key of the finished run it matches."""
    key = keyed_run(
        study.material | {"smoothers": study.smoothers, "rules": study.rules},
        ("benchmark.ablations.smoothing", "benchmark.synthetic.ensembles", "methods.postprocess"),
    )
    with claim_run(tracker, req.name, key, req.reuse, tally) as found:
        keys.append(found or key.full)
        if found is not None:
            return
        truth, ens = study.make()
        print(f"[bench run] s study on {study.label} ({truth.uv.shape[0]} frames)", flush=True)
        params = study.params | {"profile": req.profile_name}
        with tracker.run(req.name, study.run_name, key, params) as log:
            curve, picks = s_study(truth, ens, study.smoothers, study.rules, variance_scale=study.variance_scale)
            _log_study(log, study.source, study.params["dataset"], curve, picks)


def _log_study(log, source: str, dataset: str, curve: pd.DataFrame, picks: pd.DataFrame) -> None:
    """``s_curve.csv``, ``s_rules.csv`` and the long table (the default rule: what the post-processors do)."""
    # lazy: methods.postprocess (JAX, optax), only when a source is smoothed
    from methods.postprocess.s_rules import DEFAULT_S_RULE

    curve.insert(0, "source", source)
    picks.insert(0, "source", source)
    metrics = [
        "error",
        "error_occluded",
        "error_visible",
        "p99",
        "coverage_90",
        "coverage_90_calibrated",
        "s",
        "time_s",
    ]
    metrics = [m for m in metrics if m in picks]
    default = picks[picks["rule"] == DEFAULT_S_RULE].rename(columns={"smoother": "method"})
    long = default.melt(id_vars=["method"], value_vars=metrics, var_name="metric")
    long = long.assign(dataset=dataset, seed=0, n_train=0, view="all", keypoint="all")
    log.table(long[LONG_COLUMNS])
    log_csv(log, curve, "s_curve.csv")
    log_csv(log, picks, "s_rules.csv")


def _trained_study(req: AblationRequest, tracker, tally, keys) -> None:
    """The s study on the trained ensemble's first video session with ground truth (synthetic data):
    linear, and nonlinear where the dataset is calibrated; skipped with a notice on real data."""
    # lazy: the ensemble code brings OpenCV, and methods.postprocess (JAX, optax): only for a trained source
    from benchmark.ablations.ensemble import ensure_ensemble, scale_key
    from benchmark.evaluation.entries import video_truth, video_visibility
    from benchmark.synthetic.ensembles import Ensemble, Truth
    from methods.postprocess.s_rules import DEFAULT_S_RULE, S_RULES

    ens = ensure_ensemble(req, tracker, tally)
    ds = ens.dataset
    session = next((s for s in sorted(ens.sessions) if video_truth(ds.root, s, 1) is not None), None)
    if session is None:
        print(f"[bench run] notice: {ds.name} has no video ground truth; no s study on the trained ensemble")
        return
    smoothers = ["eks_linear"] + (["eks_nonlinear"] if ds.calibrated else [])
    rules = list(dict.fromkeys([*S_RULES, DEFAULT_S_RULE]))
    if req.profile_name == "smoke":
        smoothers, rules = smoothers[:1], [DEFAULT_S_RULE]
    name = f"trained {ds.name} {ens.method} ({session})"
    scale, why = ens.variance_scale(tracker)
    print(f"[bench run] variance calibration of the trained ensemble: {why}", flush=True)
    material = {
        "ablation": "smoothing",
        "source": "trained-truth",
        "members": ens.keys,
        "session": session,
        "variance_scale": scale_key(scale),
    }

    def make():
        preds, likelihood = ens.sessions[session]
        uv = video_truth(ds.root, session, preds.shape[1])
        visible = video_visibility(ds.root, session, len(uv))
        rig = ds.rig.subset(ds.view_names) if ds.calibrated else None
        members = Ensemble(preds[:, : len(uv)], likelihood[:, : len(uv)], np.zeros(visible.shape, bool))
        return Truth(rig, None, uv, visible), members

    params = {"method": "eks", "dataset": ds.name, "seed": 0, "n_train": "ensemble", "session": session}
    study = _Study(
        material=material,
        run_name=f"smoothing-trained-{ds.name}",
        params=params,
        label=f"the trained ensemble: {name}",
        source=name,
        make=make,
        smoothers=smoothers,
        rules=rules,
        variance_scale=scale,
    )
    _study_run(req, tracker, tally, keys, study)


def _sources(req: AblationRequest, tracker, tally):
    """(name, preds, likelihood, keypoints, latent_dim, key-material) for each source."""
    # lazy: the ensemble and prediction loaders bring scipy and jaxtyping, only when sources are read
    from benchmark.ablations.ensemble import ensure_ensemble
    from benchmark.loaders.predictions import discover_files, load_ensemble

    for source in OmegaConf.to_container(req.settings.sources, resolve=True):
        if source["kind"] == "synthetic":
            continue  # `_synthetic_runs`
        if source["kind"] == "trained":
            ens = ensure_ensemble(req, tracker, tally)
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
                {
                    "files": files_digest(sorted(folder.glob("*.csv"))),
                    "views": list(source["views"]),
                    "fps": source.get("fps"),
                },  # not the path
                float(source.get("fps") or "nan"),
            )


def run(req: AblationRequest, tracker: Tracker) -> dict:
    tally = Tally()
    keys = []
    for name, preds, lik, keypoints, n_latent, material, fps in _sources(req, tracker, tally):
        key = keyed_run(
            {"ablation": "smoothing", "source": name, "material": material, "n_latent": n_latent},
            ("benchmark.ablations.smoothing", "methods.postprocess.linear_eks"),
        )
        with claim_run(tracker, req.name, key, req.reuse, tally) as found:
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
                "profile": req.profile_name,
            }
            with tracker.run(req.name, f"smoothing-{name}", key, params) as log:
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
    for source in OmegaConf.to_container(req.settings.sources, resolve=True):
        if source["kind"] == "synthetic":
            _synthetic_runs(req, source, tracker, tally, keys)
        elif source["kind"] == "trained" and source.get("s_study", True):
            _trained_study(req, tracker, tally, keys)
        elif source["kind"] == "files" and source.get("panel_keypoint") and Path(source["dir"]).is_dir():
            keys.append(_panel_run(req, source, tracker, tally))
    return {"runs": keys, **tally.as_dict()}


def _panel_run(req: AblationRequest, source: dict, tracker: Tracker, tally: Tally) -> str:
    """The qualitative panels' tables (`benchmark.ablations.panels`) of a real ensemble: traces of
    ``panel_keypoint`` (the paper's paw1LH on the mirror-mouse data) and the distance-based example rules."""
    # lazy: the panels and prediction loaders bring scipy and jaxtyping, only for a panel run
    from benchmark.ablations.eks import postprocess_config
    from benchmark.ablations.panels import PANEL_METHOD, panel_tables
    from benchmark.loaders.predictions import discover_files, load_ensemble

    folder, views = Path(source["dir"]), list(source["views"])
    pp = postprocess_config({"postprocess": "eks_linear"}, {"latent_dim": int(source.get("latent_dim", 3))})
    files = files_digest(sorted(folder.glob("*.csv")))
    material = {"files": files, "views": views, "keypoint": source["panel_keypoint"]}
    key = keyed_run(
        {"ablation": "smoothing", "source": source["name"], "panel": material, "postprocess": pp},
        ("benchmark.ablations.smoothing", "benchmark.ablations.panels", "methods.postprocess.linear_eks"),
    )
    with claim_run(tracker, req.name, key, req.reuse, tally) as found:
        if found is not None:
            return found
        print(f"[bench run] panel tables: {source['name']}, {source['panel_keypoint']}", flush=True)
        preds, lik, _, keypoints = load_ensemble(discover_files(folder, views), views)[:4]
        tables = panel_tables(
            preds,
            lik,
            postprocess=pp,
            dataset=source["name"],
            session="video",
            view_names=views,
            keypoint_names=list(keypoints),
            keypoint=source["panel_keypoint"],
            threshold=float(pp.threshold),
        )
        params = {"method": PANEL_METHOD, "dataset": source["name"], "seed": 0, "n_train": "ensemble"}
        with tracker.run(req.name, f"{PANEL_METHOD}-{source['name']}", key, params) as log:
            for name, table in tables.items():
                log_csv(log, table, f"{name}.csv")
    return key.full


def write_tables(req: AblationRequest, tracker: Tracker, tables_dir, keys: list[str]) -> None:
    """metrics.csv, and each artifact stacked over the runs that logged it (the NLL-only sources log
    ``nll_grid``/``chosen_s``, the synthetic cases ``s_curve``/``s_rules``)."""
    runs = write_run_tables(tracker, write_panel_tables(tracker, keys, tables_dir), tables_dir)
    for name in ("nll_grid.csv", "chosen_s.csv", "s_curve.csv", "s_rules.csv"):
        frames = [f for f in (load_csv_artifact(tracker, run, name, required=False) for run in runs) if f is not None]
        if frames:
            write_table_atomic(pd.concat(frames, ignore_index=True), tables_dir / name)
