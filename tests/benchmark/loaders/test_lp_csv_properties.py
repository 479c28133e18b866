"""`read_lp_csv` on hostile input: any bytes give a table or a `LabelCSVError` naming the file, never
another exception; near-valid files explore the real parser paths; and the hand cases of the defects
found (encodings, values Python's float() takes but a label file must not hold, likelihoods)."""

from __future__ import annotations

import codecs
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchmark.loaders import LabelCSVError, LabelTable, read_lp_csv

# fast and the same on every run: no example database, derandomized
PROPERTY = settings(
    max_examples=300, deadline=None, derandomize=True, database=None, suppress_health_check=[HealthCheck.too_slow]
)
HEADER = "scorer,me,me,me,me,me,me\nbodyparts,nose,nose,nose,paw,paw,paw\ncoords,x,y,likelihood,x,y,likelihood\n"


@pytest.fixture(scope="module")
def scratch(tmp_path_factory) -> Path:
    """One folder for every example (a module-scoped fixture: hypothesis reruns the test body, not it)."""
    return tmp_path_factory.mktemp("examples")


def _read_bytes(folder: Path, data: bytes):
    path = folder / "f.csv"
    path.write_bytes(data)
    try:
        return read_lp_csv(path)
    except LabelCSVError as err:
        assert str(path) in str(err), str(err)  # the message names the file
        assert "\n" not in str(err), str(err)  # one line
        return err


def _check_table(table: LabelTable) -> None:
    """What a table the reader returns promises: finite or NaN numbers, likelihoods in [0, 1]."""
    assert not np.isinf(table.xy).any()
    for values in table.extra.values():
        assert not np.isinf(values).any()
    if table.likelihood is not None:
        finite = table.likelihood[np.isfinite(table.likelihood)]
        assert np.all((finite >= 0) & (finite <= 1))


@PROPERTY
@given(st.binary(max_size=3000))
def test_any_bytes_give_a_table_or_the_named_error(scratch, data):
    out = _read_bytes(scratch, data)
    if isinstance(out, LabelTable):
        _check_table(out)


@PROPERTY
@given(st.binary(max_size=400))
def test_bytes_after_a_valid_header_give_a_table_or_the_named_error(scratch, data):
    out = _read_bytes(scratch, HEADER.encode() + data)
    if isinstance(out, LabelTable):
        _check_table(out)


GOOD_CELLS = st.one_of(
    st.just(""),
    st.floats(allow_nan=False, allow_infinity=False).map(repr),
    st.integers(-(10**6), 10**6).map(str),
    st.sampled_from(["nan", "NaN", " 1.5 ", "-0", ".5", "5.", "1e-3", "+2E+2"]),
)
BAD_CELLS = st.one_of(
    st.sampled_from(["inf", "-inf", "Infinity", "1e400", "-1e999", "1_000", "\u0661\u0662", "1\x00", "0x10", "1,5"]),
    st.sampled_from(["abc", "e", ".", "--1", "nan nan", "1 2", "\u00a01", "1\u2009", "\ufeff1", "1e", "True"]),
    st.text(max_size=8),
)
LIKELIHOODS = st.one_of(
    st.just(""), st.floats(0, 1).map(repr), st.sampled_from(["0", "1", "1.0000001", "-0.0", "-1e-9", "2", "nan"])
)
COORDS = st.sampled_from([("x", "y"), ("x", "y", "likelihood"), ("x", "y", "likelihood", "visible"), ("y", "x", "z")])
ENCODINGS = st.sampled_from(["utf-8"] * 8 + ["utf-8-sig", "utf-16", "utf-16-le", "utf-32", "latin-1", "cp1252"])


@st.composite
def near_valid_csv(draw):
    """A 3-row-header CSV with random keypoints, coords, cells (mostly good, some bad), ragged rows,
    blank lines, quoting and encodings; returns (text, encoding, whether every cell was good)."""
    coords = draw(COORDS)
    keypoints = draw(
        st.lists(st.sampled_from(["nose", "paw", "tail", "é", "a,b"]), min_size=1, max_size=3, unique=True)
    )
    if draw(st.integers(0, 9)) == 7:
        keypoints.append(draw(st.sampled_from(["", keypoints[0]])))  # an empty or a repeated name
    header = [["scorer"], ["bodyparts"], ["coords"]]
    for kp in keypoints:
        for coord in coords:
            header[0].append("me")
            header[1].append(kp)
            header[2].append(coord)
    rows, clean = [], len(set(keypoints)) == len(keypoints) and "" not in keypoints
    for r in range(draw(st.integers(0, 6))):
        row = [str(r)]
        for _ in keypoints:
            for coord in coords:
                if coord == "visible":
                    cell = draw(st.sampled_from(["1", "0", "", "True", "false", "maybe"]))
                    clean &= cell != "maybe"
                elif draw(st.integers(0, 39)) == 17:
                    cell, clean = draw(BAD_CELLS), False
                else:
                    cell = draw(LIKELIHOODS if coord == "likelihood" else GOOD_CELLS)
                    clean &= cell not in ("1.0000001", "-1e-9", "2")
                row.append(cell)
        if draw(st.integers(0, 19)) == 13:
            row, clean = row + ["1"], False  # ragged
        rows.append(row)

    def line(cells):
        return ",".join('"' + c.replace('"', '""') + '"' if ("," in c or '"' in c or "\n" in c) else c for c in cells)

    lines = [line(r) for r in header + rows]
    if draw(st.booleans()):
        lines.insert(draw(st.integers(3, len(lines))), "")  # a blank line: skipped
    text = "\n".join(lines) + draw(st.sampled_from(["\n", "", "\r\n"]))
    encoding = draw(ENCODINGS)
    clean &= encoding in ("utf-8", "utf-8-sig", "utf-16", "utf-32") or (text.isascii() and encoding != "utf-16-le")
    return text, encoding, clean, keypoints, coords, rows


