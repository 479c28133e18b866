"""Fig. 2a-b's tables (`benchmark.ablations.view_traces`) on a known rig: the keypoint and frame rules, the
reprojection error per frame against `reprojection_error`, and the figure's lines equal to the tables."""

from __future__ import annotations

import matplotlib

matplotlib.use("Agg")

from types import SimpleNamespace

import numpy as np
import pytest

from benchmark.ablations.view_traces import pick_runs, view_trace_tables
from benchmark.network_run.scoring import reprojection_error
from tests.helpers.netdata import poses, ring_rig


@pytest.fixture(scope="module")
def made():
    rig = ring_rig(3, (64, 48), seed=0)
    T, K = 40, 4
    points = poses(T, K, seed=1)
    truth = np.stack([np.swapaxes(rig.project(p), 0, 1) for p in points])  # (T, V, K, 2)
    rng = np.random.default_rng(0)
    multi = truth + rng.normal(0, 0.3, truth.shape)
    single = truth + rng.normal(0, 0.3, truth.shape)
    single[:, 1, 2] += 6.0  # SVT is worst on kp2 (one view off: inconsistent in 3D)
    single[17, 0] += 9.0  # and worst of all at frame 17
    ds = SimpleNamespace(name="toy", view_names=rig.names, keypoint_names=[f"kp{k}" for k in range(K)],
                         videos={}, calibrated=True, rig=rig, meta={})  # fmt: skip
    tables = view_trace_tables(ds, {"svt": single, "mvt_pp": multi}, "s0", truth, np.ones(truth.shape[:3], bool))
    return ds, truth, single, multi, tables


def test_rules_and_values(made):
    ds, truth, single, multi, tables = made
    traces, reproj, frames = tables["view_traces"], tables["view_reprojection"], tables["view_frames"]
    assert set(traces["keypoint"]) == {"kp2"}
    svt = traces[traces["method"] == "svt"].sort_values(["frame", "view"])
    np.testing.assert_allclose(svt["x"].to_numpy().reshape(40, 3), single[:, :, 2, 0])
    np.testing.assert_allclose(svt["truth_y"].to_numpy().reshape(40, 3), truth[:, :, 2, 1])
    for method, xy in (("svt", single), ("mvt_pp", multi)):
        expected = np.nanmean(reprojection_error(ds, xy), axis=(1, 2))
        got = reproj[reproj["method"] == method].sort_values("frame")["reprojection_error"].to_numpy()
        np.testing.assert_allclose(got, expected)
    assert (reproj[reproj["method"] == "svt"]["reprojection_error"].mean()
            > 2 * reproj[reproj["method"] == "mvt_pp"]["reprojection_error"].mean())  # fmt: skip
    assert set(frames["frame"]) == {17}
    assert len(frames) == 2 * 3 * 4


def test_the_figure_draws_the_tables(made, tmp_path):
    from figures import view_traces

    *_, tables = made
    for name, table in tables.items():
        table.to_csv(tmp_path / f"{name}.csv", index=False)
    fig = view_traces.plot(tmp_path)
    traces, reproj, frames = tables["view_traces"], tables["view_reprojection"], tables["view_frames"]
    top = fig.axes[0]  # the first view at the chosen frame: one cross set per model
    for line in top.get_lines():
        rows = frames[(frames["view"] == "cam0") & (frames["method"] == line.get_label())]
        np.testing.assert_allclose(line.get_xdata(), rows["x"])
    trace_ax = fig.axes[3]
    for line in trace_ax.get_lines():
        column = "truth_x" if line.get_label() == "truth" else "x"
        method = "svt" if line.get_label() == "truth" else line.get_label()
        rows = traces[(traces["view"] == "cam0") & (traces["method"] == method)].sort_values("frame")
        np.testing.assert_allclose(line.get_ydata(), rows[column])
    bottom = fig.axes[-1]
    for line in bottom.get_lines():
        rows = reproj[reproj["method"] == line.get_label()].sort_values("frame")
        np.testing.assert_allclose(line.get_ydata(), rows["reprojection_error"])


def test_pick_runs_takes_the_lowest_seed_and_prefers_mvt_pp():
    def run(method, seed, n=200):
        return SimpleNamespace(data=SimpleNamespace(params={"method": method, "seed": str(seed), "n_train": str(n)}))

    runs = [run("svt", 1), run("svt", 0), run("mvt", 0), run("mvt_pp", 2), run("mvt_pp", 1)]
    chosen = pick_runs(runs)
    assert chosen["svt"].data.params["seed"] == "0" and chosen["mvt_pp"].data.params["seed"] == "1"
    assert set(pick_runs([run("svt", 0), run("mvt", 3)])) == {"svt", "mvt"}
    assert pick_runs([run("mvt", 0)]) == {}
