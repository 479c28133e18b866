"""`bench`: a mistake in what the user gave prints one line naming the file or key and the reason and
exits with status 2, through every verb (`bench run` goes through a Hydra app); `--debug` or
``HYDRA_FULL_ERROR=1`` shows the traceback instead; a bug keeps its traceback."""

from __future__ import annotations

import dataclasses
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import benchmark.commands.smooth as smooth_command
from benchmark.commands.cli import main
from benchmark.loaders.lp_csv import LabelTable, read_lp_csv, write_lp_csv
from benchmark.smooth import SmoothInputError
from tests.helpers.bench_process import bench_process


@pytest.fixture(scope="module")
def ensemble(tmp_path_factory):
    folder = tmp_path_factory.mktemp("ensemble")
    rng = np.random.default_rng(0)
    for m in range(2):
        for view in ("top", "bot"):
            table = LabelTable([str(t) for t in range(10)], ["nose", "paw"], 50 + rng.normal(size=(10, 2, 2)))
            write_lp_csv(folder / f"model{m}_{view}.csv", table)
    return folder


def one_line_error(argv: list[str], capsys) -> str:
    """Run `bench` in-process; assert exit status 2 and exactly one line on stderr; return it."""
    with pytest.raises(SystemExit) as exit_info:
        main(argv)
    assert exit_info.value.code == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    assert err.startswith(f"bench {argv[0]}: ")
    return err.removeprefix(f"bench {argv[0]}: ").rstrip("\n")


@pytest.mark.parametrize(
    "args, message",
    [
        (["postprocess.smooth_param=abc"], "postprocess.smooth_param=abc: must be null (choose s by Adam), a positive"),
        (["postprocess.smooth_param=-1"], "postprocess.smooth_param=-1: s must be positive and finite"),
        (["postprocess.smooth_param=0"], "postprocess.smooth_param=0: s must be positive and finite"),
        (["postprocess.n_latent=0"], "postprocess.n_latent=0: the latent dimension d must be an integer >= 1"),
        (["postprocess.n_latent=4"], "postprocess.n_latent=4: must satisfy 1 <= n_latent < 2V = 4 (2 views)"),
        (
            ["postprocess.smooth_parm=1"],
            "unknown key 'postprocess.smooth_parm'; did you mean 'postprocess.smooth_param'?",
        ),
        (["outdir=x"], "unknown key 'outdir'; did you mean 'out_dir'?"),
        (["postprocess=kalman"], "unknown postprocess 'kalman'; did you mean"),
        (["postprocess=eks_nonlinear"], "postprocess 'eks_nonlinear' needs calibration=<toml>"),
        (["postprocess.smooth_param=[1"], "postprocess.smooth_param=[1: no viable alternative at input '[1'"),
        (
            ["postprocess=anipose", "postprocess.constraints=[[0,5]]"],
            "postprocess.constraints=[[0, 5]]: [0, 5] is not a pair of distinct keypoints of 2",
        ),
        (
            ["postprocess=anipose", "postprocess.reproj_loss=cauchy"],
            "postprocess.reproj_loss=cauchy: must be one of soft_l1, huber, linear",
        ),
    ],
)
def test_smooth_user_errors_are_one_line(ensemble, tmp_path, capsys, args, message):
    base = ["smooth", f"input_dir={ensemble}", "views=[top,bot]", f"out_dir={tmp_path / 'out'}", "jax_cache_dir=null"]
    line = one_line_error([*base, *args], capsys)
    assert line.startswith(message), line
    assert not (tmp_path / "out").exists()


def test_smooth_file_errors_name_the_file(ensemble, tmp_path, capsys):
    base = ["smooth", "views=[top,bot]", f"out_dir={tmp_path / 'out'}", "jax_cache_dir=null"]
    bad = tmp_path / "bad"
    bad.mkdir()
    for view in ("top", "bot"):
        (bad / f"m_{view}.csv").write_bytes("scorer,a,a\nbodyparts,n\xe9,n\xe9\ncoords,x,y\n0,1,2\n".encode("latin-1"))
    line = one_line_error([*base, f"input_dir={bad}"], capsys)
    assert line.startswith(f"{bad / 'm_'}") and ": not UTF-8 text (byte 0xe9 at offset 22); save it as UTF-8" in line
    line = one_line_error([*base, f"input_dir={ensemble}", "postprocess=anipose", f"calibration={tmp_path}"], capsys)
    assert line == f"{tmp_path}: is a folder; calibration= takes the Anipose calibration TOML file"
    line = one_line_error([*base, "input_dir=/nonexistent/dir"], capsys)
    assert line == "/nonexistent/dir: input_dir is not a directory"
    line = one_line_error(["smooth", "views=[top,bot]", "out_dir=x", "jax_cache_dir=null"], capsys)
    assert line == "input_dir=... is required (see `bench --help`)"


