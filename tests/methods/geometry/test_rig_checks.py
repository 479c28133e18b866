"""Rig sanity (`methods.geometry.rig_checks`, issue 36): real rigs pass, including telephoto cameras with
large distortion; each degenerate rig is named by camera and check, where the calibration is read."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from benchmark.synthetic.ensembles import CASES, RIGS, ring_rig
from methods.geometry import CalibrationError, read_calibration, write_calibration
from methods.geometry.camera import CameraRig
from methods.geometry.rig_checks import rig_problems, working_point


def _replace(rig: CameraRig, index: int, **fields) -> CameraRig:
    cams = list(rig)
    cams[index] = dataclasses.replace(cams[index], **fields)
    return CameraRig(tuple(cams))


@pytest.mark.parametrize(
    ("kwargs", "seed"),
    [
        *((RIGS[rig], seed) for rig, _, seed, _ in CASES.values()),  # every case of bench compare-eks / bench perf,
        # the telephoto speed case `extreme` (f = 1e5 px) among them
        (dict(focal=30000.0, size=(4000, 3000), distortion=(-4.0, 60.0, 0.01, -0.01, -500.0)), 0),  # nonlinear EKS
    ],
    ids=[*CASES, "telephoto-k3-500"],
)
def test_real_rigs_pass_and_the_working_point_is_where_the_cameras_look(kwargs, seed):
    rig = ring_rig(**kwargs, seed=seed)
    assert rig_problems(rig) == []
    np.testing.assert_allclose(working_point(rig), np.zeros(3), atol=0.2)  # the ring looks at the origin


def _matrix(rig, v, at: tuple[int, int], value: float) -> np.ndarray:
    k = rig[v].matrix.copy()
    k[at] = value
    return k


@pytest.mark.parametrize(
    ("make", "camera", "check"),
    [
        (lambda r: CameraRig(tuple(dataclasses.replace(c, tvec=np.zeros(3), rvec=c.rvec) for c in r)), "cam1",
         "camera centre"),
        (lambda r: CameraRig(tuple(dataclasses.replace(r[0], name=f"cam{i}") for i in range(3))), "cam1",
         "camera centre"),
        (lambda r: _replace(r, 2, dist=np.array([-5.8e200, 0, 0, 0, 0])), "cam2", "distortion"),
        (lambda r: _replace(r, 1, matrix=_matrix(r, 1, (0, 2), 1e300)), "cam1", "principal point"),
        (lambda r: _replace(r, 1, matrix=_matrix(r, 1, (0, 1), 1e300)), "cam1", "skew"),
        (lambda r: _replace(r, 0, rvec=np.array([1e300, 0.0, 0.0])), "cam0", "rotation"),
        (lambda r: _replace(r, 3, matrix=_matrix(r, 3, (0, 0), 1e-300)), "cam3", "focal length"),
    ],
    ids=["one-centre", "identical", "distortion", "principal-point", "skew", "rotation", "focal"],
)  # fmt: skip
def test_each_degenerate_rig_is_named_by_camera_and_check(make, camera, check, tmp_path):
    rig = make(ring_rig())
    problems = rig_problems(rig)
    assert problems and (problems[0].camera, problems[0].check) == (camera, check), problems
    path = tmp_path / "calibration.toml"
    write_calibration(rig, path)
    with pytest.raises(CalibrationError) as err:
        read_calibration(path)
    message = str(err.value)
    assert "\n" not in message and message.startswith(f"{path}: camera {camera!r}: {check}: ")
    assert "allow_degenerate_rig=true" in message
    with pytest.warns(UserWarning, match=check):
        assert len(read_calibration(path, allow_degenerate=True)) == len(rig)


def test_a_camera_no_other_sees_from_another_angle_fails_the_baseline_check():
    """Two cameras side by side 1 mm apart 3 m from the subject, beside a proper pair: the close ones pass with
    each other only if they subtend 0.5 deg; here 0.02 deg, and the ring's cameras are far round."""
    from benchmark.synthetic.ensembles import look_at_rvec

    base = ring_rig(n_cameras=2)
    rvec, tvec = look_at_rvec(np.array([3.0, 0.0, 0.0]))
    twin_r, twin_t = look_at_rvec(np.array([3.0, 0.001, 0.0]))
    a = dataclasses.replace(base[0], name="a", rvec=rvec, tvec=tvec)
    b = dataclasses.replace(base[0], name="b", rvec=twin_r, tvec=twin_t)
    problems = rig_problems(CameraRig((a, b)))
    assert {p.camera for p in problems} == {"a", "b"} and {p.check for p in problems} == {"baseline"}
    assert rig_problems(CameraRig((a, b, *base))) == []  # with the ring's cameras every view has a partner
