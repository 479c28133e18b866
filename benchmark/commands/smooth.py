"""`bench smooth`: post-process the prediction CSVs of an ensemble.

    bench smooth input_dir=<dir> views=[top,bot] postprocess=<ensemble_median|eks_linear|eks_nonlinear|anipose>
                 out_dir=<dir> [calibration=<toml>] [postprocess.inflate=false] [postprocess.smooth_param=<float>]
                 [heldout_dir=<dir> heldout_labels=<dir>]

The post-processors are the config group ``benchmark/conf/postprocess/`` (``bench list``): each file's
``_target_`` names the function, its other keys are that function's settings. Whether one needs
calibration is read from the function itself (a ``rig`` argument without a default).

Input: one Lightning Pose / EKS CSV per (member, view) in ``input_dir`` (or SLEAP / DeepLabCut files, one per
member and view or one multi-camera ``.slp`` per member, with ``individual=<track>``:
`benchmark.convert.members`), the view named in the file
name as a ``.``/``_``/``-``-delimited token (``180607_004.train_frames=75.rng=0.top.csv``); the files
of one member share the name with the view token removed. Output: ``<out_dir>/<view>.csv`` in EKS
format (``x, y, likelihood, x_ens_median, y_ens_median, x_ens_var, y_ens_var, x_posterior_var,
y_posterior_var``) and ``<out_dir>/3d.csv`` where the method has a 3D estimate: one row per frame and keypoint,
``frame, keypoint, x, y, z`` in the calibration's units and, for the nonlinear EKS, ``x_var, y_var, z_var``
(`benchmark.loaders.points3d`); the summary then gives the median reprojection error per view and keypoint.
An estimate the ensemble cannot support is written as NaN (empty cells) and
named in the printed summary: a keypoint no member predicted in any frame and view, and, for methods
without a 3D point to reproject (ensemble median, linear EKS), a view that never saw the keypoint.

With ``heldout_dir`` (the same members' CSVs, named as in ``input_dir``, on labelled frames none of them
trained on) and ``heldout_labels`` (a folder with those frames' ``CollectedData_<view>.csv``, rows named as
in the prediction files), every posterior variance written is multiplied by the one factor that makes the
ensemble's 90% interval hold 90% of those labelled entries (`methods.postprocess.calibration`): members
trained on the same labels share their errors, and their spread alone is too small. The means are unchanged.

Every setting is checked before any output is made: the config (Hydra refuses unknown keys and wrong
types), the post-processor's settings against the loaded ensemble (``postprocess.n_latent`` < 2V, a
positive ``postprocess.smooth_param``), and ``out_dir`` (a folder, or a path one can be made at, with no
folder where an output goes). The outputs are written into a temporary folder beside or inside
``out_dir`` and moved into place only once all are written, so a failure leaves ``out_dir`` as it was.
These are the tool's outputs: ``<view>.csv`` for the views given, ``3d.csv`` and (``slp_out=true``, SLEAP
members) ``smoothed.slp``; a ``3d.csv`` or ``smoothed.slp`` left by an earlier run is removed when this run
writes none (it would sit beside outputs it does not belong to); other files in ``out_dir`` are never touched.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import tempfile
import time
import uuid
import warnings
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
from omegaconf import DictConfig, OmegaConf

from benchmark.convert.members import holds_foreign_predictions, write_foreign_members
from benchmark.convert.sleap import write_smoothed_slp
from benchmark.loaders.predictions import discover_files, load_ensemble
from benchmark.smooth import (
    BOUND_PER_SIDE,
    OUTLIER_RULES,
    OUTPUT_3D,
    OUTPUT_SLP,
    SmoothInputError,
    blank_nonfinite,
    blank_unobserved,
    check_postprocessor,
    enable_compilation_cache,
    heldout_variance_scale,
    needs_calibration,
    postprocessor_name,
    reprojection_table,
    run_postprocessor,
    screen_outliers,
    write_outputs,
)
from methods.errors import BenchUserError
from methods.geometry import read_calibration


@dataclasses.dataclass(frozen=True)
class SmoothRequest:
    """What one `bench smooth` is asked to do, read and checked once from the composed config
    (``benchmark/conf/smooth.yaml``, typed by `benchmark.core.schema.SmoothRoot`)."""

    input_dir: Path
    out_dir: Path
    views: list[str]
    postprocess: Any  # the post-processor's config group entry: ``_target_`` and that function's settings
    calibration: Path | None
    allow_degenerate_rig: bool
    max_abs_px: float  # the coordinate bound without a calibration (`_bounds`)
    on_outlier: str
    allow_duplicate_frames: bool
    individual: str | None  # SLEAP / DeepLabCut members: the track to smooth
    slp_out: bool
    heldout_dir: Path | None
    heldout_labels: Path | None
    jax_cache_dir: str | None

    @classmethod
    def from_config(cls, cfg: DictConfig) -> SmoothRequest:
        """The request, after checking the settings that need no file: the required keys, distinct views, the
        coordinate bound, the outlier rule and the held-out pair."""
        views = _views(cfg)
        limit = float(cfg.max_abs_px)
        if not np.isfinite(limit) or limit <= 0:
            raise SmoothInputError(f"max_abs_px={cfg.max_abs_px}: must be a positive number of pixels")
        if cfg.on_outlier not in OUTLIER_RULES:
            raise SmoothInputError(f"on_outlier={cfg.on_outlier}: must be one of {list(OUTLIER_RULES)}")
        if (cfg.get("heldout_dir") is None) != (cfg.get("heldout_labels") is None):
            raise SmoothInputError("heldout_dir and heldout_labels go together: give both or neither")

        def path(key: str) -> Path | None:
            return None if cfg.get(key) is None else Path(cfg[key])

        return cls(
            input_dir=Path(cfg.input_dir),
            out_dir=Path(cfg.out_dir),
            views=views,
            postprocess=cfg.postprocess,
            calibration=path("calibration") if cfg.get("calibration") else None,
            allow_degenerate_rig=bool(cfg.get("allow_degenerate_rig", False)),
            max_abs_px=limit,
            on_outlier=str(cfg.on_outlier),
            allow_duplicate_frames=bool(cfg.get("allow_duplicate_frames", False)),
            individual=None if cfg.get("individual") is None else str(cfg.individual),
            slp_out=bool(cfg.get("slp_out")),
            heldout_dir=path("heldout_dir"),
            heldout_labels=path("heldout_labels"),
            jax_cache_dir=cfg.get("jax_cache_dir"),
        )


def _load_rig(request: SmoothRequest):
    path, views = request.calibration, request.views
    rig = read_calibration(path, allow_degenerate=request.allow_degenerate_rig)
    matched = [v for v in views if v in rig.names]
    if not matched:
        raise SmoothInputError(f"{path}: calibration cameras {rig.names} match none of the views {views}")
    missing = [v for v in views if v not in rig.names]
    if missing:
        raise SmoothInputError(f"{path}: no camera for views {missing} (calibration cameras: {rig.names})")
    return rig.subset(views)


def _bounds(request: SmoothRequest, rig) -> np.ndarray:
    """Per view, the largest |coordinate| a prediction may have: 10 x the camera's longer image side where a
    calibration gives it, else ``max_abs_px``."""
    limit, views = request.max_abs_px, request.views
    if rig is None:
        return np.full(len(views), limit)
    return np.array([min(limit, BOUND_PER_SIDE * max(rig[v].size)) for v in views], dtype=float)


def _nan_notes(outliers: list[str], failed: np.ndarray, views: list[str], keypoints: list[str]) -> list[str]:
    """Summary lines naming every entry written as NaN for a reason other than never being predicted."""
    lines = []
    if outliers:
        shown = "; ".join(outliers[:10]) + (f"; and {len(outliers) - 10} more" if len(outliers) > 10 else "")
        lines.append(f"  outliers treated as missing (on_outlier=nan), {len(outliers)} entries: {shown}")
    for v, view in enumerate(views):
        names = [keypoints[k] for k in np.flatnonzero(failed[v])]
        if names:
            lines.append(
                f"  written as NaN in some frames of view {view!r}, the smoother gave no finite value: {names}"
            )
    return lines


def _summary(
    result,
    keypoints: list[str],
    method: str,
    seconds: float,
    written: list[Path],
    *,
    never: np.ndarray | None = None,
    views: list[str] | None = None,
    reproj: np.ndarray | None = None,
) -> str:
    """The printed summary: per keypoint the fitted s, NLL and inflated fraction; the keypoints (and, without a 3D
    estimate, the views) written as NaN because no member predicted them (``never``, ``(V, K)``); the median
    reprojection error per view and keypoint (``reproj``, ``(V, K)``); and the files written."""
    lines = [
        f"bench smooth: postprocess={method}, {result.mean.shape[0]} frames, {result.mean.shape[1]} views, "
        f"{len(keypoints)} keypoints, {seconds:.2f} s"
    ]
    lines.append(f"  {'keypoint':<16}{'s':>12}{'NLL':>14}{'inflated':>10}")
    for k, name in enumerate(keypoints):
        s = "-" if result.s is None else f"{result.s[k]:.4g}"
        nll = "-" if result.nll is None else f"{result.nll[k]:.2f}"
        if never is not None and never[:, k].all():
            s = nll = "-"
        lines.append(f"  {name:<16}{s:>12}{nll:>14}{result.inflated_fraction[k]:>10.1%}")
    if never is not None and never.any():
        gone = [name for k, name in enumerate(keypoints) if never[:, k].all()]
        if gone:
            lines.append(f"  never predicted by any member in any view, written as NaN: {gone}")
        if result.points3d is None:
            for v, view in enumerate(views or []):
                unseen = [name for k, name in enumerate(keypoints) if never[v, k] and not never[:, k].all()]
                if unseen:
                    lines.append(f"  never predicted in view {view!r}, written as NaN there: {unseen}")
    if reproj is not None and views:
        lines.append("  median reprojection error of the 3D estimate against the ensemble median, px (view columns):")
        lines.append(f"  {'keypoint':<16}" + "".join(f"{v[:9]:>10}" for v in views))
        for k, name in enumerate(keypoints):
            lines.append(
                f"  {name:<16}" + "".join("         -" if not np.isfinite(e) else f"{e:>10.2f}" for e in reproj[:, k])
            )
    lines.append("  wrote " + ", ".join(str(p) for p in written))
    return "\n".join(lines)


def _check_out_dir(out_dir: Path, input_dir: Path, names: list[str]) -> None:
    """Refuse an ``out_dir`` the outputs cannot go to, before anything is computed."""
    if out_dir.exists() and not out_dir.is_dir():
        raise SmoothInputError(f"out_dir={out_dir}: is a file, not a folder")
    if out_dir.is_dir() and input_dir.is_dir() and out_dir.resolve() == input_dir.resolve():
        raise SmoothInputError(f"out_dir={out_dir}: is input_dir; the outputs would be read as members next time")
    for name in names:
        if (out_dir / name).is_dir():
            raise SmoothInputError(f"out_dir={out_dir}: {name} is a folder where an output goes; remove it")
    parent = out_dir
    while not parent.exists():
        parent = parent.parent
    if not parent.is_dir():
        raise SmoothInputError(f"out_dir={out_dir}: {parent} is a file, not a folder")


class _Staging:
    """A temporary folder the outputs are written to; `commit` moves them into ``out_dir``, `discard`
    removes it and any parent folders made for it, so a failure leaves nothing behind."""

    def __init__(self, out_dir: Path):
        self.out_dir, self.made = out_dir, []
        base = out_dir if out_dir.is_dir() else out_dir.parent
        missing = []
        while not base.exists():
            missing.append(base)
            base = base.parent
        try:
            for folder in reversed(missing):
                folder.mkdir()
                self.made.append(folder)
            base = out_dir if out_dir.is_dir() else out_dir.parent
            self.path = base / f".{out_dir.name or 'out'}.smooth-tmp-{uuid.uuid4().hex[:12]}"
            self.path.mkdir(mode=0o755)
        except OSError as err:
            self.path = None
            self.discard()
            raise SmoothInputError(f"out_dir={out_dir}: cannot be written ({err.strerror or err})") from None

    def commit(self, written: list[Path]) -> list[Path]:
        """Move the written files into ``out_dir`` (the whole folder at once when it is new), remove a stale
        `OUTPUT_3D`, and check every output is in place. Returns the final paths."""
        final = [self.out_dir / p.name for p in written]
        if not self.out_dir.exists():
            os.rename(self.path, self.out_dir)
        else:
            for path, target in zip(written, final):
                os.replace(path, target)
            for stale in (self.out_dir / OUTPUT_3D, self.out_dir / OUTPUT_SLP):
                if stale not in final and (stale.is_file() or stale.is_symlink()):
                    stale.unlink()
            self.path.rmdir()
        missing = [str(p) for p in final if not p.is_file()]
        if missing:
            raise SmoothInputError(f"out_dir={self.out_dir}: outputs missing after the move: {missing}")
        return final

    def discard(self) -> None:
        if self.path is not None:
            shutil.rmtree(self.path, ignore_errors=True)
        for folder in reversed(self.made):
            try:
                folder.rmdir()
            except OSError:
                break


class _Ensemble(NamedTuple):
    """The members' predictions as `load_ensemble` reads them, outliers screened, and where they came from."""

    preds: np.ndarray  # (M, T, V, K, 2)
    likelihood: np.ndarray  # (M, T, V, K)
    index: list[str]  # the frames' names
    keypoints: list[str]
    outliers: list[str]  # entries made NaN by on_outlier=nan, one line each
    first: dict[str, Path]  # per view, the first member's file as the user named it
    foreign: bool  # the members were SLEAP / DeepLabCut files, read as the suite's CSVs