@pytest.mark.parametrize(
    "args, message",
    [
        (["train.iterations=abc"], "train.iterations=abc: Value 'abc' of type 'str' could not be converted to Integer"),
        (["seeds=abc"], "seeds=abc: Invalid value assigned: str is not a ListConfig, list or tuple."),
        (["train.iteration=5"], "unknown key 'train.iteration'; did you mean 'train.iterations'?"),
        (["trian.iterations=5"], "unknown key 'trian.iterations'; did you mean 'train.iterations'?"),
        (["dataset.nme=x"], "unknown key 'dataset.nme'; did you mean 'dataset.name'?"),
        (  # a key inside the value given is named, with the way to add one
            ["backbone.resnet_kwargs={drop_rate:0.1}"],
            "unknown key 'backbone.resnet_kwargs.drop_rate' in the value of 'backbone.resnet_kwargs' (keys of "
            "backbone.resnet_kwargs: output_stride; a new key takes a leading +: "
            "+backbone.resnet_kwargs.drop_rate=...)",
        ),
        (["method=nope"], "unknown method 'nope'; did you mean"),
        (["+backbone@other=nope"], "In 'train': Could not find 'backbone/nope'; available: resnet50,"),
        (
            ["method=mvt", "train.mvt_calibrated_augment=foo"],
            "method 'mvt': calibrated_augment (train.mvt_calibrated_augment) must be '3d' or 'per_view', got 'foo'",
        ),
    ],
)
def test_train_user_errors_are_one_line_before_any_run(tmp_path, capsys, args, message):
    line = one_line_error(["train", f"results_dir={tmp_path}", *args], capsys)
    assert line.startswith(message), line
    assert list(tmp_path.iterdir()) == []  # nothing made


def test_other_verbs_one_line(capsys):
    assert one_line_error(["list", "foo"], capsys) == "takes no arguments, got ['foo']"
    assert one_line_error(["frob"], capsys).startswith("unknown verb 'frob'")


@pytest.mark.parametrize(
    "args, message",
    [
        (["repeats=abc"], "repeats='abc': expected int"),
        (["long_full_fit=3"], "long_full_fit=3: expected bool"),
        (["long_frames=[a]"], "long_frames=['a']: expected a list of int"),
        (["network_threads=x"], "network_threads='x': expected an int or null"),
        (["benchmarks=[linear_mirror_mous]"], "benchmarks: unknown ['linear_mirror_mous']; available: ["),
    ],
)
def test_perf_settings_of_the_wrong_kind_are_one_line_before_anything_runs(tmp_path, capsys, args, message):
    line = one_line_error(["perf", f"results_dir={tmp_path}", *args], capsys)
    assert line.startswith(message)
    assert not (tmp_path / "perf").exists()


def test_compare_eks_bad_rule_or_case_is_one_line_before_anything_is_written(tmp_path, capsys):
    out = tmp_path / "out"
    line = one_line_error(["compare-eks", f"out_dir={out}", "case=tune", "rules=[nope]"], capsys)
    assert line == "rules=['nope']: not s rules (the rules: ['cv_min', 'paper', 'constant_r', 'heldout', 'lomo'])"
    line = one_line_error(["compare-eks", f"out_dir={out}", "case=nope"], capsys)
    assert line.startswith("case=nope: not a case (the cases: ['tune',")
    assert not out.exists()


