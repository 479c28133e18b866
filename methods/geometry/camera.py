"""Camera and rig dataclasses: the one description of a calibrated camera in the suite.

A camera follows the OpenCV / Anipose pinhole model with Brown-Conrady distortion (the paper's
Appendix "Nonlinear EKS"): world point X -> camera point R X + t (R from the Rodrigues vector),
perspective divide, radial (k1, k2, k3) and tangential (p1, p2) distortion, then the intrinsic
matrix K. Parameters are stored as float64 numpy arrays; `RigArrays.from_rig` (defined beside the
projection code that consumes it, re-exported here) converts a rig to stacked arrays of any array-API
namespace (numpy, torch, JAX). This module builds on `projection`, never the other way round.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
from jaxtyping import Float

from methods.geometry.projection import RigArrays, project_points, rodrigues

__all__ = ["Camera", "CameraRig", "RigArrays"]  # RigArrays re-exported from projection


def _as_f64(value: Any, shape: tuple[int, ...], what: str, name: str) -> np.ndarray:
    array = np.asarray(value, dtype=np.float64)
    if array.shape != shape:
        raise ValueError(f"camera {name!r}: {what} must have shape {shape}, got {array.shape}")
    if not np.all(np.isfinite(array)):
        raise ValueError(f"camera {name!r}: {what} has non-finite values: {array.tolist()}")
    return array


@dataclasses.dataclass(frozen=True, eq=False)
class Camera:
    """One calibrated camera.

    Attributes:
        name: the view name (matches the Lightning Pose view, e.g. ``"top"`` or ``"Cam-A"``).
        size: image ``(width, height)`` in pixels.
        matrix: intrinsics ``K`` (3, 3): ``[[fx, s, cx], [0, fy, cy], [0, 0, 1]]``.
        dist: distortion (5,) in OpenCV order ``k1, k2, p1, p2, k3``.
        rvec: rotation as a Rodrigues vector (3,), world -> camera.
        tvec: translation (3,), world -> camera.
    """

    name: str
    size: tuple[int, int]
    matrix: Float[np.ndarray, "3 3"]
    dist: Float[np.ndarray, "5"]
    rvec: Float[np.ndarray, "3"]
    tvec: Float[np.ndarray, "3"]

    def __post_init__(self) -> None:
        dist = np.asarray(self.dist, dtype=np.float64).ravel()
        if dist.size > 5:
            raise ValueError(f"camera {self.name!r}: at most 5 distortion coefficients, got {dist.size}")
        dist = np.concatenate([dist, np.zeros(5 - dist.size)])
        object.__setattr__(self, "size", (int(self.size[0]), int(self.size[1])))
        object.__setattr__(self, "matrix", _as_f64(self.matrix, (3, 3), "matrix", self.name))
        object.__setattr__(self, "dist", _as_f64(dist, (5,), "dist", self.name))
        object.__setattr__(self, "rvec", _as_f64(np.ravel(self.rvec), (3,), "rvec", self.name))
        object.__setattr__(self, "tvec", _as_f64(np.ravel(self.tvec), (3,), "tvec", self.name))

    @property
    def rotation_matrix(self) -> Float[np.ndarray, "3 3"]:
        return rodrigues(self.rvec)

    @property
    def center(self) -> Float[np.ndarray, "3"]:
        """Camera center in world coordinates, ``-R^T t``."""
        return -self.rotation_matrix.T @ self.tvec

    def equals(self, other: Camera, atol: float = 0.0) -> bool:
        return (
            self.name == other.name
            and self.size == other.size
            and all(
                np.allclose(getattr(self, f), getattr(other, f), rtol=0, atol=atol)
                for f in ("matrix", "dist", "rvec", "tvec")
            )
        )


@dataclasses.dataclass(frozen=True)
class CameraRig:
    """An ordered set of cameras; the order is the view order of every array built from it."""

    cameras: tuple[Camera, ...]
    metadata: dict = dataclasses.field(default_factory=dict)

    def __post_init__(self) -> None:
        object.__setattr__(self, "cameras", tuple(self.cameras))
        names = [c.name for c in self.cameras]
        duplicates = sorted({n for n in names if names.count(n) > 1})
        if duplicates:
            raise ValueError(f"camera rig has duplicate camera names: {duplicates}")

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self):
        return iter(self.cameras)

    def __getitem__(self, index: int | str) -> Camera:
        if isinstance(index, str):
            return self.cameras[self.names.index(index)]
        return self.cameras[index]

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]

    def subset(self, names: Sequence[str]) -> CameraRig:
        """The cameras named, in the order given (the views' order).

        Raises:
            KeyError: naming every requested view the rig lacks and the names it has.
        """
        missing = [n for n in names if n not in self.names]
        if missing:
            raise KeyError(f"calibration has no camera for views {missing}; its cameras are {self.names}")
        return CameraRig(tuple(self[n] for n in names), dict(self.metadata))

    def project(self, points3d: Float[np.ndarray, "*batch 3"]) -> Float[np.ndarray, "*batch views 2"]:
        """Project world points into every camera (numpy convenience for `project_points`)."""
        return project_points(np.asarray(points3d, dtype=np.float64), RigArrays.from_rig(self))

    def equals(self, other: CameraRig, atol: float = 0.0) -> bool:
        return len(self) == len(other) and all(a.equals(b, atol) for a, b in zip(self, other))
