"""Ray intersection, tiled rasterization, limb kinematics and rig construction of the renderer."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.synthetic.primitives import (
    Capsules,
    Ellipsoids,
    Scene,
    Texture,
    capsule_t,
    ellipsoid_t,
    frame_rotation,
    intersect,
    surface_shading,
)
from benchmark.synthetic.rays import camera_rays, grid_uv, tile_rays
from benchmark.synthetic.render import rasterize
from benchmark.synthetic.rigs import check_distortion, make_camera
from benchmark.synthetic.skeleton import two_link_ik
from methods.geometry import CameraRig, RigArrays, project_points


def _random_rotations(rng, n):
    return frame_rotation(rng.normal(size=(n, 3)), rng.normal(size=(n, 3)))


def _inside_capsule(p, a, b, r):
    ba = b - a
    s = np.clip(np.sum((p - a) * ba, -1) / np.sum(ba * ba, -1), 0, 1)
    return np.linalg.norm(p - a - s[..., None] * ba, axis=-1) < r


def _inside_ellipsoid(p, c, rot, axes):
    q = np.einsum("...ji,...j->...i", rot, p - c) / axes
    return np.sum(q * q, -1) < 1


def _bisection_oracle(origin, d, inside, t_max, n=4000):
    """First t where ``inside(origin + t d)``: dense samples, then 60 bisection steps (inf = no sample inside)."""
    ts = np.linspace(0, t_max, n)
    flags = inside(origin + ts[:, None, None] * d[None])  # (n, R)
    out = np.full(d.shape[0], np.inf)
    for r in np.flatnonzero(flags.any(0)):
        k = np.argmax(flags[:, r])
        lo, hi = ts[k - 1], ts[k]
        for _ in range(60):
            mid = 0.5 * (lo + hi)
            if inside((origin + mid * d[r])[None, None])[0, 0]:
                hi = mid
            else:
                lo = mid
        out[r] = hi
    return out


def test_capsule_hits_match_a_bisection_oracle():
    rng = np.random.default_rng(0)
    origin = np.array([0.3, -0.2, -10.0])
    for _ in range(5):
        a = rng.normal(size=3)
        b = a + rng.normal(size=3)
        r = rng.uniform(0.1, 0.5)
        targets = a + rng.uniform(-0.2, 1.2, (200, 1)) * (b - a) + rng.normal(0, r, (200, 3))
        d = targets - origin
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        t = capsule_t(d.T[:, None, :], origin, a[None], b[None], np.array([r]))[0]
        oracle = _bisection_oracle(origin, d, lambda p: _inside_capsule(p, a, b, r), 16.0)
        assert np.array_equal(np.isfinite(t), np.isfinite(oracle))
        assert np.isfinite(t).sum() > 50
        hit = np.isfinite(t)
        np.testing.assert_allclose(t[hit], oracle[hit], atol=1e-9)


def test_ellipsoid_hits_match_a_bisection_oracle():
    rng = np.random.default_rng(1)
    origin = np.array([-0.5, 0.4, -9.0])
    rots = _random_rotations(rng, 5)
    for rot in rots:
        c = rng.normal(size=3)
        axes = rng.uniform(0.05, 1.5, 3)
        targets = c + (rng.normal(0, 0.9, (200, 3)) * axes) @ rot.T
        d = targets - origin
        d /= np.linalg.norm(d, axis=-1, keepdims=True)
        t = ellipsoid_t(d.T[:, None, :], origin, c[None], rot[None], axes[None])[0]
        oracle = _bisection_oracle(origin, d, lambda p: _inside_ellipsoid(p, c, rot, axes), 16.0)
        assert np.array_equal(np.isfinite(t), np.isfinite(oracle))
        hit = np.isfinite(t)
        assert hit.sum() > 20
        np.testing.assert_allclose(t[hit], oracle[hit], atol=1e-9)


def _random_scene(rng, n_frames=3, n_caps=12, n_ells=4):
    a = rng.normal(0, 0.8, (n_frames, n_caps, 3))
    caps = Capsules(
        a, a + rng.normal(0, 0.4, a.shape), rng.uniform(0.03, 0.15, n_caps),
        Texture(rng.uniform(0.2, 1, (n_caps, 3)), np.zeros(n_caps), np.zeros(n_caps)),
    )  # fmt: skip
    ells = Ellipsoids(
        rng.normal(0, 0.8, (n_frames, n_ells, 3)),
        _random_rotations(rng, n_frames * n_ells).reshape(n_frames, n_ells, 3, 3),
        rng.uniform(0.05, 0.6, (n_ells, 3)), np.array([0, 1] * (n_ells // 2)),
        Texture(rng.uniform(0.2, 1, (n_ells, 3)), np.full(n_ells, 0.2), np.full(n_ells, 3.0)),
    )  # fmt: skip
    n_prims = n_caps + n_ells
    return Scene(caps, ells, np.zeros((n_frames, 1, 3)), np.zeros(1), np.zeros((1, n_prims), bool))


def test_tiled_culled_rasterization_equals_the_dense_z_buffer():
    rng = np.random.default_rng(2)
    scene = _random_scene(rng)
    dist = np.array([-0.2, 0.05, 0, 0, 0])
    camera = make_camera("c", [0.0, -6.0, 1.0], [0.0, 0.0, 0.0], [0, 0, 1], (40, 36), 3.5, dist=dist)
    rays = tile_rays(camera.center, camera_rays(camera, grid_uv(36, 40, 2))[None], 4, 2)
    hits = rasterize(scene, rays)
    dense = intersect(rays.flat(), camera.center, scene)  # same float32 rays, every ray against everything
    assert (dense.index >= 0).mean() > 0.1
    agree = hits.index == dense.index
    assert agree.all()  # culling only skips pairs that cannot hit
    both = agree & (dense.index >= 0)
    np.testing.assert_array_equal(hits.t[both], dense.t[both])
    exact = intersect(rays.flat().astype(np.float64), camera.center, scene)  # float64 reference
    assert np.mean(exact.index == hits.index) > 0.998
    same = (exact.index == hits.index) & (hits.index >= 0)
    assert np.median(np.abs(exact.t[same] - hits.t[same]) / exact.t[same]) < 1e-4  # float32 depth


def test_surface_normals_of_a_sphere_and_a_capsule():
    rng = np.random.default_rng(3)
    scene = _random_scene(rng, n_frames=1, n_caps=2, n_ells=2)
    ells = scene.ellipsoids._replace(axes=np.array([[0.7, 0.7, 0.7], [0.3, 0.5, 0.9]]))
    scene = scene._replace(ellipsoids=ells)
    c = ells.center[0, 0]
    n = rng.normal(size=(50, 3))
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    normals, _ = surface_shading(c + 0.7 * n, np.zeros(50, int), np.full(50, 2), scene)
    np.testing.assert_allclose(normals, n, atol=1e-9)
    a, b, r = scene.capsules.a[0, 0], scene.capsules.b[0, 0], scene.capsules.radius[0]
    axis = (b - a) / np.linalg.norm(b - a)
    perp = np.cross(axis, rng.normal(size=(50, 3)))
    perp /= np.linalg.norm(perp, axis=-1, keepdims=True)
    points = a + rng.uniform(0.1, 0.9, (50, 1)) * (b - a) + r * perp
    normals, _ = surface_shading(points, np.zeros(50, int), np.zeros(50, int), scene)
    np.testing.assert_allclose(normals, perp, atol=1e-9)


def test_two_link_ik_keeps_segment_lengths_and_bends_to_the_given_side():
    rng = np.random.default_rng(4)
    root = rng.normal(size=(100, 3))
    tip = root + rng.normal(size=(100, 3))
    bend = rng.normal(size=(100, 3))
    mid = two_link_ik(root, tip, 0.8, 0.7, bend)
    np.testing.assert_allclose(np.linalg.norm(mid - root, axis=-1), 0.8, rtol=1e-12)
    reach = np.linalg.norm(tip - root, axis=-1)
    ok = (reach < 1.2) & (reach > 0.11)  # well within reach: the tip is not pulled in
    np.testing.assert_allclose(np.linalg.norm(tip - mid, axis=-1)[ok], 0.7, rtol=1e-5)  # soft cap: ~exact
    u = (tip - root) / reach[:, None]
    w = bend - np.sum(bend * u, -1, keepdims=True) * u
    assert np.all(np.sum((mid - root) * w, -1)[ok] > 0)


def test_look_at_camera_sees_its_target_at_the_principal_point():
    camera = make_camera("c", [100.0, 50.0, 80.0], [1.0, 2.0, 3.0], [0, 0, 1], (64, 48), 20.0, dist=np.zeros(5))
    np.testing.assert_allclose(camera.center, [100.0, 50.0, 80.0], atol=1e-9)
    uv = project_points(np.array([1.0, 2.0, 3.0]), RigArrays.from_rig(CameraRig((camera,))))
    np.testing.assert_allclose(uv[0], [31.5, 23.5], atol=1e-9)
    # the shorter side spans the extent at the target's distance
    dist = np.linalg.norm(camera.center - np.array([1.0, 2.0, 3.0]))
    assert camera.matrix[0, 0] == pytest.approx(48 * dist / 20.0)


def test_distortion_that_folds_inside_the_image_is_refused():
    good = make_camera(
        "ok", [0, -900, 800], [0, 0, 80], [0, 0, 1], (192, 96), 720, dist=np.array([-0.28, 0.06, 0, 0, 0])
    )
    check_distortion(good)
    with pytest.raises(ValueError, match="'bad'.*folds over"):
        make_camera("bad", [0, -900, 800], [0, 0, 80], [0, 0, 1], (192, 96), 720, dist=np.array([-0.9, 0.0, 0, 0, 0]))
