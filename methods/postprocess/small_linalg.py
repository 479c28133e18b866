"""Unrolled linear algebra for the small (d x d, d <= 2V) matrices of the sequential Kalman steps.

Inside a ``lax.scan`` step, LAPACK calls on 3 x 3 matrices are dominated by call overhead on the
CPU. Written as explicit scalar arithmetic over the (static) matrix size, the whole step fuses into
a few XLA loops, which is several times faster. Matrices are ``(..., d, d)`` arrays; the batch
dimensions (keypoints under ``vmap``) ride along elementwise. NumPy arrays stay NumPy (the variance
inflation runs on the host), anything else goes through ``jax.numpy``.
"""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
from jaxtyping import Array, Float

__all__ = ["cholesky", "tri_inv_lower", "logdet_chol"]


def _xp(a):
    return np if isinstance(a, np.ndarray | np.generic) else jnp


def _entries(a: Array) -> list[list[Array]]:
    d = a.shape[-1]
    return [[a[..., i, j] for j in range(d)] for i in range(d)]


def _stack(rows: list[list[Array]]) -> Array:
    xp = _xp(rows[0][0])
    return xp.stack([xp.stack(r, axis=-1) for r in rows], axis=-2)


def _unpack(a: Array) -> tuple[int, list[list[Array]], Array, list[list[Array]]]:
    """``(d, entries of a, a zero entry, a d x d result of zero entries to fill)``."""
    entries = _entries(a)
    zero = _xp(a).zeros_like(entries[0][0])
    return len(entries), entries, zero, [[zero] * len(entries) for _ in entries]


def cholesky(a: Float[Array, "... d d"]) -> Float[Array, "... d d"]:
    """Lower Cholesky factor ``L L^T = a`` of a symmetric positive definite matrix."""
    d, A, zero, L = _unpack(a)
    for j in range(d):
        diag = A[j][j] - sum((L[j][k] * L[j][k] for k in range(j)), zero)
        L[j][j] = _xp(a).sqrt(diag)
        inv = 1.0 / L[j][j]
        for i in range(j + 1, d):
            L[i][j] = (A[i][j] - sum((L[i][k] * L[j][k] for k in range(j)), zero)) * inv
    return _stack(L)


def tri_inv_lower(chol: Float[Array, "... d d"]) -> Float[Array, "... d d"]:
    """Inverse of a lower-triangular matrix (lower-triangular), by forward substitution."""
    d, L, zero, X = _unpack(chol)
    for i in range(d):
        inv = 1.0 / L[i][i]
        X[i][i] = inv
        for j in range(i):
            X[i][j] = -sum((L[i][k] * X[k][j] for k in range(j, i)), zero) * inv
    return _stack(X)


def logdet_chol(chol: Float[Array, "... d d"]) -> Float[Array, ...]:
    """``log det(L L^T)`` from the Cholesky factor."""
    return 2.0 * jnp.sum(jnp.log(jnp.diagonal(chol, axis1=-2, axis2=-1)), axis=-1)
