"""`bench run ablation=<name> profile=smoke` for every registered ablation: runs, logs to a temporary
MLflow store, writes tables and renders its figure; a rerun reuses every finished run; an interrupted
run is never counted as finished; `bench figures` re-renders from the tables alone."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from benchmark.core.config import compose, registered
from benchmark.core.tracking import LONG_COLUMNS
from tests.helpers.bench_process import bench_process

ABLATIONS = registered("ablation")
# The smoke datasets hold 24 labeled frames: data_scaling's 100/200/400 would all clip to the same count.
# The smoke videos are predicted for 6 frames: distillation picks 3 per video (and 2 for its curve).
# The default run covers one ablation of each kind (networks: mvt; eks; distillation; smoothing); the other
# networks-kind ablations run the same code path with other method lists and are marked slow (-m slow).
DEFAULT_RUN = {"mvt", "eks", "distillation", "smoothing"}
CASES = [name if name in DEFAULT_RUN else pytest.param(name, marks=pytest.mark.slow) for name in ABLATIONS]
EXTRA = {"data_scaling": ("n_train=[4,8]",), "distillation": ("ablation.n_per_video=3", "ablation.curve=[2]")}
AUG3D_ARMS = len(compose("run", ["ablation=aug3d"]).ablation.methods)  # the cheap ablation the tests below rerun


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory) -> Path:
    return tmp_path_factory.mktemp("bench-results")


def _run(name: str, results_dir: Path, *extra: str) -> dict:
    from benchmark.commands.run import main

    overrides = [f"ablation={name}", "profile=smoke", f"results_dir={results_dir}", *extra]
    return main(compose("run", overrides), overrides)


def _finished(results_dir: Path, experiment: str) -> int:
    from benchmark.core.tracking import Tracker

    return len(Tracker(results_dir).finished_runs(experiment))


def test_every_paper_figure_has_an_ablation():
    expected = {
        "mvt",
        "masking",
        "backbones",
        "loss3d_weight",
        "aug3d",
        "data_scaling",
        "eks",
        "latent_dim",
        "smoothing",
        "distillation",
    }
    assert expected <= set(ABLATIONS)


@pytest.mark.parametrize("name", CASES)
def test_ablation_runs_renders_and_reuses(name, results_dir):
    # `bench run` keeps the smoothers' compiled programs (the others share the default cache folder)
    cache = results_dir / "jax-cache"
    extra = (*EXTRA.get(name, ()), *([f"jax_cache_dir={cache}"] if name == "eks" else []))
    first = _run(name, results_dir, *extra)
    assert first["trained"] + first["reused"] > 0  # runs shared with an earlier ablation are reused
    for figure in (results_dir / "figures" / f"{name}.png", results_dir / "figures" / f"{name}.pdf"):
        assert figure.exists() and figure.stat().st_size > 1000
    tables = sorted((results_dir / "tables" / name).glob("*.csv"))
    assert tables and all(len(pd.read_csv(t)) > 0 for t in tables)
    count = _finished(results_dir, name)
    metrics = pd.read_csv(results_dir / "tables" / name / "metrics.csv")
    if name == "eks":
        assert any(cache.iterdir())
    second = _run(name, results_dir, *extra)
    assert second["trained"] == 0 and second["reused"] == first["trained"] + first["reused"]
    assert _finished(results_dir, name) == count
    again = pd.read_csv(results_dir / "tables" / name / "metrics.csv")
    assert len(again) == len(metrics)
    if compose("run", [f"ablation={name}"]).ablation.kind == "networks":  # every network result: the floor
        for metric in ("mean_pose_error", "pose_ratio", "pose_slope"):
            assert metric in set(metrics["metric"]), metric
        ratio = metrics[(metrics["metric"] == "pose_ratio") & (metrics["view"] == "all")]
        error = metrics[
            (metrics["metric"] == "pixel_error") & (metrics["view"] == "all") & (metrics["keypoint"] == "all")
        ]
        floor = metrics[
            (metrics["metric"] == "mean_pose_error") & (metrics["view"] == "all") & (metrics["keypoint"] == "all")
        ]
        np.testing.assert_allclose(ratio["value"].to_numpy(), error["value"].to_numpy() / floor["value"].to_numpy())
        assert "mean pose" in set(pd.read_csv(results_dir / "tables" / name / "curves.csv")["method"])
        assert "mean pose" in (results_dir / "figures" / f"{name}_summary.md").read_text()
        if name == "mvt":  # the paper's claims: paired differences by seed of the overall test errors
            claims = pd.read_csv(results_dir / "tables" / name / "claims.csv")
            assert list(zip(claims["method"], claims["baseline"])) == [
                ("mvt", "svt"), ("mvt_patchmask", "mvt"), ("mvt_3d", "mvt"), ("mvt_pp", "mvt"), ("mvt_pp", "svt")
            ]  # fmt: skip
            by = error.groupby(["method", "seed"])["value"].mean()
            for row in claims.itertuples():
                diff = (by[row.method] - by[row.baseline]).dropna()
                assert row.seeds == len(diff) and row.mean_diff == pytest.approx(diff.mean())
            assert "method − baseline" in (results_dir / "figures" / f"{name}_summary.md").read_text()
    if name == "distillation":  # Fig. 4b's claims by seed; EKS (one ensemble output) against every member
        claims = pd.read_csv(results_dir / "tables" / name / "claims.csv").set_index(["method", "baseline", "metric"])
        video = (
            metrics[
                (metrics["metric"] == "video_pixel_error") & (metrics["view"] == "all") & (metrics["keypoint"] == "all")
            ]
            .groupby(["method", "seed"])["value"]
            .mean()
        )
        eks = claims.loc[("EKS", "ensemble member", "video_pixel_error")]
        members = video["ensemble member"]
        assert eks.seeds == len(members) == 3 and eks.mean_diff == pytest.approx(video["EKS"].iloc[0] - members.mean())
        assert ("distilled", "ensemble member", "pixel_error") in claims.index
        assert "| distilled − ensemble member | video |" in (results_dir / "figures" / f"{name}_summary.md").read_text()
    if name == "eks":  # every post-processor's intervals, as given and calibrated on held-out labelled frames
        for metric in ("coverage_90", "calibrated_coverage_90"):
            values = metrics[metrics["metric"] == metric].set_index("method")["value"]
            assert {"ensemble median", "linear EKS + inflation"} <= set(values.index) and values.between(0, 1).all(), (
                metric
            )
    if name == "smoothing":
        picks = pd.read_csv(results_dir / "tables" / name / "s_rules.csv")
        trained = picks[picks["source"].str.startswith("trained")]
        assert len(trained) and trained["coverage_90_calibrated"].between(0, 1).all()
    assert not again.duplicated(LONG_COLUMNS[:-1]).any()  # one value per (method, ..., keypoint, metric)


def test_cropped_dataset_floor_is_the_mean_pose_in_each_frames_box(results_dir):
    """synth-chickadee (labeled crops, full-frame videos through the detector's boxes): the mean-pose floor is
    the training mean as a fraction of the box, in each frame's box, on labeled frames and videos alike. A
    4-step smoke network scores about that floor (a full-frame mean would put every network at ~0.1x)."""
    from benchmark.loaders.splits import split_datasets
    from benchmark.network_run.shared import labels_in_original, load_or_make_dataset, mean_pose_of, split_for_run

    _run("mvt", results_dir, "dataset=synth-chickadee", "ablation.methods=[svt]")
    table = pd.read_csv(results_dir / "tables" / "mvt" / "metrics.csv")
    rows = table[(table["dataset"] == "synth-chickadee") & (table["view"] == "all") & (table["keypoint"] == "all")]
    value = rows.set_index("metric")["value"]
    cfg = compose("train", ["profile=smoke", "dataset=synth-chickadee", "method=svt", f"results_dir={results_dir}"])
    ds = load_or_make_dataset(cfg.dataset)
    train, _, test = split_datasets(ds, split_for_run(ds, cfg, 0, cfg.n_train))
    truth = labels_in_original(test)
    in_box = np.nanmean(np.linalg.norm(mean_pose_of(train).predict(test) - truth, axis=-1))
    full_frame = np.nanmean(np.linalg.norm(np.nanmean(labels_in_original(train), axis=0) - truth, axis=-1))
    assert value["mean_pose_error"] == pytest.approx(in_box) and in_box < 0.5 * full_frame
    assert 0.5 < value["pose_ratio"] < 2.0 and 0.5 < value["video_pose_ratio"] < 2.0


def test_uncalibrated_dataset_leaves_out_3d_methods(results_dir, capsys):
    result = _run("mvt", results_dir, "dataset=synth-mouse")
    assert set(result["skipped"]) == {"mvt_3d", "mvt_pp"}
    assert "needs calibration" in capsys.readouterr().out
    table = pd.read_csv(results_dir / "tables" / "mvt" / "metrics.csv")
    assert {"svt", "mvt", "mvt_patchmask"} <= set(table["method"])
    pca = table[table["metric"] == "reprojection_error"]["value"]  # uncalibrated: through the 3D PCA
    assert len(pca) and (pca.dropna() >= 0).all() and pca.notna().any()


def test_interrupted_run_is_redone_not_counted(tmp_path, monkeypatch):
    import benchmark.network_run.train as train

    real = train.train_one
    calls = {"n": 0}

    def flaky(cfg, seed):
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt  # Ctrl-C in the middle of the second training
        return real(cfg, seed)

    monkeypatch.setattr(train, "train_one", flaky)
    with pytest.raises(KeyboardInterrupt):
        _run("aug3d", tmp_path)
    assert _finished(tmp_path, "aug3d") == 1
    monkeypatch.setattr(train, "train_one", real)
    result = _run("aug3d", tmp_path)
    assert (result["trained"], result["reused"]) == (AUG3D_ARMS - 1, 1)
    assert _finished(tmp_path, "aug3d") == AUG3D_ARMS
    table = pd.read_csv(tmp_path / "tables" / "aug3d" / "metrics.csv")
    assert not table.duplicated(["method", "seed", "view", "keypoint", "metric"]).any()
    triangulated = table[table["metric"] == "reprojection_error"]["value"]  # calibrated: triangulate, reproject
    assert len(triangulated) and triangulated.notna().any() and (triangulated.dropna() >= 0).all()


def test_changed_settings_replace_rows_instead_of_adding_seeds(results_dir):
    _run("aug3d", results_dir)
    _run("aug3d", results_dir, "train.lr=0.002")  # a different config: new runs, the table shows only those
    table = pd.read_csv(results_dir / "tables" / "aug3d" / "metrics.csv")
    overall = table[(table["view"] == "all") & (table["keypoint"] == "all") & (table["metric"] == "pixel_error")]
    assert len(overall) == AUG3D_ARMS and overall["config_hash"].nunique() == AUG3D_ARMS


def test_bench_figures_rerenders_from_tables_only(results_dir):
    if not (results_dir / "tables").is_dir():  # run alone: make one ablation's tables first
        _run("latent_dim", results_dir, "dataset=synth-mouse")
    for png in (results_dir / "figures").glob("*.png"):
        png.unlink()
    out = bench_process(["figures", f"results_dir={results_dir}"], timeout=300)
    assert out.returncode == 0, out.stderr
    rendered = {p.stem for p in (results_dir / "figures").glob("*.png")}
    ablations = {p.name for p in (results_dir / "tables").iterdir() if p.is_dir()}
    assert ablations <= rendered  # each ablation's figure, plus its qualitative panels (<ablation>_<panel>)
    assert all(any(stem.startswith(f"{a}_") for a in ablations) for stem in rendered - ablations), rendered
    panels = {  # the qualitative panels (issue: Fig. 2a-b, 3b, 3c-e and the appendix's) each ablation draws
        "mvt": {"mvt_views"},
        "eks": {"eks_inflation", "eks_s_traces", "eks_frames"},
        "smoothing": {"smoothing_inflation", "smoothing_s_traces"},
        "aug3d": {"aug3d_examples"},
    }
    for name in ablations & set(panels):
        assert panels[name] <= rendered, (name, sorted(rendered))


def test_distillation_pseudo_labels_are_a_lightning_pose_dataset(results_dir):
    """The smoke distillation's pseudo-label sets: LP folders the loader reads, holding the selected frames."""
    import json

    from benchmark.loaders import load_dataset
    from benchmark.loaders.pseudo_labels import load_pseudo_labeled

    if not (results_dir / "tables" / "distillation").is_dir():
        _run("distillation", results_dir, *EXTRA["distillation"])
    selection = pd.read_csv(results_dir / "tables" / "distillation" / "selection.csv")
    source = load_dataset(compose("run", ["profile=smoke", f"results_dir={results_dir}"]).dataset)
    folders = sorted(p.parent for p in (results_dir / "distill" / "synth-fly").glob("*/pseudo_labels.json"))
    assert len(folders) == 4  # distilled N_v=2 and 3, random selection, median pseudo-labels
    for folder in folders:
        record = json.loads((folder / "pseudo_labels.json").read_text())
        back = load_pseudo_labeled(folder, source)
        frames = record["sessions"]["video0"]
        assert back.frame_ids == [f"labeled-data/video0/img{f:06d}.png" for f in frames]
        assert np.isfinite(back.labels).any() and back.calibrated
        variant = record["variant"]
        picked = selection[
            (selection["selector"] == variant["selector"]) & (selection["n_per_video"] == variant["n_per_video"])
        ]
        assert sorted(picked["frame"]) == frames
    # each picked frame's pseudo-label error is that frame's EKS error (the same video frame's truth)
    frames_table = pd.read_csv(results_dir / "tables" / "distillation" / "frames.csv")
    eks = selection[selection["selector"] == "EKS k-means"].merge(frames_table, on=["dataset", "session", "frame"])
    assert len(eks) and np.allclose(eks["true_error"], eks["error_eks"], rtol=1e-9)


def test_distilled_seeds_set_the_distilled_models_seeds_only(results_dir):
    """``ablation.distilled_seeds`` sets the seeds of the distilled model (and of the retrained baselines, at
    its first seed, for paired differences); the ensemble members stay those of the run's seeds, reused."""
    if not (results_dir / "tables" / "distillation").is_dir():
        _run("distillation", results_dir, *EXTRA["distillation"])
    before = pd.read_csv(results_dir / "tables" / "distillation" / "metrics.csv")
    lean = ("ablation.curve=[]", "ablation.baselines.median=false", "ablation.baselines.resnet50=false")
    out = _run("distillation", results_dir, "ablation.n_per_video=3", *lean, "ablation.distilled_seeds=[7]")
    metrics = pd.read_csv(results_dir / "tables" / "distillation" / "metrics.csv")
    retrained = metrics[~metrics["method"].str.contains("member") & (metrics["seed"].astype(str) != "")]
    networks = retrained.dropna(subset=["seed"])
    trained = networks[networks["seed"].astype(float) == 7]
    assert out["trained"] == trained[["method", "seed"]].drop_duplicates().shape[0] > 0
    assert set(metrics.loc[metrics["method"] == "distilled", "seed"].astype(float)) == {7.0}
    members = sorted(metrics.loc[metrics["method"].str.contains("member"), "seed"].astype(float).unique())
    assert members == sorted(before.loc[before["method"].str.contains("member"), "seed"].astype(float).unique())
    assert out["reused"] >= len(members) > 0
