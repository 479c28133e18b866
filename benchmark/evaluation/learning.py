"""Learning curves of a network run: validation pixel error against step, and where it flattened.

Every network run writes Lightning's ``metrics.csv`` (``val/pixel_error`` every ``train.val_every`` steps);
the recipe of a profile is fixed from these curves on validation frames, never from test numbers
(issue 12). The plateau step is the first validation step whose error is within ``tolerance`` of the
curve's best, relative to how far the curve fell: ``err_s - min <= tolerance (err_first - min)``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

__all__ = ["validation_curve", "plateau_step"]


def validation_curve(metrics_csv: str | Path | None) -> list[tuple[int, float]]:
    """``(step, val pixel error)`` pairs in step order (steps counted from 1); empty without validation."""
    if metrics_csv is None or not Path(metrics_csv).is_file():
        return []
    table = pd.read_csv(metrics_csv)
    if "val/pixel_error" not in table:
        return []
    rows = table.dropna(subset=["val/pixel_error"])
    curve = rows.groupby("step")["val/pixel_error"].last()
    return [(int(step) + 1, float(err)) for step, err in curve.items()]


def plateau_step(curve: list[tuple[int, float]], tolerance: float = 0.1) -> int | None:
    """The first step whose error has come within ``tolerance`` of the whole fall to the best error."""
    if not curve:
        return None
    steps, errs = np.array([s for s, _ in curve]), np.array([e for _, e in curve])
    best, first = errs.min(), errs[0]
    close = errs - best <= tolerance * max(first - best, 1e-12)
    return int(steps[np.argmax(close)])
