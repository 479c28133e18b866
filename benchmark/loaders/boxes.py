"""Crop boxes: the square-box rule of labeled crops, and the one box CSV format of the suite.

`crop_boxes` is the rule the labeled crops follow (synthetic crops, pseudo-labeled crops). Box files use
Lightning Pose's ``bboxes_<view>.csv`` format (one file per view)::

    ,x,y,h,w
    labeled-data/sess_view/img0001.png,12.0,40.0,64.0,64.0

One row per label row (same index as ``CollectedData_<view>.csv``), or per video frame (index ``0, 1, ...``
for the boxes a top-down run cut a video at); ``x, y`` is the top-left corner and ``h, w`` the size, in
full-frame pixels (`methods.contracts.crop_to_full`). Floats are written with ``repr`` (bit-exact round
trip); the first header cell is not checked (older video box files wrote ``frame``).
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from jaxtyping import Float

from benchmark.loaders.errors import DatasetFileNotFoundError, file_error
from methods.fsutil import atomic_write_text

__all__ = ["crop_boxes", "read_bboxes", "write_bboxes", "BOX_COLUMNS"]

BOX_COLUMNS = ("x", "y", "h", "w")


def crop_boxes(uv: Float[np.ndarray, "*B K 2"], margin: float, min_size: float) -> Float[np.ndarray, "*B 4"]:
    """Square boxes ``(..., 4)``: integer ``x, y, h, w`` (Lightning Pose order) around keypoints ``(..., K, 2)``.

    Side ``(1 + 2 margin)`` times the keypoints' larger extent (at least ``min_size``), centered on them.
    """
    lo, hi = uv.min(axis=-2), uv.max(axis=-2)
    side = np.maximum((hi - lo).max(axis=-1) * (1 + 2 * margin), min_size)
    side = np.ceil(side)
    corner = np.round((lo + hi) / 2 - side[..., None] / 2)
    return np.concatenate([corner, side[..., None], side[..., None]], axis=-1)  # h = w


def read_bboxes(path: str | Path, index: Sequence[str] | None = None) -> Float[np.ndarray, "rows 4"]:
    """Read a box CSV (header ``,x,y,h,w``).

    Args:
        path: the CSV file.
        index: the row names the file must list, in order (the label CSV's index); None = any.

    Returns:
        ``(N, 4)`` float64 boxes ``(x, y, h, w)`` in full-frame pixels.

    Raises:
        DatasetFileNotFoundError: no such file.
        DatasetError: wrong header, rows that do not match ``index``, or a non-numeric cell.
    """
    path = Path(path)
    if not path.is_file():
        raise file_error(path, "box CSV not found", DatasetFileNotFoundError)
    with open(path, newline="", encoding="utf-8-sig") as f:
        rows = [r for r in csv.reader(f) if any(c.strip() for c in r)]
    if not rows or [c.strip() for c in rows[0][1:]] != list(BOX_COLUMNS):
        raise file_error(path, f"header must be ',x,y,h,w', found {','.join(rows[0]) if rows else 'an empty file'!r}")
    body = rows[1:]
    if index is not None and len(body) != len(index):
        raise file_error(path, f"has {len(body)} rows but the label CSV has {len(index)}")
    boxes = np.empty((len(body), 4))
    for r, row in enumerate(body):
        if len(row) != 5:
            raise file_error(path, f"row {r + 2} has {len(row)} cells, expected 5 (index,x,y,h,w)")
        if index is not None and row[0].strip() != index[r]:
            raise file_error(path, f"row {r + 2} is {row[0]!r} but the label CSV row is {index[r]!r}")
        try:
            boxes[r] = [float(c) for c in row[1:]]
        except ValueError:
            raise file_error(path, f"row {r + 2} has a non-numeric box {row[1:]}") from None
    return boxes


def write_bboxes(path: str | Path, index: Sequence[str], boxes: Float[np.ndarray, "rows 4"]) -> Path:
    """Write ``(N, 4)`` boxes ``(x, y, h, w)`` with row names ``index`` as a box CSV, atomically."""
    boxes = np.asarray(boxes, float)
    if boxes.shape != (len(index), 4):
        raise ValueError(f"{path}: boxes have shape {boxes.shape}, expected {(len(index), 4)}")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["", *BOX_COLUMNS])
    for name, box in zip(index, boxes.tolist()):
        w.writerow([name, *(repr(v) for v in box)])
    return atomic_write_text(path, buf.getvalue())
