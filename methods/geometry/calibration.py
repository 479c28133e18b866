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
Every value is checked as it is read (`read_calibration`): a file that is not one (a folder, non-UTF-8
bytes, invalid TOML), a section or ``metadata`` that is not a table, a size other than two positive
integers, a matrix other than 3 x 3 with positive focal lengths and last row ``[0, 0, 1]``, a string or
boolean where a number goes, non-finite numbers: a `CalibrationError` naming the file, section and key.
"""

from __future__ import annotations

import os
import re
import tomllib
import warnings
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from methods.errors import BenchUserError
from methods.fsutil import atomic_open
from methods.geometry.camera import Camera, CameraRig
from methods.geometry.rig_checks import rig_problems

__all__ = ["CalibrationError", "calibration_data", "read_calibration", "write_calibration"]

_REQUIRED = ("name", "size", "matrix", "distortions", "rotation", "translation")
_SECTION = re.compile(r"^cam_([0-9]+)$")


class CalibrationError(BenchUserError, ValueError):
    """A calibration file that cannot be used; the message names the file, the section and key, and the problem."""


def _load_toml(path: Path) -> dict:
    """The file's TOML table; every way it can fail is a `CalibrationError` naming the file."""
    try:
        raw = path.read_bytes()
    except FileNotFoundError:
        raise CalibrationError(f"{path}: calibration file not found") from None
    except IsADirectoryError:
        raise CalibrationError(f"{path}: is a folder; calibration= takes the Anipose calibration TOML file") from None
    except OSError as err:
        raise CalibrationError(f"{path}: cannot be read ({err.strerror or err})") from None
    try:
        text = raw.decode("utf-8-sig")  # TOML is UTF-8; a leading byte-order mark is tolerated
    except UnicodeDecodeError as err:
        raise CalibrationError(
            f"{path}: not UTF-8 text (byte 0x{raw[err.start]:02x} at offset {err.start}); TOML files are UTF-8"
        ) from None
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise CalibrationError(f"{path}: not valid TOML ({err})") from None
    except (ValueError, RecursionError) as err:  # out-of-range values, absurd nesting
        raise CalibrationError(f"{path}: not valid TOML ({type(err).__name__}: {err})") from None


def _numbers(value: Any, where: str) -> np.ndarray:
    """A (nested) TOML array of real numbers as float64, refusing strings, booleans, ragged rows and
    non-finite values (numpy would turn ``"1"`` into 1.0 and ``true`` into 1.0 silently)."""

    def check(v: Any) -> None:
        if isinstance(v, list):
            for item in v:
                check(item)
        elif isinstance(v, bool) or not isinstance(v, (int, float)):
            raise CalibrationError(f"{where}: {v!r} is not a number")

    if not isinstance(value, list):
        raise CalibrationError(f"{where}: must be an array of numbers, got {type(value).__name__} {value!r}")
    check(value)
    try:
        array = np.asarray(value, dtype=np.float64)
    except OverflowError:
        raise CalibrationError(f"{where}: a number too large for a float ({value!r})") from None
    except ValueError:
        raise CalibrationError(f"{where}: rows of different lengths ({value!r})") from None
    if not np.all(np.isfinite(array)):
        raise CalibrationError(f"{where}: non-finite values ({value!r})")
    return array


