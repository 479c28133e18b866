"""The s-study rows of the smoothing figure: error and NLL against s per (case, smoother), each rule's
choice at its s and error, and the error and NLL minima marked."""

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd

from figures.smoothing import plot


def test_study_rows_draw_curves_rules_and_minima(tmp_path):
    s = np.exp(np.arange(-6.0, 2.01, 1.0))
    curve = pd.concat(
        [
            pd.DataFrame(
                {
                    "source": case,
                    "smoother": sm,
                    "s": s,
                    "error": 1 + (np.log(s) + 3) ** 2 / 10,
                    "nll": (np.log(s) - 1) ** 2,
                }
            )
            for case in ("tune", "heldout-rig")
            for sm in ("eks_linear", "eks_nonlinear")
        ]
    )
    rules = pd.DataFrame(
        [
            {"source": case, "smoother": sm, "rule": rule, "s": val, "error": 1 + (np.log(val) + 3) ** 2 / 10}
            for case in ("tune", "heldout-rig")
            for sm in ("eks_linear", "eks_nonlinear")
            for rule, val in (("paper", np.e), ("cv_min", np.exp(-2.5)))
        ]
    )
    curve.to_csv(tmp_path / "s_curve.csv", index=False)
    rules.to_csv(tmp_path / "s_rules.csv", index=False)
    fig = plot(tmp_path)
    try:
        error_axes = [ax for ax in fig.axes if "error vs s" in ax.get_title()]
        assert len(error_axes) == 4
        ax = next(a for a in error_axes if a.get_title().startswith("tune eks_linear"))
        lines = {line.get_label(): line for line in ax.lines}
        np.testing.assert_allclose(lines["fixed s"].get_ydata(), 1 + (np.log(s) + 3) ** 2 / 10)
        np.testing.assert_allclose(lines["cv_min"].get_xdata(), [np.exp(-2.5)])
        np.testing.assert_allclose(lines["paper"].get_xdata(), [np.e])
        np.testing.assert_allclose(lines["error minimum"].get_xdata(), [np.exp(-3.0)] * 2)
        np.testing.assert_allclose(lines["NLL minimum"].get_xdata(), [np.exp(1.0)] * 2)
    finally:
        plt.close(fig)
