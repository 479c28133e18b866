"""Triangulation against known 3D points and OpenCV's triangulatePoints; NaN handling; frameworks."""

import itertools

import cv2
import numpy as np
import pytest
import torch

from methods.geometry import (
    RigArrays,
    nanmedian,
    reprojection_error,
    triangulate_dlt,
    triangulate_pairwise,
    undistort_points,
)
from tests.helpers.rigs import MILD, STRONG, points_in_view, ring_rig

TRIANGULATORS = {"dlt": triangulate_dlt, "pairwise": triangulate_pairwise}
DISTORTIONS = {"none": (0, 0, 0, 0, 0), "mild": MILD, "strong": STRONG, "radial": (-0.35, 0.15, 0.0, 0.0, -0.03)}


def _rel_error(estimate, truth):
    return np.linalg.norm(estimate - truth, axis=-1) / np.linalg.norm(truth, axis=-1).mean()


@pytest.mark.parametrize("method", TRIANGULATORS)
@pytest.mark.parametrize("kind", DISTORTIONS)
def test_noiseless_triangulation_recovers_truth(method, kind):
    rig = ring_rig(6, DISTORTIONS[kind])
    truth = points_in_view(300)
    estimate = TRIANGULATORS[method](rig.project(truth), RigArrays.from_rig(rig))
    assert _rel_error(estimate, truth).max() < 1e-6


@pytest.mark.parametrize("kind", DISTORTIONS)
def test_pairwise_matches_opencv_pairs_under_noise(kind):
    rig = ring_rig(4, DISTORTIONS[kind])
    cams = RigArrays.from_rig(rig)
    truth = points_in_view(200)
    uv = rig.project(truth) + np.random.default_rng(3).normal(scale=0.5, size=(200, 4, 2))
    xy = undistort_points(uv, cams)
    per_pair = triangulate_pairwise(uv, cams, reduce=False)
    for p, (i, j) in enumerate(itertools.combinations(range(4), 2)):
        proj = [np.hstack([rig[k].rotation_matrix, rig[k].tvec[:, None]]) for k in (i, j)]
        hom = cv2.triangulatePoints(proj[0], proj[1], xy[:, i].T, xy[:, j].T)
        expected = (hom[:3] / hom[3]).T
        assert _rel_error(per_pair[:, p], expected).max() < 1e-9
        unrefined = triangulate_pairwise(
            uv[:, [i, j]], RigArrays.from_rig(rig.subset([f"cam{i}", f"cam{j}"])), refine_steps=0
        )
        assert _rel_error(unrefined, expected).max() > 1e-6  # the refinement is what makes them equal
    np.testing.assert_allclose(triangulate_pairwise(uv, cams), np.median(per_pair, axis=1))


def test_nan_views_are_ignored_and_fewer_than_two_give_nan():
    rig = ring_rig(5, MILD)
    cams = RigArrays.from_rig(rig)
    truth = points_in_view(4)
    uv = rig.project(truth)
    uv[0, 1] = np.nan  # one view missing: still exact
    uv[1, [0, 2, 3]] = np.nan  # two views left: still exact
    uv[2, 1:] = np.nan  # one view left: NaN
    uv[3] = np.nan  # none: NaN
    for triangulate in TRIANGULATORS.values():
        estimate = triangulate(uv, cams)
        assert _rel_error(estimate[:2], truth[:2]).max() < 1e-6
        assert np.isnan(estimate[2:]).all()


def test_batched_shapes():
    rig = ring_rig(3, MILD)
    truth = points_in_view(24).reshape(2, 3, 4, 3)
    uv = rig.project(truth)
    assert uv.shape == (2, 3, 4, 3, 2)
    for triangulate in TRIANGULATORS.values():
        assert _rel_error(triangulate(uv, RigArrays.from_rig(rig)), truth).max() < 1e-6


def test_reprojection_error_is_zero_for_truth_and_measures_offsets():
    rig = ring_rig(3, STRONG)
    cams = RigArrays.from_rig(rig)
    truth = points_in_view(10)
    uv = rig.project(truth)
    np.testing.assert_allclose(reprojection_error(truth, uv, cams), 0.0, atol=1e-9)
    uv[:, 1, 0] += 3.0
    err = reprojection_error(truth, uv, cams)
    np.testing.assert_allclose(err[:, 1], 3.0, atol=1e-9)


