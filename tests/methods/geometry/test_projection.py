"""Projection and undistortion against OpenCV, in numpy, torch and JAX."""

import cv2
import numpy as np
import pytest
import torch

from methods.geometry import RigArrays, project_points, rodrigues, undistort_points, world_to_camera
from tests.helpers.rigs import MILD, STRONG, points_in_view, ring_rig

DISTORTIONS = {"none": (0, 0, 0, 0, 0), "mild": MILD, "strong": STRONG, "radial": (-0.35, 0.15, 0.0, 0.0, -0.03)}


@pytest.mark.parametrize("kind", DISTORTIONS)
def test_projection_matches_opencv(kind):
    rig = ring_rig(6, DISTORTIONS[kind])
    points = points_in_view(500)
    uv = rig.project(points)
    assert uv.shape == (500, 6, 2)
    for v, cam in enumerate(rig):
        expected, _ = cv2.projectPoints(points, cam.rvec, cam.tvec, cam.matrix, cam.dist)
        np.testing.assert_allclose(uv[:, v], expected[:, 0], rtol=0, atol=1e-6)


def test_rodrigues_matches_opencv_and_is_finite_at_zero():
    rng = np.random.default_rng(0)
    for rvec in [*rng.normal(size=(20, 3)), np.zeros(3), np.full(3, 1e-9)]:
        expected, _ = cv2.Rodrigues(rvec)
        np.testing.assert_allclose(rodrigues(rvec), expected, atol=1e-12)
    rvec = torch.zeros(3, dtype=torch.float64, requires_grad=True)
    rodrigues(rvec).sum().backward()
    assert torch.isfinite(rvec.grad).all()


@pytest.mark.parametrize("kind", DISTORTIONS)
def test_undistort_matches_opencv_and_inverts_projection(kind):
    rig = ring_rig(4, DISTORTIONS[kind])
    cams = RigArrays.from_rig(rig)
    points = points_in_view(400)
    uv = rig.project(points)
    xy = undistort_points(uv, cams)
    cam_xyz = world_to_camera(points, cams)
    np.testing.assert_allclose(xy, cam_xyz[..., :2] / cam_xyz[..., 2:], rtol=0, atol=1e-10)
    criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    for v, cam in enumerate(rig):
        expected = cv2.undistortPoints(uv[:, v][:, None], cam.matrix, cam.dist, criteria=criteria)
        np.testing.assert_allclose(xy[:, v], expected[:, 0], rtol=0, atol=1e-8)


def test_nan_stays_nan():
    rig = ring_rig(3, MILD)
    uv = rig.project(points_in_view(5))
    uv[2, 1] = np.nan
    xy = undistort_points(uv, RigArrays.from_rig(rig))
    assert np.isnan(xy[2, 1]).all() and np.isfinite(np.delete(xy.reshape(-1, 2), 2 * 3 + 1, axis=0)).all()


def test_torch_projection_agrees_and_is_differentiable():
    rig = ring_rig(6, STRONG)
    points = points_in_view(50)
    expected = rig.project(points)
    pt = torch.tensor(points, requires_grad=True)
    uv = project_points(pt, RigArrays.from_rig(rig, like=pt))
    np.testing.assert_allclose(uv.detach().numpy(), expected, atol=1e-9)
    uv.sum().backward()
    # finite-difference check of d(sum uv)/dX for one point
    eps = 1e-6
    bumped = points.copy()
    bumped[0, 0] += eps
    fd = (rig.project(bumped).sum() - expected.sum()) / eps
    assert pt.grad[0, 0].item() == pytest.approx(fd, rel=1e-4)


def test_jax_projection_agrees_under_jit():
    jax = pytest.importorskip("jax")
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    rig = ring_rig(6, STRONG)
    points = points_in_view(50)
    pj = jnp.asarray(points)
    uv = jax.jit(project_points)(pj, RigArrays.from_rig(rig, like=pj))
    np.testing.assert_allclose(np.asarray(uv), rig.project(points), atol=1e-9)
    xy = jax.jit(undistort_points)(uv, RigArrays.from_rig(rig, like=pj))
    np.testing.assert_allclose(
        np.asarray(xy), undistort_points(rig.project(points), RigArrays.from_rig(rig)), atol=1e-12
    )


def test_float32_input_keeps_float32():
    rig = ring_rig(2, MILD)
    points = points_in_view(4).astype(np.float32)
    uv = project_points(points, RigArrays.from_rig(rig, like=points))
    assert uv.dtype == np.float32
    np.testing.assert_allclose(uv, rig.project(points.astype(np.float64)), atol=1e-2)


@pytest.mark.parametrize("kind", ["mild", "strong"])
def test_torch_undistortion_gradient_is_the_inverse_jacobian(kind):
    # torch iterates without a graph and records one Newton step from the solution (implicit gradient): the
    # values equal the numpy path's, the gradient equals finite differences of the numpy undistortion and
    # gradcheck passes in float64
    rig = ring_rig(3, DISTORTIONS[kind])
    cams = RigArrays.from_rig(rig)
    uv = rig.project(points_in_view(20))
    ut = torch.tensor(uv, requires_grad=True)
    xy = undistort_points(ut, RigArrays.from_rig(rig, like=ut))
    np.testing.assert_allclose(xy.detach().numpy(), undistort_points(uv, cams), rtol=0, atol=1e-12)
    (xy[..., 0] * 2.0 + xy[..., 1]).sum().backward()
    eps = 1e-4
    for index in [(0, 0, 0), (7, 1, 1), (19, 2, 0)]:
        hi, lo = uv.copy(), uv.copy()
        hi[index] += eps
        lo[index] -= eps
        f = lambda a: (undistort_points(a, cams)[..., 0] * 2.0 + undistort_points(a, cams)[..., 1]).sum()  # noqa: E731
        assert ut.grad[index].item() == pytest.approx((f(hi) - f(lo)) / (2 * eps), rel=1e-6)
    small = torch.tensor(uv[:3], requires_grad=True)
    tcams = RigArrays.from_rig(rig, like=small)
    assert torch.autograd.gradcheck(lambda a: undistort_points(a, tcams), (small,))
