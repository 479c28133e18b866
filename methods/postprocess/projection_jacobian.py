"""Closed-form Jacobian of the camera model, for the extended Kalman filter's inner loop.

``jax.jacfwd(project_points)`` pushes three tangents through the whole camera model; inside the
s search (forward-mode derivative of a filter that linearizes at every frame) that nesting costs
2.5x more than this chain rule, which is checked against ``jacfwd`` in the tests. With camera
coordinates ``c = R p + t``, ``x = X / Z``, ``y = Y / Z``, ``r2 = x^2 + y^2``,
``rad = 1 + k1 r2 + k2 r2^2 + k3 r2^3`` and ``rad' = k1 + 2 k2 r2 + 3 k3 r2^2``:

    d(x_d)/dx = rad + 2 x^2 rad' + 2 p1 y + 6 p2 x,    d(x_d)/dy = 2 x y rad' + 2 p1 x + 2 p2 y,
    d(y_d)/dx = 2 x y rad' + 2 p1 x + 2 p2 y,           d(y_d)/dy = rad + 2 y^2 rad' + 6 p1 y + 2 p2 x,
    d(x, y)/dc = [[1/Z, 0, -x/Z], [0, 1/Z, -y/Z]],      dc/dp = R,
    d(u, v)/d(x_d, y_d) = [[fx, skew], [0, fy]].
"""

from __future__ import annotations

import jax.numpy as jnp
from jaxtyping import Array, Float

from methods.geometry import RigArrays, rodrigues, world_to_camera

__all__ = ["projection_jacobian"]


def projection_jacobian(points3d: Float[Array, "*B 3"], cams: RigArrays) -> Float[Array, "*B views 2 3"]:
    """``d project_points(p) / dp`` for every view: ``(*B, V, 2, 3)`` pixels per world unit (JAX)."""
    c = world_to_camera(points3d, cams)  # (*B, V, 3)
    inv_z = 1.0 / c[..., 2]
    x, y = c[..., 0] * inv_z, c[..., 1] * inv_z
    k1, k2, p1, p2, k3 = (cams.dist[..., i] for i in range(5))
    r2 = x * x + y * y
    rad = 1.0 + r2 * (k1 + r2 * (k2 + r2 * k3))
    drad = k1 + r2 * (2.0 * k2 + 3.0 * k3 * r2)
    dxx = rad + 2.0 * x * x * drad + 2.0 * p1 * y + 6.0 * p2 * x
    dxy = 2.0 * x * y * drad + 2.0 * p1 * x + 2.0 * p2 * y
    dyy = rad + 2.0 * y * y * drad + 6.0 * p1 * y + 2.0 * p2 * x
    fx, skew, fy = cams.K[..., 0, 0], cams.K[..., 0, 1], cams.K[..., 1, 1]
    pix = jnp.stack(
        [jnp.stack([fx * dxx + skew * dxy, fx * dxy + skew * dyy], -1), jnp.stack([fy * dxy, fy * dyy], -1)], -2
    )  # d(u, v) / d(x, y): (*B, V, 2, 2)
    zero = jnp.zeros_like(inv_z)
    persp = jnp.stack(
        [jnp.stack([inv_z, zero, -x * inv_z], -1), jnp.stack([zero, inv_z, -y * inv_z], -1)], -2
    )  # d(x, y) / dc: (*B, V, 2, 3)
    return jnp.einsum("...ab,...bc,...cd->...ad", pix, persp, rodrigues(cams.rvec))
