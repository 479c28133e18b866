"""Ground truth without images: 3D keypoints, their 2D projections and per-view visibility.

`simulate` is what smoother tests use (fast: no pixels); `make_dataset` renders the very same sessions,
so a video's ground truth equals ``simulate(cfg, seed, video_frames, session="video0")``.

Visibility of keypoint k in view v is a depth test against the same primitives the renderer draws: the
ray from the camera center to the keypoint is intersected with every primitive except the keypoint's own
limb segments; the keypoint is occluded when something is hit more than its joint radius in front of it.
It is visible when it is not occluded, lies in front of the camera and projects inside the frame.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np
from jaxtyping import Bool, Float

from benchmark.synthetic.motion import smooth_noise
from benchmark.synthetic.presets import SynthConfig, keypoint_names, parse_config, preset_module, rng_for
from benchmark.synthetic.primitives import Scene, intersect, take_frames
from benchmark.synthetic.render import Lighting
from benchmark.synthetic.rigs import build_rig
from methods.geometry import CameraRig, RigArrays, project_points, world_to_camera

__all__ = ["Simulation", "simulate", "make_rig", "session_scene", "session_lighting", "project_and_test"]

_CHUNK = 256


@dataclasses.dataclass(frozen=True, eq=False)
class Simulation:
    """One simulated session.

    Attributes:
        rig: the cameras (also for uncalibrated presets, whose calibration is never written).
        points3d: ``(T, K, 3)`` true 3D keypoints (world units of the preset: mm).
        uv: ``(T, V, K, 2)`` true distorted pixel coordinates in full camera frames (finite even when out of
            frame or occluded).
        visible: ``(T, V, K)`` in frame, in front of the camera and not occluded.
        in_frame: ``(T, V, K)`` projects inside the ``[-0.5, size - 0.5]`` sensor area, in front of the camera.
        view_names, keypoint_names: the orders of the V and K axes.
        fps: frame rate.
    """

    rig: CameraRig
    points3d: Float[np.ndarray, "time keypoints 3"]
    uv: Float[np.ndarray, "time views keypoints 2"]
    visible: Bool[np.ndarray, "time views keypoints"]
    in_frame: Bool[np.ndarray, "time views keypoints"]
    view_names: list[str]
    keypoint_names: list[str]
    fps: float


def make_rig(cfg: SynthConfig, seed: int) -> CameraRig:
    """The dataset's cameras; depends only on (config, seed), not on session counts."""
    cameras = preset_module(cfg).make_rig(cfg, rng_for(seed, cfg, "rig"))
    return build_rig(cameras, cfg.preset, cfg.preset_version, seed)


def session_scene(cfg: SynthConfig, seed: int, session: str, n_frames: int) -> Scene:
    """Primitives and keypoints of one named session (``train3``, ``test0``, ``video1``, ...)."""
    return preset_module(cfg).make_scene(cfg, rng_for(seed, cfg, "scene", session), n_frames)


def session_lighting(cfg: SynthConfig, seed: int, session: str, n_frames: int) -> Lighting:
    """Per-frame lighting of a session: a light direction that wanders and a global gain that drifts.

    Config ``synthetic.lighting``: ``ambient``, ``diffuse``, ``gain_drift`` (std of the gain's slow
    variation), ``session_gain`` (std of the gain between sessions); preset defaults otherwise.
    """
    p = {**preset_module(cfg).LIGHTING, **cfg.lighting}
    rng = rng_for(seed, cfg, "lighting", session)
    base = np.array([rng.normal(0, 0.6), rng.normal(0, 0.6), rng.uniform(0.6, 1.2)])
    direction = base + 0.25 * smooth_noise(rng, n_frames, 3, 2.0 * cfg.fps)
    direction /= np.linalg.norm(direction, axis=-1, keepdims=True)
    session_gain = 1.0 + float(p.get("session_gain", 0.1)) * rng.standard_normal()
    drift = float(p.get("gain_drift", 0.1)) * smooth_noise(rng, n_frames, 1, 1.5 * cfg.fps)[:, 0]
    gain = np.clip(session_gain + drift, 0.5, 1.6)
    return Lighting(direction, gain, float(p.get("ambient", 0.35)), float(p.get("diffuse", 0.75)))


def project_and_test(
    scene: Scene, rig: CameraRig
) -> tuple[Float[np.ndarray, "T V K 2"], Bool[np.ndarray, "T V K"], Bool[np.ndarray, "T V K"]]:
    """Projections, in-frame flags and visibility of a scene's keypoints in every camera."""
    points = scene.keypoints
    cams = RigArrays.from_rig(rig)
    uv = np.swapaxes(project_points(points, cams), 1, 2)  # (T, K, V, 2) -> (T, V, K, 2)
    depth = np.swapaxes(world_to_camera(points, cams)[..., 2], 1, 2)
    size = np.array([c.size for c in rig], dtype=np.float64)[None, :, None, :]  # (1, V, 1, 2) width, height
    in_frame = (depth > 0) & np.all((uv >= -0.5) & (uv <= size - 0.5), axis=-1)
    occluded = np.zeros(in_frame.shape, dtype=bool)
    for v, cam in enumerate(rig):
        center = cam.center
        for start in range(0, points.shape[0], _CHUNK):
            part = take_frames(scene, slice(start, start + _CHUNK))
            offset = part.keypoints - center
            dist = np.linalg.norm(offset, axis=-1)
            hits = intersect(offset / dist[..., None], center, part, exclude=scene.keypoint_owner)
            occluded[start : start + _CHUNK, v] = hits.t < dist - scene.keypoint_radius
    return uv, in_frame & ~occluded, in_frame


def simulate(dataset_cfg: Any, seed: int, n_frames: int, session: str = "video0") -> Simulation:
    """Simulate one session of a synthetic dataset without rendering images.

    Args:
        dataset_cfg: a synth-* dataset config (DictConfig or mapping).
        seed: the dataset seed (same seed, same config -> identical arrays).
        n_frames: T.
        session: which session; ``video<i>`` equals the ground truth of video i of `make_dataset`
            when ``n_frames`` is the config's ``video_frames``.

    Returns:
        The `Simulation`.
    """
    cfg = dataset_cfg if isinstance(dataset_cfg, SynthConfig) else parse_config(dataset_cfg)
    rig = make_rig(cfg, seed)
    scene = session_scene(cfg, seed, session, int(n_frames))
    uv, visible, in_frame = project_and_test(scene, rig)
    return Simulation(rig, scene.keypoints, uv, visible, in_frame, list(cfg.views), keypoint_names(cfg), cfg.fps)