def _views(cfg: DictConfig) -> list[str]:
    """The views, after checking that the required settings are given and the views are distinct."""
    for key in ("input_dir", "views", "out_dir"):
        if OmegaConf.is_missing(cfg, key) or cfg.get(key) is None:
            raise SmoothInputError(f"{key}=... is required (see `bench --help`)")
    views = [str(cfg.views)] if isinstance(cfg.views, str) else [str(v) for v in cfg.views]
    if len(set(views)) != len(views) or not views:
        raise SmoothInputError(f"views must be distinct and non-empty, got {views}")
    if OUTPUT_3D in {f"{v}.csv" for v in views}:
        raise SmoothInputError(f"views: a view named '3d' would overwrite the 3D output {OUTPUT_3D}")
    return views


def _read_ensemble(request: SmoothRequest, rig) -> _Ensemble:
    """Read the members of ``input_dir`` (SLEAP / DeepLabCut files converted to the suite's CSVs first) and screen
    their outliers. An error in a converted file names the user's file, not the temporary copy."""
    input_dir, views, individual = request.input_dir, request.views, request.individual
    with tempfile.TemporaryDirectory(prefix="bench-smooth-members-") as tmp:
        sources = {}  # written CSV -> the user's SLEAP / DeepLabCut file it came from
        if holds_foreign_predictions(input_dir):
            sources = write_foreign_members(input_dir, views, individual, Path(tmp))
        try:
            members = discover_files(Path(tmp) if sources else input_dir, views)
            preds, likelihood, index, keypoints = load_ensemble(
                members, views, allow_duplicate_frames=request.allow_duplicate_frames
            )
            outliers = screen_outliers(
                preds, members, views, keypoints, index, bounds=_bounds(request, rig), rule=request.on_outlier
            )
        except BenchUserError as err:
            if not sources:
                raise
            message = str(err)
            for written, source in sources.items():
                message = message.replace(str(written), str(source))
            raise SmoothInputError(message) from None
    member = next(iter(members.values()))
    first = {v: sources.get(member[v], member[v]) for v in views}
    return _Ensemble(preds, likelihood, index, keypoints, outliers, first, bool(sources))


