"""`bench smooth` outputs: out_dir refused before anything is written, written all or nothing, no stale
3D output beside new views, NaN (and a note) for what the ensemble never saw, a clear error for no frames."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

import benchmark.commands.smooth as smooth_command
import benchmark.smooth as smooth
from benchmark.core.config import compose
from benchmark.loaders.lp_csv import LabelTable, read_lp_csv, write_lp_csv
from benchmark.loaders.points3d import read_points3d
from benchmark.smooth import SmoothInputError
from methods.geometry import write_calibration
from tests.helpers.synthetic_ensembles import make_ensemble, ring_rig, smooth_trajectories

FAST = ["postprocess.smooth_param=1.0", "postprocess.inflate=false"]  # no Adam, no inflation: quick


def run(args: list[str]) -> None:
    smooth_command.main(compose("smooth", [*args, "jax_cache_dir=null"]))


def write_members(folder: Path, preds: np.ndarray, views: list[str], keypoints: list[str]) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    M, T = preds.shape[:2]
    for m in range(M):
        for v, view in enumerate(views):
            table = LabelTable([str(t) for t in range(T)], keypoints, preds[m, :, v], np.full((T, len(keypoints)), 0.9))
            write_lp_csv(folder / f"model{m}_{view}.csv", table)
    return folder


@pytest.fixture(scope="module")
def uncalibrated(tmp_path_factory):
    """3 members, 2 views, 30 frames; 'tail' never predicted, 'paw' never predicted in the bot view."""
    rng = np.random.default_rng(0)
    preds = 50 + rng.normal(size=(3, 30, 2, 3, 2))
    preds[:, :, :, 1] = np.nan
    preds[:, :, 1, 2] = np.nan
    folder = write_members(tmp_path_factory.mktemp("uncal") / "preds", preds, ["top", "bot"], ["nose", "tail", "paw"])
    return folder, preds


@pytest.fixture(scope="module")
def calibrated(tmp_path_factory):
    """3 cameras, 2 keypoints seen plus 'ghost', never predicted by any member in any view."""
    root = tmp_path_factory.mktemp("cal")
    rig = ring_rig(3, seed=4)
    uv = np.swapaxes(rig.project(smooth_trajectories(np.random.default_rng(4), 40, 2, 0.3)), 1, 2)
    preds = make_ensemble(uv, np.random.default_rng(4), n_members=3, outlier_rate=0.0).preds
    preds = np.concatenate([preds, np.full(preds[..., :1, :].shape, np.nan)], axis=3)
    write_members(root / "preds", preds, rig.names, ["nose", "tail", "ghost"])
    write_calibration(rig, root / "calibration.toml")
    base = [f"input_dir={root / 'preds'}", f"views=[{','.join(rig.names)}]", f"calibration={root / 'calibration.toml'}"]
    return base, rig


def test_out_dir_that_is_a_file_or_holds_a_folder_named_like_an_output_is_refused(uncalibrated, tmp_path):
    folder, _ = uncalibrated
    base = [f"input_dir={folder}", "views=[top,bot]", *FAST]
    afile = tmp_path / "afile"
    afile.write_text("keep")
    with pytest.raises(SmoothInputError, match=rf"out_dir={afile}: is a file, not a folder"):
        run([*base, f"out_dir={afile}"])
    with pytest.raises(SmoothInputError, match=rf"out_dir={afile}/sub: {afile} is a file, not a folder"):
        run([*base, f"out_dir={afile}/sub"])
    out = tmp_path / "out"
    (out / "bot.csv").mkdir(parents=True)
    with pytest.raises(SmoothInputError, match=r"bot.csv is a folder where an output goes"):
        run([*base, f"out_dir={out}"])
    assert sorted(p.name for p in out.iterdir()) == ["bot.csv"] and afile.read_text() == "keep"
    with pytest.raises(SmoothInputError, match="is input_dir"):
        run([*base, f"out_dir={folder}"])


@pytest.mark.skipif(not Path("/proc/self").is_dir(), reason="needs /proc, where nobody can make a folder")
def test_out_dir_that_cannot_be_written_is_refused_before_smoothing(uncalibrated, monkeypatch):
    folder, _ = uncalibrated
    never = lambda *a, **k: pytest.fail("smoothed before checking out_dir")  # noqa: E731
    monkeypatch.setattr(smooth_command, "run_postprocessor", never)
    with pytest.raises(SmoothInputError, match=r"out_dir=/proc/mvpose-bench-out/x: cannot be written"):
        run([f"input_dir={folder}", "views=[top,bot]", "out_dir=/proc/mvpose-bench-out/x", *FAST])


def test_a_failure_while_writing_leaves_nothing(uncalibrated, tmp_path, monkeypatch):
    folder, _ = uncalibrated
    base = [f"input_dir={folder}", "views=[top,bot]", *FAST]
    calls = []

    def failing_write(path, table):
        calls.append(path)
        if len(calls) == 2:
            raise OSError(28, "No space left on device")
        return write_lp_csv(path, table)

    monkeypatch.setattr(smooth, "write_lp_csv", failing_write)
    new = tmp_path / "parent" / "new"
    with pytest.raises(OSError, match="No space left"):
        run([*base, f"out_dir={new}"])
    assert not (tmp_path / "parent").exists()  # nor the parent folder made for it
    old = tmp_path / "old"
    old.mkdir()
    (old / "top.csv").write_text("previous")
    (old / "notes.txt").write_text("mine")
    calls.clear()
    with pytest.raises(OSError, match="No space left"):
        run([*base, f"out_dir={old}"])
    assert sorted(p.name for p in old.iterdir()) == ["notes.txt", "top.csv"]  # no temporary folder left
    assert (old / "top.csv").read_text() == "previous"


def test_a_3d_output_from_an_earlier_method_is_removed(calibrated, tmp_path, capsys):
    base, rig = calibrated
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    run([*base, "postprocess=eks_nonlinear", *FAST, f"out_dir={out}"])
    assert sorted(p.name for p in out.iterdir()) == sorted(["3d.csv", "notes.txt", *(f"{v}.csv" for v in rig.names)])
    _, keypoints3d, xyz, var = read_points3d(out / "3d.csv")
    ghost = keypoints3d.index("ghost")
    assert np.isnan(xyz[:, ghost]).all() and np.isnan(var[:, ghost]).all()
    assert np.isfinite(xyz[:, 0]).all() and np.isfinite(var[:, 0]).all()
    for view in rig.names:
        table = read_lp_csv(out / f"{view}.csv")
        assert np.isnan(table.xy[:, ghost]).all() and np.isnan(table.extra["x_posterior_var"][:, ghost]).all()
    assert "never predicted by any member in any view, written as NaN: ['ghost']" in capsys.readouterr().out
    run([*base, "postprocess=eks_linear", *FAST, f"out_dir={out}"])
    assert sorted(p.name for p in out.iterdir()) == sorted(["notes.txt", *(f"{v}.csv" for v in rig.names)])
    assert read_lp_csv(out / f"{rig.names[0]}.csv").scorer == "eks_linear"


@pytest.mark.parametrize("method", ["eks_linear", "ensemble_median"])
def test_unobserved_keypoints_are_nan_and_named_in_the_summary(uncalibrated, tmp_path, capsys, method):
    folder, _ = uncalibrated
    settings = FAST if method == "eks_linear" else []
    run([f"input_dir={folder}", "views=[top,bot]", f"postprocess={method}", f"out_dir={tmp_path}", *settings])
    text = capsys.readouterr().out
    top, bot = read_lp_csv(tmp_path / "top.csv"), read_lp_csv(tmp_path / "bot.csv")
    for table in (top, bot):  # 'tail': never predicted anywhere (was x = y = 0.0, variance 1e6)
        assert np.isnan(table.xy[:, 1]).all() and np.isnan(table.extra["x_posterior_var"][:, 1]).all()
        assert np.isfinite(table.xy[:, 0]).all()
    assert np.isfinite(top.xy[:, 2]).all() and np.isnan(bot.xy[:, 2]).all()  # 'paw': seen in top only
    assert "never predicted by any member in any view, written as NaN: ['tail']" in text
    assert "never predicted in view 'bot', written as NaN there: ['paw']" in text
    tail_row = next(line for line in text.splitlines() if line.strip().startswith("tail"))
    assert tail_row.split()[1:3] == ["-", "-"]  # no s or NLL for a keypoint with no data


def test_no_frames_is_a_clear_error(tmp_path):
    folder = write_members(tmp_path / "empty", np.zeros((1, 0, 2, 1, 2)), ["top", "bot"], ["nose"])
    with pytest.raises(SmoothInputError, match=r"model0_top.csv: no frames \(a header without data rows\)"):
        run([f"input_dir={folder}", "views=[top,bot]", f"out_dir={tmp_path / 'out'}"])
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    "override, message",
    [
        ("postprocess.smooth_param=abc", "postprocess.smooth_param=abc: must be null (choose s by Adam), a positive"),
        ("postprocess.smooth_param=-1", "postprocess.smooth_param=-1: s must be positive and finite"),
        ("postprocess.smooth_param=0", "postprocess.smooth_param=0: s must be positive and finite"),
        ("postprocess.smooth_param=[1,2]", "postprocess.smooth_param=[1, 2]: a list needs one value per keypoint (3)"),
        ("postprocess.n_latent=0", "postprocess.n_latent=0: the latent dimension d must be an integer >= 1"),
        ("postprocess.n_latent=4", "postprocess.n_latent=4: must satisfy 1 <= n_latent < 2V = 4 (2 views)"),
        ("postprocess.inflate=maybe", "postprocess.inflate=maybe: must be true or false"),
        ("postprocess.adam.lr=-1", "postprocess.adam.lr=-1: must be a positive number"),
        ("+postprocess.foo=1", "postprocess.foo: not a setting of eks_linear"),
    ],
)
def test_bad_settings_are_refused_before_smoothing(uncalibrated, tmp_path, monkeypatch, override, message):
    folder, _ = uncalibrated
    monkeypatch.setattr(smooth_command, "run_postprocessor", lambda *a, **k: pytest.fail("smoothed a bad setting"))
    with pytest.raises(SmoothInputError) as err:
        run([f"input_dir={folder}", "views=[top,bot]", f"out_dir={tmp_path / 'out'}", override])
    assert str(err.value).startswith(message), str(err.value)
    assert not (tmp_path / "out").exists()
