"""`bench smooth`: the real mirror-mouse ensemble in, EKS-format CSVs out that the loader reads back;
clear errors for inputs it cannot pair; 3D output with a calibration."""

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from benchmark.commands.smooth import main
from benchmark.core.config import compose
from benchmark.loaders.lp_csv import LabelTable, read_lp_csv, write_lp_csv
from benchmark.loaders.points3d import read_points3d
from benchmark.smooth import EKS_COORDS, SmoothInputError, discover_files
from methods.geometry import write_calibration
from tests.helpers.synthetic_ensembles import make_ensemble, ring_rig, smooth_trajectories

MEMBER = "180607_004.train_frames=75.rng={m}.{v}.csv"


def run(args: list[str]):
    """Compose `conf/smooth.yaml` like the CLI (``postprocess=<name>`` picks the group entry) and run it."""
    main(compose("smooth", [*args, "jax_cache_dir=null"]))


@pytest.fixture(scope="module")
def mirror_out(tmp_path_factory, sample_data):
    out = tmp_path_factory.mktemp("mirror")
    src = sample_data / "ensembles" / "mirror-mouse-separate"
    run([f"input_dir={src}", "views=[top,bot]", "postprocess=eks_linear", "postprocess.inflate=true", f"out_dir={out}"])
    return src, out


def test_mirror_mouse_outputs_read_back_in_eks_format(mirror_out, capsys):
    src, out = mirror_out
    assert sorted(p.name for p in out.iterdir()) == ["bot.csv", "top.csv"]
    for view in ("top", "bot"):
        table = read_lp_csv(out / f"{view}.csv")
        members = [read_lp_csv(src / MEMBER.format(m=m, v=view)) for m in range(5)]
        assert table.keypoints == members[0].keypoints == ["paw1LH", "paw2LF", "paw3RF", "paw4RH"]
        assert table.index == members[0].index and len(table.index) == 501
        assert table.column_order == EKS_COORDS
        median = np.median(np.stack([t.xy for t in members]), axis=0)
        np.testing.assert_allclose(table.extra["x_ens_median"], median[..., 0])
        np.testing.assert_allclose(
            table.extra["y_ens_var"], np.maximum(np.var(np.stack([t.xy for t in members]), 0)[..., 1], 1e-2)
        )
        assert np.all(np.isfinite(table.xy)) and np.all(table.extra["x_posterior_var"] > 0)
        assert np.all(table.extra["x_posterior_var"] >= table.extra["x_ens_var"] * (1 - 1e-9))
        np.testing.assert_allclose(table.likelihood, np.mean(np.stack([t.likelihood for t in members]), 0))
        assert np.nanmean(np.abs(table.xy - median)) < 5.0  # smoothed, not moved elsewhere


def test_summary_names_keypoints_with_s_and_inflation(tmp_path, sample_data, capsys):
    src = sample_data / "ensembles" / "mirror-mouse-separate"
    run([f"input_dir={src}", "views=[top,bot]", "postprocess=ensemble_median", f"out_dir={tmp_path}"])
    text = capsys.readouterr().out
    assert "postprocess=ensemble_median" in text and "paw3RF" in text and "inflated" in text