def _check_settings(request: SmoothRequest, ens: _Ensemble, rig, name: str) -> None:
    """Refuse settings the loaded ensemble cannot serve, before any output is made."""
    views = request.views
    if ens.preds.shape[1] == 0:
        raise SmoothInputError(f"{ens.first[views[0]]}: no frames (a header without data rows); nothing to smooth")
    check_postprocessor(request.postprocess, len(views), len(ens.keypoints))
    if request.slp_out and not (ens.foreign and all(p.suffix.lower() == ".slp" for p in ens.first.values())):
        raise SmoothInputError("slp_out=true: the members must be SLEAP .slp files (it writes their videos back)")
    if needs_calibration(request.postprocess) and rig is None:
        raise SmoothInputError(f"postprocess {name!r} needs calibration=<toml>")


def _smooth(request: SmoothRequest, ens: _Ensemble, rig, scale) -> tuple:
    """``(result, never, failed)``: the post-processor's result, variances scaled by the held-out factor ``scale``
    (None: unscaled), with NaN where no member predicted (``never``) and where the smoother gave no finite value
    (``failed``)."""
    result = run_postprocessor(request.postprocess, ens.preds, ens.likelihood, rig)
    if scale is not None:
        # lazy: methods.postprocess (JAX, optax), loaded with the post-processor when smoothing, not at import
        from methods.postprocess.calibration import scale_variance

        result = scale_variance(result, scale)
    result, never = blank_unobserved(result, ens.preds)
    result, failed = blank_nonfinite(result, never)
    return result, never, failed