def _camera(path: Path, key: str, section: dict) -> Camera:
    """One ``[cam_<n>]`` table as a `Camera`, every key checked (the error names file, section and key)."""
    missing = [k for k in _REQUIRED if k not in section]
    if missing:
        raise CalibrationError(f"{path}: section [{key}] lacks key(s) {missing}")
    where = f"{path}: [{key}]"
    name = section["name"]
    if not isinstance(name, str) or not name:
        raise CalibrationError(f"{where} name: must be a non-empty string, got {name!r}")
    size = _numbers(section["size"], f"{where} size")
    if size.shape != (2,) or np.any(size <= 0) or np.any(size != np.round(size)):
        raise CalibrationError(f"{where} size: must be [width, height], two positive integers; got {section['size']!r}")
    matrix = _numbers(section["matrix"], f"{where} matrix")
    if matrix.shape != (3, 3):
        raise CalibrationError(f"{where} matrix: must be 3 rows of 3 numbers, got shape {matrix.shape}")
    if not np.array_equal(matrix[2], [0.0, 0.0, 1.0]):
        raise CalibrationError(f"{where} matrix: last row must be [0, 0, 1], got {matrix[2].tolist()}")
    if not (matrix[0, 0] > 0 and matrix[1, 1] > 0):
        raise CalibrationError(
            f"{where} matrix: focal lengths fx = matrix[0][0] and fy = matrix[1][1] must be positive, "
            f"got {matrix[0, 0]:g} and {matrix[1, 1]:g}"
        )
    dist = _numbers(section["distortions"], f"{where} distortions")
    if dist.ndim != 1 or dist.size > 5:
        raise CalibrationError(
            f"{where} distortions: at most 5 numbers (k1, k2, p1, p2, k3), got {section['distortions']!r}"
        )
    vectors = {}
    for field, what in (("rotation", "Rodrigues vector"), ("translation", "translation")):
        vectors[field] = _numbers(section[field], f"{where} {field}")
        if vectors[field].shape != (3,):
            raise CalibrationError(f"{where} {field}: must be 3 numbers (a {what}), got {section[field]!r}")
    try:
        return Camera(name, (int(size[0]), int(size[1])), matrix, dist, vectors["rotation"], vectors["translation"])
    except (ValueError, TypeError, OverflowError) as err:
        raise CalibrationError(f"{where}: {err}") from None


def read_calibration(
    path: str | os.PathLike, views: list[str] | None = None, allow_degenerate: bool = False
) -> CameraRig:
    """Read an Anipose calibration TOML, and check that its rig is usable (`methods.geometry.rig_checks`).

    Args:
        path: the TOML file.
        views: if given, return the cameras of these views in this order; every view must have a camera.
        allow_degenerate: a rig that fails a check is returned with a warning per problem instead of refused.

    Raises:
        CalibrationError: a missing file or a folder, bytes that are not UTF-8, invalid TOML, no
            ``cam_<n>`` sections, a section or ``metadata`` that is not a table, a missing key, a malformed
            value (a size other than two positive integers, a matrix other than 3 x 3 with positive focal
            lengths and last row ``[0, 0, 1]``, non-numbers, non-finite numbers), duplicate camera numbers or
            names, or views without a camera. The message names the file, and the section and key. A rig
            failing a check of `methods.geometry.rig_checks` (the file, the camera and the check), unless
            ``allow_degenerate``.
    """
    path = Path(path)
    data = _load_toml(path)
    numbered = [(int(m.group(1)), key) for key in data if (m := _SECTION.match(key))]
    sections = sorted(numbered, key=lambda item: item[0])
    if not sections:
        raise CalibrationError(f"{path}: no [cam_<n>] sections found (keys: {sorted(data)})")
    for (a, key_a), (b, key_b) in zip(sections, sections[1:]):
        if a == b:
            raise CalibrationError(f"{path}: sections [{key_a}] and [{key_b}] have the same camera number")
    cameras = []
    for _, key in sections:
        section = data[key]
        if not isinstance(section, dict):
            raise CalibrationError(f"{path}: [{key}] must be a table of camera keys, got {type(section).__name__}")
        cameras.append(_camera(path, key, section))
    metadata = data.get("metadata", {})
    if not isinstance(metadata, dict):
        raise CalibrationError(f"{path}: [metadata] must be a table, got {type(metadata).__name__}")
    try:
        rig = CameraRig(tuple(cameras), dict(metadata))
        rig = rig if views is None else rig.subset(list(views))
    except (KeyError, ValueError) as err:
        raise CalibrationError(f"{path}: {err.args[0]}") from None
    problems = rig_problems(rig)
    if problems and not allow_degenerate:
        more = f" (and {len(problems) - 1} more)" if len(problems) > 1 else ""
        raise CalibrationError(f"{path}: {problems[0]}{more}; allow_degenerate_rig=true accepts such a rig")
    for problem in problems:
        warnings.warn(f"{path}: {problem} (accepted: allow_degenerate_rig=true)", stacklevel=2)
    return rig


def calibration_data(rig: CameraRig) -> dict:
    """A rig as the Anipose TOML's tables: ``cam_<i>`` (name, size, matrix, distortions, rotation,
    translation) in rig order, and ``metadata``."""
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
    return data


def write_calibration(rig: CameraRig, path: str | os.PathLike) -> None:
    """Write a rig as an Anipose calibration TOML, atomically (temporary file, then rename)."""
    with atomic_open(Path(path), "wb") as handle:
        tomli_w.dump(calibration_data(rig), handle)
