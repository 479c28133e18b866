"""Anipose's triangulation, as Anipose runs it: a robust least-squares fit of the whole sequence's 3D points.

The paper compares EKS with "the established triangulation package Anipose" (Karashchuk et al. 2021), whose
3D step (aniposelib's ``CameraGroup.triangulate_optim``) fits every frame's 3D keypoints at once. This module
is that objective, written here from its published description and defaults:

- start: the all-view DLT of each frame's undistorted points (`methods.geometry.triangulate_dlt`); gaps
  filled by linear interpolation over time (a keypoint never seen starts at 0);
- residuals, minimised as a sum of squares (scipy's trust-region reflective solver, ``ftol`` 1e-3):
  - reprojection: each coordinate's error ``e`` (px) of each observed view, through the robust map
    ``2 t (sqrt(1 + |e| / t) - 1)`` (``soft_l1``; ``huber`` and ``linear`` also), ``t = reproj_error_threshold``;
  - temporal smoothness: the ``n_deriv_smooth``-th difference over frames of every coordinate, times
    ``scale_smooth / mean |Δ p|`` with ``Δ p`` the frame-to-frame change of the start, median-filtered over 7
    frames (so the weight does not depend on the rig's units);
  - limb lengths: ``100 (|p_a - p_b| - L) / L`` per frame for each ``constraints`` pair (times
    ``scale_length``) and each ``constraints_weak`` pair (times ``scale_length_weak``), the lengths ``L`` fitted
    with the points, starting at their median over the sequence (a median above ``median + 5 MAD`` of all of
    them, or zero, starts at that median).
- With fewer than 20 finite start points it returns the start, as Anipose does.

`fit_anipose`'s defaults are aniposelib's function defaults (``optim_points``: smoothness 4, limbs 2 and 0.5,
threshold 15 px, first differences); the post-processor's, `anipose_triangulation`, are the Anipose tool's
(its config's ``triangulation`` section: 2, 2 and 1, 5 px, third differences), which is what a lab running
Anipose gets; Anipose's cut of points scored below 0.8 is ``score_threshold``, off by default (see there).

The Jacobian is analytic (`methods.postprocess.projection_jacobian`, sparse). The 2D estimate is the fitted
points reprojected, and its variance the squared reprojection error, as in `pairwise_triangulation`.
`scripts/peer-anipose.sh` runs aniposelib itself on the same inputs (tests/methods/postprocess/
test_anipose_optim.py, `bench perf`).
"""

from __future__ import annotations

import dataclasses
import warnings
from collections.abc import Sequence

import numpy as np
import scipy.optimize
import scipy.signal
import scipy.sparse
from jaxtyping import Float

from methods.geometry import CameraRig, RigArrays, project_points, triangulate_dlt
from methods.postprocess.checks import ROBUST_LOSSES, check_settings
from methods.postprocess.ensemble import ensemble_stats
from methods.postprocess.projection_jacobian import projection_jacobian
from methods.postprocess.triangulation import reprojected
from methods.postprocess.types import EnsembleStats, PostprocessResult

__all__ = ["AniposeFit", "anipose_triangulation", "fit_anipose"]

MIN_START_POINTS = 20  # fewer finite start points: the start is returned (Anipose's rule)
MEDIAN_FILTER = 7  # frames of the median filter behind the smoothness weight


def _interpolate(p3d: np.ndarray) -> np.ndarray:
    """Fill NaN gaps of ``(T, K, 3)`` by linear interpolation over time (ends held); never seen: 0."""
    out = p3d.copy()
    t = np.arange(p3d.shape[0])
    for k in range(p3d.shape[1]):
        for c in range(3):
            column = p3d[:, k, c]
            ok = np.isfinite(column)
            out[:, k, c] = np.interp(t, t[ok], column[ok]) if ok.any() else 0.0
    return out


def _median_filtered(p3d: np.ndarray, size: int = MEDIAN_FILTER) -> np.ndarray:
    pad = size + 5
    padded = np.pad(p3d, ((pad, pad), (0, 0), (0, 0)), mode="reflect")
    return scipy.signal.medfilt(padded, kernel_size=(size, 1, 1))[pad:-pad]


