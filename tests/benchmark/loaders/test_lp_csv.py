"""Lightning Pose / DLC CSV reader and writer: real files, round trips, and every error path."""

from __future__ import annotations

import csv

import numpy as np
import pytest

from benchmark.loaders import DatasetFileNotFoundError, LabelCSVError, LabelTable, read_lp_csv, write_lp_csv


def _raw(path):
    with open(path, newline="") as f:
        return list(csv.reader(f))


def test_reads_mirror_mouse_labels(sample_data):
    path = sample_data / "mirror-mouse-example" / "CollectedData.csv"
    table = read_lp_csv(path)
    raw = _raw(path)
    assert len(table.index) == 90 and table.index[0] == "labeled-data/img01.png"
    assert len(table.keypoints) == 17 and table.keypoints[0] == "paw1LH_top"
    assert sum(k.endswith("_top") for k in table.keypoints) == 8
    assert table.column_order == ("x", "y") and table.likelihood is None and table.scorer == "rick"
    # oracle: the raw cells of every row (empty = NaN)
    expected = np.array([[float(c) if c else np.nan for c in row[1:]] for row in raw[3:]])
    np.testing.assert_array_equal(table.xy.reshape(90, -1), expected)
    assert np.isnan(table.xy[0, table.keypoints.index("tailBase_top")]).all()


def test_reads_ensemble_predictions(sample_data):
    files = sorted((sample_data / "ensembles" / "mirror-mouse-separate").glob("*.csv"))
    assert len(files) == 10
    for path in files:
        table = read_lp_csv(path)
        assert table.keypoints == ["paw1LH", "paw2LF", "paw3RF", "paw4RH"]
        assert table.index[:3] == ["0", "1", "2"] and len(table.index) == 501
        assert table.column_order == ("x", "y", "likelihood")
        row = _raw(path)[3 + 250]
        np.testing.assert_array_equal(table.xy[250, 2], [float(row[7]), float(row[8])])
        assert table.likelihood[250, 2] == float(row[9])


def test_round_trip_is_byte_identical_on_real_labels(sample_data, tmp_path):
    src = sample_data / "mirror-mouse-example" / "CollectedData.csv"
    out = write_lp_csv(tmp_path / "copy.csv", read_lp_csv(src))
    assert out.read_bytes() == src.read_bytes()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["copy.csv"]  # no temp files left


def test_round_trip_keeps_eks_and_visible_columns_in_order(tmp_path):
    rng = np.random.default_rng(1)
    n, k = 6, 2
    order = (
        "x",
        "y",
        "likelihood",
        "x_ens_median",
        "y_ens_median",
        "x_ens_var",
        "y_ens_var",
        "x_posterior_var",
        "y_posterior_var",
        "visible",
    )
    extra = {c: rng.normal(size=(n, k)) for c in order if c.startswith(("x_", "y_"))}
    xy = rng.normal(size=(n, k, 2)) * 1e3
    xy[2, 1] = np.nan
    table = LabelTable(
        [str(i) for i in range(n)],
        ["a", "b"],
        xy,
        likelihood=rng.uniform(size=(n, k)),
        visible=rng.uniform(size=(n, k)) > 0.5,
        extra=extra,
        scorer="eks",
        coords=order,
    )
    back = read_lp_csv(write_lp_csv(tmp_path / "eks.csv", table))
    assert back.column_order == order and back.keypoints == ["a", "b"] and back.scorer == "eks"
    np.testing.assert_array_equal(back.xy, xy)  # bit-exact, NaN kept
    np.testing.assert_array_equal(back.likelihood, table.likelihood)
    np.testing.assert_array_equal(back.visible, table.visible)
    for c in extra:
        np.testing.assert_array_equal(back.extra[c], extra[c])
    assert _raw(tmp_path / "eks.csv")[2][1:11] == list(order)


