"""Camera rigs for the synthetic presets, built with the shared `methods.geometry.Camera`.

A camera is placed at a world position and aimed at a target ("look-at"): its rows of ``R`` (world ->
camera) are the OpenCV axes x right, y down, z forward; ``t = -R C``. The focal length makes a given
world extent at the target's distance span the image's shorter side; principal point at the center.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import cv2
import numpy as np
from jaxtyping import Float

from benchmark.synthetic.presets import SynthConfig
from methods.geometry import Camera, CameraRig

__all__ = ["look_at", "ring_positions", "make_camera", "aimed_cameras", "check_distortion", "distortion_vector"]

_DIST_KEYS = ("k1", "k2", "p1", "p2", "k3")


def look_at(
    position: Float[np.ndarray, "3"], target: Float[np.ndarray, "3"], up: Float[np.ndarray, "3"], roll: float = 0.0
) -> tuple[Float[np.ndarray, "3"], Float[np.ndarray, "3"]]:
    """Rodrigues vector and translation of a camera at ``position`` looking at ``target``.

    Args:
        up: world direction that appears upwards in the image (must not be parallel to the view axis).
        roll: extra rotation (rad) about the viewing axis.
    """
    position, target, up = (np.asarray(v, dtype=np.float64) for v in (position, target, up))
    z = target - position
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    if np.linalg.norm(x) < 1e-9:
        raise ValueError(f"look_at: up {up.tolist()} is parallel to the viewing direction {z.tolist()}")
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    c, s = np.cos(roll), np.sin(roll)
    x, y = c * x + s * y, -s * x + c * y
    rot = np.stack([x, y, z])
    rvec = cv2.Rodrigues(rot)[0].ravel()
    return rvec, -rot @ position


def ring_positions(
    target: Sequence[float], distance: float, azimuth_deg: Sequence[float], elevation_deg: Sequence[float]
) -> Float[np.ndarray, "V 3"]:
    """Positions on a sphere around ``target``; azimuth from +x towards +y, elevation above the xy plane."""
    az, el = np.deg2rad(np.asarray(azimuth_deg)), np.deg2rad(np.asarray(elevation_deg))
    offsets = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=-1)
    return np.asarray(target, dtype=np.float64) + distance * offsets


def distortion_vector(distortion: Mapping[str, float] | None) -> Float[np.ndarray, "5"]:
    """``k1, k2, p1, p2, k3`` from a config mapping (missing keys are 0)."""
    distortion = dict(distortion or {})
    unknown = sorted(set(distortion) - set(_DIST_KEYS) - {"jitter"})
    if unknown:
        raise ValueError(f"synthetic.distortion: unknown keys {unknown}; use {list(_DIST_KEYS)} and 'jitter'")
    return np.array([float(distortion.get(k, 0.0)) for k in _DIST_KEYS])


def check_distortion(camera: Camera) -> None:
    """Refuse a distortion that folds over inside the image (the radial map must be increasing there).

    The distorted radius ``r_d(r) = r (1 + k1 r^2 + k2 r^4 + k3 r^6)`` must increase from the center until it
    covers the farthest image corner; otherwise the image would show the world twice.
    """
    k1, k2, _, _, k3 = camera.dist
    width, height = camera.size
    K = camera.matrix
    corners = np.array([[0, 0], [width - 1, 0], [0, height - 1], [width - 1, height - 1]], dtype=np.float64)
    rd_max = np.max(np.hypot((corners[:, 0] - K[0, 2]) / K[0, 0], (corners[:, 1] - K[1, 2]) / K[1, 1]))
    r = np.linspace(0.0, 4.0 * rd_max + 1.0, 20001)
    rd = r * (1 + k1 * r**2 + k2 * r**4 + k3 * r**6)
    slope = 1 + 3 * k1 * r**2 + 5 * k2 * r**4 + 7 * k3 * r**6
    reached = np.flatnonzero(rd >= rd_max * 1.02)
    folded = np.flatnonzero(slope <= 0.05)
    if reached.size == 0 or (folded.size and folded[0] < reached[0]):
        raise ValueError(
            f"camera {camera.name!r}: distortion {camera.dist.tolist()} folds over inside the image "
            f"(distorted radius stops growing before the corner radius {rd_max:.3f}); use weaker coefficients"
        )


def make_camera(
    name: str,
    position: Float[np.ndarray, "3"],
    target: Float[np.ndarray, "3"],
    up: Float[np.ndarray, "3"],
    size_wh: tuple[int, int],
    extent: float,
    *,
    dist: Float[np.ndarray, "5"],
    roll: float = 0.0,
) -> Camera:
    """A camera whose shorter image side spans ``extent`` world units at the target's distance."""
    width, height = size_wh
    distance = float(np.linalg.norm(np.asarray(target) - np.asarray(position)))
    focal = min(width, height) * distance / extent
    matrix = np.array([[focal, 0.0, (width - 1) / 2], [0.0, focal, (height - 1) / 2], [0.0, 0.0, 1.0]])
    rvec, tvec = look_at(position, target, up, roll)
    camera = Camera(name=name, size=(width, height), matrix=matrix, dist=dist, rvec=rvec, tvec=tvec)
    check_distortion(camera)
    return camera


def aimed_cameras(
    cfg: SynthConfig,
    positions: Float[np.ndarray, "views 3"],
    target: Float[np.ndarray, "3"],
    rng: np.random.Generator,
    *,
    jitter_default: float,
    aim_std: float,
    roll_deg: float,
    extent: float,
) -> list[Camera]:
    """One z-up camera per view of ``cfg`` at ``positions``, sized to its full frames, each with its own jitter:
    distortion ``base * (1 + jitter * N(0, 1))`` (``cfg.distortion``, its ``jitter`` else ``jitter_default``),
    aim point ``target + N(0, aim_std)`` and roll ``U(-1, 1) * roll_deg``, drawn from ``rng`` in that order per
    view."""
    base = distortion_vector(cfg.distortion)
    jitter = float((cfg.distortion or {}).get("jitter", jitter_default))
    size_wh = cfg.frame_size[::-1]
    cameras = []
    for name, pos in zip(cfg.views, positions):
        dist = base * (1 + jitter * rng.standard_normal(5))
        aim = target + rng.normal(0, aim_std, 3)
        roll = np.deg2rad(roll_deg) * rng.uniform(-1, 1)
        cameras.append(make_camera(name, pos, aim, (0, 0, 1), size_wh, extent, dist=dist, roll=roll))
    return cameras


def build_rig(cameras: Sequence[Camera], preset: str, version: int, seed: int) -> CameraRig:
    """A rig with provenance metadata."""
    meta = {"generator": "benchmark.synthetic", "preset": preset, "version": version, "seed": seed}
    return CameraRig(tuple(cameras), meta)