def _start_lengths(p3d: np.ndarray, strong: np.ndarray, weak: np.ndarray) -> np.ndarray:
    pairs = np.concatenate([strong, weak]).astype(int).reshape(-1, 2)
    lengths = np.array([np.median(np.linalg.norm(p3d[:, a] - p3d[:, b], axis=-1)) for a, b in pairs])
    if lengths.size == 0:
        return lengths
    med = np.median(lengths)
    med = med if med != 0 else 1e-3
    mad = np.median(np.abs(lengths - med))
    return np.where((lengths == 0) | (lengths > med + 5 * mad), med, lengths)


def _robust(e: np.ndarray, threshold: float, loss: str) -> tuple[np.ndarray, np.ndarray]:
    """The robust map of ``|e|`` and its derivative with respect to ``e`` (``loss``: one of `ROBUST_LOSSES`)."""
    a, sign = np.abs(e), np.where(e < 0, -1.0, 1.0)
    if loss == "linear":
        return a, sign
    if loss == "soft_l1":
        root = np.sqrt(1.0 + a / threshold)
        return 2.0 * threshold * (root - 1.0), sign / root
    if loss == "huber":
        big = a > threshold
        root = np.sqrt(np.where(big, a, threshold) / threshold)
        return np.where(big, threshold * (2.0 * root - 1.0), a), sign * np.where(big, 1.0 / root, 1.0)
    raise ValueError(f"reproj_loss={loss!r}: one of {', '.join(ROBUST_LOSSES)}")


