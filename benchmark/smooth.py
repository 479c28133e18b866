"""Post-processing an ensemble's prediction files: read and screen the members, run a post-processor, write
the smoothed CSVs, the 3D points and the reprojection table. `bench smooth` (`benchmark.commands.smooth`, whose
docstring is the verb's page) and the eks and distillation ablations call these."""

from __future__ import annotations

import inspect
import sys
import warnings
from pathlib import Path

import numpy as np
from omegaconf import DictConfig

from benchmark.loaders.lp_csv import LabelTable, read_lp_csv, write_lp_csv
from benchmark.loaders.points3d import write_points3d
from benchmark.loaders.predictions import PredictionFilesError, discover_files, load_ensemble
from methods.geometry import RigArrays, project_points

__all__ = [
    "SmoothInputError",
    "OUTPUT_3D",
    "blank_unobserved",
    "check_postprocessor",
    "enable_compilation_cache",
    "heldout_variance_scale",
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
OUTPUT_3D = "3d.csv"
OUTPUT_SLP = "smoothed.slp"  # slp_out=true: the smoothed points as SLEAP predicted instances


def heldout_variance_scale(heldout_dir: Path, labels_dir: Path, views: list[str], keypoints: list[str]) -> tuple:
    """The variance multiplier ``(K,)`` fitted on the members' predictions in ``heldout_dir`` against the labels
    in ``labels_dir`` (`methods.postprocess.calibration.fit_variance_scale`), and how many frames it used.

    Raises:
        SmoothInputError: unpairable files, a label file or row that is missing, too few labelled entries.
    """
    # lazy: methods.postprocess (JAX, optax), only where a held-out scale is fitted
    from methods.postprocess.calibration import CalibrationDataError, fit_variance_scale

    members = discover_files(heldout_dir, views)
    preds, likelihood, _, names = load_ensemble(members, views, rows_by_view=True)
    # each view's rows (load_ensemble returns the first view's; the members agree on them within a view)
    index = {v: read_lp_csv(p).index for v, p in next(iter(members.values())).items()}
    order = [names.index(k) if k in names else None for k in keypoints]
    if None in order:
        missing = [k for k, o in zip(keypoints, order) if o is None]
        raise SmoothInputError(f"{heldout_dir}: no predictions of keypoints {missing}")
    preds, likelihood = preds[..., order, :], likelihood[..., order]
    truth = np.full(preds.shape[1:], np.nan)
    for v, view in enumerate(views):
        path = labels_dir / f"CollectedData_{view}.csv"
        if not path.is_file():
            raise SmoothInputError(f"{path}: no such label file (heldout_labels needs CollectedData_<view>.csv)")
        table = read_lp_csv(path)
        rows = {name: i for i, name in enumerate(table.index)}
        absent = [r for r in index[view] if r not in rows]
        if absent:
            raise SmoothInputError(f"{path}: no label row {absent[0]!r} ({len(absent)} predicted frames unlabelled)")
        columns = {k: i for i, k in enumerate(table.keypoints)}
        for k, name in enumerate(keypoints):
            if name in columns:
                truth[:, v, k] = table.xy[[rows[r] for r in index[view]], columns[name]]
    try:
        return fit_variance_scale(preds, truth, likelihood), preds.shape[1]
    except CalibrationDataError as err:
        raise SmoothInputError(f"{heldout_dir}: {err}") from None


def postprocessor_name(pp_cfg: DictConfig) -> str:
    """The post-processor's function name (``eks_linear``, ``anipose_triangulation``, ...)."""
    return str(pp_cfg._target_).rsplit(".", 1)[-1]


def needs_calibration(pp_cfg: DictConfig) -> bool:
    """Whether the post-processor needs a camera rig: its function takes ``rig`` without a default.

    The one place that says which post-processors are calibrated-only: the functions' signatures.
    """
    # lazy: Hydra; `bench run` imports this module for the compilation cache alone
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
    # lazy: Hydra; `bench run` imports this module for the compilation cache alone
    from hydra.utils import instantiate

    calibrated = needs_calibration(pp_cfg)
    if calibrated and rig is None:
        raise SmoothInputError(f"postprocess {postprocessor_name(pp_cfg)!r} needs calibration=<toml>")
    fn = instantiate(pp_cfg, _convert_="all")
    return fn(preds, likelihood, rig) if calibrated else fn(preds, likelihood)


def check_postprocessor(pp_cfg: DictConfig, n_views: int, n_keypoints: int) -> None:
    """Refuse a ``postprocess.<setting>`` the function does not take or that is out of range for this
    ensemble (`methods.postprocess.check_settings`), naming the config key, before anything is run.

    Raises:
        SmoothInputError: ``postprocess.<setting>=<value>: <rule>``.
    """
    # lazy: Hydra and methods.postprocess (JAX, optax); `bench run` imports this for the cache alone
    from hydra.utils import instantiate

    from methods.postprocess import PostprocessSettingError, check_settings

    fn = instantiate(pp_cfg, _convert_="all")  # a functools.partial: the function and its settings
    accepted = inspect.signature(fn.func).parameters
    unknown = [k for k in fn.keywords if k not in accepted]
    if unknown:
        takes = [k for k, p in accepted.items() if p.default is not inspect.Parameter.empty and k != "stats"]
        raise SmoothInputError(
            f"postprocess.{unknown[0]}: not a setting of {postprocessor_name(pp_cfg)} (its settings: {takes})"
        )
    try:
        check_settings(fn.keywords, n_views=n_views, n_keypoints=n_keypoints)
    except PostprocessSettingError as err:
        raise SmoothInputError(f"postprocess.{err}") from None


OUTLIER_RULES = ("refuse", "nan")
BOUND_PER_SIDE = 10.0  # with a calibration: a coordinate may lie this many image sides away, no further


def screen_outliers(preds, members, views, keypoints, index, *, bounds: np.ndarray, rule: str) -> list[str]:
    """Coordinates beyond their view's bound: refused (``rule="refuse"``), or made NaN in ``preds`` in place
    (``"nan"``) and returned, one line each, for the summary. No smoother ever squares such a number.

    Raises:
        SmoothInputError: the first such coordinate, naming its file, row, frame, keypoint and column.
    """
    with np.errstate(invalid="ignore"):
        beyond = np.abs(preds) > bounds[None, None, :, None, None]  # (M, T, V, K, 2)
    if not beyond.any():
        return []
    names = list(members)
    hits = np.argwhere(beyond)
    if rule == "refuse":
        m, t, v, k, c = hits[0]
        raise SmoothInputError(
            f"{members[names[m]][views[v]]}: row {t} (frame {index[t]}), keypoint {keypoints[k]}, column "
            f"{'xy'[c]} = {preds[m, t, v, k, c]:.6g} is beyond ±{bounds[v]:.6g} px ({len(hits)} such values in "
            f"all); fix the file, or on_outlier=nan treats them as missing"
        )
    notes = []
    for m, t, v, k in sorted({tuple(h[:4]) for h in hits}):
        notes.append(f"{Path(members[names[m]][views[v]]).name} frame {index[t]} {keypoints[k]}")
    preds[np.any(beyond, axis=-1)] = np.nan
    return notes


def blank_nonfinite(result, never: np.ndarray):
    """NaN in place of any infinite mean or variance (no output holds inf), and the ``(V, K)`` entries where a
    seen keypoint came out not finite in some frame (the smoother failed there), for the summary."""
    bad = ~np.isfinite(result.mean).all(-1) | ~np.isfinite(result.var).all(-1)  # (T, V, K)
    failed = bad.any(axis=0) & ~never
    if not (np.isinf(result.mean).any() or np.isinf(result.var).any()):
        return result, failed
    clean = {k: np.where(np.isinf(getattr(result, k)), np.nan, getattr(result, k)) for k in ("mean", "var")}
    return result._replace(**clean), failed


def blank_unobserved(result, preds: np.ndarray):
    """NaN where the ensemble gives the method nothing to estimate from, and what was blanked.

    A keypoint no member predicted in any frame or view has no estimate anywhere (the smoothers would
    report their prior: x = y = 0 with a variance of 1e6); a view that never saw a keypoint has one only
    when the method has a 3D point to project into it (``points3d``).

    Args:
        result: the `PostprocessResult`.
        preds: ``(M, T, V, K, 2)`` the ensemble.

    Returns:
        ``(result, never)``: the result with means and variances NaN there (``points3d`` and its variance
        too for the keypoints never seen), and ``never`` ``(V, K)`` bool, True where a view never saw a keypoint.
    """
    never = ~np.any(np.all(np.isfinite(preds), axis=-1), axis=(0, 1))  # (V, K)
    blank = np.broadcast_to(never.all(axis=0), never.shape) if result.points3d is not None else never
    if not blank.any():
        return result, never
    keep = ~blank[None, :, :, None]
    changes = {"mean": np.where(keep, result.mean, np.nan), "var": np.where(keep, result.var, np.nan)}
    if result.points3d is not None:
        gone = never.all(axis=0)[None, :, None]
        changes["points3d"] = np.where(gone, np.nan, result.points3d)
        if result.latent_var is not None and result.latent_var.shape == result.points3d.shape:
            changes["latent_var"] = np.where(gone, np.nan, result.latent_var)
    return result._replace(**changes), never


def write_outputs(
    out_dir: Path,
    result,
    likelihood: np.ndarray,
    index: list[str],
    keypoints: list[str],
    views: list[str],
    *,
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
        var3 = result.latent_var
        var3 = var3 if var3 is not None and var3.shape == result.points3d.shape else None
        written.append(write_points3d(out_dir / OUTPUT_3D, index, keypoints, result.points3d, var3))
    return written


def reprojection_table(result, rig) -> np.ndarray | None:
    """``(V, K)`` median over frames of the 3D estimate's reprojection error against the ensemble median (px)."""
    if result.points3d is None or rig is None:
        return None
    reproj = np.asarray(project_points(result.points3d, RigArrays.from_rig(rig)))  # (T, K, V, 2)
    err = np.linalg.norm(reproj - np.swapaxes(result.ens_median, 1, 2), axis=-1)  # (T, K, V)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a keypoint never seen in a view
        return np.nanmedian(err, axis=0).T


def enable_compilation_cache(cache_dir: str | None) -> None:
    """Keep JAX's compiled smoothers on disk (``jax_compilation_cache_dir``), so a repeated command
    skips most of the ~3 s of XLA compilation. ``None`` leaves the cache off (and turns off one an earlier
    call in this process turned on). JAX opens its cache at the first compile and keeps it: a new folder is
    applied by resetting that cache."""
    if not cache_dir:
        if "jax" in sys.modules:  # never import JAX only to find the cache off
            # lazy: JAX: never imported only to find the cache off
            import jax

            if jax.config.jax_compilation_cache_dir is not None:
                jax.config.update("jax_compilation_cache_dir", None)
                _reopen_compilation_cache()
        return
    # lazy: JAX; `bench smooth` and `bench run` import this module before any smoother runs
    import jax

    path = Path(cache_dir).expanduser()
    path.mkdir(parents=True, exist_ok=True)
    if jax.config.jax_compilation_cache_dir != str(path):
        jax.config.update("jax_compilation_cache_dir", str(path))
        _reopen_compilation_cache()
    jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.2)
    jax.config.update("jax_persistent_cache_min_entry_size_bytes", 0)


def _reopen_compilation_cache() -> None:
    # lazy: JAX, only when the cache folder changes
    from jax.experimental.compilation_cache import compilation_cache

    compilation_cache.reset_cache()  # the next compile opens the folder now configured
