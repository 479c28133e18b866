"""`bench smooth`: post-process the prediction CSVs of an ensemble.

    bench smooth input_dir=<dir> views=[top,bot] method=<ensemble_median|eks_linear|eks_nonlinear|anipose>
                 inflate=<true|false> out_dir=<dir> [calibration=<toml>] [smooth_param=<float>]

Input: one Lightning Pose / EKS CSV per (member, view) in ``input_dir``, the view named in the file
name as a ``.``/``_``/``-``-delimited token (``180607_004.train_frames=75.rng=0.top.csv``); the files
of one member share the name with the view token removed. Output: ``<out_dir>/<view>.csv`` in EKS
format (``x, y, likelihood, x_ens_median, y_ens_median, x_ens_var, y_ens_var, x_posterior_var,
y_posterior_var``) and ``<out_dir>/3d.csv`` (``x, y, z`` and their posterior variances) where the
method has a 3D estimate.
"""

from __future__ import annotations

import re
import time
import warnings
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from benchmark.loaders.lp_csv import LabelTable, read_lp_csv, write_lp_csv

__all__ = ["main", "SmoothInputError", "enable_compilation_cache", "discover_files", "load_ensemble", "run_method", "write_outputs"]

METHODS = ("ensemble_median", "eks_linear", "eks_nonlinear", "anipose")
CALIBRATED = ("eks_nonlinear", "anipose")
EKS_COORDS = (
    "x", "y", "likelihood", "x_ens_median", "y_ens_median", "x_ens_var", "y_ens_var",
    "x_posterior_var", "y_posterior_var",
)


class SmoothInputError(ValueError):
    """The input folder, its CSVs or the calibration cannot be paired with the requested views."""


def _view_spans(name: str, view: str) -> list[tuple[int, int]]:
    pattern = r"(?:^|(?<=[._-]))" + re.escape(view) + r"(?=[._-]|$)"
    return [(m.start(), m.end()) for m in re.finditer(pattern, name)]


def discover_files(input_dir: Path, views: list[str]) -> dict[str, dict[str, Path]]:
    """Pair the CSVs of ``input_dir`` into members: ``{member key: {view: path}}``.

    A file belongs to view v when v occurs in its stem as a token delimited by ``.``, ``_``, ``-`` or
    the ends; when two views match (``top`` inside ``top-left``) the longest match wins if it covers
    the others. The member key is the file name with the view token replaced by ``{view}``.

    Raises:
        SmoothInputError: naming unmatched files, ambiguous files, duplicate or incomplete members.
    """
    if not input_dir.is_dir():
        raise SmoothInputError(f"{input_dir}: input_dir is not a directory")
    files = sorted(p for p in input_dir.iterdir() if p.suffix.lower() == ".csv" and p.is_file())
    if not files:
        raise SmoothInputError(f"{input_dir}: no .csv prediction files found")
    members: dict[str, dict[str, Path]] = {}
    unmatched, ambiguous = [], []
    for path in files:
        hits = [(view, span) for view in views for span in _view_spans(path.stem, view)]
        if not hits:
            unmatched.append(path.name)
            continue
        view, (a, b) = max(hits, key=lambda h: h[1][1] - h[1][0])
        if any(not (a <= s and e <= b) for _, (s, e) in hits):
            ambiguous.append(f"{path.name} (matches {sorted({v for v, _ in hits})})")
            continue
        key = path.stem[:a] + "{view}" + path.stem[b:]
        if view in members.setdefault(key, {}):
            raise SmoothInputError(f"{input_dir}: two files for member {key!r} and view {view!r}")
        members[key][view] = path
    if unmatched:
        raise SmoothInputError(f"{input_dir}: files whose names contain none of the views {views}: {unmatched}")
    if ambiguous:
        raise SmoothInputError(f"{input_dir}: files matching several views: {ambiguous}")
    incomplete = {k: sorted(set(views) - set(v)) for k, v in members.items() if set(v) != set(views)}
    if incomplete:
        raise SmoothInputError(
            f"{input_dir}: members lacking a view's file (member name with {{view}}: missing views): {incomplete}"
        )
    return members


