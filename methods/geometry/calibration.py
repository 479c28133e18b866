"""Anipose calibration TOML: read and write a `CameraRig`.

Format (one section per camera, plus an optional ``[metadata]`` table)::

    [cam_0]
    name = "A"
    size = [1280, 1024]                  # width, height
    matrix = [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
    distortions = [k1, k2, p1, p2, k3]   # OpenCV order; fewer values are zero-padded
    rotation = [r1, r2, r3]              # Rodrigues vector, world -> camera
    translation = [t1, t2, t3]

Cameras keep the file's order by the number in ``cam_<n>`` (numerically: cam_10 follows cam_9).
"""

from __future__ import annotations

import os
import re
import tomllib
from pathlib import Path

import tomli_w

from methods.fsutil import atomic_open
from methods.geometry.camera import Camera, CameraRig

__all__ = ["CalibrationError", "read_calibration", "write_calibration"]

_REQUIRED = ("name", "size", "matrix", "distortions", "rotation", "translation")
_SECTION = re.compile(r"^cam_(\d+)$")


class CalibrationError(ValueError):
    """A calibration file that cannot be used; the message names the file and the problem."""


def read_calibration(path: str | os.PathLike, views: list[str] | None = None) -> CameraRig:
    """Read an Anipose calibration TOML.

    Args:
        path: the TOML file.
        views: if given, return the cameras of these views in this order; every view must have a camera.

    Raises:
        CalibrationError: unreadable TOML, no ``cam_<n>`` sections, a missing key, a malformed value,
            or views without a camera (all named, with the file).
    """
    path = Path(path)
    try:
        data = tomllib.loads(path.read_text())
    except FileNotFoundError:
        raise CalibrationError(f"{path}: calibration file not found") from None
    except tomllib.TOMLDecodeError as err:
        raise CalibrationError(f"{path}: not valid TOML ({err})") from None
    sections = sorted(((int(m.group(1)), key) for key in data if (m := _SECTION.match(key))), key=lambda item: item[0])
    if not sections:
        raise CalibrationError(f"{path}: no [cam_<n>] sections found (keys: {sorted(data)})")
    cameras = []
    for _, key in sections:
        section = data[key]
        missing = [k for k in _REQUIRED if k not in section]
        if missing:
            raise CalibrationError(f"{path}: section [{key}] lacks key(s) {missing}")
        try:
            cameras.append(
                Camera(
                    name=str(section["name"]),
                    size=tuple(section["size"]),
                    matrix=section["matrix"],
                    dist=section["distortions"],
                    rvec=section["rotation"],
                    tvec=section["translation"],
                )
            )
        except (ValueError, TypeError) as err:
            raise CalibrationError(f"{path}: section [{key}]: {err}") from None
    try:
        rig = CameraRig(tuple(cameras), dict(data.get("metadata", {})))
        return rig if views is None else rig.subset(list(views))
    except (KeyError, ValueError) as err:
        raise CalibrationError(f"{path}: {err.args[0]}") from None


def write_calibration(rig: CameraRig, path: str | os.PathLike) -> None:
    """Write a rig as an Anipose calibration TOML, atomically (temporary file, then rename)."""
    path = Path(path)
    data = {
        f"cam_{i}": {
            "name": cam.name,
            "size": list(cam.size),
            "matrix": cam.matrix.tolist(),
            "distortions": cam.dist.tolist(),
            "rotation": cam.rvec.tolist(),
            "translation": cam.tvec.tolist(),
        }
        for i, cam in enumerate(rig)
    }
    data["metadata"] = dict(rig.metadata)
    with atomic_open(path, "wb") as handle:
        tomli_w.dump(data, handle)
