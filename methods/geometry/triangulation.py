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

from methods.geometry.projection import (
    RigArrays,
    device_kw,
    iterate,
    project_points,
    rodrigues,
    undistort_points,
    undistorted_planes,
)

__all__ = ["triangulate_dlt", "triangulate_pairwise", "reprojection_error", "nanmedian"]

Array = Any
# most points per numpy block in `triangulate_pairwise`: a 15,000-point float64 plane (117 KiB) stays under
# glibc's 128 KiB mmap threshold, so the block's many temporaries come from the heap; at 16,384 points (the
# threshold exactly) the same 30,000 x 6 triangulation took 0.092 s instead of 0.078 s after the EKS
# benchmarks had allocated large arrays (one `bench perf` process, 2-core CPU)
_CHUNK = 15000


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
    proj = xp.concat([rodrigues(cams.rvec), cams.tvec[..., :, None]], axis=-1)  # (..., V, 3, 4)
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


def _solve_pair(xp, m: list, refine_steps: int) -> Array:
    """Homogeneous DLT point ``(3, *B)`` of one camera pair from the 10 entries of ``M = A^T A``.

    With ``M = [[N, n], [n^T, c]]`` and the eigenvector written ``(X, 1)``, ``M (X, 1) = lam (X, 1)`` reads
    ``X(lam) = -(N - lam I)^-1 n`` and ``f(lam) = c - lam + n^T X(lam) = 0``. The smallest eigenvalue is
    f's first root; f is concave and decreasing below N's smallest eigenvalue mu1 with
    ``f'(lam) = -(1 + |X(lam)|^2)``, so Newton from ``lam = 0`` (the w = 1 least-squares point) steps once
    to the Rayleigh quotient of ``(X0, 1)`` and then converges quadratically from above. Without noise
    ``f(0) = 0`` and X0 is already exact. On ill-conditioned pairs a step can land next to or beyond mu1
    (the pole of X(lam)), where Newton crawls or jumps to another eigenvalue's branch: a step with
    ``det(N - lam I) <= 0`` or that more than doubles |X| (as ``|X|^2 <= 4 (1 + |X_prev|^2)``) is
    rejected and the next one bisects towards it (a safeguarded Newton). Each step is one 3x3 solve.
    """
    start, _ = _shifted_solve(xp, m, None)
    state = (xp.zeros_like(m[9]), start, xp.full_like(m[9], float("inf")))
    if not isinstance(m[9], np.ndarray) or refine_steps <= 2:
        return xp.stack(iterate(lambda s: _newton_step(xp, m, s), state, refine_steps)[1], axis=0)
    # numpy: after two steps (quadratic convergence), only the points whose second step still moved X by
    # more than 1e-6 of |X| (the next step then moves it by ~1e-12), or was rejected, take further steps.
    first = _newton_step(np, m, state)
    lam, point, upper = _newton_step(np, m, first)
    active = np.flatnonzero(_moved(point, first[1]) | (upper != first[2]))
    point = [c.copy() for c in point]
    for _ in range(refine_steps - 2):
        if active.size == 0:
            break
        old = tuple(c[active] for c in point)
        new = _newton_step(np, [c[active] for c in m], (lam[active], old, upper[active]))
        moved = _moved(new[1], old) | (new[2] != upper[active])
        lam[active], upper[active] = new[0], new[2]
        for c, value in zip(point, new[1]):
            c[active] = value
        active = active[moved]
    return np.stack(point, axis=0)


def _moved(new: tuple, old: tuple) -> np.ndarray:
    change = np.maximum(np.maximum(np.abs(new[0] - old[0]), np.abs(new[1] - old[1])), np.abs(new[2] - old[2]))
    size = np.maximum(np.maximum(np.abs(new[0]), np.abs(new[1])), np.abs(new[2]))
    return change > 1e-6 * size


