"""Projection, distortion and undistortion, written once over the Python array API.

The same functions run on numpy, torch (differentiable, for the 3D loss) and JAX (for the nonlinear
EKS): the namespace is taken from the input arrays (`array_api_compat`). Model (paper Appendix
"Nonlinear EKS", identical to OpenCV's `projectPoints`):

    [X, Y, Z] = R(rvec) @ P + t                         world -> camera
    x, y = X / Z, Y / Z                                 perspective divide
    r2 = x^2 + y^2,  d_r = 1 + k1 r2 + k2 r2^2 + k3 r2^3
    x_d = x d_r + 2 p1 x y + p2 (r2 + 2 x^2)
    y_d = y d_r + p1 (r2 + 2 y^2) + 2 p2 x y
    [u, v, 1] = K @ [x_d, y_d, 1]

Shapes: points ``(*B, 3)`` project to ``(*B, V, 2)``; the views axis sits just before the coordinates.
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any, NamedTuple

import array_api_compat
import numpy as np
from jaxtyping import Float

__all__ = [
    "RigArrays",
    "device_kw",
    "rodrigues",
    "project_points",
    "distort_normalized",
    "undistort_points",
    "pixels_to_normalized",
]

Array = Any


class RigArrays(NamedTuple):
    """A rig's parameters stacked over views, in one array namespace (a JAX pytree when JAX arrays).

    It lives here, with the code that consumes it, so that `camera` (the dataclasses) builds on this
    module and not the other way round.
    """

    K: Any  # (V, 3, 3)
    dist: Any  # (V, 5)
    rvec: Any  # (V, 3)
    tvec: Any  # (V, 3)

    @classmethod
    def from_rig(cls, rig: Iterable[Any], like: Any = None) -> RigArrays:
        """Stack a rig's parameters.

        Args:
            rig: the cameras, in view order: a `CameraRig`, or any iterable of `Camera`s (anything with
                ``matrix``, ``dist``, ``rvec`` and ``tvec``).
            like: an array whose namespace, dtype (if floating) and device the result takes; numpy float64
                when None. Use a float64 array for extreme focal lengths (float32 loses pixels there).
        """
        cameras = list(rig)
        stacked = [
            np.stack([c.matrix for c in cameras]),
            np.stack([c.dist for c in cameras]),
            np.stack([c.rvec for c in cameras]),
            np.stack([c.tvec for c in cameras]),
        ]
        if like is None or isinstance(like, np.ndarray):
            dtype = like.dtype if isinstance(like, np.ndarray) and like.dtype.kind == "f" else np.float64
            return cls(*(a.astype(dtype) for a in stacked))
        xp = array_api_compat.array_namespace(like)
        kwargs = {"dtype": like.dtype}
        device = array_api_compat.device(like)
        if array_api_compat.is_torch_array(like):
            kwargs["device"] = device
        return cls(*(xp.asarray(a, **kwargs) for a in stacked))


def _xp(*arrays: Array):
    return array_api_compat.array_namespace(*arrays)


def rodrigues(rvec: Float[Array, "*views 3"]) -> Float[Array, "*views 3 3"]:
    """Rotation matrices from Rodrigues vectors, ``R = I + A [r]x + B [r]x^2``.

    ``A = sin(theta) / theta`` and ``B = (1 - cos(theta)) / theta^2`` with ``theta = |r|``; both switch to
    their Taylor series near zero so values and gradients stay finite at ``r = 0``.
    """
    xp = _xp(rvec)
    theta2 = xp.sum(rvec * rvec, axis=-1)
    small = theta2 < 1e-12
    safe2 = xp.where(small, xp.ones_like(theta2), theta2)
    theta = xp.sqrt(safe2)
    a = xp.where(small, 1.0 - theta2 / 6.0, xp.sin(theta) / theta)
    b = xp.where(small, 0.5 - theta2 / 24.0, (1.0 - xp.cos(theta)) / safe2)
    rx, ry, rz = rvec[..., 0], rvec[..., 1], rvec[..., 2]
    zero = xp.zeros_like(rx)
    skew = xp.stack(
        [
            xp.stack([zero, -rz, ry], axis=-1),
            xp.stack([rz, zero, -rx], axis=-1),
            xp.stack([-ry, rx, zero], axis=-1),
        ],
        axis=-2,
    )
    skew2 = xp.matmul(skew, skew)
    eye = xp.eye(3, dtype=rvec.dtype, **device_kw(rvec))
    return eye + a[..., None, None] * skew + b[..., None, None] * skew2


def iterate(body, state: tuple, steps: int, converged=None) -> tuple:
    """Apply ``state = body(state)`` `steps` times.

    JAX arrays run as `lax.fori_loop` (static trip count, so reverse-mode differentiable): unrolled,
    XLA's CPU fusion recomputes each step's inputs inside the next and the cost grows exponentially
    with the step count (10 undistortion steps on 180k points took 5 s). Concrete numpy arrays stop
    early once ``converged(old, new)`` holds; torch runs the plain loop (autograd records every step).
    """
    if steps <= 0:
        return state
    if array_api_compat.is_jax_array(state[0]):
        # lazy: reached only with JAX arrays; numpy and torch callers never load JAX
        import jax

        return jax.lax.fori_loop(0, steps, lambda _, s: body(s), state)
    concrete = isinstance(state[0], np.ndarray)
    for _ in range(steps):
        new = body(state)
        done = concrete and converged is not None and converged(state, new)
        state = new
        if done:
            break
    return state


def device_kw(array: Array) -> dict:
    if array_api_compat.is_torch_array(array):
        return {"device": array.device}
    return {}


def world_to_camera(points3d: Float[Array, "*B 3"], cams: RigArrays) -> Float[Array, "*B views 3"]:
    """Camera-frame coordinates ``R_v P + t_v`` of every point in every view."""
    xp = _xp(points3d, cams.rvec)
    rot = rodrigues(cams.rvec)  # (V, 3, 3)
    return xp.sum(rot * points3d[..., None, None, :], axis=-1) + cams.tvec


def distort_normalized(xy: Float[Array, "*B views 2"], dist: Float[Array, "views 5"]) -> Float[Array, "*B views 2"]:
    """Apply radial (k1, k2, k3) and tangential (p1, p2) distortion to normalized coordinates."""
    xp = _xp(xy, dist)
    x, y = xy[..., 0], xy[..., 1]
    k1, k2, p1, p2, k3 = (dist[..., i] for i in range(5))
    r2 = x * x + y * y
    radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    xd = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
    yd = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
    return xp.stack([xd, yd], axis=-1)


def _apply_intrinsics(xy: Array, K: Array) -> Array:
    xp = _xp(xy, K)
    u = K[..., 0, 0] * xy[..., 0] + K[..., 0, 1] * xy[..., 1] + K[..., 0, 2]
    v = K[..., 1, 1] * xy[..., 1] + K[..., 1, 2]
    return xp.stack([u, v], axis=-1)


def project_points(points3d: Float[Array, "*B 3"], cams: RigArrays) -> Float[Array, "*B views 2"]:
    """Project world points into every view, in distorted pixel coordinates.

    Points behind a camera (Z <= 0) still get the perspective formula's value; callers that care
    check the depth with `world_to_camera`.
    """
    cam = world_to_camera(points3d, cams)
    xy = cam[..., :2] / cam[..., 2:3]
    return _apply_intrinsics(distort_normalized(xy, cams.dist), cams.K)


def pixels_to_normalized(uv: Float[Array, "*B views 2"], K: Float[Array, "views 3 3"]) -> Float[Array, "*B views 2"]:
    """Remove the intrinsics: distorted pixels -> distorted normalized coordinates."""
    xp = _xp(uv, K)
    yd = (uv[..., 1] - K[..., 1, 2]) / K[..., 1, 1]
    xd = (uv[..., 0] - K[..., 0, 2] - K[..., 0, 1] * yd) / K[..., 0, 0]
    return xp.stack([xd, yd], axis=-1)


def undistort_points(
    uv: Float[Array, "*B views 2"],
    cams: RigArrays,
    fixed_point_iterations: int = 5,
    newton_iterations: int = 5,
) -> Float[Array, "*B views 2"]:
    """Invert the camera's distortion: pixels -> undistorted normalized coordinates.

    OpenCV's fixed-point iteration ``x <- (x_d - tangential(x)) / d_r(x)`` gives a starting point;
    Newton steps on ``distort(x) = x_d`` (with the analytic 2x2 Jacobian) then converge to machine
    precision, also for strong distortion where the fixed point alone is slow. NaN stays NaN.
    """
    xp = _xp(uv, cams.K)
    target = pixels_to_normalized(uv, cams.K)
    xd, yd = target[..., 0], target[..., 1]
    steps = (fixed_point_iterations, newton_iterations)
    if isinstance(xd, np.ndarray) and xd.ndim >= 2:
        planes = undistorted_planes(uv.reshape(-1, *uv.shape[-2:]), cams, *steps)
        return np.stack([np.stack(p, axis=-1) for p in planes], axis=-2).reshape(uv.shape)
    x, y = _undistort_plane(xd, yd, cams.dist, *steps)
    return xp.stack([x, y], axis=-1)


def undistorted_planes(
    uv: Float[np.ndarray, "N views 2"], cams: RigArrays, fixed_point_iterations: int = 5, newton_iterations: int = 5
) -> list[tuple[np.ndarray, np.ndarray]]:
    """`undistort_points` for numpy, as one contiguous ``(x, y)`` pair of (N,) planes per view.

    Each view is undistorted on its own plane with scalar coefficients: planes of a few 10k points stay in
    cache, where an elementwise pass costs half as much per point as on the strided (N, V) arrays
    (45 -> 24 ms for 30,000 points x 6 views).
    """
    target = pixels_to_normalized(uv, cams.K)
    steps = (fixed_point_iterations, newton_iterations)
    return [
        _undistort_plane(
            np.ascontiguousarray(target[:, v, 0]), np.ascontiguousarray(target[:, v, 1]), cams.dist[v], *steps
        )
        for v in range(uv.shape[-2])
    ]


def _undistort_plane(xd: Array, yd: Array, dist: Array, fixed_point_iterations: int, newton_iterations: int):
    """`undistort_points` on the distorted normalized coordinates ``(xd, yd)``; `dist` broadcasts against them
    (``(V, 5)`` for ``(*B, V)`` planes, or one view's ``(5,)`` for that view's plane)."""
    k1, k2, p1, p2, k3 = (dist[..., i] for i in range(5))
    if isinstance(dist, np.ndarray):
        k1, k2, p1, p2, k3 = (float(c) if np.ndim(c) == 0 else c for c in (k1, k2, p1, p2, k3))
        if isinstance(p1, float) and p1 == 0.0 and p2 == 0.0:
            return _undistort_radial(xd, yd, (k1, k2, k3), fixed_point_iterations, newton_iterations)

    def fixed_point(state):
        x, y = state
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        return (xd - dx) / radial, (yd - dy) / radial

    def newton(state):
        x, y = state
        r2 = x * x + y * y
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
        fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - xd
        fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - yd
        jxx = radial + 2.0 * x * x * dradial + 2.0 * p1 * y + 6.0 * p2 * x
        jxy = 2.0 * x * y * dradial + 2.0 * p1 * x + 2.0 * p2 * y
        jyy = radial + 2.0 * y * y * dradial + 6.0 * p1 * y + 2.0 * p2 * x
        det = jxx * jyy - jxy * jxy
        return x - (jyy * fx - jxy * fy) / det, y - (jxx * fy - jxy * fx) / det

    def converged(old, new):
        return not np.nanmax(np.abs(new[0] - old[0]) + np.abs(new[1] - old[1]), initial=0.0) > 1e-15

    if array_api_compat.is_torch_array(xd) and (xd.requires_grad or yd.requires_grad) and newton_iterations > 0:
        # implicit gradient: iterate without a graph, then one recorded Newton step from the (detached) solution.
        # At the solution x* of distort(x) = x_d that step returns x* and its derivative in x_d is J(x*)^-1,
        # exactly d x* / d x_d, so autograd records one step instead of every iteration (the 3D loss's
        # undistortion was ~36 ms of an 87 ms loss forward + backward at the CPU size; issue 13)
        # lazy: torch, only for torch tensors; `bench smooth` loads this module and never torch
        import torch

        with torch.no_grad():
            x, y = iterate(fixed_point, (xd.detach(), yd.detach()), fixed_point_iterations)
            x, y = iterate(newton, (x, y), newton_iterations - 1)
        return newton((x, y))
    x, y = iterate(fixed_point, (xd, yd), fixed_point_iterations)
    return iterate(newton, (x, y), newton_iterations, converged)


def _undistort_radial(xd, yd, k: tuple[float, float, float], fixed_point_iterations: int, newton_iterations: int):
    """Radial-only distortion (p1 = p2 = 0) on numpy planes: ``x = s x_d`` for one scale s per point, with
    ``g(s) = s d_r(s^2 r_d^2) - 1 = 0``; the same fixed point and Newton steps on one plane instead of two."""
    k1, k2, k3 = k
    rd2 = xd * xd + yd * yd

    def fixed_point(state):
        r2 = state[0] * state[0] * rd2
        return (1.0 / (1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))),)

    def newton(state):
        s = state[0]
        r2 = s * s * rd2
        radial = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)  # d radial / d r2
        return (s - (s * radial - 1.0) / (radial + 2.0 * r2 * dradial),)

    def converged(old, new):
        return not np.nanmax(np.abs(new[0] - old[0]), initial=0.0) > 1e-16

    (s,) = iterate(fixed_point, (np.ones_like(rd2),), fixed_point_iterations)
    (s,) = iterate(newton, (s,), newton_iterations, converged)
    return xd * s, yd * s
