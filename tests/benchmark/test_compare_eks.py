"""`bench compare-eks` without the EKS package: one line says the package is missing, and this suite's
side is still run as whole commands and scored against the truth written with the case."""

import numpy as np
import pandas as pd
from omegaconf import OmegaConf

import benchmark.compare_eks as compare
from benchmark.synthetic.ensembles import network_like_case


def test_compare_scores_the_suite_when_the_package_is_missing(tmp_path, monkeypatch, capsys):
    monkeypatch.setattr(compare, "PEER_SCRIPT", tmp_path / "missing-peer-eks.sh")
    inputs, views, _, truth_dir = compare.write_case("heldout-mix", tmp_path / "case", n_frames=120)
    cfg = OmegaConf.create({"out_dir": str(tmp_path / "out"), "input_dir": str(inputs), "views": views})
    cfg.truth, cfg.calibration, cfg.case = str(truth_dir), None, None  # linear only: two bench smooth runs
    compare.main(cfg)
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