def _shifted_solve(xp, m: list, lam) -> tuple[tuple, Array]:
    """``X(lam) = -(N - lam I)^-1 n`` by the adjugate (one reciprocal: a division costs two products) and
    ``det(N - lam I)``; `lam` None is 0."""
    if isinstance(m[9], np.ndarray):
        return _shifted_solve_numpy(m, lam)
    n0, n1, n2 = m[6], m[7], m[8]
    m00, m11, m22 = (m[0], m[3], m[5]) if lam is None else (m[0] - lam, m[3] - lam, m[5] - lam)
    m01, m02, m12 = m[1], m[2], m[4]
    c00 = m11 * m22 - m12 * m12
    c01 = m02 * m12 - m01 * m22
    c02 = m01 * m12 - m02 * m11
    det = m00 * c00 + m01 * c01 + m02 * c02
    scale = -1.0 / xp.where(det == 0, xp.ones_like(det), det)  # degenerate (masked-out) pairs: NaN later
    c11 = m00 * m22 - m02 * m02
    c12 = m01 * m02 - m00 * m12
    c22 = m00 * m11 - m01 * m01
    point = (
        (c00 * n0 + c01 * n1 + c02 * n2) * scale,
        (c01 * n0 + c11 * n1 + c12 * n2) * scale,
        (c02 * n0 + c12 * n1 + c22 * n2) * scale,
    )
    return point, det


def _shifted_solve_numpy(m: list, lam) -> tuple[tuple, np.ndarray]:
    """`_shifted_solve` on numpy planes, the same operations in the same order (bit-identical results)
    written in place into one scratch plane: each product lands in an existing buffer instead of a new
    allocation, ~8% of the pairwise triangulation's time."""
    n0, n1, n2 = m[6], m[7], m[8]
    m00, m11, m22 = (m[0], m[3], m[5]) if lam is None else (m[0] - lam, m[3] - lam, m[5] - lam)
    m01, m02, m12 = m[1], m[2], m[4]
    tmp = np.empty_like(m00)

    def minor(a, b, c, d):  # a * b - c * d
        out = np.multiply(a, b)
        out -= np.multiply(c, d, out=tmp)
        return out

    def dot(a, b, c, x, y, z):  # a * x + b * y + c * z
        out = np.multiply(a, x)
        out += np.multiply(b, y, out=tmp)
        out += np.multiply(c, z, out=tmp)
        return out

    c00, c01, c02 = minor(m11, m22, m12, m12), minor(m02, m12, m01, m22), minor(m01, m12, m02, m11)
    det = dot(m00, m01, m02, c00, c01, c02)
    scale = np.divide(-1.0, np.where(det == 0, 1.0, det) if not det.all() else det)
    c11, c12, c22 = minor(m00, m22, m02, m02), minor(m01, m02, m00, m12), minor(m00, m11, m01, m01)
    point = []
    for row in ((c00, c01, c02), (c01, c11, c12), (c02, c12, c22)):
        out = dot(*row, n0, n1, n2)
        out *= scale
        point.append(out)
    return tuple(point), det


def _newton_step(xp, m: list, state: tuple) -> tuple:
    """One safeguarded Newton step on ``f(lam)`` (see `_solve_pair`); state ``(lam, X, upper)``."""
    lam, x, upper = state
    residual = m[9] - lam + m[6] * x[0] + m[7] * x[1] + m[8] * x[2]
    norm2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2]
    step = lam + residual / (1.0 + norm2)
    below = step < upper
    if not (isinstance(below, np.ndarray) and below.all()):
        step = xp.where(below, step, 0.5 * (lam + upper))
    new, det = _shifted_solve(xp, m, step)
    ok = (det > 0) & (new[0] * new[0] + new[1] * new[1] + new[2] * new[2] <= 4.0 * (1.0 + norm2))
    if isinstance(ok, np.ndarray) and ok.all():
        return step, new, upper  # numpy, every step accepted: no selection passes
    return (
        xp.where(ok, step, lam),
        tuple(xp.where(ok, a, b) for a, b in zip(new, x)),
        xp.where(ok, upper, step),
    )