def test_torch_pairwise_triangulation_is_differentiable_and_agrees():
    rig = ring_rig(4, MILD)
    truth = points_in_view(20)
    uv = rig.project(truth) + np.random.default_rng(0).normal(scale=0.3, size=(20, 4, 2))
    uv[3, 2] = np.nan
    ut = torch.tensor(uv, requires_grad=True)
    cams_t = RigArrays.from_rig(rig, like=ut)
    estimate = triangulate_pairwise(ut, cams_t)
    np.testing.assert_allclose(estimate.detach().numpy(), triangulate_pairwise(uv, RigArrays.from_rig(rig)), atol=1e-10)
    estimate.sum().backward()
    grad = ut.grad.numpy()
    assert np.isfinite(grad).all() and np.abs(grad).sum() > 0
    assert np.all(grad[3, 2] == 0)  # the NaN view does not take part
    dlt = triangulate_dlt(ut, cams_t)
    np.testing.assert_allclose(dlt.detach().numpy(), triangulate_dlt(uv, RigArrays.from_rig(rig)), atol=1e-10)


def test_jax_triangulation_agrees():
    jax = pytest.importorskip("jax")
    jax.config.update("jax_enable_x64", True)
    import jax.numpy as jnp

    rig = ring_rig(6, STRONG)
    truth = points_in_view(30)
    uv = rig.project(truth)
    uv[0, :4] = np.nan
    uj = jnp.asarray(uv)
    cams_j = RigArrays.from_rig(rig, like=uj)
    for triangulate in TRIANGULATORS.values():
        out = np.asarray(jax.jit(triangulate)(uj, cams_j))
        np.testing.assert_allclose(out, triangulate(uv, RigArrays.from_rig(rig)), atol=1e-10, equal_nan=True)


@pytest.mark.parametrize("n", [1, 2, 5, 6])
def test_nanmedian_matches_numpy(n):
    x = np.random.default_rng(n).normal(size=(50, n))
    x[::3, 0] = np.nan
    x[5] = np.nan
    with np.errstate(all="ignore"), pytest.warns(RuntimeWarning):
        expected = np.nanmedian(x, axis=-1)
    np.testing.assert_allclose(nanmedian(x, axis=-1), expected, equal_nan=True)
    np.testing.assert_allclose(nanmedian(torch.tensor(x), axis=-1).numpy(), expected, equal_nan=True)
    clean = np.nan_to_num(x)  # numpy without NaN takes the selection (np.partition) path
    np.testing.assert_array_equal(nanmedian(clean, axis=-1), np.median(clean, axis=-1))
    np.testing.assert_array_equal(nanmedian(clean.T, axis=0), np.median(clean, axis=-1))


def test_pairwise_matches_opencv_on_a_wide_noisy_rig():
    """2 px noise on 2,000 points (30,000 pair points): the safeguarded Newton reaches OpenCV's SVD point for
    all but ~0.06% of them (5 inverse-iteration steps, the earlier solver, missed 0.66%); the few left are
    ill-conditioned pairs whose SVD point lies far from the truth."""
    rig = ring_rig(6, MILD)
    cams = RigArrays.from_rig(rig)
    truth = points_in_view(2000)
    uv = rig.project(truth) + np.random.default_rng(4).normal(size=(2000, 6, 2)) * 2.0
    per_pair = triangulate_pairwise(uv, cams, reduce=False)
    xy = undistort_points(uv, cams)
    errors = []
    for p, (i, j) in enumerate(itertools.combinations(range(6), 2)):
        proj = [np.hstack([rig[k].rotation_matrix, rig[k].tvec[:, None]]) for k in (i, j)]
        hom = cv2.triangulatePoints(proj[0], proj[1], xy[:, i].T, xy[:, j].T)
        errors.append(_rel_error(per_pair[:, p], (hom[:3] / hom[3]).T))
    errors = np.concatenate(errors)
    assert np.mean(errors > 1e-9) < 2e-3 and np.median(errors) < 1e-12


def test_numpy_blocks_give_the_points_of_one_call_per_point_group():
    """Above `_CHUNK` points numpy input runs in equal blocks (31,001 points: three of 10,334 or fewer); every
    point, NaN views included, gets exactly what a small call on its own group gives, in input order."""
    rig = ring_rig(5, MILD)
    cams = RigArrays.from_rig(rig)
    rng = np.random.default_rng(4)
    uv = rig.project(points_in_view(31001, seed=3)) + rng.normal(0, 0.5, size=(31001, 5, 2))
    uv[rng.uniform(size=(31001, 5)) < 0.2] = np.nan
    whole = triangulate_pairwise(uv, cams)
    pieces = np.concatenate([triangulate_pairwise(uv[s : s + 997], cams) for s in range(0, 31001, 997)])
    np.testing.assert_array_equal(whole, pieces)
    per_pair = triangulate_pairwise(uv, cams, reduce=False)
    assert per_pair.shape == (31001, 10, 3)
    np.testing.assert_array_equal(per_pair[:997], triangulate_pairwise(uv[:997], cams, reduce=False))