def test_whole_command_runs_through_the_cli(tmp_path, sample_data):
    src = sample_data / "ensembles" / "mirror-mouse-separate"
    proc = subprocess.run(
        [
            sys.executable,
            "-m",
            "benchmark.commands.cli",
            "smooth",
            f"input_dir={src}",
            "views=[top,bot]",
            f"out_dir={tmp_path}",
            "postprocess.inflate=false",
            "postprocess.smooth_param=20.0",
            "jax_cache_dir=null",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "paw1LH" in proc.stdout
    assert read_lp_csv(tmp_path / "bot.csv").extra["x_posterior_var"].shape == (501, 4)


def write_member_csvs(folder: Path, preds: np.ndarray, views: list[str], keypoints: list[str], stem="model{m}"):
    folder.mkdir(parents=True, exist_ok=True)
    M, T = preds.shape[:2]
    for m in range(M):
        for v, view in enumerate(views):
            table = LabelTable(
                index=[str(t) for t in range(T)],
                keypoints=keypoints,
                xy=preds[m, :, v],
                likelihood=np.full((T, len(keypoints)), 0.9),
            )
            write_lp_csv(folder / f"{stem.format(m=m)}_{view}.csv", table)


@pytest.fixture(scope="module")
def calibrated_folder(tmp_path_factory):
    root = tmp_path_factory.mktemp("calibrated")
    rig = ring_rig(3, distortion=(-0.2, 0.05, 0.0, 0.0, 0.0), seed=4)
    points = smooth_trajectories(np.random.default_rng(4), 80, 2, 0.3)
    uv = np.swapaxes(rig.project(points), 1, 2)
    ens = make_ensemble(uv, np.random.default_rng(4), n_members=3, outlier_rate=0.0)
    write_member_csvs(root / "preds", ens.preds, rig.names, ["nose", "tail"])
    write_calibration(rig, root / "calibration.toml")
    return root, rig, points, uv


@pytest.mark.parametrize("method", ["anipose", "eks_nonlinear"])
def test_calibrated_methods_write_3d(calibrated_folder, tmp_path, method):
    root, rig, points, uv = calibrated_folder
    run(
        [
            f"input_dir={root / 'preds'}",
            f"views=[{','.join(reversed(rig.names))}]",
            f"postprocess={method}",
            f"calibration={root / 'calibration.toml'}",
            f"out_dir={tmp_path}",
        ]
    )
    frames, keypoints, xyz, var = read_points3d(tmp_path / "3d.csv")
    assert (var is not None) == (method == "eks_nonlinear")  # Anipose's fit has no posterior
    assert len(frames) == len(points)
    assert np.nanmean(np.linalg.norm(xyz - points, axis=-1)) < 0.02
    cam2 = read_lp_csv(tmp_path / f"{rig.names[2]}.csv")  # views given in reverse order: names still match
    assert np.nanmean(np.linalg.norm(cam2.xy - uv[:, 2], axis=-1)) < 2.0


def test_unpairable_inputs_give_clear_errors(calibrated_folder, tmp_path):
    root, rig, _, _ = calibrated_folder
    preds_dir = root / "preds"
    views = f"views=[{','.join(rig.names)}]"
    base = [f"input_dir={preds_dir}", views, f"out_dir={tmp_path / 'out'}"]
    with pytest.raises(SmoothInputError, match="calibration=<toml>"):
        run([*base, "postprocess=anipose"])
    with pytest.raises(SmoothInputError, match="match none of the views"):
        run(
            [
                f"input_dir={preds_dir}",
                "views=[top,bot]",
                f"out_dir={tmp_path}",
                "postprocess=eks_nonlinear",
                f"calibration={root / 'calibration.toml'}",
            ]
        )
    from benchmark.commands.cli import main as cli_main

    with pytest.raises(SystemExit, match="unknown postprocess 'kalman'"):
        cli_main(["smooth", *base, "postprocess=kalman"])

    bad = tmp_path / "bad"
    write_member_csvs(bad, np.zeros((1, 5, 2, 1, 2)), ["top", "bot"], ["nose"])
    (bad / "notes.csv").write_text("scorer\n")
    with pytest.raises(SmoothInputError, match="notes.csv"):
        discover_files(bad, ["top", "bot"])
    (bad / "notes.csv").unlink()
    (bad / "model0_top_bot.csv").write_text("x")
    with pytest.raises(SmoothInputError, match="model0_top_bot.csv"):
        discover_files(bad, ["top", "bot"])
    (bad / "model0_top_bot.csv").unlink()
    (bad / "model0_bot.csv").unlink()
    with pytest.raises(SmoothInputError, match="missing views.*bot"):
        discover_files(bad, ["top", "bot"])

    short = tmp_path / "short"
    write_member_csvs(short, np.zeros((2, 5, 2, 1, 2)), ["top", "bot"], ["nose"])
    write_member_csvs(short, np.zeros((1, 4, 2, 1, 2)), ["top", "bot"], ["nose"], stem="model{m}")
    with pytest.raises(SmoothInputError, match="5 frames but model0_top.csv has 4"):
        run([f"input_dir={short}", "views=[top,bot]", f"out_dir={tmp_path}"])
    other_kp = tmp_path / "keypoints"
    write_member_csvs(other_kp, np.zeros((1, 5, 2, 1, 2)), ["top", "bot"], ["nose"])
    write_member_csvs(other_kp, np.zeros((1, 5, 2, 1, 2)), ["top", "bot"], ["paw"], stem="second{m}")
    with pytest.raises(SmoothInputError, match="keypoints"):
        run([f"input_dir={other_kp}", "views=[top,bot]", f"out_dir={tmp_path}"])


def test_view_tokens_are_matched_whole(tmp_path):
    names = ["a.top-left.csv", "a.top.csv", "b_top-left.csv", "b_top.csv"]
    for n in names:
        (tmp_path / n).write_text("")
    members = discover_files(tmp_path, ["top", "top-left"])
    assert members == {
        "a.{view}": {"top": tmp_path / "a.top.csv", "top-left": tmp_path / "a.top-left.csv"},
        "b_{view}": {"top": tmp_path / "b_top.csv", "top-left": tmp_path / "b_top-left.csv"},
    }
    (tmp_path / "c.stop.csv").write_text("")  # 'top' inside 'stop' is not a token
    with pytest.raises(SmoothInputError, match="c.stop.csv"):
        discover_files(tmp_path, ["top", "top-left"])


def test_perf_prints_its_table(tmp_path, capsys):
    import benchmark.commands.perf as perf
    from benchmark.perf.suite import PerfSettingError

    cfg = compose("perf", ["benchmarks=[pairwise_triangulation]", "repeats=1", f"results_dir={tmp_path}"])
    perf.main(cfg)
    text = capsys.readouterr().out
    assert "pairwise triangulation" in text and "compile s" in text and "target s" in text
    assert (tmp_path / "perf" / "perf.csv").read_text().startswith("work,size,compile_s,run_s,target_s")
    assert "reference: cv2.triangulatePoints" in text and "OpenCV on the same points" in text
    with pytest.raises(PerfSettingError, match=r"benchmarks: unknown \['nope'\]"):
        perf.main(compose("perf", ["benchmarks=[nope]"]))


def test_heldout_labels_scale_the_posterior_variance(calibrated_folder, tmp_path, capsys):
    """Two members at median ± 0.5 px whose median errs by N(0, 2²) per coordinate on the held-out frames:
    the ensemble's intervals are 4x too narrow, so every written posterior variance is multiplied by 16."""
    root, rig, _, _ = calibrated_folder
    rng = np.random.default_rng(7)
    truth = rng.uniform(0, 500, size=(3000, len(rig.names), 2, 2))
    median = truth + rng.normal(0, 2.0, size=truth.shape)
    sign = rng.choice([-1.0, 1.0], size=truth.shape)
    write_member_csvs(
        tmp_path / "heldout", np.stack([median + 0.5 * sign, median - 0.5 * sign]), rig.names, ["nose", "tail"]
    )
    labels = tmp_path / "labels"
    labels.mkdir()
    for v, view in enumerate(rig.names):
        table = LabelTable(index=[str(t) for t in range(len(truth))], keypoints=["tail", "nose"], xy=truth[:, v, ::-1])
        write_lp_csv(labels / f"CollectedData_{view}.csv", table)
    common = [f"input_dir={root / 'preds'}", f"views=[{','.join(rig.names)}]", "postprocess=ensemble_median"]
    run([*common, f"out_dir={tmp_path / 'plain'}"])
    run([*common, f"out_dir={tmp_path / 'scaled'}", f"heldout_dir={tmp_path / 'heldout'}", f"heldout_labels={labels}"])
    out = capsys.readouterr().out
    factor = float(out.split("posterior variances x ")[1].split(":")[0])
    assert factor == pytest.approx(16.0, rel=0.05)
    for view in rig.names:
        plain, scaled = (read_lp_csv(tmp_path / d / f"{view}.csv") for d in ("plain", "scaled"))
        np.testing.assert_allclose(scaled.xy, plain.xy)
        for c in ("x_posterior_var", "y_posterior_var"):  # the factor as printed has 4 digits
            np.testing.assert_allclose(scaled.extra[c], plain.extra[c] * factor, rtol=2e-3)
    with pytest.raises(SmoothInputError, match="go together"):
        run([*common, f"out_dir={tmp_path / 'x'}", f"heldout_dir={tmp_path / 'heldout'}"])
    (labels / f"CollectedData_{rig.names[1]}.csv").unlink()
    with pytest.raises(SmoothInputError, match=f"CollectedData_{rig.names[1]}.csv: no such label file"):
        run([*common, f"out_dir={tmp_path / 'x'}", f"heldout_dir={tmp_path / 'heldout'}", f"heldout_labels={labels}"])
    assert not (tmp_path / "x").exists()


def test_opencv_reference_triangulation_agrees_with_the_suite():
    """The perf reference (OpenCV's DLT per pair + median) and the suite's agree on a known rig's points."""
    from benchmark.perf.suite import opencv_pairwise
    from methods.geometry import RigArrays, triangulate_pairwise
    from tests.helpers.rigs import MILD, points_in_view, ring_rig

    rig = ring_rig(4, MILD)
    points = points_in_view(200)
    uv = rig.project(points) + np.random.default_rng(0).normal(0, 0.5, (200, 4, 2))
    cams = RigArrays.from_rig(rig)
    reference = opencv_pairwise(uv, cams)
    np.testing.assert_allclose(reference, triangulate_pairwise(uv, cams), atol=1e-8)
    assert np.abs(opencv_pairwise(rig.project(points), cams) - points).max() < 1e-9


def test_compilation_cache_folder_follows_each_call(tmp_path):
    """`bench run` and `bench smooth` name the cache folder per call: in one process (a test session, a
    notebook), a later folder or `null` applies even after JAX has opened an earlier one."""
    import jax
    import jax.numpy as jnp

    from benchmark.smooth import enable_compilation_cache

    saved = {
        k: getattr(jax.config, k) for k in ("jax_compilation_cache_dir", "jax_persistent_cache_min_compile_time_secs")
    }

    def compile_new(n: int) -> None:  # a shape not compiled before in this process
        jax.jit(lambda x: jnp.sin(x) * 2.0 + x.sum())(jnp.ones(n + 7919)).block_until_ready()

    try:
        for n, folder in enumerate(("a", "b")):
            enable_compilation_cache(str(tmp_path / folder))
            jax.config.update("jax_persistent_cache_min_compile_time_secs", 0.0)  # keep even a tiny program
            compile_new(n)
            assert jax.config.jax_compilation_cache_dir == str(tmp_path / folder)
            assert any((tmp_path / folder).iterdir()), folder
        written = sorted((tmp_path / "b").iterdir())
        enable_compilation_cache(None)
        compile_new(2)
        assert jax.config.jax_compilation_cache_dir is None and sorted((tmp_path / "b").iterdir()) == written
    finally:
        for key, value in saved.items():
            jax.config.update(key, value)
        enable_compilation_cache(saved["jax_compilation_cache_dir"])