def load_ensemble(members: dict[str, dict[str, Path]], views: list[str]):
    """Read every member's CSVs into ``preds (M, T, V, K, 2)``, ``likelihood (M, T, V, K)``.

    Raises:
        SmoothInputError: files that disagree on frame count, frame index or keypoints (named).
    """
    tables = {key: {v: read_lp_csv(p) for v, p in per_view.items()} for key, per_view in members.items()}
    first_key = next(iter(tables))
    ref = tables[first_key][views[0]]
    ref_path = members[first_key][views[0]]
    preds, likes = [], []
    for key, per_view in tables.items():
        for view in views:
            table, path = per_view[view], members[key][view]
            if len(table.index) != len(ref.index):
                raise SmoothInputError(
                    f"{path}: {len(table.index)} frames but {ref_path.name} has {len(ref.index)}"
                )
            if table.index != ref.index:
                bad = next(i for i, (a, b) in enumerate(zip(table.index, ref.index)) if a != b)
                raise SmoothInputError(
                    f"{path}: row {bad} is frame {table.index[bad]!r} but {ref_path.name} has {ref.index[bad]!r}"
                )
            if sorted(table.keypoints) != sorted(ref.keypoints):
                raise SmoothInputError(
                    f"{path}: keypoints {table.keypoints} differ from {ref_path.name}'s {ref.keypoints}"
                )
        ordered = [per_view[v].select_keypoints(ref.keypoints) for v in views]
        preds.append(np.stack([t.xy for t in ordered], axis=1))
        likes.append(np.stack([t.likelihood if t.likelihood is not None else np.ones(t.xy.shape[:2])
                               for t in ordered], axis=1))
    return np.stack(preds), np.stack(likes), ref.index, list(ref.keypoints)


def _load_rig(cfg: DictConfig, views: list[str]):
    from methods.geometry import read_calibration

    path = Path(cfg.calibration)
    rig = read_calibration(path)
    matched = [v for v in views if v in rig.names]
    if not matched:
        raise SmoothInputError(f"{path}: calibration cameras {rig.names} match none of the views {views}")
    missing = [v for v in views if v not in rig.names]
    if missing:
        raise SmoothInputError(f"{path}: no camera for views {missing} (calibration cameras: {rig.names})")
    return rig.subset(views)


def run_method(cfg: DictConfig, preds: np.ndarray, likelihood: np.ndarray, rig=None):
    """Dispatch to the post-processor named by ``cfg.method`` with the config's settings."""
    import methods.postprocess as pp

    method = cfg.method
    if method not in METHODS:
        raise SmoothInputError(f"unknown method {method!r}; choose one of {list(METHODS)}")
    if method in CALIBRATED and rig is None:
        raise SmoothInputError(f"method {method!r} needs calibration=<toml> (methods without one: "
                               f"{[m for m in METHODS if m not in CALIBRATED]})")
    adam = pp.AdamConfig(**OmegaConf.to_container(cfg.adam)) if "adam" in cfg else pp.AdamConfig()
    smooth_param = cfg.get("smooth_param")
    if OmegaConf.is_config(smooth_param):
        smooth_param = OmegaConf.to_container(smooth_param)
    common = dict(smooth_param=smooth_param, inflate=bool(cfg.inflate), threshold=float(cfg.threshold),
                  max_doublings=int(cfg.max_doublings), adam=adam, s_fit_frames=cfg.get("s_fit_frames"))
    if method == "ensemble_median":
        return pp.ensemble_median(preds, likelihood)
    if method == "anipose":
        return pp.anipose_triangulation(preds, likelihood, rig)
    if method == "eks_linear":
        return pp.eks_linear(preds, likelihood, n_latent=int(cfg.n_latent),
                             pca_quantile=float(cfg.pca_quantile), **common)
    return pp.eks_nonlinear(preds, likelihood, rig, **common)


