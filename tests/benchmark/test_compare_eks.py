"""`bench compare-eks` without the EKS package: one line says the package is missing, and this suite's
side is still run as whole commands and scored against the truth written with the case."""

import numpy as np
import pandas as pd
import pytest
from omegaconf import OmegaConf

import benchmark.commands.compare_eks as compare_command
import benchmark.compare_eks as compare
from benchmark.synthetic.ensembles import network_like_case


def test_compare_scores_the_suite_when_the_package_is_missing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(compare, "PEER_SCRIPT", tmp_path / "missing-peer-eks.sh")
    inputs, views, _, truth_dir = compare.write_case("heldout-mix", tmp_path / "case", n_frames=120)
    cfg = OmegaConf.create({"out_dir": str(tmp_path / "out"), "input_dir": str(inputs), "views": views})
    cfg.truth, cfg.calibration, cfg.case = str(truth_dir), None, None  # linear only: two bench smooth runs
    compare_command.main(cfg)
    out = capsys.readouterr().out
    assert out.count("the EKS package could not be set up") == 1
    table = pd.read_csv(tmp_path / "out" / "compare_eks.csv")
    assert list(table["rule"]) == ["cv_min", "paper"] and set(table["implementation"]) == {"suite"}
    truth, ens = network_like_case("heldout-mix", n_frames=120)
    median_error = np.nanmean(np.linalg.norm(np.median(ens.preds, axis=0) - truth.uv, axis=-1))
    assert np.all(table["error"] < median_error)
    assert np.all(table["error_occluded"] > table["error_visible"])
    assert np.all((table["coverage_50"] < table["coverage_90"]) & (table["coverage_90"] < table["coverage_95"]))
    assert np.all(table["time_s"] > 0) and np.all(table["time_cold_s"] > 0)
    assert table["speedup"].isna().all()  # no package run to divide by
    for name in ("compare_eks.md", "compare_eks.png"):
        assert (tmp_path / "out" / name).stat().st_size > 100


def test_extreme_case_is_a_telephoto_rig_the_nonlinear_smoother_handles():
    """`case=extreme` (issue 13's speed case): 3 cameras at f = 1e5 px, 12 keypoints, 3 members; its motion
    spans thousands of pixels and the nonlinear mvEKS stays finite, in float64, and beats the median."""
    import methods.postprocess as pp

    truth, ens = network_like_case("extreme", n_frames=150)
    assert truth.uv.shape == (150, 3, 12, 2) and ens.preds.shape == (3, 150, 3, 12, 2)
    focal = [cam.matrix[0, 0] for cam in truth.rig.cameras]
    assert min(focal) > 9e4 and np.ptp(truth.uv, axis=(0, 2)).min() > 1000
    res = pp.eks_nonlinear(ens.preds, ens.likelihood, truth.rig, inflate=True)
    assert res.mean.dtype == np.float64 and np.all(np.isfinite(res.mean)) and np.all(np.isfinite(res.var))
    median_error = np.nanmean(np.linalg.norm(np.median(ens.preds, axis=0) - truth.uv, axis=-1))
    assert np.nanmean(np.linalg.norm(res.mean - truth.uv, axis=-1)) < 0.8 * median_error


@pytest.mark.slow  # four whole `bench smooth` commands, two of them nonlinear on a cold cache (~40 s)
def test_perf_package_rows_time_both_commands_and_say_when_the_package_is_missing(tmp_path, monkeypatch):
    """`bench perf`'s package_speedup: one row per smoother (mirror-mouse linear, the extreme case nonlinear)
    with this suite's warm time, its cold time in the note, the 10 s target on the nonlinear command, and
    one clause saying the package could not run."""
    import benchmark.perf.suite as perf
    from benchmark.core.config import compose

    monkeypatch.setattr(compare, "PEER_SCRIPT", tmp_path / "missing-peer-eks.sh")
    rows = perf.package_speedup(perf.PerfOptions.from_config(compose("perf", ["extreme_frames=60"])))
    assert [r["work"].split()[2] for r in rows] == ["eks_linear", "eks_nonlinear"]
    assert all(r["run_s"] > 0 and "EKS package not available" in r["note"] for r in rows)
    assert rows[0]["target_s"] is None and rows[1]["target_s"] == 10.0
    assert "60f x 3v x 12kp" in rows[1]["size"]
    cold = [float(r["note"].split()[1]) for r in rows]
    assert all(c > 0 for c in cold)


def test_package_runs_without_building_never_start_the_peer_script(tmp_path, monkeypatch, capsys):
    """`bench perf`'s rows use the package only where its venv is built already: nothing is downloaded."""
    marker = tmp_path / "ran"
    script = tmp_path / "peer.sh"
    script.write_text(f"touch {marker}\nexit 1\n")
    monkeypatch.setattr(compare, "PEER_SCRIPT", script)
    monkeypatch.setenv("PEER_EKS_VENV", str(tmp_path / "no-venv"))
    assert compare.peer_venv() == tmp_path / "no-venv"
    assert list(compare._peer_runs(tmp_path, ["a", "b"], None, tmp_path / "out", build=False)) == []
    assert not marker.exists() and "venv is not built" in capsys.readouterr().out
    assert list(compare._peer_runs(tmp_path, ["a", "b"], None, tmp_path / "out", build=True)) == []
    assert marker.exists()  # building allowed: the script is started (and here fails, reported in one line)
