"""Anipose calibration TOML round trip, camera order, and errors."""

import numpy as np
import pytest

from methods.geometry import CalibrationError, Camera, CameraRig, read_calibration, write_calibration
from tests.helpers.rigs import STRONG, ring_rig


def test_round_trip_is_exact(tmp_path):
    rig = ring_rig(6, STRONG)
    write_calibration(rig, tmp_path / "calibration.toml")
    back = read_calibration(tmp_path / "calibration.toml")
    assert back.equals(rig) and back.metadata == {"adjusted": False}


def test_twelve_cameras_keep_numeric_order(tmp_path):
    rig = ring_rig(12)
    path = tmp_path / "calibration.toml"
    write_calibration(rig, path)
    # Reorder the sections textually: cam_10, cam_11 first, then cam_0..cam_9 (a lexical sort would misplace them).
    blocks = path.read_text().split("\n[")
    text = blocks[0] + "".join("\n[" + b for b in sorted(blocks[1:]))
    path.write_text(text)
    back = read_calibration(path)
    assert back.names == [f"cam{i}" for i in range(12)]
    assert back.equals(rig)


def test_views_select_and_order(tmp_path):
    rig = ring_rig(4)
    write_calibration(rig, tmp_path / "c.toml")
    sub = read_calibration(tmp_path / "c.toml", views=["cam3", "cam1"])
    assert sub.names == ["cam3", "cam1"]
    np.testing.assert_array_equal(sub[0].matrix, rig["cam3"].matrix)
    with pytest.raises(CalibrationError, match=r"c\.toml.*\['top'\]"):
        read_calibration(tmp_path / "c.toml", views=["cam0", "top"])


def test_missing_key_and_bad_values_are_named(tmp_path):
    rig = ring_rig(2)
    path = tmp_path / "calibration.toml"
    write_calibration(rig, path)
    text = path.read_text()
    path.write_text(text.replace("translation", "translationX", 1))
    with pytest.raises(CalibrationError, match=r"calibration\.toml.*\[cam_0\].*translation"):
        read_calibration(path)
    path.write_text(text.replace("matrix = [", "matrix = [[1.0, 2.0], ", 1))
    with pytest.raises(CalibrationError, match=r"calibration\.toml.*cam_0"):
        read_calibration(path)
    path.write_text("not [ toml")
    with pytest.raises(CalibrationError, match="not valid TOML"):
        read_calibration(path)
    with pytest.raises(CalibrationError, match="not found"):
        read_calibration(tmp_path / "missing.toml")


def test_short_distortion_is_zero_padded():
    cam = Camera("a", (10, 10), np.eye(3), [0.1, 0.01], np.zeros(3), np.zeros(3))
    np.testing.assert_array_equal(cam.dist, [0.1, 0.01, 0, 0, 0])
    with pytest.raises(ValueError, match="duplicate"):
        CameraRig((cam, cam))