def test_debug_and_hydra_full_error_show_the_exception(ensemble, tmp_path, monkeypatch, capsys):
    args = ["smooth", f"input_dir={ensemble}", "views=[top,bot]", f"out_dir={tmp_path}", "postprocess.n_latent=4"]
    with pytest.raises(SmoothInputError, match="postprocess.n_latent=4"):
        main([*args, "--debug"])
    with pytest.raises(SmoothInputError, match="postprocess.n_latent=4"):
        main(["--debug", *args])  # anywhere in argv
    monkeypatch.setenv("HYDRA_FULL_ERROR", "1")
    with pytest.raises(SmoothInputError, match="postprocess.n_latent=4"):
        main(args)
    assert capsys.readouterr().err == ""


def test_a_bug_keeps_its_traceback(ensemble, tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise ZeroDivisionError("a bug")

    monkeypatch.setattr(smooth_command, "run_postprocessor", broken)
    with pytest.raises(ZeroDivisionError, match="a bug"):
        main(["smooth", f"input_dir={ensemble}", "views=[top,bot]", f"out_dir={tmp_path / 'o'}", "jax_cache_dir=null"])


def _bench(args: list[str], **env) -> subprocess.CompletedProcess:
    environ = {k: v for k, v in os.environ.items() if k != "HYDRA_FULL_ERROR"} | env
    return bench_process(args, env=environ, timeout=300)


def test_bench_run_errors_are_one_line_through_the_hydra_app(tmp_path):
    results = tmp_path / "results"
    proc = _bench(["run", f"results_dir={results}", "train.iterations=abc", "seeds=[0]"])
    assert proc.returncode == 2, proc.stderr[-2000:]
    assert proc.stderr == (
        "bench run: train.iterations=abc: Value 'abc' of type 'str' could not be converted to Integer\n"
    )
    assert not results.exists()  # refused while composing: no run folder, no MLflow store
    proc = _bench(["run", f"results_dir={results}", "train.iteration=5"])
    assert (
        proc.returncode == 2
        and proc.stderr == "bench run: unknown key 'train.iteration'; did you mean 'train.iterations'?\n"
    )
    # a user error raised inside the job (no dataset there): Hydra's own "Error executing job" line is held back
    args = ["run", "ablation=mvt", "dataset=fly", "profile=smoke", f"results_dir={results}", f"data_root={tmp_path}"]
    proc = _bench(args)
    assert proc.returncode == 2, proc.stderr[-2000:]
    lines = proc.stderr.splitlines()  # (MLflow may log its store's creation before)
    assert lines[-1] == f"bench run: {tmp_path / 'fly'}: dataset folder not found"
    assert "Traceback" not in proc.stderr and "Error executing job" not in proc.stderr
    proc = _bench(args, HYDRA_FULL_ERROR="1")
    assert proc.returncode == 1 and "Traceback" in proc.stderr and "Error executing job with overrides" in proc.stderr


def test_a_bad_training_option_is_one_line_before_any_data_is_made(tmp_path, monkeypatch):
    import benchmark.network_run.shared as runs
    import benchmark.network_run.train as train
    from benchmark.commands.cli import user_error_message
    from benchmark.commands.train import main
    from benchmark.core.config import compose

    def no_data(*args, **kwargs):
        raise AssertionError("the dataset was loaded or made before the training options were checked")

    monkeypatch.setattr(train, "load_or_make_dataset", no_data)
    monkeypatch.setattr(runs, "load_or_make_dataset", no_data)
    cfg = compose("train", ["profile=smoke", "train.lr_milestones=[0.5,1.5]", f"results_dir={tmp_path}"])
    with pytest.raises(Exception) as caught:
        main(cfg)
    assert user_error_message(caught.value, []) == "train.lr_milestones: [0.5, 1.5] must lie strictly between 0 and 1"
    assert not any(tmp_path.iterdir())  # nothing written


def test_folder_settings_that_cannot_be_folders_are_one_line_before_anything_runs(ensemble, tmp_path, capsys):
    """A file, a dangling link, an empty value or a place under a file, for jax_cache_dir, out_dir, data_root and
    results_dir: one line naming the key and the reason, exit 2, nothing written (issue 36)."""
    a_file = tmp_path / "a_file"
    a_file.write_text("not a folder")
    dangling = tmp_path / "dangling"
    dangling.symlink_to(tmp_path / "gone")
    smooth_args = ["smooth", f"input_dir={ensemble}", "views=[top,bot]"]
    out = f"out_dir={tmp_path / 'out'}"
    cases = [
        ([*smooth_args, out, f"jax_cache_dir={a_file}"], f"jax_cache_dir={a_file}: is a file, not a folder"),
        ([*smooth_args, f"out_dir={dangling}", "jax_cache_dir=null"], f"out_dir={dangling}: a link to "),
        ([*smooth_args, "out_dir=", "jax_cache_dir=null"], "out_dir: empty; give a folder path"),
        ([*smooth_args, f"out_dir={a_file}/x", "jax_cache_dir=null"], f"out_dir={a_file}/x: {a_file} is a file"),
        (["data", "make", "dataset=synth-mouse", f"data_root={a_file}"], f"data_root={a_file}: is a file"),
        (["train", "profile=smoke", f"results_dir={a_file}"], f"results_dir={a_file}: is a file, not a folder"),
    ]
    for argv, message in cases:
        line = one_line_error(argv, capsys)
        assert line.startswith(message), (argv, line)
    assert not (tmp_path / "out").exists() and not (tmp_path / "gone").exists()
    assert not list(tmp_path.glob("*.csv")) and not list(Path.cwd().glob("top.csv"))


def test_ctrl_c_is_one_line_exit_130_and_leaves_nothing(ensemble, tmp_path, monkeypatch, capsys):
    def interrupted(*args, **kwargs):
        raise KeyboardInterrupt

    monkeypatch.setattr(smooth_command, "run_postprocessor", interrupted)
    out = tmp_path / "out"
    with pytest.raises(SystemExit) as exit_info:
        main(["smooth", f"input_dir={ensemble}", "views=[top,bot]", f"out_dir={out}", "jax_cache_dir=null"])
    assert exit_info.value.code == 130
    err = capsys.readouterr().err
    assert err == f"bench smooth: interrupted; nothing written to {out}\n"
    assert not out.exists()


def test_a_frame_named_twice_in_every_file_is_refused_naming_file_and_rows(tmp_path, capsys):
    """A duplicated frame index, consistent across the files, is not two instants (issue 36)."""
    folder = tmp_path / "dup"
    folder.mkdir()
    rng = np.random.default_rng(0)
    index = [str(t) for t in range(10)]
    index[6] = "3"
    for m in range(2):
        for view in ("top", "bot"):
            write_lp_csv(folder / f"model{m}_{view}.csv", LabelTable(index, ["nose"], 50 + rng.normal(size=(10, 1, 2))))
    line = one_line_error(
        ["smooth", f"input_dir={folder}", "views=[top,bot]", f"out_dir={tmp_path / 'out'}", "jax_cache_dir=null"],
        capsys,
    )
    assert (
        "model0_bot.csv: frame '3' is on rows 3 and 6" in line or "model0_top.csv: frame '3' is on rows 3 and 6" in line
    )
    assert "allow_duplicate_frames=true" in line
    assert not (tmp_path / "out").exists()
    main(["smooth", f"input_dir={folder}", "views=[top,bot]", f"out_dir={tmp_path / 'out'}", "jax_cache_dir=null",
          "allow_duplicate_frames=true"])  # fmt: skip
    assert len(read_lp_csv(tmp_path / "out" / "top.csv").index) == 10


def _ensemble_with(folder: Path, value: float, members=(0,)) -> Path:
    """The mirror-like 2-member ensemble with ``value`` in paw x at frame 4 of the given members' top view."""
    folder.mkdir()
    rng = np.random.default_rng(0)
    for m in range(2):
        for view in ("top", "bot"):
            xy = 50 + rng.normal(size=(30, 2, 2))
            if view == "top" and m in members:
                xy[4, 1, 0] = value
            write_lp_csv(folder / f"model{m}_{view}.csv", LabelTable([str(t) for t in range(30)], ["nose", "paw"], xy))
    return folder


def test_huge_finite_coordinates_are_refused_naming_the_cell_or_made_missing_and_named(tmp_path, capsys):
    """1e160 in one member (issue 36): refused with file, row, keypoint and column; with on_outlier=nan the entry
    is missing, named in the summary, and no output holds inf or a NaN the summary does not name."""
    from benchmark.loaders.lp_csv import read_lp_csv

    folder = _ensemble_with(tmp_path / "huge", 1e160)
    base = ["smooth", f"input_dir={folder}", "views=[top,bot]", "jax_cache_dir=null"]
    line = one_line_error([*base, f"out_dir={tmp_path / 'out'}"], capsys)
    assert line.startswith(f"{folder / 'model0_top.csv'}: row 4 (frame 4), keypoint paw, column x = 1e+160 is beyond")
    assert not (tmp_path / "out").exists()
    main([*base, f"out_dir={tmp_path / 'out'}", "on_outlier=nan"])
    out = capsys.readouterr().out
    assert "outliers treated as missing (on_outlier=nan), 1 entries: model0_top.csv frame 4 paw" in out
    for view in ("top", "bot"):
        table = read_lp_csv(tmp_path / "out" / f"{view}.csv")  # the suite's reader refuses inf
        assert np.isfinite(table.xy).all()
    # the other member still saw frame 4: the smoothed paw there is near the clean member's, not 1e160
    assert abs(read_lp_csv(tmp_path / "out" / "top.csv").xy[4, 1, 0] - 50) < 5
    # values within the bound, however large, smooth to finite output
    near = _ensemble_with(tmp_path / "near", 9e5, members=(0, 1))
    main(["smooth", f"input_dir={near}", "views=[top,bot]", "jax_cache_dir=null", f"out_dir={tmp_path / 'o2'}"])
    assert np.isfinite(read_lp_csv(tmp_path / "o2" / "top.csv").xy).all()
    assert one_line_error([*base, f"out_dir={tmp_path / 'o3'}", "on_outlier=drop"], capsys).startswith(
        "on_outlier=drop: must be one of"
    )


def test_an_unwritable_place_is_one_line(tmp_path, monkeypatch, capsys):
    """A folder setting this process cannot write or create (os.access says no; as root every place is
    writable, so the answer is patched): one line naming the key and the place."""
    import benchmark.core.path_settings as path_settings

    locked = tmp_path / "locked"
    locked.mkdir()
    real = os.access
    monkeypatch.setattr(path_settings.os, "access", lambda p, mode: False if Path(p) == locked else real(p, mode))
    line = one_line_error(["train", "profile=smoke", f"results_dir={locked / 'r'}"], capsys)
    assert line == f"results_dir={locked / 'r'}: cannot be made: {locked} is not writable"
    line = one_line_error(["train", "profile=smoke", f"results_dir={locked}"], capsys)
    assert line == f"results_dir={locked}: is not writable"


def test_1e200_in_every_member_and_a_degenerate_rig_through_bench_smooth_are_one_line(tmp_path, capsys):
    """Issue 36's other cases through the command: 1e200 in every member (it came out NaN everywhere with no
    notice), and a rig of three identical cameras given as calibration= (anipose reprojected to 1e7 px)."""
    from benchmark.synthetic.ensembles import ring_rig
    from methods.geometry import write_calibration
    from methods.geometry.camera import CameraRig

    folder = _ensemble_with(tmp_path / "every", 1e200, members=(0, 1))
    base = ["smooth", f"input_dir={folder}", "views=[top,bot]", "jax_cache_dir=null"]
    line = one_line_error([*base, f"out_dir={tmp_path / 'out'}"], capsys)
    assert "keypoint paw, column x = 1e+200 is beyond" in line and "(2 such values in all)" in line
    ring = ring_rig(n_cameras=2)
    same = CameraRig(tuple(dataclasses.replace(ring[0], name=name) for name in ("top", "bot")))
    write_calibration(same, tmp_path / "calibration.toml")
    clean = _ensemble_with(tmp_path / "clean", 50.0)
    line = one_line_error(
        ["smooth", f"input_dir={clean}", "views=[top,bot]", "jax_cache_dir=null", f"out_dir={tmp_path / 'o'}",
         "postprocess=anipose", f"calibration={tmp_path / 'calibration.toml'}"],
        capsys,
    )  # fmt: skip
    assert line.startswith(
        f"{tmp_path / 'calibration.toml'}: camera 'bot': camera centre: at the centre of camera 'top'"
    )
    assert not (tmp_path / "out").exists() and not (tmp_path / "o").exists()
