"""`read_calibration` on hostile input: any bytes give a rig or a `CalibrationError` naming the file,
never another exception; valid Anipose files with one value, key or section mutated explore every check;
and the hand cases of the defects found (each names the file, the section and the key)."""

from __future__ import annotations

import datetime
import math
from pathlib import Path

import numpy as np
import pytest
import tomli_w
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from methods.geometry import CalibrationError, CameraRig, read_calibration
from methods.geometry.calibration import calibration_data
from tests.helpers.rigs import STRONG, ring_rig

PROPERTY = settings(
    max_examples=300, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    """One folder for every example (a module-scoped fixture: hypothesis reruns the test body, not it)."""
    return tmp_path_factory.mktemp("examples")


RIG = ring_rig(2, STRONG)
KEYS = ("name", "size", "matrix", "distortions", "rotation", "translation")


def _valid_data() -> dict:
    return {**calibration_data(RIG), "metadata": {"adjusted": False}}


def _read(folder: Path, data: bytes):
    path = folder / "calibration.toml"
    path.write_bytes(data)
    try:
        return read_calibration(path)
    except CalibrationError as err:
        assert str(err).startswith(f"{path}: "), str(err)
        return err


def _check_rig(rig: CameraRig) -> None:
    """What a rig the reader returns promises."""
    for cam in rig:
        assert cam.name and isinstance(cam.name, str)
        assert all(isinstance(s, int) and s > 0 for s in cam.size)
        assert cam.matrix[0, 0] > 0 and cam.matrix[1, 1] > 0
        np.testing.assert_array_equal(cam.matrix[2], [0, 0, 1])
        for array in (cam.matrix, cam.dist, cam.rvec, cam.tvec):
            assert np.all(np.isfinite(array))


@PROPERTY
@given(st.binary(max_size=2000))
def test_any_bytes_give_a_rig_or_the_named_error(scratch, data):
    out = _read(scratch, data)
    if isinstance(out, CameraRig):
        _check_rig(out)


@PROPERTY
@given(st.binary(max_size=300), st.integers(0, 10_000))
def test_bytes_spliced_into_a_valid_file_give_a_rig_or_the_named_error(scratch, junk, at):
    text = tomli_w.dumps(_valid_data()).encode()
    at = at % (len(text) + 1)
    out = _read(scratch, text[:at] + junk + text[at:])
    if isinstance(out, CameraRig):
        _check_rig(out)


SCALARS = st.one_of(
    st.integers(-(10**20), 10**20),
    st.floats(allow_nan=True, allow_infinity=True),
    st.text(max_size=6),
    st.booleans(),
    st.sampled_from([0, -1, 1, 64, 0.0, 1.0, -0.0, 1e308]),
    st.just(datetime.date(2024, 1, 2)),
)
VALUES = st.recursive(
    SCALARS,
    lambda inner: st.one_of(
        st.lists(inner, max_size=4), st.dictionaries(st.sampled_from(["a", "b"]), inner, max_size=2)
    ),
    max_leaves=12,
)
NEAR_ARRAYS = st.one_of(
    st.lists(st.floats(-1e4, 1e4), min_size=0, max_size=6),
    st.lists(st.lists(st.floats(-1e4, 1e4), min_size=2, max_size=4), min_size=2, max_size=4),
)


@st.composite
def mutated_calibration(draw):
    """A valid file with a few mutations: a key's value replaced (random TOML value or a near-valid array),
    a key deleted, a section or ``metadata`` replaced by a non-table, a matrix entry changed."""
    data = _valid_data()
    for _ in range(draw(st.integers(1, 3))):
        section = draw(st.sampled_from(["cam_0", "cam_1", "cam_0", "cam_1", "metadata", "cam_7", "cam_01"]))
        kind = draw(st.sampled_from(["value", "array", "matrix", "size", "delete", "value", "replace"]))
        node = data.get(section)
        if kind == "replace" or section == "metadata":  # a section (maybe a new one) that is any value
            data[section] = draw(VALUES)
            continue
        if not isinstance(node, dict):
            continue
        key = draw(st.sampled_from(KEYS))
        if kind == "delete":
            node.pop(key, None)
        elif kind == "value":
            node[key] = draw(VALUES)
        elif kind == "array":
            node[key] = draw(NEAR_ARRAYS)
        elif kind == "matrix" and node.get("matrix") in [cam.matrix.tolist() for cam in RIG]:  # still valid
            row, col = draw(st.integers(0, 2)), draw(st.integers(0, 2))
            node["matrix"] = [list(r) for r in node["matrix"]]
            node["matrix"][row][col] = draw(st.sampled_from([0, 0.0, -1.0, 1.0, 1e-300, math.inf, 2.0]))
        elif kind == "size":
            node["size"] = draw(st.lists(st.sampled_from([64, 0, -64, 64.0, 64.5, True, 10**30]), max_size=3))
    return data


@PROPERTY
@given(mutated_calibration())
def test_mutated_files_give_a_rig_or_the_named_error(scratch, data):
    try:
        text = tomli_w.dumps(data)
    except (TypeError, ValueError):  # a value TOML cannot hold (tomli_w refuses): nothing to read
        return
    out = _read(scratch, text.encode())
    if isinstance(out, CameraRig):
        _check_rig(out)


def test_the_unmutated_file_reads_back_exactly(tmp_path):
    out = _read(tmp_path, tomli_w.dumps(_valid_data()).encode())
    assert isinstance(out, CameraRig) and out.equals(RIG)


# ----------------------------------------------------------------------------------------- hand cases


def _write(tmp_path, section: str, key: str | None, value) -> Path:
    """The valid file with ``[section] key`` (or the whole section when key is None) set to ``value``."""
    data = _valid_data()
    if key is None:
        data[section] = value
    else:
        data[section][key] = value
    path = tmp_path / "calibration.toml"
    path.write_text(tomli_w.dumps(data))
    return path


K = RIG[0].matrix.tolist()


@pytest.mark.parametrize(
    "section, key, value, problem",
    [
        ("cam_0", "size", [64], r"\[cam_0\] size: must be \[width, height\], two positive integers; got \[64\]"),
        ("cam_0", "size", [64, 64, 3], r"\[cam_0\] size: must be \[width, height\].*got \[64, 64, 3\]"),
        ("cam_0", "size", [-64, 64], r"\[cam_0\] size: must be \[width, height\].*got \[-64, 64\]"),
        ("cam_0", "size", [64.5, 64], r"\[cam_0\] size: must be \[width, height\]"),
        ("cam_0", "size", ["64", 64], r"\[cam_0\] size: '64' is not a number"),
        ("cam_0", "size", [True, 64], r"\[cam_0\] size: True is not a number"),
        ("cam_0", "size", 64, r"\[cam_0\] size: must be an array of numbers, got int 64"),
        ("cam_0", None, 5, r"\[cam_0\] must be a table of camera keys, got int"),
        ("cam_1", None, [1, 2], r"\[cam_1\] must be a table of camera keys, got list"),
        ("metadata", None, 3, r"\[metadata\] must be a table, got int"),
        ("metadata", None, [{"a": 1}], r"\[metadata\] must be a table, got list"),
        ("cam_0", "name", 7, r"\[cam_0\] name: must be a non-empty string, got 7"),
        ("cam_0", "rotation", [1.0, 2.0], r"\[cam_0\] rotation: must be 3 numbers \(a Rodrigues vector\)"),
        ("cam_0", "distortions", [0.1] * 6, r"\[cam_0\] distortions: at most 5 numbers"),
        ("cam_0", "translation", [math.inf, 0.0, 1.0], r"\[cam_0\] translation: non-finite values"),
        (
            "cam_0",
            "matrix",
            [[0.0, 0, 320], [0, 800.0, 240], [0, 0, 1]],
            r"\[cam_0\] matrix: focal lengths .*got 0 and 800",
        ),
        (
            "cam_1",
            "matrix",
            [[800.0, 0, 320], [0, -8.0, 240], [0, 0, 1]],
            r"\[cam_1\] matrix: focal lengths .*got 800 and -8",
        ),
        (
            "cam_0",
            "matrix",
            [K[0], K[1], [0, 0, 2]],
            r"\[cam_0\] matrix: last row must be \[0, 0, 1\], got \[0.0, 0.0, 2.0\]",
        ),
        ("cam_0", "matrix", [K[0], K[1], [0.1, 0, 1]], r"\[cam_0\] matrix: last row must be \[0, 0, 1\]"),
        ("cam_0", "matrix", [K[0], K[1]], r"\[cam_0\] matrix: must be 3 rows of 3 numbers, got shape \(2, 3\)"),
        ("cam_0", "matrix", [K[0], K[1][:2], K[2]], r"\[cam_0\] matrix: rows of different lengths"),
        ("cam_0", "matrix", [K[0], K[1], [0, 0, "1"]], r"\[cam_0\] matrix: '1' is not a number"),
    ],
)
def test_malformed_values_name_file_section_and_key(tmp_path, section, key, value, problem):
    path = _write(tmp_path, section, key, value)
    with pytest.raises(CalibrationError, match=problem) as err:
        read_calibration(path)
    assert str(err.value).startswith(f"{path}: ") and "\n" not in str(err.value)


def test_a_folder_invalid_toml_and_non_utf8_bytes_are_named_errors(tmp_path):
    with pytest.raises(CalibrationError, match=rf"^{tmp_path}: is a folder"):
        read_calibration(tmp_path)
    path = tmp_path / "calibration.toml"
    text = tomli_w.dumps(_valid_data())
    path.write_text(text.replace("[cam_1]", "[cam_1"))
    with pytest.raises(CalibrationError, match=r"calibration\.toml: not valid TOML \(.*line"):
        read_calibration(path)
    path.write_bytes(text.replace('"cam0"', '"cam\u00e9"').encode("latin-1"))
    with pytest.raises(CalibrationError, match=r"calibration\.toml: not UTF-8 text \(byte 0xe9 at offset \d+\)"):
        read_calibration(path)
    path.write_bytes(text.encode("utf-8-sig"))  # a byte-order mark is tolerated
    assert read_calibration(path).equals(RIG)


def test_duplicate_camera_numbers_are_refused(tmp_path):
    data = _valid_data()
    data["cam_01"] = data.pop("cam_1")
    path = tmp_path / "calibration.toml"
    path.write_text(tomli_w.dumps(data))
    assert read_calibration(path).names == RIG.names  # cam_01 alone is camera 1
    data["cam_1"] = dict(data["cam_01"], name="other")
    path.write_text(tomli_w.dumps(data))
    with pytest.raises(CalibrationError, match=r"sections \[cam_0?1\] and \[cam_0?1\] have the same camera number"):
        read_calibration(path)
