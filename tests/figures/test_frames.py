"""The frame overlays (`figures.frames`, Fig. 3c-e) frame the truth and every cross with its error bars, and show
the whole view beside the magnified window (issue 34)."""

from __future__ import annotations

import cv2
import matplotlib
import numpy as np
import pandas as pd
import pytest

from figures import frames

matplotlib.use("Agg")


def test_the_window_holds_every_point_with_its_margin_and_is_square():
    xs, ys = [10.0, 30.0, np.nan, 12.0], [5.0, 9.0, 1.0, np.nan]
    x0, x1, y0, y1 = frames.crop_window(xs, ys, margin=2.0, min_half=1.0)
    assert (x0, x1) == pytest.approx((8.0, 32.0))  # 10 - 2 .. 30 + 2
    assert x1 - x0 == pytest.approx(y1 - y0) and (y0 + y1) / 2 == pytest.approx(7.0)
    small = frames.crop_window([5.0], [5.0], margin=1.0, min_half=6.0)
    assert small == pytest.approx((-1.0, 11.0, -1.0, 11.0))
    with pytest.raises(ValueError, match="no finite point"):
        frames.crop_window([np.nan], [1.0])


def _panel_table(video) -> pd.DataFrame:
    rows = []
    for case in frames.CASES:
        for method, x, var in (("ensemble median", 20.0, 4.0), ("mvEKS", 24.0, 1.0), ("mvEKS + inflation", 25.0, 9.0)):
            rows.append(dict(dataset="synth-fly", session="video0", case=case, frame=1, view="Cam-A", keypoint="R3B",
                             method=method, x=x, y=30.0, var_x=var, var_y=var, truth_x=28.0, truth_y=33.0,
                             mahalanobis=1.0, n_doublings=0.0, rule="a rule", score=1.0, video=str(video)))  # fmt: skip
    return pd.DataFrame(rows)


def test_each_panel_shows_the_whole_view_and_an_inset_around_every_cross(tmp_path):
    video = tmp_path / "video0_Cam-A.mp4"
    writer = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"mp4v"), 10, (64, 48))
    for _ in range(3):
        writer.write(np.full((48, 64, 3), 90, np.uint8))
    writer.release()
    _panel_table(video).to_csv(tmp_path / "panel_frames.csv", index=False)
    fig = frames.plot(tmp_path)
    main = fig.axes[0]
    assert main.get_xlim() == pytest.approx((-0.5, 63.5)) and main.get_ylim() == pytest.approx((47.5, -0.5))
    inset = main.child_axes[0]
    x0, x1 = inset.get_xlim()
    y1, y0 = inset.get_ylim()
    # the truth and every cross's error-bar ends (x ± s.d.) lie inside the inset
    for x, y in ((28.0, 33.0), (20.0 - 2.0, 30.0), (25.0 + 3.0, 30.0 + 3.0)):
        assert x0 < x < x1 and y0 < y < y1
    assert len(fig.axes[0].images) == 1 and len(inset.images) == 1
