"""Nonlinear (calibrated) mvEKS: the camera Jacobian and the fast EKF against JAX / dynamax, numerical
health on an extreme rig, and accuracy against linear EKS on distorted rigs with known ground truth."""

import warnings

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import methods.postprocess as pp
from methods.geometry import RigArrays, project_points, triangulate_pairwise
from methods.postprocess import nonlinear_eks as ne
from methods.postprocess.linear_eks import observations, stack_views
from tests.helpers.synthetic_ensembles import make_ensemble, pixel_error, ring_rig, simulated_truth, smooth_trajectories

STRONG = (-0.35, 0.15, 0.002, -0.003, -0.03)
# a telephoto rig like the real ones that break float32: f = 30,000 px, large distortion coefficients
EXTREME = dict(focal=30000.0, size=(4000, 3000), distortion=(-4.0, 60.0, 0.01, -0.01, -500.0), radius=3.0)


def jax_cams(rig):
    return RigArrays(*(jnp.asarray(a) for a in RigArrays.from_rig(rig)))


@pytest.mark.parametrize("kwargs", [dict(distortion=STRONG), EXTREME], ids=["strong", "extreme"])
def test_projection_jacobian_matches_jacfwd(kwargs):
    rig = ring_rig(4, seed=3, **kwargs)
    cams = jax_cams(rig)
    cams = cams._replace(K=cams.K.at[:, 0, 1].set(3.0))  # a skew term too
    points = jnp.asarray(np.random.default_rng(0).uniform(-0.05, 0.05, size=(20, 3)))
    want = jax.vmap(jax.jacfwd(lambda p: project_points(p, cams)))(points)
    got = pp.projection_jacobian(points, cams)
    np.testing.assert_allclose(got, want, rtol=1e-10, atol=1e-10 * float(jnp.abs(want).max()))


def small_problem(rig, rng, T=120, K=2, extent=0.3, noise=1.0):
    points = smooth_trajectories(rng, T, K, extent)
    uv = np.swapaxes(rig.project(points), 1, 2)  # (T, V, K, 2)
    ens = make_ensemble(uv, rng, n_members=3, noise_px=noise, outlier_rate=0.0)
    return points, uv, ens


def test_information_form_ekf_nll_equals_dynamax_ekf():
    rng = np.random.default_rng(1)
    rig = ring_rig(4, distortion=STRONG, seed=1)
    _, _, ens = small_problem(rig, rng)
    preds = ens.preds.copy()
    preds[:, 30:40, 1, 0] = np.nan  # missing entries handled by both
    stats = pp.ensemble_stats(preds)
    cams = jax_cams(rig)
    tri = triangulate_pairwise(np.swapaxes(stats.median, 1, 2), RigArrays.from_rig(rig))
    x, r = stack_views(stats.median), stack_views(stats.var)
    obs = observations(x, r, x.shape[1])
    ref_nll, fast_nll = jax.jit(ne._ekf_nll), jax.jit(ne._fast_ekf_nll)
    for k in range(2):
        model = ne.NonlinearModel(*(jnp.asarray(a) for a in ne.fit_nonlinear_model(tri[:, k], np.zeros(3))))
        o = type(obs)(*(a[k] for a in obs))
        for s in (0.3, 1.0, 4.0):
            ref = float(ref_nll(cams, model, o, s))
            fast = float(fast_nll(cams, model, o, s))
            assert fast == pytest.approx(ref, rel=1e-9)


def test_information_form_smoother_equals_dynamax_smoother():
    rng = np.random.default_rng(4)
    rig = ring_rig(3, distortion=STRONG, seed=4)
    _, _, ens = small_problem(rig, rng, T=80)
    preds = ens.preds.copy()
    preds[:, 20:26, 0, 1] = np.nan
    stats = pp.ensemble_stats(preds)
    cams = jax_cams(rig)
    tri = triangulate_pairwise(np.swapaxes(stats.median, 1, 2), RigArrays.from_rig(rig))
    obs = observations(stack_views(stats.median), stack_views(stats.var), 80)
    ours, ref = jax.jit(ne._smooth), jax.jit(ne._dynamax_smooth)
    for k in range(2):
        model = ne.NonlinearModel(*(jnp.asarray(a) for a in ne.fit_nonlinear_model(tri[:, k], np.zeros(3))))
        o = type(obs)(*(a[k] for a in obs))
        for s in (0.5, 3.0):
            got, want = ours(cams, model, o, s), ref(cams, model, o, s)
            assert float(got.nll) == pytest.approx(float(want.nll), rel=1e-9)
            np.testing.assert_allclose(got.latent, want.latent, rtol=0, atol=1e-9 * float(np.abs(want.latent).max()))
            np.testing.assert_allclose(got.latent_var, want.latent_var, rtol=1e-6)
            np.testing.assert_allclose(got.mean, want.mean, rtol=0, atol=1e-7)  # px
            np.testing.assert_allclose(got.var, want.var, rtol=1e-6)


