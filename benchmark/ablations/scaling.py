"""Data-scaling claims: does each method's test error fall from one training-set size to the next?

For every method of a long metrics table and every pair of consecutive ``n_train`` values it ran at (numbers
ascending, ``all`` last), the paired difference by seed ``error(larger) - error(smaller)`` with its 95% t
interval, in the rows of ``claims.csv`` (`benchmark.ablations.common.paired_claims`): ``method`` and ``baseline``
read ``"<method> @ <larger>"`` and ``"<method> @ <smaller>"``, ``n_train`` reads ``"<larger> vs <smaller>"``. A
negative difference whose interval excludes zero says more labels helped.
"""

from __future__ import annotations

import pandas as pd

from benchmark.ablations.common import paired_claims
from benchmark.core.sentinels import ALL

__all__ = ["size_order", "size_claims"]


def size_order(sizes) -> list:
    """The distinct ``n_train`` values (the first of equal ones), numbers ascending and ``all`` last; values may
    be ints or strings."""
    distinct: dict = {}
    for size in sizes:
        distinct.setdefault(str(size), size)
    return [distinct[k] for k in sorted(distinct, key=lambda s: (s == ALL, int(s) if s != ALL else 0))]


def size_claims(metrics: pd.DataFrame, metric_names=("pixel_error",)) -> pd.DataFrame:
    """The consecutive-size differences of every method in ``metrics`` (see the module docstring)."""
    overall = metrics[(metrics["view"] == ALL) & (metrics["keypoint"] == ALL)]
    parts, pairs = [], []
    for method in dict.fromkeys(overall["method"]):
        rows = overall[overall["method"] == method]
        sizes = size_order(rows["n_train"])
        for smaller, larger in zip(sizes, sizes[1:]):
            name, base, label = f"{method} @ {larger}", f"{method} @ {smaller}", f"{larger} vs {smaller}"
            parts.append(rows[rows["n_train"].astype(str) == str(larger)].assign(method=name, n_train=label))
            parts.append(rows[rows["n_train"].astype(str) == str(smaller)].assign(method=base, n_train=label))
            pairs.append((name, base))
    if not pairs:
        return paired_claims(overall.iloc[:0], [], metric_names)
    return paired_claims(pd.concat(parts, ignore_index=True), pairs, metric_names)
