"""The held-out variance calibration against cases whose miscalibration is known exactly."""

import numpy as np
import pytest
from scipy import stats

from methods.postprocess import CalibrationDataError, fit_variance_scale, scale_variance
from methods.postprocess.types import PostprocessResult


def _two_member_case(rng, n, n_kp, spread, error_sd):
    """Two members at ``median ± spread`` (ensemble variance exactly spread², the median their mean) and a
    median whose error is Gaussian with s.d. ``error_sd`` per keypoint: the squared Mahalanobis distance is
    ``(error_sd / spread)² · chi2_2``, so the calibrating multiplier is ``(error_sd / spread)²``."""
    truth = rng.uniform(0, 64, size=(n, 1, n_kp, 2))
    median = truth + rng.normal(size=truth.shape) * np.asarray(error_sd)[None, None, :, None]
    sign = rng.choice([-1.0, 1.0], size=truth.shape)
    preds = np.stack([median + spread * sign, median - spread * sign])
    return preds, truth


def test_scale_is_the_known_underdispersion():
    rng = np.random.default_rng(0)
    preds, truth = _two_member_case(rng, 20000, 1, spread=0.5, error_sd=[2.0])
    scale = fit_variance_scale(preds, truth)
    assert scale.shape == (1,)
    assert scale[0] == pytest.approx(16.0, rel=0.03)  # (2.0 / 0.5)²; the 90% quantile of 20000 draws: ~2%


def test_per_keypoint_scales_and_coverage_on_fresh_frames():
    rng = np.random.default_rng(1)
    error_sd = np.array([1.0, 3.0, 0.5])
    preds, truth = _two_member_case(rng, 4000, 3, spread=0.5, error_sd=error_sd)
    scale = fit_variance_scale(preds, truth, per_keypoint=True)
    np.testing.assert_allclose(scale, (error_sd / 0.5) ** 2, rtol=0.06)
    overall = fit_variance_scale(preds, truth)
    assert np.all(overall == overall[0]) and scale.min() < overall[0] < scale.max()
    # the scale fitted on one set of frames calibrates another drawn the same way
    fresh_preds, fresh_truth = _two_member_case(rng, 4000, 3, spread=0.5, error_sd=error_sd)
    median = fresh_preds.mean(axis=0)
    result = PostprocessResult(
        mean=median,
        var=np.full(median.shape, 0.25),
        ens_median=median,
        ens_var=np.full(median.shape, 0.25),
        inflated_fraction=np.zeros(3),
    )
    limit = stats.chi2.ppf(0.9, df=2)

    def covered(res):
        return np.mean(np.sum((res.mean - fresh_truth) ** 2 / res.var, axis=-1) <= limit, axis=(0, 1))

    # as given: P(c² chi2_2 <= limit) = 1 - exp(-limit / (2 c²)) with c² = (error_sd / spread)²
    np.testing.assert_allclose(covered(result), 1 - np.exp(-limit / (2 * (error_sd / 0.5) ** 2)), atol=0.02)
    calibrated = scale_variance(result, scale)
    np.testing.assert_allclose(covered(calibrated), 0.9, atol=0.02)
    np.testing.assert_array_equal(calibrated.mean, result.mean)
    np.testing.assert_allclose(calibrated.var, result.var * scale[None, None, :, None])


def test_missing_entries_are_left_out_and_too_few_refused():
    rng = np.random.default_rng(2)
    preds, truth = _two_member_case(rng, 2000, 2, spread=0.5, error_sd=[1.0, 1.0])
    full = fit_variance_scale(preds, truth)
    holes = truth.copy()
    holes[::2, :, 1] = np.nan  # unlabelled entries of keypoint 1
    preds_holes = preds.copy()
    preds_holes[:, 1::2, :, 0] = np.nan  # both members missing keypoint 0 on the other frames
    assert fit_variance_scale(preds_holes, holes)[0] == pytest.approx(full[0], rel=0.1)
    with pytest.raises(CalibrationDataError, match="at least 50"):
        fit_variance_scale(preds[:, :10], truth[:10])
    with pytest.raises(CalibrationDataError, match="disagree"):
        fit_variance_scale(preds, truth[:5])
    with pytest.raises(ValueError, match="positive"):
        scale_variance(
            PostprocessResult(truth, np.ones_like(truth), truth, np.ones_like(truth), np.zeros(2)), np.array([1.0, 0.0])
        )
