"""Shape aliases and NamedTuple containers shared by the post-processors.

Axes follow docs/design.md §3: ``members`` (M), ``time`` (T), ``views`` (V), ``keypoints`` (K),
coordinates last. Single-keypoint smoother arrays stack the views as ``obs = 2V`` entries
``[x_1, y_1, ..., x_V, y_V]`` and carry a latent of dimension ``latent`` (d).
"""

from __future__ import annotations

from typing import NamedTuple

from jaxtyping import Array, Bool, Float

Predictions = Float[Array, "members time views keypoints 2"]
Likelihoods = Float[Array, "members time views keypoints"]
ViewArray = Float[Array, "time views keypoints 2"]


class EnsembleStats(NamedTuple):
    """Per-entry ensemble summary.

    Attributes:
        median: ``(T, V, K, 2)`` NaN-aware median over members; NaN where every member is NaN.
        var: ``(T, V, K, 2)`` NaN-aware variance over members (floored); NaN where every
            member is NaN.
        likelihood: ``(T, V, K)`` mean likelihood over the valid members (NaN where none).
    """

    median: ViewArray
    var: ViewArray
    likelihood: Float[Array, "time views keypoints"]


class LGSSMParams(NamedTuple):
    """Linear-Gaussian state-space model of one keypoint (random-walk latent).

    ``z_0 ~ N(m0, P0)``, ``z_t ~ N(z_{t-1}, s E)``, ``y_t ~ N(W z_t + mu, diag(r_t))``.

    Attributes:
        m0: ``(d,)`` initial mean.
        P0: ``(d, d)`` initial covariance.
        E: ``(d, d)`` dynamics covariance shape (scaled by the smoothing parameter s).
        W: ``(2V, d)`` loading matrix.
        mu: ``(2V,)`` observation offset.
    """

    m0: Float[Array, " latent"]
    P0: Float[Array, "latent latent"]
    E: Float[Array, "latent latent"]
    W: Float[Array, "obs latent"]
    mu: Float[Array, " obs"]


class Observations(NamedTuple):
    """Observations of one keypoint with per-frame diagonal noise and a missing-data mask.

    Attributes:
        y: ``(T, 2V)`` observations (any finite value where ``mask`` is False).
        r: ``(T, 2V)`` observation variances (positive, finite where ``mask`` is True).
        mask: ``(T, 2V)`` True where the entry is observed.
    """

    y: Float[Array, "time obs"]
    r: Float[Array, "time obs"]
    mask: Bool[Array, "time obs"]


class FilterPosterior(NamedTuple):
    """Kalman filter output.

    Attributes:
        nll: ``-log p(y_{0:T-1})`` of the observed entries.
        filtered_means, filtered_covs: ``(T, d)``, ``(T, d, d)``, the filtered ``p(z_t | y_{<=t})``.
        predicted_means, predicted_covs: the same shapes, the one-step predictions ``p(z_t | y_{<t})``.
    """

    nll: Float[Array, ""]
    filtered_means: Float[Array, "time latent"]
    filtered_covs: Float[Array, "time latent latent"]
    predicted_means: Float[Array, "time latent"]
    predicted_covs: Float[Array, "time latent latent"]


class SmootherPosterior(NamedTuple):
    """RTS smoother output.

    Attributes:
        nll: the filter's ``-log p(y_{0:T-1})``.
        smoothed_means, smoothed_covs: ``(T, d)``, ``(T, d, d)``, the smoothed ``p(z_t | y_{0:T-1})``.
    """

    nll: Float[Array, ""]
    smoothed_means: Float[Array, "time latent"]
    smoothed_covs: Float[Array, "time latent latent"]


class InflationResult(NamedTuple):
    """Variance inflation output.

    Attributes:
        var: ``(T, V, K, 2)`` inflated ensemble variances (NaN where the input was NaN).
        n_doublings: ``(T, V, K)`` how many times each entry's variance was doubled.
        mahalanobis: ``(T, V, K)`` squared Mahalanobis distance before inflation
            (0 where it could not be computed).
    """

    var: ViewArray
    n_doublings: Float[Array, "time views keypoints"]
    mahalanobis: Float[Array, "time views keypoints"]


class PostprocessResult(NamedTuple):
    """What every post-processor returns (numpy arrays, float64).

    Attributes:
        mean: ``(T, V, K, 2)`` posterior (predictive) means in pixels.
        var: ``(T, V, K, 2)`` posterior predictive variances in px².
        ens_median: ``(T, V, K, 2)`` ensemble median (the input to the smoother).
        ens_var: ``(T, V, K, 2)`` ensemble variance as observed (before inflation).
        inflated_fraction: ``(K,)`` fraction of observed (frame, view) entries inflated.
        s: ``(K,)`` smoothing parameter used per keypoint, or None.
        nll: ``(K,)`` negative log-likelihood of the filter at ``s``, or None.
        latent: ``(T, K, d)`` latent means (PCA space or 3D world), or None.
        latent_var: ``(T, K, d)`` marginal latent variances, or None.
        points3d: ``(T, K, 3)`` 3D means in world units where there is a calibration, or None.
        n_doublings: ``(T, V, K)`` how often the inflation doubled each entry's variance (EKS), or None.
        mahalanobis: ``(T, V, K)`` squared Mahalanobis distance of each entry to the other views' prediction
            before inflation (EKS with inflation; NaN where it cannot be computed), or None.
    """

    mean: ViewArray
    var: ViewArray
    ens_median: ViewArray
    ens_var: ViewArray
    inflated_fraction: Float[Array, " keypoints"]
    s: Float[Array, " keypoints"] | None = None
    nll: Float[Array, " keypoints"] | None = None
    latent: Float[Array, "time keypoints latent"] | None = None
    latent_var: Float[Array, "time keypoints latent"] | None = None
    points3d: Float[Array, "time keypoints 3"] | None = None
    n_doublings: Float[Array, "time views keypoints"] | None = None
    mahalanobis: Float[Array, "time views keypoints"] | None = None
