"""Known test rigs: cameras on a ring looking at the origin, with and without distortion."""

import numpy as np

from methods.geometry import Camera, CameraRig


def look_at_rvec(center: np.ndarray, target: np.ndarray = np.zeros(3)) -> tuple[np.ndarray, np.ndarray]:
    """Rodrigues vector and translation of a camera at `center` looking at `target` (y down)."""
    import cv2

    forward = target - center
    forward = forward / np.linalg.norm(forward)
    up = np.array([0.0, 0.0, 1.0])
    right = np.cross(forward, up)
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    rot = np.stack([right, down, forward])  # rows: camera x, y, z axes in world
    rvec, _ = cv2.Rodrigues(rot)
    return rvec.ravel(), -rot @ center


def ring_rig(
    n_cameras: int = 6, distortion: tuple = (0, 0, 0, 0, 0), radius: float = 4.0, focal: float = 600.0, seed: int = 0
) -> CameraRig:
    rng = np.random.default_rng(seed)
    cameras = []
    for i in range(n_cameras):
        angle = 2 * np.pi * i / n_cameras + rng.uniform(-0.2, 0.2)
        center = np.array([radius * np.cos(angle), radius * np.sin(angle), rng.uniform(-1.0, 1.5)])
        rvec, tvec = look_at_rvec(center)
        matrix = [
            [focal * rng.uniform(0.9, 1.1), 0, 320 + rng.uniform(-10, 10)],
            [0, focal * rng.uniform(0.9, 1.1), 240 + rng.uniform(-10, 10)],
            [0, 0, 1],
        ]
        dist = np.asarray(distortion, dtype=float) * rng.uniform(0.8, 1.2, size=5)
        cameras.append(Camera(f"cam{i}", (640, 480), matrix, dist, rvec, tvec))
    return CameraRig(tuple(cameras), {"adjusted": False})


MILD = (-0.05, 0.01, 0.001, -0.001, 0.0)
STRONG = (-0.35, 0.15, 0.002, -0.003, -0.03)


def points_in_view(n: int, seed: int = 1, scale: float = 0.6) -> np.ndarray:
    return np.random.default_rng(seed).uniform(-scale, scale, size=(n, 3))
