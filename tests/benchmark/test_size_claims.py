"""`size_claims`: data scaling's paired differences between consecutive training-set sizes of each method,
by seed, against scipy's paired t interval."""

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from benchmark.ablations.scaling import size_claims, size_order

ERRORS = {  # (method, n_train) -> {seed: test px}; n_train as the long tables hold it (ints and "all")
    ("svt", 50): {0: 2.9, 1: 3.1, 2: 3.0},
    ("svt", 200): {0: 1.8, 1: 1.7, 2: 1.75},
    ("svt", 100): {0: 2.2, 1: 2.4, 2: 2.1},
    ("svt", "all"): {0: 1.5, 1: 1.6},
    ("mvt", 50): {0: 2.5, 1: 2.6, 2: 2.8},
    ("mvt", 200): {0: 1.6, 1: 1.6, 2: 1.62},
}


def _long() -> pd.DataFrame:
    rows = []
    for (method, n_train), by_seed in ERRORS.items():
        for seed, value in by_seed.items():
            common = {"method": method, "dataset": "synth-fly", "n_train": n_train, "seed": seed}
            rows.append({**common, "metric": "pixel_error", "view": "all", "keypoint": "all", "value": value})
            rows.append({**common, "metric": "pixel_error", "view": "Cam-A", "keypoint": "all", "value": 99.0})
    return pd.DataFrame(rows)


def test_sizes_order_numbers_ascending_and_all_last():
    assert size_order([200, "all", 50, "100", 100, 50]) == [50, "100", 200, "all"]


def test_each_method_pairs_its_consecutive_sizes_by_seed():
    out = size_claims(_long())
    got = {(r.method, r.baseline): r for r in out.itertuples()}
    assert list(got) == [
        ("svt @ 100", "svt @ 50"),
        ("svt @ 200", "svt @ 100"),
        ("svt @ all", "svt @ 200"),
        ("mvt @ 200", "mvt @ 50"),  # mvt ran at 50 and 200 only: those two are consecutive
    ]
    for method, larger, smaller in [("svt", 100, 50), ("svt", 200, 100), ("mvt", 200, 50)]:
        row = got[f"{method} @ {larger}", f"{method} @ {smaller}"]
        a = [ERRORS[method, larger][s] for s in range(3)]
        b = [ERRORS[method, smaller][s] for s in range(3)]
        oracle = stats.ttest_rel(a, b).confidence_interval(0.95)  # the 99 px per-view rows are left out
        assert row.n_train == f"{larger} vs {smaller}" and row.seeds == 3
        assert row.mean_diff == pytest.approx(np.mean(np.subtract(a, b)))
        assert (row.ci_low, row.ci_high) == pytest.approx((oracle.low, oracle.high))
    top = got["svt @ all", "svt @ 200"]  # "all" has seeds 0 and 1: two pairs
    assert top.seeds == 2 and top.mean_diff == pytest.approx(np.mean([1.5 - 1.8, 1.6 - 1.7]))
