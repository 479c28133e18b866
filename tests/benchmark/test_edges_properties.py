"""The promise at the edges (issue 36), property by property: for random finite magnitudes in an ensemble,
random degenerate rigs and random kinds of path, a command either ends in one line with exit 2 or gives
finite output (NaN only where named). Never inf, never a traceback.

The default run draws few examples per family (the suite's time budget); ``-m slow`` runs 5,000 each.
"""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchmark.commands.cli import main
from benchmark.core.path_settings import FolderSettingError, check_folder
from benchmark.loaders.lp_csv import LabelTable, read_lp_csv, write_lp_csv
from benchmark.synthetic.ensembles import ring_rig
from methods.geometry import CalibrationError, read_calibration, write_calibration
from methods.geometry.camera import CameraRig

FAST = settings(max_examples=25, deadline=None, derandomize=True, database=None,
                suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture])  # fmt: skip
SLOW = settings(FAST, max_examples=5000)

FINITE = st.floats(allow_nan=False, allow_infinity=False, width=64)


def _smooth(argv, capsys) -> tuple[int, str, str]:
    """Run `bench smooth` in-process: (exit code, stdout, stderr)."""
    try:
        main(argv)
        code = 0
    except SystemExit as exit_info:
        code = int(exit_info.code)
    out, err = capsys.readouterr()
    return code, out, err


def _magnitudes(tmp_path: Path, capsys, cells: list[tuple[int, int, int, float]], rule: str) -> None:
    folder = tmp_path / "in"
    folder.mkdir(exist_ok=True)
    rng = np.random.default_rng(0)
    base = 50 + rng.normal(size=(2, 2, 16, 2, 2))  # member, view, frame, keypoint, xy
    for m, t, k, value in cells:
        base[m, 0, t, k, 0] = value
    for m in range(2):
        for v, view in enumerate(("top", "bot")):
            write_lp_csv(folder / f"m{m}_{view}.csv", LabelTable([str(t) for t in range(16)], ["a", "b"], base[m, v]))
    out = tmp_path / f"out-{len(list(tmp_path.iterdir()))}"
    argv = ["smooth", f"input_dir={folder}", "views=[top,bot]", f"out_dir={out}", "jax_cache_dir=null",
            "postprocess=eks_linear", f"on_outlier={rule}"]  # fmt: skip
    code, stdout, stderr = _smooth(argv, capsys)
    assert code in (0, 2), (code, stderr)
    if code == 2:
        assert stderr.count("\n") == 1 and not out.exists(), stderr
        return
    for view in ("top", "bot"):
        table = read_lp_csv(out / f"{view}.csv")  # the suite's reader refuses inf
        if np.isnan(table.xy).any():
            assert "NaN" in stdout or "missing" in stdout, stdout


def _cells():
    return st.lists(st.tuples(st.integers(0, 1), st.integers(0, 15), st.integers(0, 1), FINITE), min_size=1, max_size=4)


@FAST
@given(cells=_cells(), rule=st.sampled_from(["refuse", "nan"]))
def test_random_finite_magnitudes_give_one_line_or_finite_output(tmp_path, capsys, cells, rule):
    _magnitudes(tmp_path, capsys, cells, rule)


_SMOOTH = None


def _magnitudes_direct(cells, rule: str) -> None:
    """The same promise without the CLI around it (5,000 examples fit this way): the steps `bench smooth` runs
    (`screen_outliers`, the smoother, `blank_unobserved`, `blank_nonfinite`) refuse or give no inf."""
    global _SMOOTH
    from benchmark.core.config import compose
    from benchmark.smooth import SmoothInputError, blank_nonfinite, blank_unobserved, run_postprocessor, screen_outliers

    if _SMOOTH is None:
        _SMOOTH = compose("smooth", ["input_dir=x", "views=[top,bot]", "out_dir=y", "postprocess=eks_linear"])
    rng = np.random.default_rng(0)
    preds = 50 + rng.normal(size=(2, 16, 2, 2, 2))  # member, frame, view, keypoint, xy
    for m, t, k, value in cells:
        preds[m, t, 0, k, 0] = value
    members = {f"m{m}": {"top": f"m{m}_top.csv", "bot": f"m{m}_bot.csv"} for m in range(2)}
    try:
        screen_outliers(preds, members, ["top", "bot"], ["a", "b"], [str(t) for t in range(16)],
                        bounds=np.full(2, float(_SMOOTH.max_abs_px)), rule=rule)  # fmt: skip
    except SmoothInputError as err:
        assert "\n" not in str(err) and "beyond" in str(err)
        return
    result = run_postprocessor(_SMOOTH.postprocess, preds, np.ones(preds.shape[:-1]), None)
    result, never = blank_unobserved(result, preds)
    result, _ = blank_nonfinite(result, never)
    assert not np.isinf(result.mean).any() and not np.isinf(result.var).any()
    seen = ~np.isnan(preds).all(axis=(0, -1))  # (T, V, K): some member saw it
    assert np.isfinite(result.mean[seen]).all(), "a seen entry came out NaN"