@PROPERTY
@given(near_valid_csv())
def test_near_valid_files_give_a_table_or_the_named_error(scratch, case):
    text, encoding, clean, keypoints, coords, rows = case
    try:
        data = text.encode(encoding)
    except UnicodeEncodeError:
        data, clean = text.encode("utf-8", "surrogatepass"), False
    out = _read_bytes(scratch, data)
    if isinstance(out, LabelTable):
        _check_table(out)
    if clean:  # every cell good: the oracle is float() of each cell, empty/nan = NaN
        assert isinstance(out, LabelTable), str(out)
        assert out.keypoints == keypoints and len(out.index) == len(rows)
        x = coords.index("x")
        expected = [[float(r[1 + k * len(coords) + x] or "nan") for k in range(len(keypoints))] for r in rows]
        np.testing.assert_array_equal(out.xy[..., 0], np.array(expected).reshape(len(rows), len(keypoints)))


# ----------------------------------------------------------------------------------------- hand cases


def _write(tmp_path, data: bytes) -> Path:
    path = tmp_path / "labels.csv"
    path.write_bytes(data)
    return path


BODY = HEADER + "0,1.5,2.5,0.9,3,4,1\n"


@pytest.mark.parametrize("encoding", ["utf-16", "utf-8-sig", "utf-16-be", "utf-32"])
def test_utf16_and_utf8_with_a_byte_order_mark_are_read(tmp_path, encoding):
    data = BODY.encode(encoding)
    if encoding == "utf-16-be":
        data = codecs.BOM_UTF16_BE + data
    table = read_lp_csv(_write(tmp_path, data))
    np.testing.assert_array_equal(table.xy[0], [[1.5, 2.5], [3, 4]])
    assert table.keypoints == ["nose", "paw"]


@pytest.mark.parametrize(
    "data, problem",
    [
        (BODY.replace("nose", "n\u00e9").encode("latin-1"), "not UTF-8 text (byte 0xe9 at offset"),
        (BODY.encode("utf-16-le"), "UTF-16 or UTF-32 without a byte-order mark"),
        (codecs.BOM_UTF16_LE + b"\x00\xd8s\x00", "not UTF-16 text"),
    ],
)
def test_other_encodings_are_named_errors(tmp_path, data, problem):
    path = _write(tmp_path, data)
    with pytest.raises(LabelCSVError, match="save it as UTF-8") as err:
        read_lp_csv(path)
    assert str(err.value).startswith(f"{path}: ") and problem in str(err.value)


@pytest.mark.parametrize(
    "cell, problem",
    [
        ("inf", "value 'inf' in row 4 (keypoint 'nose', column 'y') is not a finite number"),
        ("-inf", "value '-inf' in row 4 (keypoint 'nose', column 'y') is not a finite number"),
        ("1e400", "value '1e400' in row 4 (keypoint 'nose', column 'y') is not a finite number"),
        ("1_000", "non-numeric value '1_000' in row 4 (keypoint 'nose', column 'y')"),
        ("\u0661\u0662", "non-numeric value '\u0661\u0662' in row 4 (keypoint 'nose', column 'y')"),
        ("1\x00", "non-numeric value '1\\x00' in row 4 (keypoint 'nose', column 'y')"),
    ],
)
def test_values_float_takes_but_a_label_file_must_not_hold_are_refused(tmp_path, cell, problem):
    path = _write(tmp_path, BODY.replace("0,1.5,2.5,", f"0,1.5,{cell},").encode())
    with pytest.raises(LabelCSVError) as err:
        read_lp_csv(path)
    assert str(err.value).startswith(f"{path}: ") and problem in str(err.value), str(err.value)


def test_a_cell_over_the_csv_field_limit_is_a_named_error(tmp_path):
    path = _write(tmp_path, BODY.replace("0,1.5,", "0," + "1" * 131_073 + ",").encode())
    with pytest.raises(LabelCSVError, match=r"row 4, column 2: a cell of more than 131072 characters") as err:
        read_lp_csv(path)
    assert str(err.value).startswith(f"{path}: ")


@pytest.mark.parametrize("value", ["1.5", "-0.01", "2"])
def test_likelihood_outside_0_1_is_refused(tmp_path, value):
    path = _write(tmp_path, (HEADER + f"0,1,2,0.5,3,4,{value}\n").encode())
    with pytest.raises(
        LabelCSVError, match=rf"likelihood {float(value)!r} in row 4 \(keypoint 'paw'\) is outside \[0, 1\]"
    ):
        read_lp_csv(path)


def test_plain_numbers_blanks_and_nan_still_read(tmp_path):
    path = _write(tmp_path, (HEADER + "0, 1.5 ,.5,,nan,-2E+2,1\n\n1,5.,-0,0,,,\n").encode())
    table = read_lp_csv(path)
    np.testing.assert_array_equal(table.xy[0], [[1.5, 0.5], [np.nan, -200.0]])
    np.testing.assert_array_equal(table.likelihood, [[np.nan, 1.0], [0.0, np.nan]])


def test_errors_count_rows_as_file_lines(tmp_path):
    path = _write(tmp_path, (HEADER + "\n0,1,2,0.5,3,4,1\n1,1,x,0.5,3,4,1\n").encode())
    with pytest.raises(LabelCSVError, match=r"non-numeric value 'x' in row 6 \(keypoint 'nose', column 'y'\)"):
        read_lp_csv(path)


def test_a_folder_is_a_named_error(tmp_path):
    with pytest.raises(LabelCSVError, match="is a folder, not a label CSV"):
        read_lp_csv(tmp_path)
