"""`bench smooth`: post-process the prediction CSVs of an ensemble.

    bench smooth input_dir=<dir> views=[top,bot] postprocess=<ensemble_median|eks_linear|eks_nonlinear|anipose>
                 out_dir=<dir> [calibration=<toml>] [postprocess.inflate=false] [postprocess.smooth_param=<float>]

The post-processors are the config group ``benchmark/conf/postprocess/`` (``bench list``): each file's
``_target_`` names the function, its other keys are that function's settings. Whether one needs
calibration is read from the function itself (a ``rig`` argument without a default).

Input: one Lightning Pose / EKS CSV per (member, view) in ``input_dir``, the view named in the file
name as a ``.``/``_``/``-``-delimited token (``180607_004.train_frames=75.rng=0.top.csv``); the files
of one member share the name with the view token removed. Output: ``<out_dir>/<view>.csv`` in EKS
format (``x, y, likelihood, x_ens_median, y_ens_median, x_ens_var, y_ens_var, x_posterior_var,
y_posterior_var``) and ``<out_dir>/3d.csv`` (``x, y, z`` and their posterior variances) where the
method has a 3D estimate.
"""

from __future__ import annotations

import time
import warnings
from pathlib import Path

import numpy as np
from omegaconf import DictConfig, OmegaConf

from benchmark.loaders.lp_csv import LabelTable, write_lp_csv
from benchmark.predictions import PredictionFilesError, discover_files, load_ensemble

__all__ = [
    "main",
    "SmoothInputError",
    "enable_compilation_cache",
    "discover_files",
    "load_ensemble",
    "postprocessor_name",
    "needs_calibration",
    "run_postprocessor",
    "write_outputs",
]

EKS_COORDS = (
    "x",
    "y",
    "likelihood",
    "x_ens_median",
    "y_ens_median",
    "x_ens_var",
    "y_ens_var",
    "x_posterior_var",
    "y_posterior_var",
)


SmoothInputError = PredictionFilesError  # `bench smooth`'s bad-input error: the files, the calibration, the views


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


def postprocessor_name(pp_cfg: DictConfig) -> str:
    """The post-processor's function name (``eks_linear``, ``anipose_triangulation``, ...)."""
    return str(pp_cfg._target_).rsplit(".", 1)[-1]


def needs_calibration(pp_cfg: DictConfig) -> bool:
    """Whether the post-processor needs a camera rig: its function takes ``rig`` without a default.

    The one place that says which post-processors are calibrated-only: the functions' signatures.
    """
    import inspect

    from hydra.utils import get_method

    param = inspect.signature(get_method(str(pp_cfg._target_))).parameters.get("rig")
    return param is not None and param.default is inspect.Parameter.empty


def run_postprocessor(pp_cfg: DictConfig, preds: np.ndarray, likelihood: np.ndarray, rig=None):
    """Build the post-processor of ``pp_cfg`` (a ``conf/postprocess`` entry) and run it on one ensemble.

    Args:
        pp_cfg: the composed ``postprocess`` node (``_target_`` + settings).
        preds, likelihood: ``(M, T, V, K, 2)`` and ``(M, T, V, K)``.
        rig: the views' `CameraRig` (required by calibrated post-processors).

    Raises:
        SmoothInputError: a calibrated post-processor without a rig.
    """
    from hydra.utils import instantiate

    calibrated = needs_calibration(pp_cfg)
    if calibrated and rig is None:
        raise SmoothInputError(f"postprocess {postprocessor_name(pp_cfg)!r} needs calibration=<toml>")
    fn = instantiate(pp_cfg, _convert_="all")
    return fn(preds, likelihood, rig) if calibrated else fn(preds, likelihood)


def write_outputs(
    out_dir: Path,
    result,
    likelihood: np.ndarray,
    index: list[str],
    keypoints: list[str],
    views: list[str],
    scorer: str = "ensemble-kalman",
) -> list[Path]:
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
            "x_ens_median": result.ens_median[:, v, :, 0],
            "y_ens_median": result.ens_median[:, v, :, 1],
            "x_ens_var": result.ens_var[:, v, :, 0],
            "y_ens_var": result.ens_var[:, v, :, 1],
            "x_posterior_var": result.var[:, v, :, 0],
            "y_posterior_var": result.var[:, v, :, 1],
        }
        table = LabelTable(
            index=index,
            keypoints=keypoints,
            xy=result.mean[:, v],
            likelihood=likelihood[:, v],
            extra=extra,
            scorer=scorer,
            coords=EKS_COORDS,
        )
        written.append(write_lp_csv(out_dir / f"{view}.csv", table))
    if result.points3d is not None:
        var3 = result.latent_var if result.latent_var is not None else np.full_like(result.points3d, np.nan)
        extra = {"z": result.points3d[..., 2], "x_var": var3[..., 0], "y_var": var3[..., 1], "z_var": var3[..., 2]}
        table = LabelTable(
            index=index,
            keypoints=keypoints,
            xy=result.points3d[..., :2],
            extra=extra,
            scorer=scorer,
            coords=("x", "y", "z", "x_var", "y_var", "z_var"),
        )
        written.append(write_lp_csv(out_dir / "3d.csv", table))
    return written


def _summary(result, keypoints: list[str], method: str, seconds: float, written: list[Path]) -> str:
    lines = [
        f"bench smooth: postprocess={method}, {result.mean.shape[0]} frames, {result.mean.shape[1]} views, "
        f"{len(keypoints)} keypoints, {seconds:.2f} s"
    ]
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
    name = postprocessor_name(cfg.postprocess)
    rig = _load_rig(cfg, views) if cfg.get("calibration") else None
    members = discover_files(Path(cfg.input_dir), views)
    preds, likelihood, index, keypoints = load_ensemble(members, views)
    result = run_postprocessor(cfg.postprocess, preds, likelihood, rig)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # frames where every member is NaN
        valid = np.all(np.isfinite(preds), axis=-1)
        mean_like = np.nanmean(np.where(valid, likelihood, np.nan), axis=0)
    written = write_outputs(Path(cfg.out_dir), result, mean_like, index, keypoints, views, scorer=name)
    print(_summary(result, keypoints, name, time.perf_counter() - start, written))