def test_three_column_index_is_joined(tmp_path):
    path = tmp_path / "dlc.csv"
    path.write_text(
        "scorer,,,me,me\nbodyparts,,,nose,nose\ncoords,,,x,y\n"
        "labeled-data,sess_top,img1.png,1.5,2.5\nlabeled-data,sess_top,img2.png,,\n"
    )
    table = read_lp_csv(path)
    assert table.index == ["labeled-data/sess_top/img1.png", "labeled-data/sess_top/img2.png"]
    np.testing.assert_array_equal(table.xy[:, 0], [[1.5, 2.5], [np.nan, np.nan]])


@pytest.mark.parametrize(
    "text, problem",
    [
        ("scorers,a,a\nbodyparts,n,n\ncoords,x,y\n0,1,2\n", "header row 1 must start with 'scorer'"),
        ("scorer,a,a\nbodyparts,n,n\n", "expected the 3-row header"),
        ("scorer,a,a\ncoords,x,y\nbodyparts,n,n\n0,1,2\n", "header row 2 must start with 'bodyparts'"),
        ("scorer,a,a\nbodyparts,n,m\ncoords,x,y\n0,1,2\n", "keypoint 'n' has a 'x' column but no 'y' column"),
        ("scorer,a,a,a\nbodyparts,n,n,m\ncoords,x,y,y\n0,1,2,3\n", "keypoint 'm' has a 'y' column but no 'x'"),
        (
            "scorer,a,a\nbodyparts,n,n\ncoords,x,y\n0,1,abc\n",
            "non-numeric value 'abc' in row 4 (keypoint 'n', column 'y')",
        ),
        ("scorer,a,a\nbodyparts,n,n\ncoords,x,y\n0,1,2,3\n", "row 4 has 4 cells but the header has 3"),
        (
            "scorer,a,a,a,a,a\nbodyparts,n,n,n,m,m\ncoords,x,y,likelihood,x,y\n0,1,2,1,3,4\n",
            "keypoint 'm' has columns ['x', 'y']",
        ),
        ("scorer,a,a,a\nbodyparts,n,n,n\ncoords,x,y,x\n0,1,2,3\n", "keypoint 'n' has column 'x' twice"),
        ("scorer,a,a,a\nbodyparts,n,n,n\ncoords,x,y,visible\n0,1,2,maybe\n", "visible value 'maybe'"),
    ],
)
def test_bad_csv_errors_name_file_and_problem(tmp_path, text, problem):
    path = tmp_path / "bad.csv"
    path.write_text(text)
    with pytest.raises(LabelCSVError) as err:
        read_lp_csv(path)
    assert str(path) in str(err.value) and problem in str(err.value)


def test_missing_csv_is_file_not_found(tmp_path):
    with pytest.raises(DatasetFileNotFoundError, match="label CSV not found"):
        read_lp_csv(tmp_path / "nope.csv")
    with pytest.raises(FileNotFoundError):  # also a FileNotFoundError for generic handlers
        read_lp_csv(tmp_path / "nope.csv")


def test_empty_cells_are_nan_and_visible_parses_words(tmp_path):
    path = tmp_path / "v.csv"
    path.write_text("scorer,a,a,a\nbodyparts,n,n,n\ncoords,x,y,visible\n0,,,False\n1,3,4,True\n2,5,6,1\n")
    table = read_lp_csv(path)
    assert np.isnan(table.xy[0, 0]).all()
    assert table.visible[:, 0].tolist() == [False, True, True]


def test_select_keypoints_reorders_and_names_missing():
    table = LabelTable(["0"], ["a", "b"], np.arange(4.0).reshape(1, 2, 2), likelihood=np.ones((1, 2)))
    picked = table.select_keypoints(["b", "a"])
    np.testing.assert_array_equal(picked.xy[0], [[2, 3], [0, 1]])
    with pytest.raises(KeyError, match=r"\['c'\]"):
        table.select_keypoints(["c"])
