"""The qualitative panels' tables (`benchmark.ablations.panels`) on a synthetic ensemble with known truth and
occlusions, and the two figures that draw them, checked through their Axes: the traces are the smoother's
outputs, the chosen frames satisfy their rules, the plotted lines and crosses are the table's values."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

import numpy as np
import pandas as pd
import pytest

from benchmark.ablations.panels import TRACE_METHODS, longest_run, panel_tables
from benchmark.core.config import compose
from benchmark.smooth import run_postprocessor
from benchmark.synthetic.ensembles import network_like_case


@pytest.fixture(scope="module")
def case():
    truth, ens = network_like_case("tune", n_frames=120, n_keypoints=4, n_members=3, seed=3)
    pp = compose("smooth", ["postprocess=eks_linear", "postprocess.smooth_param=1.0"]).postprocess
    views = [f"cam{v}" for v in range(truth.uv.shape[1])]
    keypoints = [f"kp{k}" for k in range(truth.uv.shape[2])]
    tables = panel_tables(
        ens.preds,
        ens.likelihood,
        postprocess=pp,
        dataset="synthetic",
        session="s0",
        view_names=views,
        keypoint_names=keypoints,
        truth=truth.uv,
        visible=truth.visible,
    )
    return truth, ens, pp, views, keypoints, tables


def test_longest_run():
    assert longest_run(np.array([0, 1, 1, 0, 1, 1, 1, 0], bool)) == (4, 7)
    assert longest_run(np.array([1, 1, 0, 1, 1], bool)) == (0, 2)  # first on ties
    assert longest_run(np.zeros(4, bool)) is None


def test_traces_are_the_smoothers_outputs_for_the_most_inflated_keypoint(case):
    truth, ens, pp, views, keypoints, tables = case
    traces = tables["panel_traces"]
    inflated = pp.copy()
    inflated.inflate = True
    oracle = run_postprocessor(inflated, ens.preds, ens.likelihood)
    k = int(np.argmax((oracle.n_doublings > 0).sum(axis=(0, 1))))
    assert set(traces["keypoint"]) == {keypoints[k]}
    assert (oracle.n_doublings[:, :, k] > 0).sum() > 0
    T, V = truth.uv.shape[:2]
    assert len(traces) == len(TRACE_METHODS) * T * V
    mine = traces[traces["method"] == "mvEKS + inflation"].sort_values(["frame", "view"])
    np.testing.assert_allclose(mine["x"].to_numpy().reshape(T, V), oracle.mean[:, :, k, 0])
    np.testing.assert_allclose(mine["var_y"].to_numpy().reshape(T, V), oracle.var[:, :, k, 1])
    np.testing.assert_array_equal(mine["n_doublings"].to_numpy().reshape(T, V), oracle.n_doublings[:, :, k])
    median = traces[traces["method"] == "ensemble median"].sort_values(["frame", "view"])
    np.testing.assert_allclose(
        median["y"].to_numpy().reshape(T, V), np.nanmedian(ens.preds[:, :, :, k, 1], axis=0), atol=1e-9
    )
    np.testing.assert_allclose(median["truth_x"].to_numpy().reshape(T, V), truth.uv[:, :, k, 0])
    assert set(median["visible"]) <= {0.0, 1.0}
    d2 = mine["mahalanobis"].to_numpy().reshape(T, V)
    np.testing.assert_allclose(d2, oracle.mahalanobis[:, :, k])
    assert np.isfinite(d2).mean() > 0.5 and np.nanmax(d2) > 5.0  # distances exist, some over the threshold


def test_the_example_frames_satisfy_their_rules(case):
    truth, ens, pp, views, keypoints, tables = case
    traces, frames = tables["panel_traces"], tables["panel_frames"]
    assert {"agree", "corrected", "confident_wrong", "strip"} <= set(frames["case"])
    wide = traces.pivot_table(index=["frame", "view"], columns="method", values=["x", "y", "var_x", "var_y"])
    per_entry = traces[traces["method"] == "mvEKS + inflation"].set_index(["frame", "view"])
    err = {
        m: np.hypot(wide[("x", m)] - per_entry["truth_x"], wide[("y", m)] - per_entry["truth_y"]) for m in TRACE_METHODS
    }
    d2 = per_entry["mahalanobis"].unstack("view")

    agree = frames[frames["case"] == "agree"].iloc[0]
    complete = d2.dropna()
    assert agree["frame"] == complete.max(axis=1).idxmin()
    assert np.isclose(agree["score"], complete.max(axis=1).min())

    corrected = frames[frames["case"] == "corrected"].iloc[0]
    drop = (err["ensemble median"] - err["mvEKS + inflation"])[per_entry["n_doublings"] > 0]
    assert (corrected["frame"], corrected["view"]) == drop.idxmax()
    assert drop.max() > 0  # inflation helped there

    wrong = frames[frames["case"] == "confident_wrong"].iloc[0]
    sd = np.sqrt((wide[("var_x", "ensemble median")] + wide[("var_y", "ensemble median")]) / 2)
    confident = sd <= sd.quantile(0.25)
    assert (wrong["frame"], wrong["view"]) == err["ensemble median"][confident].idxmax()

    strip = frames[(frames["case"] == "strip") & (frames["method"] == "ensemble median")]
    view = strip["view"].iloc[0]
    hidden = per_entry.xs(view, level="view")["visible"].to_numpy() == 0
    start, stop = longest_run(hidden)
    assert strip["score"].iloc[0] == stop - start
    runs = [longest_run(per_entry.xs(v, level="view")["visible"].to_numpy() == 0) for v in views]
    assert stop - start == max(r[1] - r[0] for r in runs if r)
    assert strip["frame"].min() < stop and strip["frame"].max() >= start
    # every example row carries the three methods' values at that entry
    for _, row in frames.iterrows():
        assert np.isclose(row["x"], wide.loc[(row["frame"], row["view"]), ("x", row["method"])])


def test_figures_draw_the_table_values(case, tmp_path):
    from figures import frames as frames_fig
    from figures import inflation

    *_, tables = case
    for name, table in tables.items():
        table.to_csv(tmp_path / f"{name}.csv", index=False)
    traces = tables["panel_traces"]
    fig = inflation.plot(tmp_path)
    drawn = inflation.trace_views(traces, tables["panel_frames"])
    ax = fig.axes[0]
    assert drawn[0] in ax.get_title()
    part = traces[(traces["view"] == drawn[0])]
    for line in ax.get_lines():
        label = line.get_label()
        column = "truth_x" if label == "truth" else "x"
        method = "ensemble median" if label == "truth" else label
        expected = part[part["method"] == method].sort_values("frame")[column].to_numpy()
        np.testing.assert_allclose(line.get_ydata(), expected)
    assert {ln.get_label() for ln in ax.get_lines()} == {"truth", *TRACE_METHODS}
    distances = fig.axes[len(drawn)]
    d2 = part[part["method"] == "mvEKS + inflation"].sort_values("frame")["mahalanobis"].to_numpy()
    np.testing.assert_allclose(distances.get_lines()[0].get_ydata(), d2)
    assert any(np.allclose(ln.get_ydata(), 5.0) for ln in distances.get_lines())  # the threshold

    fig = frames_fig.plot(tmp_path)
    table = tables["panel_frames"]
    for ax, case_name in zip(fig.axes, frames_fig.CASES):
        rows = table[table["case"] == case_name].set_index("method")
        crosses = [ln for ln in ax.get_lines() if ln.get_marker() == "+"]
        assert len(crosses) == len(frames_fig.CROSS_METHODS)
        for line, method in zip(crosses, frames_fig.CROSS_METHODS):
            assert line.get_xdata()[0] == pytest.approx(rows.loc[method, "x"])
            assert line.get_ydata()[0] == pytest.approx(rows.loc[method, "y"])
        assert str(rows["frame"].iloc[0]) in ax.get_title()
        assert f"{rows['score'].iloc[0]:.3g}" in ax.get_title().replace("\n", " ")


def test_real_data_rules_use_the_distance_and_a_named_keypoint(case):
    truth, ens, pp, views, keypoints, _ = case
    tables = panel_tables(
        ens.preds,
        ens.likelihood,
        postprocess=pp,
        dataset="real",
        session="s0",
        view_names=views,
        keypoint_names=keypoints,
        keypoint="kp1",
    )
    traces, frames = tables["panel_traces"], tables["panel_frames"]
    assert set(traces["keypoint"]) == {"kp1"}
    assert traces["truth_x"].isna().all() and traces["visible"].isna().all()
    corrected = frames[frames["case"] == "corrected"].iloc[0]
    assert "Mahalanobis" in corrected["rule"]
    per_entry = traces[traces["method"] == "mvEKS + inflation"]
    inflated = per_entry[per_entry["n_doublings"] > 0]
    assert np.isclose(corrected["score"], inflated["mahalanobis"].max())
    strip = frames[frames["case"] == "strip"]
    if len(strip):
        assert "Mahalanobis distance > 5" in strip["rule"].iloc[0]
    with pytest.raises(ValueError, match="not one of"):
        panel_tables(ens.preds, ens.likelihood, postprocess=pp, dataset="r", session="s", view_names=views,
                     keypoint_names=keypoints, keypoint="nose")  # fmt: skip


def test_tables_are_plain_frames(case):
    *_, tables = case
    assert all(isinstance(t, pd.DataFrame) and len(t) for t in tables.values())


def test_s_traces_are_the_smoother_at_the_chosen_and_the_oversmoothed_s(case, tmp_path):
    from benchmark.ablations.panels import OVERSMOOTH
    from figures import s_traces

    truth, ens, pp, views, keypoints, tables = case
    table = tables["panel_s_traces"]
    k = keypoints.index(table["keypoint"].iloc[0])
    inflated = pp.copy()
    inflated.inflate = True
    chosen = run_postprocessor(inflated, ens.preds, ens.likelihood)
    over = inflated.copy()
    over.smooth_param = [float(v) for v in chosen.s / OVERSMOOTH]
    smoothed = run_postprocessor(over, ens.preds, ens.likelihood)
    T, V = truth.uv.shape[:2]
    for label, result, s_value in (
        ("chosen s", chosen, chosen.s[k]),
        (f"chosen s / {OVERSMOOTH:g}", smoothed, chosen.s[k] / OVERSMOOTH),
    ):
        rows = table[table["method"] == label].sort_values(["frame", "view"])
        np.testing.assert_allclose(rows["x"].to_numpy().reshape(T, V), result.mean[:, :, k, 0])
        assert np.allclose(rows["s"], s_value)
    # oversmoothing moves the trace away from the truth
    err = {m: np.nanmean(np.hypot(g["x"] - g["truth_x"], g["y"] - g["truth_y"])) for m, g in table.groupby("method")}
    assert err[f"chosen s / {OVERSMOOTH:g}"] > err["chosen s"]
    table.to_csv(tmp_path / "panel_s_traces.csv", index=False)
    fig = s_traces.plot(tmp_path)
    assert len(fig.axes) == V
    ax = fig.axes[0]
    part = table[table["view"] == views[0]]
    for line in ax.get_lines():
        label = line.get_label()
        if label == "truth":
            continue
        method = label if label == "ensemble median" else label.split(", ", 1)[1].rsplit(" (s", 1)[0]
        expected = part[part["method"] == method].sort_values("frame")["x"].to_numpy()
        np.testing.assert_allclose(line.get_ydata(), expected)
