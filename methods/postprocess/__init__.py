"""Post-processors of ensemble predictions: ensemble median, linear and nonlinear multi-view EKS
(each with optional variance inflation), Anipose's triangulation (its robust optimisation) and pairwise
triangulation.

Importing this package turns on JAX 64-bit mode (``jax_enable_x64``): the smoothers run in float64,
which the nonlinear EKS needs for focal lengths of tens of thousands of pixels (float32 would lose
whole pixels there) and which the oracle tests assume.
"""

import jax

jax.config.update("jax_enable_x64", True)

from methods.postprocess.anipose import anipose_triangulation, fit_anipose  # noqa: E402
from methods.postprocess.calibration import CalibrationDataError, fit_variance_scale, scale_variance  # noqa: E402
from methods.postprocess.checks import PostprocessSettingError, check_settings  # noqa: E402
from methods.postprocess.ensemble import ensemble_stats  # noqa: E402
from methods.postprocess.inflation import inflate_variances, mahalanobis_per_view  # noqa: E402
from methods.postprocess.kalman import kalman_filter, kalman_nll, kalman_smoother  # noqa: E402
from methods.postprocess.linear_eks import eks_linear, fit_linear_model  # noqa: E402
from methods.postprocess.nonlinear_eks import eks_nonlinear  # noqa: E402
from methods.postprocess.projection_jacobian import projection_jacobian  # noqa: E402
from methods.postprocess.smoothing import AdamConfig, fit_log_s  # noqa: E402
from methods.postprocess.triangulation import ensemble_median, pairwise_triangulation  # noqa: E402
from methods.postprocess.types import (  # noqa: E402
    EnsembleStats,
    FilterPosterior,
    InflationResult,
    LGSSMParams,
    Observations,
    PostprocessResult,
    SmootherPosterior,
)

__all__ = [
    "AdamConfig",
    "CalibrationDataError",
    "EnsembleStats",
    "FilterPosterior",
    "InflationResult",
    "LGSSMParams",
    "Observations",
    "PostprocessResult",
    "PostprocessSettingError",
    "SmootherPosterior",
    "anipose_triangulation",
    "fit_anipose",
    "pairwise_triangulation",
    "check_settings",
    "eks_nonlinear",
    "ensemble_median",
    "ensemble_stats",
    "projection_jacobian",
    "fit_linear_model",
    "fit_log_s",
    "fit_variance_scale",
    "scale_variance",
    "inflate_variances",
    "kalman_filter",
    "kalman_nll",
    "kalman_smoother",
    "eks_linear",
    "mahalanobis_per_view",
]
