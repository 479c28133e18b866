"""Evaluators against hand-computed values and a known rig."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from benchmark.evaluation.metrics import (
    calibration_metrics,
    ensemble_std,
    error_vs_esd,
    paired_differences,
    pca_reprojection_error,
    pixel_error,
    reprojection_error_2d,
)
from tests.helpers.rigs import MILD, points_in_view, ring_rig


def test_pixel_error_and_nan():
    labels = np.zeros((2, 1, 2, 2))
    preds = labels.copy()
    preds[0, 0, 0] = [3, 4]
    labels[1, 0, 1] = np.nan
    err = pixel_error(preds, labels)
    assert err[0, 0, 0] == 5 and err[0, 0, 1] == 0 and np.isnan(err[1, 0, 1])
    with pytest.raises(ValueError, match="shape"):
        pixel_error(preds, labels[:1])


def test_ensemble_std_is_rms_of_coordinate_stds():
    preds = np.zeros((4, 1, 1, 1, 2))
    preds[:, 0, 0, 0, 0] = [0, 2, 0, 2]  # var_x = 1
    preds[:, 0, 0, 0, 1] = [0, 6, 0, 6]  # var_y = 9
    assert ensemble_std(preds)[0, 0, 0] == pytest.approx(np.sqrt(5))


def test_error_vs_esd_uses_common_entries_and_thresholds():
    esd = np.array([1.0, 2.0, 3.0, 4.0])
    errors = {"a": np.array([1.0, 1.0, 3.0, 5.0]), "b": np.array([2.0, np.nan, 2.0, 2.0])}
    rows = error_vs_esd(errors, esd, thresholds=[0, 2.5])
    by = {(r["method"], r["esd_threshold"]): r for r in rows}
    assert by[("a", 0)]["mean_error"] == pytest.approx(3.0)  # entry 1 dropped: b has no error there
    assert by[("a", 2.5)]["mean_error"] == pytest.approx(4.0)
    assert by[("b", 2.5)]["fraction_kept"] == pytest.approx(2 / 3)


def test_triangulation_reprojection_error_is_zero_for_consistent_views():
    rig = ring_rig(4, MILD)
    truth = points_in_view(30).reshape(10, 3, 3)
    preds = np.moveaxis(rig.project(truth), -2, 1)  # (T, V, K, 2)
    err, points = reprojection_error_2d(preds, rig)
    assert err.shape == (10, 4, 3) and np.nanmax(err) < 1e-6
    np.testing.assert_allclose(points, truth, atol=1e-8)
    preds[2, 1, 0] += [8.0, 0.0]
    err, _ = reprojection_error_2d(preds, rig)
    assert err[2, 1, 0] > 2.0


def test_pca_reprojection_error_zero_on_rank3_data():
    rng = np.random.default_rng(0)
    latent = 10 * rng.normal(size=(200, 3))
    loading = rng.normal(size=(3, 6))
    preds = (latent @ loading + 10).reshape(200, 3, 1, 2)
    assert np.nanmax(pca_reprojection_error(preds)) < 1e-9
    preds[7, 0, 0, 0] += 10
    assert np.nanargmax(pca_reprojection_error(preds)[:, 0, 0]) == 7


def test_calibration_of_a_calibrated_gaussian():
    rng = np.random.default_rng(1)
    sigma = rng.uniform(0.5, 3.0, size=(20000, 1, 1, 1)) * np.ones((1, 1, 1, 2))
    labels = np.zeros_like(sigma)
    preds = rng.normal(size=sigma.shape) * sigma
    out = calibration_metrics(preds, sigma**2, labels)
    assert out["coverage_50"] == pytest.approx(0.5, abs=0.02)
    assert out["coverage_90"] == pytest.approx(0.9, abs=0.01)
    assert out["coverage_95"] == pytest.approx(0.95, abs=0.01)
    assert out["spearman_std_error"] > 0.4
    over = calibration_metrics(preds, (sigma / 3) ** 2, labels)  # overconfident: covers far less
    assert over["coverage_90"] < 0.5


def _runs(values: dict[str, list[float]], seeds=(0, 1, 2), dataset="synth-fly"):
    return pd.DataFrame(
        [
            {"method": m, "dataset": dataset, "n_train": 200, "seed": s, "value": v}
            for m, vs in values.items()
            for s, v in zip(seeds, vs)
        ]
    )


def test_paired_differences_match_scipys_paired_t_interval():
    a, b = [2.26, 2.24, 2.31], [1.72, 1.80, 1.69]
    out = paired_differences(_runs({"mvt": a, "svt": b}), [("mvt", "svt")])
    assert len(out) == 1
    row = out.iloc[0]
    oracle = stats.ttest_rel(a, b).confidence_interval(0.95)
    assert row.seeds == 3 and row.mean_diff == pytest.approx(np.mean(np.subtract(a, b)))
    assert (row.ci_low, row.ci_high) == pytest.approx((oracle.low, oracle.high))
    assert row.diffs == ";".join(f"{d:.4g}" for d in np.subtract(a, b))


def test_paired_differences_pair_only_common_seeds_and_skip_absent_methods():
    runs = pd.concat([_runs({"mvt": [3.0, 2.0, 1.0]}), _runs({"svt": [1.0, 1.5]}, seeds=(1, 2))])
    out = paired_differences(runs, [("mvt", "svt"), ("mvt_pp", "mvt")])
    assert list(out["method"]) == ["mvt"]  # mvt_pp never ran
    row = out.iloc[0]
    assert row.seeds == 2 and row.mean_diff == pytest.approx(((2.0 - 1.0) + (1.0 - 1.5)) / 2)
    one = paired_differences(_runs({"mvt": [2.0], "svt": [1.5]}, seeds=(0,)), [("mvt", "svt")]).iloc[0]
    assert one.seeds == 1 and one.mean_diff == pytest.approx(0.5) and np.isnan(one.ci_low) and np.isnan(one.ci_high)
