"""Principal component analysis, written once (numpy only, no JAX): the linear EKS's observation model,
the uncalibrated PCA pose of distillation, the PCA reprojection error and the latent-dimension ablation.

For the n complete rows ``x_i`` (p coordinates each) with mean ``mu``, the thin SVD of the centered data

    X - 1 mu^T = U S V^T

gives the components, the rows of ``V^T`` by decreasing singular value, and their explained variances
``S^2 / (n - 1)`` (the eigenvalues of the sample covariance, ``/ 1`` for a single row). A component's
sign is LAPACK's; a caller that reports the components themselves fixes its own convention.

Missing data: a row with any non-finite entry is left out of the fit; `project` reads a missing entry
as its coordinate's mean (it then moves the projection nowhere), and so does `reconstruct`.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np
from jaxtyping import Float

__all__ = ["PCAFit", "fit_pca", "project", "reconstruct"]


class PCAFit(NamedTuple):
    """A fitted PCA.

    Attributes:
        mean: ``(p,)`` mean of the complete rows.
        components: ``(k, p)`` orthonormal components, by decreasing explained variance.
        explained_variance: ``(k,)`` variance of the data along each component, ``S^2 / (n - 1)``
            (0 for a component beyond the data's rank).
        n_samples: the number n of complete rows the fit used.
    """

    mean: Float[np.ndarray, " coords"]
    components: Float[np.ndarray, "components coords"]
    explained_variance: Float[np.ndarray, " components"]
    n_samples: int


def fit_pca(x: Float[np.ndarray, "samples coords"], n_components: int | None = None) -> PCAFit:
    """PCA of the rows of ``x`` that have no missing entry.

    Args:
        x: ``(N, p)`` data, NaN (or inf) where missing; only complete rows enter the fit.
        n_components: k, how many components to keep (``0 <= k <= p``; all p when None). With fewer
            complete rows than k, the components past the data's span complete an orthonormal basis
            (explained variance 0).

    Returns:
        `PCAFit`.

    Raises:
        ValueError: no complete row, or k outside ``[0, p]``.
    """
    x = np.asarray(x, dtype=np.float64)
    p = x.shape[1]
    k = p if n_components is None else int(n_components)
    if not 0 <= k <= p:
        raise ValueError(f"fit_pca: n_components must be in [0, {p}], got {n_components}")
    data = x[np.all(np.isfinite(x), axis=1)]
    n = len(data)
    if n == 0:
        raise ValueError("fit_pca: every row has a missing entry")
    mean = data.mean(axis=0)
    _, singular, vt = np.linalg.svd(data - mean, full_matrices=n < k)
    variance = np.zeros(k)
    m = min(k, len(singular))
    variance[:m] = singular[:m] ** 2 / max(n - 1, 1)
    return PCAFit(mean, vt[:k], variance, n)


def project(fit: PCAFit, x: Float[np.ndarray, "*batch coords"]) -> Float[np.ndarray, "*batch components"]:
    """Coordinates ``(x - mu) V_k`` of each row on the components; a missing entry counts as the mean."""
    x = np.asarray(x, dtype=np.float64)
    return (np.where(np.isfinite(x), x, fit.mean) - fit.mean) @ fit.components.T


def reconstruct(fit: PCAFit, x: Float[np.ndarray, "*batch coords"]) -> Float[np.ndarray, "*batch coords"]:
    """Each row's closest point ``mu + (x - mu) V_k V_k^T`` in the components' affine span."""
    return project(fit, x) @ fit.components + fit.mean