def write_outputs(out_dir: Path, result, likelihood: np.ndarray, index: list[str], keypoints: list[str],
                  views: list[str], scorer: str = "ensemble-kalman") -> list[Path]:
    """Write one EKS-format CSV per view and ``3d.csv`` when the result has 3D points.

    Args:
        out_dir: output folder (created).
        result: a `PostprocessResult`.
        likelihood: ``(T, V, K)`` likelihood column (the ensemble's mean confidence).
        index, keypoints, views: row names, keypoint names and view names.
        scorer: header scorer.
    """
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for v, view in enumerate(views):
        extra = {
            "x_ens_median": result.ens_median[:, v, :, 0], "y_ens_median": result.ens_median[:, v, :, 1],
            "x_ens_var": result.ens_var[:, v, :, 0], "y_ens_var": result.ens_var[:, v, :, 1],
            "x_posterior_var": result.var[:, v, :, 0], "y_posterior_var": result.var[:, v, :, 1],
        }
        table = LabelTable(index=index, keypoints=keypoints, xy=result.mean[:, v], likelihood=likelihood[:, v],
                           extra=extra, scorer=scorer, coords=EKS_COORDS)
        written.append(write_lp_csv(out_dir / f"{view}.csv", table))
    if result.points3d is not None:
        var3 = result.latent_var if result.latent_var is not None else np.full_like(result.points3d, np.nan)
        extra = {"z": result.points3d[..., 2], "x_var": var3[..., 0], "y_var": var3[..., 1], "z_var": var3[..., 2]}
        table = LabelTable(index=index, keypoints=keypoints, xy=result.points3d[..., :2], extra=extra,
                           scorer=scorer, coords=("x", "y", "z", "x_var", "y_var", "z_var"))
        written.append(write_lp_csv(out_dir / "3d.csv", table))
    return written


def _summary(result, keypoints: list[str], method: str, seconds: float, written: list[Path]) -> str:
    lines = [f"bench smooth: method={method}, {result.mean.shape[0]} frames, {result.mean.shape[1]} views, "
             f"{len(keypoints)} keypoints, {seconds:.2f} s"]
    lines.append(f"  {'keypoint':<16}{'s':>12}{'NLL':>14}{'inflated':>10}")
    for k, name in enumerate(keypoints):
        s = "-" if result.s is None else f"{result.s[k]:.4g}"
        nll = "-" if result.nll is None else f"{result.nll[k]:.2f}"
        lines.append(f"  {name:<16}{s:>12}{nll:>14}{result.inflated_fraction[k]:>10.1%}")
    lines.append("  wrote " + ", ".join(str(p) for p in written))
    return "\n".join(lines)


def enable_compilation_cache(cache_dir: str | None) -> None:
    """Keep JAX's compiled smoothers on disk (``jax_compilation_cache_dir``), so a repeated command
    skips most of the ~3 s of XLA compilation. ``None`` leaves the cache off."""
    if not cache_dir:
        return
    import jax

    path = Path(cache_dir).expanduser()
    path.mkdir(parents=True, exist_ok=True)
    jax.config.update("jax_compilation_cache_dir", str(path))
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def main(cfg: DictConfig) -> None:
    """Entry point of `bench smooth` (see the module docstring)."""
    start = time.perf_counter()
    enable_compilation_cache(cfg.get("jax_cache_dir"))
    for key in ("input_dir", "views", "out_dir"):
        if OmegaConf.is_missing(cfg, key) or cfg.get(key) is None:
            raise SmoothInputError(f"bench smooth needs {key}=... (see `bench --help`)")
    views = [str(cfg.views)] if isinstance(cfg.views, str) else [str(v) for v in cfg.views]
    if len(set(views)) != len(views) or not views:
        raise SmoothInputError(f"views must be distinct and non-empty, got {views}")
    if cfg.method not in METHODS:
        raise SmoothInputError(f"unknown method {cfg.method!r}; choose one of {list(METHODS)}")
    rig = _load_rig(cfg, views) if cfg.get("calibration") else None
    members = discover_files(Path(cfg.input_dir), views)
    preds, likelihood, index, keypoints = load_ensemble(members, views)
    result = run_method(cfg, preds, likelihood, rig)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # frames where every member is NaN
        valid = np.all(np.isfinite(preds), axis=-1)
        mean_like = np.nanmean(np.where(valid, likelihood, np.nan), axis=0)
    written = write_outputs(Path(cfg.out_dir), result, mean_like, index, keypoints, views, scorer=str(cfg.method))
    print(_summary(result, keypoints, cfg.method, time.perf_counter() - start, written))
