"""3D keypoint tables: one row per (frame, keypoint), ``frame, keypoint, x, y, z`` in the calibration's units,
then ``x_var, y_var, z_var`` where the method has a posterior (empty cells: NaN).

`bench smooth` writes its 3D estimate as ``<out_dir>/3d.csv`` and `bench convert` a session's 3D labels as
``labels3d.csv`` in this one format; `read_points3d` gives the arrays back.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
from jaxtyping import Float

from methods.errors import BenchUserError
from methods.fsutil import atomic_write_text

__all__ = ["Points3DError", "read_points3d", "write_points3d"]

COLUMNS = ("frame", "keypoint", "x", "y", "z")
VARIANCES = ("x_var", "y_var", "z_var")


class Points3DError(BenchUserError, ValueError):
    """A 3D table that cannot be read (the message names the file and line)."""


def _cell(value: float) -> str:
    return "" if not np.isfinite(value) else repr(float(value))


def write_points3d(
    path: Path,
    frames: list[str],
    keypoints: list[str],
    xyz: Float[np.ndarray, "frames keypoints 3"],
    var: Float[np.ndarray, "frames keypoints 3"] | None = None,
) -> Path:
    """Write the table atomically; every (frame, keypoint) gets a row, NaN as an empty cell."""
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(COLUMNS + (VARIANCES if var is not None else ()))
    for t, frame in enumerate(frames):
        for k, name in enumerate(keypoints):
            row = [str(frame), name, *(_cell(v) for v in xyz[t, k])]
            if var is not None:
                row += [_cell(v) for v in var[t, k]]
            writer.writerow(row)
    return atomic_write_text(Path(path), buf.getvalue())


def read_points3d(path: Path) -> tuple[list[str], list[str], np.ndarray, np.ndarray | None]:
    """``(frames, keypoints, xyz (T, K, 3), var (T, K, 3) or None)`` in first-appearance order."""
    with open(path, newline="", encoding="utf-8") as handle:
        rows = list(csv.reader(handle))
    if not rows or tuple(rows[0][:5]) != COLUMNS:
        raise Points3DError(f"{path}: header must start with {','.join(COLUMNS)}")
    has_var = tuple(rows[0][5:8]) == VARIANCES
    frames = list(dict.fromkeys(r[0] for r in rows[1:]))
    keypoints = list(dict.fromkeys(r[1] for r in rows[1:]))
    fi, ki = {f: i for i, f in enumerate(frames)}, {k: i for i, k in enumerate(keypoints)}
    xyz = np.full((len(frames), len(keypoints), 3), np.nan)
    var = np.full_like(xyz, np.nan) if has_var else None
    for line, row in enumerate(rows[1:], start=2):
        try:
            values = [float(c) if c != "" else np.nan for c in row[2 : 8 if has_var else 5]]
        except ValueError:
            raise Points3DError(f"{path}: line {line}: a value is not a number: {row}") from None
        xyz[fi[row[0]], ki[row[1]]] = values[:3]
        if has_var:
            var[fi[row[0]], ki[row[1]]] = values[3:6]
    return frames, keypoints, xyz, var