def nanmedian(x: Array, axis: int = -1) -> Array:
    """Median ignoring NaN (mean of the two middle values for even counts, like `np.nanmedian`).

    Generic over namespaces (sort + take) so torch gradients flow to the middle elements.
    All-NaN slices give NaN.
    """
    xp = _xp(x)
    if isinstance(x, np.ndarray) and x.shape[axis] > 0 and not np.isnan(x).any():
        # numpy without NaN: one selection of the middle elements instead of a full sort
        n = x.shape[axis]
        kth = sorted({(n - 1) // 2, n // 2})
        part = np.partition(x, kth, axis=axis)
        lo, hi = np.take(part, (n - 1) // 2, axis=axis), np.take(part, n // 2, axis=axis)
        return 0.5 * (lo + hi)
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
    refine_steps: int = 4,
) -> Float[Array, "*B 3"]:
    """Anipose-style triangulation: a linear DLT per camera pair, then the median over pairs.

    Each pair's homogeneous DLT (the smallest right singular vector of its four rows ``A = [A3 | a]``,
    as OpenCV's `triangulatePoints` and Anipose compute it) is found without an SVD, which would cost
    one LAPACK call per pair and point: the least-squares point with w = 1, ``X0 = -N^-1 n`` with
    ``N = A3^T A3``, ``n = A3^T a``, starts Newton's method on the secular equation of ``M = A^T A``'s
    smallest eigenvalue (`_solve_pair`). Newton converges quadratically (inverse iteration, used before,
    converges linearly at the ratio of M's two smallest eigenvalues, slow on ill-conditioned pairs): on
    30,000 noisy synth-fly points x 15 pairs, 4 steps leave 0.004% of the pair points more than 1e-9
    (relative) from the SVD answer, where 5 inverse-iteration steps left 0.8%, in half the time. All of
    it is elementwise 3x3 algebra, and gradients are smooth (the 3D loss uses them). Pairs with a NaN
    view are NaN and drop out of the median. numpy input runs in equal blocks of at most `_CHUNK` points, one
    contiguous plane per quantity, and takes steps beyond the second only where X still moves.

    Args:
        uv: pixel coordinates (distorted), NaN where a view did not see the point.
        cams: the rig, in the views' order.
        normalized: True when `uv` already holds undistorted normalized coordinates.
        reduce: False returns every pair's point, ``(*B, n_pairs, 3)`` in `itertools.combinations` order.
        refine_steps: Newton steps from the w = 1 solution to the homogeneous DLT (0: w = 1 only).

    Returns:
        World points ``(*B, 3)``; NaN where no pair of valid views exists.
    """
    xp = _xp(uv, cams.rvec)
    n_views = uv.shape[-2]
    if n_views < 2:
        raise ValueError(f"triangulation needs at least 2 views, got {n_views}")
    contiguous = isinstance(uv, np.ndarray)
    if contiguous and uv.size // (2 * n_views) > _CHUNK:
        # numpy: equal blocks of at most _CHUNK points keep each elementwise pass's planes in L2 (0.33 against
        # 0.43 ns per element for 30,000-point planes, measured) and every block's temporaries the same size
        flat = uv.reshape(-1, n_views, 2)
        n_blocks = -(-flat.shape[0] // _CHUNK)
        size = -(-flat.shape[0] // n_blocks)
        out = [
            triangulate_pairwise(flat[s : s + size], cams, normalized, reduce, refine_steps)
            for s in range(0, flat.shape[0], size)
        ]
        return np.concatenate(out, axis=0).reshape(*uv.shape[:-2], *out[0].shape[1:])
    valid, uv = _finite_views(uv)
    batch = uv.shape[:-2]
    xy, valid = _view_planes(uv, valid, cams, normalized, contiguous)
    proj = xp.concat([rodrigues(cams.rvec), cams.tvec[..., :, None]], axis=-1)  # (..., V, 3, 4)
    per_view = _normal_entries(xp, xy, valid, proj, contiguous)
    pairs = list(itertools.combinations(range(n_views), 2))
    if contiguous:
        points = _pair_points_planes(xp, per_view, valid, pairs, refine_steps)  # (P, 3, N)
    else:
        points = _pair_points_stacked(xp, per_view, valid, pairs, refine_steps, device_kw(xy[0][0]))
    if contiguous and reduce:
        return np.ascontiguousarray(nanmedian(points, axis=0).T).reshape(*batch, 3)
    points = xp.permute_dims(points, (*range(2, points.ndim), 0, 1))  # (*B, P, 3)
    if contiguous:
        points = np.ascontiguousarray(points).reshape(*batch, *points.shape[-2:])
    if not reduce:
        return points
    return nanmedian(points, axis=-2)


def _view_planes(uv, valid, cams: RigArrays, normalized: bool, contiguous: bool):
    """Each view's undistorted normalized coordinates as ``[(x, y)]`` and its validity: for numpy one
    contiguous ``(N,)`` plane per view and quantity (small enough to stay in cache, where an elementwise pass
    costs about half as much as on strided ``(*B,)`` slices) and ``valid`` as ``(V, N)``; for torch / JAX
    ``(*B,)`` slices and a list of ``(*B,)`` masks."""
    n_views = uv.shape[-2]
    if contiguous:
        uv = uv.reshape(-1, n_views, 2)
        valid = np.ascontiguousarray(valid.reshape(-1, n_views).T)  # (V, N)
        xy = [tuple(np.ascontiguousarray(uv[:, v, c]) for c in (0, 1)) for v in range(n_views)]
        return (xy if normalized else undistorted_planes(uv, cams)), valid
    xy = uv if normalized else undistort_points(uv, cams)
    return [(xy[..., v, 0], xy[..., v, 1]) for v in range(n_views)], [valid[..., v] for v in range(n_views)]


# the 10 distinct entries of a 4x4 symmetric normal matrix, as (row, column)
_ENTRIES = [(0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2), (0, 3), (1, 3), (2, 3), (3, 3)]


def _normal_entries(xp, xy, valid, proj, contiguous: bool) -> list[list]:
    """Per view, the 10 distinct entries of its DLT rows' ``rows^T rows`` (a pair's normal equations are the sum
    of its two views'); rows are ``x P[2] - P[0]`` and ``y P[2] - P[1]``, zero for invalid views."""
    per_view = []
    for v, (x, y) in enumerate(xy):
        r0 = [x * proj[..., v, 2, i] - proj[..., v, 0, i] for i in range(4)]
        r1 = [y * proj[..., v, 2, i] - proj[..., v, 1, i] for i in range(4)]
        if not (contiguous and valid[v].all()):  # numpy with every point seen: nothing to zero
            weight = xp.astype(valid[v], x.dtype)
            r0, r1 = [r * weight for r in r0], [r * weight for r in r1]
        per_view.append([r0[i] * r0[j] + r1[i] * r1[j] for i, j in _ENTRIES])
    return per_view


def _pair_points_planes(xp, per_view, valid, pairs, refine_steps: int):
    """numpy: each pair's point, one pair at a time on ``(N,)`` planes (which stay in cache): ``(P, 3, N)``,
    NaN where either view is invalid."""
    points = []
    for i, j in pairs:
        point = _solve_pair(xp, [a + b for a, b in zip(per_view[i], per_view[j])], refine_steps)  # (3, N)
        points.append(xp.where(valid[i] & valid[j], point, xp.full_like(point, float("nan"))))
    return xp.stack(points, axis=0)


def _pair_points_stacked(xp, per_view, valid, pairs, refine_steps: int, device: dict):
    """torch / JAX: all pairs in one solve on ``(P, *B)`` arrays (P times fewer small kernels and autograd
    nodes than a loop over pairs): ``(P, 3, *B)``, NaN where either view is invalid."""
    first, second = (xp.asarray([p[k] for p in pairs], **device) for k in (0, 1))
    per_view = xp.stack([xp.stack(e, axis=0) for e in per_view], axis=0)  # (V, 10, *B)
    m = xp.take(per_view, first, axis=0) + xp.take(per_view, second, axis=0)  # (P, 10, *B)
    point = _solve_pair(xp, [m[:, k] for k in range(10)], refine_steps)  # (3, P, *B)
    valid = xp.stack(valid, axis=0)
    pair_valid = xp.take(valid, first, axis=0) & xp.take(valid, second, axis=0)  # (P, *B)
    return xp.where(pair_valid[:, None], xp.permute_dims(point, (1, 0, *range(2, point.ndim))), float("nan"))


def reprojection_error(
    points3d: Float[Array, "*B 3"], uv: Float[Array, "*B views 2"], cams: RigArrays
) -> Float[Array, "*B views"]:
    """Pixel distance between observed `uv` and the projection of `points3d` in every view (NaN-propagating)."""
    xp = _xp(points3d, uv)
    diff = project_points(points3d, cams) - uv
    return xp.sqrt(xp.sum(diff * diff, axis=-1))
