"""Triangulation (all-view DLT and Anipose-style pairwise DLT) and reprojection error.

Both triangulators undistort the pixels first (`undistort_points`), so they work on distorted rigs,
and both are NaN-aware: a view whose (x, y) is NaN is ignored, and a point seen in fewer than two
views triangulates to NaN. Written over the array API, so numpy, torch (differentiable) and JAX share
the code. In normalized coordinates the camera matrix of view v is ``P_v = [R_v | t_v]`` and each
view contributes the two DLT rows ``x P_v[2] - P_v[0]`` and ``y P_v[2] - P_v[1]``.
"""

from __future__ import annotations

import itertools
from typing import Any

import array_api_compat
import numpy as np
from jaxtyping import Float

from methods.geometry.projection import RigArrays, iterate, project_points, rodrigues, undistort_points

__all__ = ["triangulate_dlt", "triangulate_pairwise", "reprojection_error", "nanmedian"]

Array = Any


def _xp(*arrays: Array):
    return array_api_compat.array_namespace(*arrays)


def _finite_views(uv: Array) -> tuple[Array, Array]:
    """Validity of every view ``(*B, V)`` and `uv` with NaN views set to 0.

    Zeroing before any arithmetic keeps torch/JAX gradients finite: a NaN that is only masked
    later still turns the backward pass into NaN (0 * NaN).
    """
    xp = _xp(uv)
    valid = xp.all(xp.isfinite(uv), axis=-1)
    return valid, xp.where(valid[..., None], uv, xp.zeros_like(uv))


def _dlt_rows(xy: Array, valid: Array, cams: RigArrays) -> Array:
    """DLT rows of every view, ``(*B, V, 2, 4)``, from normalized coordinates; invalid views' rows are zero.

    Rows are not rescaled, as in OpenCV's `triangulatePoints` and Anipose, so the estimates equal theirs.
    """
    xp = _xp(xy, cams.rvec)
    proj = xp.concat([rodrigues(cams.rvec), cams.tvec[..., :, None]], axis=-1)  # (V, 3, 4)
    rows = xy[..., :, None] * proj[..., 2:3, :] - proj[..., 0:2, :]  # (*B, V, 2, 4)
    return rows * xp.astype(valid, rows.dtype)[..., None, None]


def triangulate_dlt(uv: Float[Array, "*B views 2"], cams: RigArrays, normalized: bool = False) -> Float[Array, "*B 3"]:
    """All-view homogeneous DLT: the smallest right singular vector of the stacked rows.

    Args:
        uv: pixel coordinates (distorted), NaN where a view did not see the point.
        cams: the rig, in the views' order.
        normalized: True when `uv` already holds undistorted normalized coordinates.

    Returns:
        World points; NaN where fewer than two views are valid.
    """
    xp = _xp(uv, cams.rvec)
    valid, uv = _finite_views(uv)
    xy = uv if normalized else undistort_points(uv, cams)
    rows = _dlt_rows(xy, valid, cams)
    a = xp.reshape(rows, (*rows.shape[:-3], rows.shape[-3] * 2, 4))
    _, _, vh = xp.linalg.svd(a, full_matrices=False)
    hom = vh[..., -1, :]
    points = hom[..., :3] / hom[..., 3:4]
    enough = xp.sum(xp.astype(valid, xp.int32), axis=-1) >= 2
    return xp.where(enough[..., None], points, xp.full_like(points, float("nan")))


def _symmetric_inverse(m00, m01, m02, m11, m12, m22):
    """Entries (i00, i01, i02, i11, i12, i22) of the inverse of batched symmetric 3x3 matrices (adjugate / det).

    Degenerate matrices (det = 0, e.g. masked-out pairs) get det = 1; callers NaN those results.
    """
    c00 = m11 * m22 - m12 * m12
    c01 = m02 * m12 - m01 * m22
    c02 = m01 * m12 - m02 * m11
    det = m00 * c00 + m01 * c01 + m02 * c02
    xp = _xp(det)
    det = xp.where(det == 0, xp.ones_like(det), det)
    c11 = m00 * m22 - m02 * m02
    c12 = m01 * m02 - m00 * m12
    c22 = m00 * m11 - m01 * m01
    return tuple(c / det for c in (c00, c01, c02, c11, c12, c22))


def _symmetric_apply(inv, x0, x1, x2):
    i00, i01, i02, i11, i12, i22 = inv
    return (i00 * x0 + i01 * x1 + i02 * x2, i01 * x0 + i11 * x1 + i12 * x2, i02 * x0 + i12 * x1 + i22 * x2)


def _solve_pair(xp, m: list, refine_steps: int) -> Array:
    """Homogeneous DLT point of one camera pair from the 10 entries of ``M = A^T A`` (see `triangulate_pairwise`)."""
    inverse = _symmetric_inverse(*m[:6])
    n0, n1, n2, last = m[6], m[7], m[8], m[9]
    start = tuple(-c for c in _symmetric_apply(inverse, n0, n1, n2))
    schur = last + n0 * start[0] + n1 * start[1] + n2 * start[2]

    def refine(point):
        step = _symmetric_apply(inverse, *point)
        denominator = 1.0 - (n0 * step[0] + n1 * step[1] + n2 * step[2])
        exact = denominator == 0  # noiseless to the last bit: X0 is already the DLT point
        scale = xp.where(exact, xp.zeros_like(schur), schur / xp.where(exact, xp.ones_like(schur), denominator))
        return tuple(s0 + scale * d for s0, d in zip(start, step))

    concrete = isinstance(n0, np.ndarray)
    size = max(float(np.nanmax(np.abs(c), initial=1.0)) for c in start) if concrete else 1.0

    def converged(old, new):
        return not max(np.nanmax(np.abs(a - b), initial=0.0) for a, b in zip(new, old)) > 1e-13 * size

    return xp.stack(iterate(refine, start, refine_steps, converged), axis=-1)


