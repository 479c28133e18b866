"""`simulate`: determinism, occlusion statistics and the visibility depth test against an oracle."""

from __future__ import annotations

import numpy as np
import pytest

from benchmark.synthetic import occluded_visible_elsewhere, parse_config, simulate
from benchmark.synthetic.presets import preset_module
from benchmark.synthetic.simulate import make_rig, session_scene
from methods.geometry import RigArrays, project_points
from tests.helpers.synth_configs import load_config


def test_same_seed_gives_identical_arrays_and_other_seeds_differ(preset_name):
    cfg = load_config(preset_name, tiny=False)
    a, b = simulate(cfg, seed=3, n_frames=200), simulate(cfg, seed=3, n_frames=200)
    for field in ("points3d", "uv", "visible", "in_frame"):
        np.testing.assert_array_equal(getattr(a, field), getattr(b, field))
    assert a.rig.equals(b.rig)
    c = simulate(cfg, seed=4, n_frames=200)
    assert not np.allclose(a.points3d, c.points3d)
    assert not a.rig.equals(c.rig, atol=1e-6)
    other = simulate(cfg, seed=3, n_frames=200, session="train1")
    assert not np.allclose(a.points3d, other.points3d)


def test_shapes_names_and_projection(preset_name):
    cfg = load_config(preset_name, tiny=False)
    sim = simulate(cfg, seed=0, n_frames=50)
    n_v, n_k = len(cfg.views), len(preset_module(parse_config(cfg)).KEYPOINTS)
    assert sim.points3d.shape == (50, n_k, 3) and sim.uv.shape == (50, n_v, n_k, 2)
    assert sim.visible.shape == sim.in_frame.shape == (50, n_v, n_k)
    assert sim.view_names == list(cfg.views) and sim.rig.names == list(cfg.views)
    assert sim.keypoint_names == preset_module(parse_config(cfg)).KEYPOINTS
    assert sim.fps == cfg.fps
    np.testing.assert_allclose(np.swapaxes(project_points(sim.points3d, RigArrays.from_rig(sim.rig)), 1, 2), sim.uv)
    assert not np.any(sim.visible & ~sim.in_frame)
    size = np.array([c.size for c in sim.rig])[None, :, None]
    inside = sim.uv[sim.in_frame]
    assert np.all(inside >= -0.5) and np.all(inside <= np.broadcast_to(size, sim.uv.shape)[sim.in_frame] - 0.5)


def test_at_least_15_percent_occluded_but_visible_in_other_views(preset_name):
    """The issue's requirement, measured as make_dataset measures it (labeled-like frames of several sessions)."""
    cfg = load_config(preset_name, tiny=False)
    vis, inf = [], []
    for session in ("train0", "train1", "test0"):
        sim = simulate(cfg, seed=0, n_frames=1500, session=session)
        vis.append(sim.visible[::10]), inf.append(sim.in_frame[::10])
    fraction = occluded_visible_elsewhere(np.concatenate(vis), np.concatenate(inf))
    assert fraction >= 0.15, fraction
    assert np.concatenate(inf).mean() > 0.85  # mostly in frame


def test_occluded_visible_elsewhere_counts_what_it_says():
    visible = np.array([[[True], [False], [True], [True]], [[False], [False], [True], [False]]])  # (2, 4, 1)
    in_frame = np.array([[[True], [True], [True], [True]], [[True], [False], [True], [True]]])
    # frame 0: view 1 occluded, 3 others visible -> counts; frame 1: view 0 occluded, 1 other visible -> no;
    # view 1 out of frame -> no; view 3 occluded with 1 other visible -> no
    assert occluded_visible_elsewhere(visible, in_frame) == pytest.approx(1 / 8)
    two_views = np.array([[[True], [False]]]), np.array([[[True], [True]]])
    assert occluded_visible_elsewhere(*two_views) == pytest.approx(1 / 2)  # V = 2: one other view suffices


def _inside(p, scene, frame, s):
    caps, ells = scene.capsules, scene.ellipsoids
    n_caps = caps.radius.shape[0]
    if s < n_caps:
        a, b, r = caps.a[frame, s], caps.b[frame, s], caps.radius[s]
        ba = b - a
        u = np.clip((p - a) @ ba / (ba @ ba), 0, 1)
        return np.linalg.norm(p - a - u[:, None] * ba, axis=-1) < r
    e = s - n_caps
    q = (p - ells.center[frame, e]) @ ells.rotation[frame, e] / ells.axes[e]
    return np.sum(q * q, axis=-1) < 1


@pytest.mark.parametrize("name", ["synth-fly", "synth-chickadee"])
def test_visibility_matches_a_ray_sampling_oracle(name):
    """Visible iff no non-own primitive contains a point of the camera->keypoint ray before ``t_k - r_k``."""
    cfg = parse_config(load_config(name, tiny=False))
    rig = make_rig(cfg, 0)
    scene = session_scene(cfg, 0, "video0", 40)
    sim = simulate(cfg, 0, 40, session="video0")
    frames = [0, 13, 27, 39]
    n_prims = scene.keypoint_owner.shape[1]
    agree = total = 0
    for f in frames:
        for v, cam in enumerate(rig):
            for k in range(scene.keypoints.shape[1]):
                x = scene.keypoints[f, k]
                t_k = np.linalg.norm(x - cam.center)
                d = (x - cam.center) / t_k
                ts = np.linspace(0, t_k - scene.keypoint_radius[k], 3000)
                points = cam.center + ts[:, None] * d
                blocked = any(
                    _inside(points, scene, f, s).any() for s in range(n_prims) if not scene.keypoint_owner[k, s]
                )
                oracle = sim.in_frame[f, v, k] and not blocked
                agree += oracle == sim.visible[f, v, k]
                total += 1
    assert agree / total > 0.995, (agree, total)