@pytest.mark.slow
@SLOW
@given(cells=_cells(), rule=st.sampled_from(["refuse", "nan"]))
def test_random_finite_magnitudes_5000(cells, rule):
    _magnitudes_direct(cells, rule)


def _edited(cams: list, index: int, what: str, value: float):
    cam = cams[index]
    if what == "copy":
        return dataclasses.replace(cams[int(abs(value)) % 3], name=cam.name)
    if what in ("tvec", "rvec"):
        return dataclasses.replace(cam, **{what: getattr(cam, what) * value})
    if what == "dist":
        return dataclasses.replace(cam, dist=np.array([value, 0.0, 0.0, 0.0, 0.0]))
    k = cam.matrix.copy()  # an intrinsic entry
    k[{"fx": (0, 0), "fy": (1, 1), "cx": (0, 2), "cy": (1, 2), "skew": (0, 1)}[what]] = value
    return dataclasses.replace(cam, matrix=k)


def _degenerate(tmp_path: Path, edits) -> None:
    """A ring rig with random edits written and read back: refused naming a camera, or finite geometry."""
    cams = list(ring_rig(n_cameras=3))
    try:
        with np.errstate(over="ignore", invalid="ignore"):
            for index, what, value in edits:
                cams[index] = _edited(cams, index, what, value)
        rig = CameraRig(tuple(cams))
    except ValueError:
        return  # the Camera class refuses it already (a non-positive focal length, a non-finite product)
    path = tmp_path / "calibration.toml"
    write_calibration(rig, path)
    try:
        read = read_calibration(path)
    except CalibrationError as err:
        message = str(err)
        assert "\n" not in message and str(path) in message, message
        assert re.search(r"\[cam_\d+\]|camera '", message), message  # the section or the camera, by name
        return
    uv = read.project(np.array([[0.01, -0.02, 0.03]]))
    assert np.isfinite(uv).all(), uv


_EDITS = st.lists(
    st.tuples(
        st.integers(0, 2),
        st.sampled_from(["copy", "tvec", "rvec", "dist", "fx", "fy", "cx", "cy", "skew"]),
        st.one_of(FINITE, st.sampled_from([0.0, 1e-300, 1e300, -5.8e200, 1.0, 1e5])),
    ),
    min_size=1,
    max_size=3,
)


@FAST
@given(edits=_EDITS)
def test_random_degenerate_rigs_are_refused_naming_a_camera_or_project_finitely(tmp_path, edits):
    _degenerate(tmp_path, edits)


@pytest.mark.slow
@SLOW
@given(edits=_EDITS)
def test_random_degenerate_rigs_5000(tmp_path, edits):
    _degenerate(tmp_path, edits)


_KINDS = ["empty", "blank", "file", "folder", "missing", "under_file", "dangling", "link_to_folder", "link_to_file"]


def _path_kind(tmp_path: Path, kind: str, key: str) -> None:
    root = tmp_path / f"case-{len(list(tmp_path.iterdir()))}"
    root.mkdir()
    (root / "f").write_text("x")
    (root / "d").mkdir()
    value = {
        "empty": "",
        "blank": "   ",
        "file": str(root / "f"),
        "folder": str(root / "d"),
        "missing": str(root / "a" / "b"),
        "under_file": str(root / "f" / "x"),
        "dangling": str(root / "dangling"),
        "link_to_folder": str(root / "ld"),
        "link_to_file": str(root / "lf"),
    }[kind]
    os.symlink(root / "gone", root / "dangling")
    os.symlink(root / "d", root / "ld")
    os.symlink(root / "f", root / "lf")
    try:
        path = check_folder(key, value)
    except FolderSettingError as err:
        assert str(err).startswith(key) and "\n" not in str(err)
        assert kind in ("empty", "blank", "file", "under_file", "dangling", "link_to_file"), kind
        return
    assert kind in ("folder", "missing", "link_to_folder"), kind
    base = path
    while not base.exists():
        base = base.parent
    assert base.is_dir()


@FAST
@given(kind=st.sampled_from(_KINDS), key=st.sampled_from(["out_dir", "results_dir", "data_root", "jax_cache_dir"]))
def test_random_path_kinds_are_a_folder_or_one_line_naming_the_key(tmp_path, kind, key):
    _path_kind(tmp_path, kind, key)


@pytest.mark.slow
@SLOW
@given(kind=st.sampled_from(_KINDS), key=st.sampled_from(["out_dir", "results_dir", "data_root", "jax_cache_dir"]))
def test_random_path_kinds_5000(tmp_path, kind, key):
    _path_kind(tmp_path, kind, key)