@dataclasses.dataclass(eq=False)
class AniposeFit:
    """The residuals of one sequence and their sparse Jacobian (see the module docstring).

    Attributes:
        uv: ``(T, K, V, 2)`` observed points (px), NaN where unseen.
        cams: the rig's cameras, in the views' order.
        strong, weak: ``(C, 2)`` keypoint-index pairs of the strong and weak limb constraints.
        smooth_weight: the weight of the temporal-smoothness residuals (``scale_smooth / mean |Δ p|``).
        scale_length, scale_length_weak: the weights of the strong and weak limb residuals.
        threshold: the robust loss's reprojection threshold ``t`` (px).
        loss: the robust loss, one of `ROBUST_LOSSES`.
        n_deriv: the order of the difference over frames that the smoothness residuals take.
    """

    uv: Float[np.ndarray, "time keypoints views 2"]
    cams: RigArrays
    strong: np.ndarray
    weak: np.ndarray
    _: dataclasses.KW_ONLY  # the weights and settings are named at the call
    smooth_weight: float
    scale_length: float
    scale_length_weak: float
    threshold: float
    loss: str
    n_deriv: int

    def __post_init__(self) -> None:
        self.T, self.K, self.V, _ = self.uv.shape
        self.strong, self.weak = self.strong.reshape(-1, 2), self.weak.reshape(-1, 2)
        self.pairs = np.concatenate([self.strong, self.weak]).astype(int)
        self.pair_scale = np.r_[
            np.full(len(self.strong), self.scale_length), np.full(len(self.weak), self.scale_length_weak)
        ]
        self.observed = np.isfinite(self.uv)  # (T, K, V, 2)
        self.n_points = self.T * self.K * 3
        # the n-th difference over frames as a sparse operator on one coordinate's T values
        diff = scipy.sparse.eye(self.T, format="csr")
        for _ in range(self.n_deriv):
            diff = (diff[1:] - diff[:-1]).tocsr()
        self.diff = diff

    def split(self, params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return params[: self.n_points].reshape(self.T, self.K, 3), params[self.n_points :]

    def residuals(self, params: np.ndarray) -> np.ndarray:
        p3d, lengths = self.split(params)
        e = self.uv - np.asarray(project_points(p3d, self.cams))  # (T, K, V, 2)
        reproj, _ = _robust(e[self.observed], self.threshold, self.loss)
        smooth = (self.diff @ p3d.reshape(self.T, -1)).ravel() * self.smooth_weight
        a, b = self.pairs[:, 0], self.pairs[:, 1]
        span = np.linalg.norm(p3d[:, a] - p3d[:, b], axis=-1)  # (T, C)
        limbs = (100.0 * (span - lengths) / lengths * self.pair_scale).T.ravel()
        return np.concatenate([reproj, smooth, limbs])

    def jacobian(self, params: np.ndarray) -> scipy.sparse.csr_matrix:
        p3d, lengths = self.split(params)
        e = self.uv - np.asarray(project_points(p3d, self.cams))
        _, slope = _robust(e, self.threshold, self.loss)  # (T, K, V, 2)
        jp = np.asarray(projection_jacobian(p3d, self.cams))  # (T, K, V, 2, 3): d proj / d p
        block = -slope[..., None] * jp  # d residual / d p
        point = np.arange(self.T * self.K).reshape(self.T, self.K)
        rows_obs = np.nonzero(self.observed.ravel())[0]
        cols = (point[:, :, None, None, None] * 3 + np.arange(3)).repeat(self.V, 2).repeat(2, 3)
        n_obs = rows_obs.size
        r_idx = np.repeat(np.arange(n_obs), 3)
        c_idx = cols.reshape(-1, 3)[rows_obs].ravel()
        vals = block.reshape(-1, 3)[rows_obs].ravel()
        parts = [scipy.sparse.csr_matrix((vals, (r_idx, c_idx)), shape=(n_obs, len(params)))]
        # smoothness: rows (diff row, point coordinate) in the residuals' order
        smooth = scipy.sparse.kron(self.diff, scipy.sparse.eye(self.K * 3), format="csr") * self.smooth_weight
        parts.append(scipy.sparse.hstack([smooth, scipy.sparse.csr_matrix((smooth.shape[0], len(lengths)))]))
        if len(self.pairs):
            a, b = self.pairs[:, 0], self.pairs[:, 1]
            d = p3d[:, a] - p3d[:, b]  # (T, C, 3)
            span = np.linalg.norm(d, axis=-1)
            unit = d / np.where(span > 0, span, 1.0)[..., None]
            w = (100.0 * self.pair_scale / lengths)[None, :, None]  # (1, C, 1)
            C = len(self.pairs)
            row = np.arange(C)[None, :] * self.T + np.arange(self.T)[:, None]  # (T, C): constraint-major
            ra = np.repeat(row[..., None], 3, -1)
            ca = point[:, a][..., None] * 3 + np.arange(3)
            cb = point[:, b][..., None] * 3 + np.arange(3)
            dl = -100.0 * self.pair_scale[None, :] * span / lengths[None, :] ** 2  # d / d L
            r_all = np.concatenate([ra.ravel(), ra.ravel(), row.ravel()])
            c_all = np.concatenate(
                [ca.ravel(), cb.ravel(), (self.n_points + np.arange(C))[None, :].repeat(self.T, 0).ravel()]
            )
            v_all = np.concatenate([(w * unit).ravel(), (-w * unit).ravel(), dl.ravel()])
            parts.append(scipy.sparse.csr_matrix((v_all, (r_all, c_all)), shape=(C * self.T, len(params))))
        return scipy.sparse.vstack(parts, format="csr")


def fit_anipose(
    uv: Float[np.ndarray, "time keypoints views 2"],
    rig: CameraRig,
    constraints: Sequence[Sequence[int]] = (),
    constraints_weak: Sequence[Sequence[int]] = (),
    scale_smooth: float = 4.0,
    scale_length: float = 2.0,
    *,
    scale_length_weak: float = 0.5,
    reproj_error_threshold: float = 15.0,
    reproj_loss: str = "soft_l1",
    n_deriv_smooth: int = 1,
    ftol: float = 1e-3,
) -> tuple[Float[np.ndarray, "time keypoints 3"], dict]:
    """Anipose's optimisation of one sequence of 2D points (pixels, NaN where unseen) into 3D points.

    Returns:
        ``(points3d (T, K, 3), info)``: NaN for a keypoint no frame triangulates; ``info`` holds the solver's
        ``status``, ``nfev`` and ``cost`` (or ``start_only`` when too few start points).
    """
    T, K, V, _ = uv.shape
    if len(rig) != V:
        raise ValueError(f"anipose: the rig has {len(rig)} cameras for {V} views ({rig.names})")
    cams = RigArrays.from_rig(rig)
    start = np.asarray(triangulate_dlt(uv, cams))  # (T, K, 3)
    never = ~np.isfinite(start[..., 0]).any(axis=0)  # (K,)
    if np.isfinite(start[..., 0]).sum() < MIN_START_POINTS:
        return start, {"start_only": True}
    strong = np.asarray(constraints, dtype=int).reshape(-1, 2)
    weak = np.asarray(constraints_weak, dtype=int).reshape(-1, 2)
    filled = _interpolate(start)
    if T > n_deriv_smooth:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", RuntimeWarning)
            step = np.mean(np.abs(np.diff(_median_filtered(filled), axis=0)))
        smooth_weight = scale_smooth / step if np.isfinite(step) and step > 0 else 0.0
    else:
        smooth_weight = 0.0
    fit = AniposeFit(
        uv,
        cams,
        strong,
        weak,
        smooth_weight=smooth_weight,
        scale_length=scale_length,
        scale_length_weak=scale_length_weak,
        threshold=reproj_error_threshold,
        loss=reproj_loss,
        n_deriv=n_deriv_smooth,
    )
    x0 = np.concatenate([filled.ravel(), _start_lengths(filled, strong, weak)])
    x0[~np.isfinite(x0)] = 0.0
    result = scipy.optimize.least_squares(
        fit.residuals, x0, jac=fit.jacobian, method="trf", ftol=ftol, tr_solver="lsmr"
    )
    points, _ = fit.split(result.x)
    points = points.copy()
    points[:, never] = np.nan
    return points, {"status": int(result.status), "nfev": int(result.nfev), "cost": float(result.cost)}


def anipose_triangulation(
    preds: Float[np.ndarray, "members time views keypoints 2"],
    likelihood: Float[np.ndarray, "members time views keypoints"] | None,
    rig: CameraRig,
    stats: EnsembleStats | None = None,
    constraints: Sequence[Sequence[int]] = (),
    constraints_weak: Sequence[Sequence[int]] = (),
    *,
    scale_smooth: float = 2.0,
    scale_length: float = 2.0,
    scale_length_weak: float = 1.0,
    reproj_error_threshold: float = 5.0,
    reproj_loss: str = "soft_l1",
    n_deriv_smooth: int = 3,
    score_threshold: float = 0.0,
) -> PostprocessResult:
    """Anipose's triangulation of the ensemble median (`fit_anipose`), reprojected into every view.

    Args:
        preds: ``(M, T, V, K, 2)`` ensemble predictions (px).
        likelihood: ``(M, T, V, K)`` or None.
        rig: cameras in the views' order.
        stats: precomputed `ensemble_stats`.
        constraints, constraints_weak: keypoint-index pairs whose distance is held constant (limb lengths).
        scale_smooth ... n_deriv_smooth: the fit's settings; the defaults are the Anipose tool's
            (``triangulation`` section of its config: 2, 2, 1, 5 px, soft-l1, third differences), not
            aniposelib's function defaults (`fit_anipose`'s).
        score_threshold: an entry whose ensemble likelihood is below it is left out of the fit, as Anipose
            drops 2D points scored below its ``score_threshold`` (0.8, on DeepLabCut's scores) before
            triangulating; 0 here, because this suite's networks score their heatmap peak (0.33-0.63 on
            synth-fly), where 0.8 would leave nothing.

    Returns:
        `PostprocessResult`: reprojected means, squared reprojection errors as variances, ``points3d``.
    """
    stats = stats if stats is not None else ensemble_stats(preds, likelihood)
    T, V, K, _ = stats.median.shape
    settings = dict(
        constraints=constraints,
        constraints_weak=constraints_weak,
        scale_smooth=scale_smooth,
        scale_length=scale_length,
        scale_length_weak=scale_length_weak,
        reproj_error_threshold=reproj_error_threshold,
        reproj_loss=reproj_loss,
        n_deriv_smooth=n_deriv_smooth,
    )
    check_settings({**settings, "score_threshold": score_threshold}, n_views=V, n_keypoints=K)
    median = np.swapaxes(stats.median, 1, 2)  # (T, K, V, 2)
    if likelihood is not None and score_threshold > 0:
        low = np.swapaxes(np.asarray(stats.likelihood), 1, 2) < score_threshold  # NaN compares False: kept NaN
        median = np.where(low[..., None], np.nan, median)
    points, _ = fit_anipose(median, rig, **settings)
    return reprojected(points, RigArrays.from_rig(rig), stats)