def nanmedian(x: Array, axis: int = -1) -> Array:
    """Median ignoring NaN (mean of the two middle values for even counts, like `np.nanmedian`).

    Generic over namespaces (sort + take) so torch gradients flow to the middle elements.
    All-NaN slices give NaN.
    """
    xp = _xp(x)
    finite = ~xp.isnan(x)
    count = xp.sum(xp.astype(finite, xp.int64), axis=axis, keepdims=True)
    ordered = xp.sort(xp.where(finite, x, xp.full_like(x, float("inf"))), axis=axis)
    lo = xp.clip((count - 1) // 2, 0, None)
    hi = xp.clip(count // 2, 0, None)
    middle = 0.5 * (xp.take_along_axis(ordered, lo, axis=axis) + xp.take_along_axis(ordered, hi, axis=axis))
    middle = xp.where(count > 0, middle, xp.full_like(middle, float("nan")))
    return xp.squeeze(middle, axis=axis)


def triangulate_pairwise(
    uv: Float[Array, "*B views 2"],
    cams: RigArrays,
    normalized: bool = False,
    reduce: bool = True,
    refine_steps: int = 5,
) -> Float[Array, "*B 3"]:
    """Anipose-style triangulation: a linear DLT per camera pair, then the median over pairs.

    Each pair's homogeneous DLT (the smallest right singular vector of its four rows ``A = [A3 | a]``,
    as OpenCV's `triangulatePoints` and Anipose compute it) is found without an SVD, which would cost
    one LAPACK call per pair and point: the least-squares point with w = 1, ``X0 = -N^-1 n`` with
    ``N = A3^T A3``, ``n = A3^T a``, starts inverse iteration on ``M = A^T A``; by the block inverse of M
    each step is ``X <- X0 + s N^-1 X / (1 - n^T N^-1 X)`` with ``s = a^T a + n^T X0`` (the Schur
    complement). Without noise s = 0 and X0 is exact; with noise the ratio of M's two smallest
    eigenvalues is tiny and `refine_steps` steps reach the SVD answer to machine precision. All of it is
    elementwise 3x3 algebra: 30,000 points x 15 pairs take milliseconds, and gradients are smooth (the
    3D loss uses them). Pairs with a NaN view are NaN and drop out of the median.

    Args:
        uv: pixel coordinates (distorted), NaN where a view did not see the point.
        cams: the rig, in the views' order.
        normalized: True when `uv` already holds undistorted normalized coordinates.
        reduce: False returns every pair's point, ``(*B, n_pairs, 3)`` in `itertools.combinations` order.
        refine_steps: inverse-iteration steps from the w = 1 solution to the homogeneous DLT (0: w = 1 only).

    Returns:
        World points ``(*B, 3)``; NaN where no pair of valid views exists.
    """
    xp = _xp(uv, cams.rvec)
    n_views = uv.shape[-2]
    if n_views < 2:
        raise ValueError(f"triangulation needs at least 2 views, got {n_views}")
    valid, uv = _finite_views(uv)
    xy = uv if normalized else undistort_points(uv, cams)
    rows = _dlt_rows(xy, valid, cams)
    # A pair's normal equations are the sum of its two views' (rows^T rows): form the 10 distinct entries
    # per view once. Pairs are then solved one at a time on (*B)-sized arrays, which stay in cache.
    r0, r1 = rows[..., 0, :], rows[..., 1, :]  # (*B, V, 4)
    entries = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2), (0, 3), (1, 3), (2, 3), (3, 3)]
    per_view = [
        [r0[..., v, i] * r0[..., v, j] + r1[..., v, i] * r1[..., v, j] for i, j in entries] for v in range(n_views)
    ]
    nan = float("nan")
    points = []
    for i, j in itertools.combinations(range(n_views), 2):
        m = [a + b for a, b in zip(per_view[i], per_view[j])]
        point = _solve_pair(xp, m, refine_steps)
        pair_valid = (valid[..., i] & valid[..., j])[..., None]
        points.append(xp.where(pair_valid, point, xp.full_like(point, nan)))
    points = xp.stack(points, axis=-2)  # (*B, P, 3)
    if not reduce:
        return points
    return nanmedian(points, axis=-2)


def reprojection_error(
    points3d: Float[Array, "*B 3"], uv: Float[Array, "*B views 2"], cams: RigArrays
) -> Float[Array, "*B views"]:
    """Pixel distance between observed `uv` and the projection of `points3d` in every view (NaN-propagating)."""
    xp = _xp(points3d, uv)
    diff = project_points(points3d, cams) - uv
    return xp.sqrt(xp.sum(diff * diff, axis=-1))
