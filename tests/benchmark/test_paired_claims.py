"""`paired_claims`: the paper's claims as paired differences by seed, per metric, with a shared method
(the ensemble's EKS output, one value for all seeds) paired with every seed of the other side."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from benchmark.ablations.common import paired_claims
from figures.common import write_summary


def _long(values: dict[tuple[str, str], dict[int, float]]) -> pd.DataFrame:
    """A long metrics table: overall rows from ``{(method, metric): {seed: value}}``, plus a per-view row that
    must be left out."""
    rows = []
    for (method, metric), by_seed in values.items():
        for seed, value in by_seed.items():
            common = {"method": method, "dataset": "synth-fly", "n_train": 200, "seed": seed, "metric": metric}
            rows.append({**common, "view": "all", "keypoint": "all", "value": value})
            rows.append({**common, "view": "Cam-A", "keypoint": "all", "value": 100.0})
    return pd.DataFrame(rows)


MEMBERS = {0: 2.6, 1: 2.5, 2: 2.7}
DISTILLED = {0: 2.9, 1: 2.8, 2: 3.1}
METRICS = _long(
    {
        ("ensemble member", "video_pixel_error"): MEMBERS,
        ("distilled", "video_pixel_error"): DISTILLED,
        ("EKS", "video_pixel_error"): {0: 2.0},
        ("ensemble member", "pixel_error"): {0: 1.9, 1: 2.0, 2: 1.8},
        ("distilled", "pixel_error"): {0: 2.4, 1: 2.3, 2: 2.5},
        ("random selection", "pixel_error"): {0: 2.6},
    }
)


def test_claims_pair_by_seed_per_metric_and_broadcast_a_shared_method():
    pairs = [("distilled", "ensemble member"), ("EKS", "ensemble member"), ("random selection", "distilled")]
    out = paired_claims(METRICS, pairs, ("video_pixel_error", "pixel_error"), shared=("EKS",))
    got = {(r.method, r.baseline, r.metric): r for r in out.itertuples()}
    # EKS has no test-frame score, random selection no video score: those claims are absent, not NaN
    assert set(got) == {
        ("distilled", "ensemble member", "video_pixel_error"),
        ("EKS", "ensemble member", "video_pixel_error"),
        ("distilled", "ensemble member", "pixel_error"),
        ("random selection", "distilled", "pixel_error"),
    }
    row = got["distilled", "ensemble member", "video_pixel_error"]
    a, b = [DISTILLED[s] for s in range(3)], [MEMBERS[s] for s in range(3)]
    oracle = stats.ttest_rel(a, b).confidence_interval(0.95)  # the per-view rows (100 px) are left out
    assert row.seeds == 3 and row.mean_diff == pytest.approx(np.mean(np.subtract(a, b)))
    assert (row.ci_low, row.ci_high) == pytest.approx((oracle.low, oracle.high))
    eks = got["EKS", "ensemble member", "video_pixel_error"]  # 2.0 against each member: the members' spread
    oracle = stats.ttest_1samp(2.0 - np.array(b), 0.0).confidence_interval(0.95)
    assert eks.seeds == 3 and eks.mean_diff == pytest.approx(2.0 - np.mean(b))
    assert (eks.ci_low, eks.ci_high) == pytest.approx((oracle.low, oracle.high))
    one = got["random selection", "distilled", "pixel_error"]
    assert one.seeds == 1 and one.mean_diff == pytest.approx(0.2) and np.isnan(one.ci_low)
    # without `shared`, EKS pairs with seed 0 alone
    alone = paired_claims(METRICS, [("EKS", "ensemble member")], ("video_pixel_error",)).iloc[0]
    assert alone.seeds == 1 and alone.mean_diff == pytest.approx(2.0 - 2.6)


def test_summary_names_what_each_claim_scores(tmp_path):
    tables = tmp_path / "tables"
    tables.mkdir()
    METRICS.to_csv(tables / "metrics.csv", index=False)
    pairs = [("distilled", "ensemble member")]
    paired_claims(METRICS, pairs, ("video_pixel_error", "pixel_error")).to_csv(tables / "claims.csv", index=False)
    text = write_summary("distillation", tables, tmp_path / "figures").read_text()
    assert "| distilled − ensemble member | video | synth-fly | 200 | 3 | +0.33 |" in text
    assert "| distilled − ensemble member | test frames | synth-fly | 200 | 3 | +0.50 |" in text