def _mean_likelihood(preds: np.ndarray, likelihood: np.ndarray) -> np.ndarray:
    """``(T, V, K)`` mean likelihood over the members that predicted each entry (NaN where none did)."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # frames where every member is NaN
        valid = np.all(np.isfinite(preds), axis=-1)
        return np.nanmean(np.where(valid, likelihood, np.nan), axis=0)


def main(cfg: DictConfig) -> None:
    """Entry point of `bench smooth` (see the module docstring)."""
    start = time.perf_counter()
    request = SmoothRequest.from_config(cfg)
    enable_compilation_cache(request.jax_cache_dir)
    views, input_dir, out_dir = request.views, request.input_dir, request.out_dir
    name = postprocessor_name(request.postprocess)
    rig = _load_rig(request) if request.calibration is not None else None
    ens = _read_ensemble(request, rig)
    keypoints = ens.keypoints
    _check_settings(request, ens, rig, name)
    scale = None
    if request.heldout_dir is not None:
        scale, n_heldout = heldout_variance_scale(request.heldout_dir, request.heldout_labels, views, list(keypoints))
    _check_out_dir(out_dir, input_dir, [f"{v}.csv" for v in views] + [OUTPUT_3D, OUTPUT_SLP])
    staging = _Staging(out_dir)
    try:
        result, never, failed = _smooth(request, ens, rig, scale)
        mean_like = _mean_likelihood(ens.preds, ens.likelihood)
        written = write_outputs(staging.path, result, mean_like, ens.index, keypoints, views, scorer=name)
        if request.slp_out:
            score = np.nan_to_num(mean_like, nan=0.0)
            written.append(
                write_smoothed_slp(
                    staging.path / OUTPUT_SLP,
                    ens.first,
                    list(keypoints),
                    ens.index,
                    result.mean,
                    score,
                    track_name=request.individual,
                )
            )
        written = staging.commit(written)
    except BaseException:
        staging.discard()
        raise
    reproj = reprojection_table(result, rig)
    seconds = time.perf_counter() - start
    print(_summary(result, keypoints, name, seconds, written, never=never, views=views, reproj=reproj))
    for line in _nan_notes(ens.outliers, failed, views, keypoints):
        print(line)
    if scale is not None:
        print(
            f"  posterior variances x {scale[0]:.4g}: the 90% interval fitted on {n_heldout} held-out labelled frames"
        )
