"""Anipose's triangulation (`methods.postprocess.anipose`, issue 35): the analytic Jacobian against finite
differences, the fit against an independent per-point minimiser, the limb-length and smoothness terms doing
what they say, and (slow, in aniposelib's own venv) the fit against aniposelib's ``triangulate_optim`` on the
DANNCE rig and the SLEAP session."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import cv2
import numpy as np
import pytest
import scipy.optimize

import methods.postprocess as pp
from methods.geometry import Camera, CameraRig, RigArrays, triangulate_dlt
from methods.postprocess.anipose import AniposeFit, fit_anipose

SAMPLE = Path(__file__).resolve().parents[3] / "benchmark" / "sample_data"
# the Anipose tool's defaults (its config's `triangulation` section), which postprocess=anipose uses
ANIPOSE_TOOL = {
    "scale_smooth": 2.0,
    "scale_length": 2.0,
    "scale_length_weak": 1.0,
    "reproj_error_threshold": 5.0,
    "n_deriv_smooth": 3,
}


def _rig(n: int = 4) -> CameraRig:
    cams = []
    for i in range(n):
        a = 2 * np.pi * i / n
        R = np.array([[np.cos(a), 0, -np.sin(a)], [0, 1, 0], [np.sin(a), 0, np.cos(a)]])
        K = [[900, 2.0, 330], [0, 880, 250], [0, 0, 1]]
        cams.append(
            Camera(f"c{i}", (640, 480), K, [-0.1, 0.02, 0.001, -0.001, 0], cv2.Rodrigues(R)[0].ravel(), [5, -3, 400])
        )
    return CameraRig(tuple(cams))


def _walk(T: int, K: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return 30 * rng.normal(size=(1, K, 3)) + np.cumsum(rng.normal(scale=0.5, size=(T, 1, 3)), axis=0)


def test_the_jacobian_is_the_residuals_derivative():
    rig, rng = _rig(), np.random.default_rng(1)
    points = _walk(6, 3)
    uv = rig.project(points) + rng.normal(scale=2.0, size=(6, 3, 4, 2))
    uv[2, 1, 3] = np.nan
    for loss, n_deriv in (("soft_l1", 1), ("huber", 1), ("linear", 1), ("soft_l1", 3)):
        fit = AniposeFit(
            uv,
            RigArrays.from_rig(rig),
            np.array([[0, 1], [1, 2]]),
            np.array([[0, 2]]),
            smooth_weight=0.7,
            scale_length=2.0,
            scale_length_weak=0.5,
            threshold=3.0,
            loss=loss,
            n_deriv=n_deriv,
        )
        x = np.r_[(points + rng.normal(size=points.shape)).ravel(), 25.0, 30.0, 40.0]
        dense = fit.jacobian(x).toarray()
        step = 1e-6
        numeric = np.stack(
            [(fit.residuals(x + step * e) - fit.residuals(x - step * e)) / (2 * step) for e in np.eye(len(x))], axis=1
        )
        np.testing.assert_allclose(dense, numeric, atol=1e-5 * np.abs(numeric).max())


def test_without_smoothing_each_point_is_its_own_robust_fit():
    """scale_smooth=0 and no limbs: the problem splits into one robust reprojection fit per point, solved here
    independently (BFGS on the same cost) from the truth."""
    rig, rng = _rig(), np.random.default_rng(2)
    points = _walk(12, 2)  # 24 points: Anipose fits from 20 on
    uv = rig.project(points) + rng.normal(scale=1.0, size=(12, 2, 4, 2))
    uv[:, 0, 2] += 40.0  # one view far off: the robust loss discounts it
    fitted, info = fit_anipose(uv, rig, scale_smooth=0.0, ftol=1e-14)
    assert "start_only" not in info
    cams = RigArrays.from_rig(rig)
    threshold = 15.0

    def cost(p, obs):
        e = np.abs(obs - rig.project(p))
        r = 2 * threshold * (np.sqrt(1 + e / threshold) - 1)
        return np.sum(r**2)

    for t in range(12):
        for k in range(2):
            best = scipy.optimize.minimize(cost, points[t, k], args=(uv[t, k],), method="BFGS", options={"gtol": 1e-10})
            np.testing.assert_allclose(fitted[t, k], best.x, atol=1e-4)
    dlt = np.asarray(triangulate_dlt(uv, cams))
    assert (
        np.linalg.norm(fitted[:, 0] - points[:, 0], axis=-1).mean()
        < np.linalg.norm(dlt[:, 0] - points[:, 0], axis=-1).mean()
    )


def test_limb_lengths_and_smoothness_do_what_they_say():
    rig, rng = _rig(), np.random.default_rng(3)
    T = 60
    base = _walk(T, 1, seed=4)
    angle = np.linspace(0, np.pi, T)
    tip = base[:, 0] + 20.0 * np.stack([np.cos(angle), np.sin(angle), 0 * angle], -1)  # a limb of length 20
    points = np.stack([base[:, 0], tip], axis=1)
    uv = rig.project(points) + rng.normal(scale=3.0, size=(T, 2, 4, 2))
    free, _ = fit_anipose(uv, rig, scale_smooth=0.0)
    held, _ = fit_anipose(uv, rig, constraints=[[0, 1]], scale_smooth=0.0, scale_length=20.0)
    length = lambda p: np.linalg.norm(p[:, 0] - p[:, 1], axis=-1)  # noqa: E731
    assert length(held).std() < 0.5 * length(free).std()
    assert abs(np.median(length(held)) - 20.0) < 1.0
    smooth, _ = fit_anipose(uv, rig, scale_smooth=4.0)
    jitter = lambda p: np.abs(np.diff(p, n=2, axis=0)).mean()  # noqa: E731
    assert jitter(smooth) < 0.5 * jitter(free)
    assert np.linalg.norm(smooth - points, axis=-1).mean() < np.linalg.norm(free - points, axis=-1).mean()


def test_the_post_processor_reprojects_its_fit_and_names_bad_constraints():
    rig = _rig()
    points = _walk(30, 3)
    uv = rig.project(points)
    preds = np.swapaxes(uv, 1, 2)[None] + np.random.default_rng(5).normal(scale=0.5, size=(3, 30, 4, 3, 2))
    res = pp.anipose_triangulation(preds, None, rig, scale_smooth=0.0)  # Anipose's default smoothing biases a walk
    assert res.points3d.shape == (30, 3, 3)
    np.testing.assert_allclose(np.swapaxes(res.mean, 1, 2), rig.project(res.points3d), atol=1e-9)
    assert np.linalg.norm(res.points3d - points, axis=-1).mean() < 0.2
    with pytest.raises(ValueError, match="constraint"):
        pp.anipose_triangulation(preds, None, rig, constraints=[[0, 7]])


def _dannce():
    from benchmark.convert import read_session

    session = read_session(SAMPLE / "dannce-markerless_mouse_1" / "label3d_dannce.mat")
    return session.rig, session.points3d


@pytest.mark.slow
def test_the_fit_matches_aniposelib_on_the_dannce_rig_and_the_sleap_session():
    """Within 1% of the animal's extent (median) of aniposelib's triangulate_optim on the same inputs: the DANNCE
    rig with 3 px noise on its projected 3D labels and one camera's extrinsics perturbed, and the SLEAP session's
    predictions with its skeleton as limb constraints."""
    from benchmark.convert import read_session
    from benchmark.peer_anipose import peer_available, run_peer_anipose

    if not peer_available():
        pytest.skip("aniposelib's venv is not built: scripts/peer-anipose.sh setup")
    rig, truth = _dannce()
    uv = rig.project(truth) + np.random.default_rng(0).normal(scale=3.0, size=(*truth.shape[:2], len(rig), 2))
    moved = dataclasses.replace(rig[2], rvec=rig[2].rvec + [0.02, -0.01, 0.015], tvec=rig[2].tvec + [3.0, -2.0, 1.0])
    rig = CameraRig(tuple(moved if i == 2 else c for i, c in enumerate(rig)))
    session = read_session(SAMPLE / "sleap-minimal-session" / "min_session.slp", individual="track_0")
    sleap_uv = np.stack([next(iter(session.members.values()))[v].xy for v in session.views], axis=2)
    cases = [
        ("dannce", uv, rig, [[0, 1], [1, 2], [3, 4]], truth),
        ("sleap", sleap_uv, session.rig, session.edges, None),
    ]
    for name, points, case_rig, limbs, reference in cases:
        for settings in ({}, ANIPOSE_TOOL):  # aniposelib's function defaults, and the Anipose tool's (postprocess)
            ours, _ = fit_anipose(points, case_rig, limbs, **settings)
            peer = run_peer_anipose(points, case_rig, limbs, settings=settings)["points3d"]
            shape = reference if reference is not None else ours
            extent = np.nanmedian([np.linalg.norm(np.nanmax(p, 0) - np.nanmin(p, 0)) for p in shape])
            gap = np.linalg.norm(ours - peer, axis=-1)
            assert np.nanmedian(gap) < 0.01 * extent, (name, settings, np.nanmedian(gap), extent)