def test_extreme_focal_length_and_distortion_stay_finite_and_accurate():
    rng = np.random.default_rng(2)
    rig = ring_rig(4, seed=2, **EXTREME)
    points, uv, ens = small_problem(rig, rng, T=150, K=2, extent=0.01, noise=3.0)
    assert np.ptp(uv, axis=(0, 2)).max() > 100  # the motion spans hundreds of pixels
    preds = ens.preds.astype(np.float32)  # float32 input must not leak into the computation
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        res = pp.eks_nonlinear(preds, None, rig, inflate=True)
    for name in ("mean", "var", "points3d", "s", "nll"):
        value = getattr(res, name)
        assert value.dtype == np.float64 and np.all(np.isfinite(value)), name
    assert pixel_error(res.mean, uv) < 0.8 * pixel_error(res.ens_median, uv)
    err3d = np.linalg.norm(res.points3d - points, axis=-1).mean()
    assert err3d < 0.1 * np.linalg.norm(np.diff(points, axis=0), axis=-1).sum(0).mean()


@pytest.fixture(scope="module")
def chickadee():
    truth = simulated_truth("synth-chickadee", 0, 300)
    K = slice(0, 6)
    uv, vis, p3 = truth.uv[:, :, K], truth.visible[:, :, K], truth.points3d[:, K]
    ens = make_ensemble(
        uv,
        np.random.default_rng(0),
        n_members=3,
        noise_px=1.0,
        visible=vis,
        outlier_rate=0.06,
        outlier_px=8.0,
        outlier_view=2,
    )
    return truth.rig, uv, p3, ens


def test_nonlinear_beats_linear_on_a_distorted_rig(chickadee):
    rig, uv, p3, ens = chickadee
    assert max(abs(c.dist[0]) for c in rig) > 0.15  # strong radial distortion
    lin = pp.eks_linear(ens.preds, ens.likelihood, inflate=False)
    nl = pp.eks_nonlinear(ens.preds, ens.likelihood, rig, inflate=False)
    assert pixel_error(nl.mean, uv) < 0.9 * pixel_error(lin.mean, uv)
    nl_inf = pp.eks_nonlinear(ens.preds, ens.likelihood, rig, inflate=True)
    assert pixel_error(nl_inf.mean, uv) < pixel_error(nl.mean, uv)
    assert pixel_error(nl_inf.mean, uv) < pixel_error(pp.pairwise_triangulation(ens.preds, None, rig).mean, uv)
    # outliers sit in view 2 only: inflation finds them (the ensemble spread underestimates the
    # median's error in this generator, so some clean entries are inflated too)
    inflated = np.any(nl_inf.var > 1.5 * nl.var, axis=-1)
    assert inflated[ens.outlier].mean() > 0.7
    assert inflated[ens.outlier].mean() > 2 * inflated[:, 2][~ens.outlier[:, 2]].mean()
    # 3D latent close to the truth (world units: mm), better than triangulating the median
    tri = pp.pairwise_triangulation(ens.preds, None, rig)
    err = lambda p: np.nanmean(np.linalg.norm(p - p3, axis=-1))  # noqa: E731
    assert err(nl_inf.points3d) < err(tri.points3d)


def test_each_view_gets_its_own_ensemble_variance(chickadee):
    rig, uv, _, ens = chickadee
    preds = ens.preds.copy()
    noisy = np.random.default_rng(5).normal(size=preds[:, :, 0].shape) * 20.0
    preds[:, :, 0] = preds[:, :, 0] + noisy  # camera 0: huge ensemble variance
    res = pp.eks_nonlinear(preds, None, rig, inflate=False)
    extra = res.var - res.ens_var  # the latent part J P J^T, the same order in every view
    assert np.all(extra > 0)
    assert np.median(res.var[:, 1:]) < 0.05 * np.median(res.var[:, 0])  # not camera 0's variance


def test_missing_views_and_frames_give_finite_output_with_large_variance(chickadee):
    rig, uv, _, ens = chickadee
    preds = ens.preds.copy()
    preds[:, 50:80, 3, 1] = np.nan
    preds[:, 150:160] = np.nan
    preds[:, :, 4, 5] = np.nan  # a view that never sees keypoint 5
    res = pp.eks_nonlinear(preds, None, rig, inflate=True)
    assert np.all(np.isfinite(res.mean)) and np.all(np.isfinite(res.var)) and np.all(np.isfinite(res.points3d))
    seen = np.ones(res.var.shape[1:], bool)
    seen[4, 5] = False
    assert np.all(res.var[150:160][:, seen] > 2 * np.median(res.var, axis=0)[seen])
    assert np.all(res.var[:, 4, 5] >= np.nanmax(res.ens_var[:, :, 5]))  # never seen: the worst variance
    assert pixel_error(res.mean[50:80, 3, 1], uv[50:80, 3, 1]) < 3.0  # the other views place it
    assert pixel_error(res.mean[:, 4, 5], uv[:, 4, 5]) < 3.0


def test_nonlinear_needs_a_matching_rig(chickadee):
    rig, _, _, ens = chickadee
    with pytest.raises(ValueError, match="cameras"):
        pp.eks_nonlinear(ens.preds[:, :, :3], None, rig)
