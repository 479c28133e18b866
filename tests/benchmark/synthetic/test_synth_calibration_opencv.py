"""The geometry against OpenCV on the calibration TOMLs the renderer writes (distorted real-like rigs)."""

import cv2
import numpy as np
import pytest

from benchmark.synthetic import make_dataset
from methods.geometry import RigArrays, read_calibration, triangulate_dlt, triangulate_pairwise
from tests.helpers.synth_configs import load_config


@pytest.mark.parametrize("name", ["synth-fly", "synth-chickadee"])
def test_written_calibration_matches_opencv(name, tmp_path):
    cfg = load_config(name)
    make_dataset(cfg, tmp_path / name, seed=3, progress=False)
    rig = read_calibration(tmp_path / name / "calibration.toml", views=list(cfg.views))
    with np.load(tmp_path / name / "ground_truth" / "labeled.npz") as gt:
        points = gt["points3d"].reshape(-1, 3)
    uv = rig.project(points)  # (N, V, 2)
    for v, cam in enumerate(rig):
        expected, _ = cv2.projectPoints(points, cam.rvec, cam.tvec, cam.matrix, cam.dist)
        np.testing.assert_allclose(uv[:, v], expected[:, 0], rtol=0, atol=1e-6)
    assert np.abs(rig[0].dist).max() > 0  # the rig really is distorted
    scale = np.linalg.norm(points - points.mean(axis=0), axis=-1).mean()
    for triangulate in (triangulate_dlt, triangulate_pairwise):
        estimate = triangulate(uv, RigArrays.from_rig(rig))
        assert np.linalg.norm(estimate - points, axis=-1).max() / scale < 1e-6
