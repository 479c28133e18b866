"""The Lightning Pose multiview layout on disk: file names, per-view checks, and the writer.

Layout of a dataset folder (DESIGN.md §3)::

    CollectedData_<view>.csv           labels; row n is the same instant in every view
    CollectedData_<view>_new.csv       optional fixed test set (same rules)
    labeled-data/<session>_<view>/<frame>.png
    videos/<session>_<view>.mp4
    calibration.toml | calibrations/<session>.toml
    bboxes_<view>.csv, bboxes_<view>_new.csv   optional crop boxes ``,x,y,h,w`` per row (same
                                       index as the CSV); labels are then in crop pixels
    ground_truth/labeled.npz           optional (synthetic): points3d (N, K, 3), points3d_new

A frame's id is its image path with the view name removed (``labeled-data/sess0_top/img1.png``
-> ``labeled-data/sess0/img1.png``); the views of one row must agree on it.
"""

from __future__ import annotations

import csv
import io
import re
import struct
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
from jaxtyping import Float

from benchmark.loaders.errors import DatasetError, DatasetFileNotFoundError, file_error
from benchmark.loaders.fsutil import atomic_save_npz, atomic_write_text
from benchmark.loaders.lp_csv import LabelTable, write_lp_csv

__all__ = [
    "labels_csv", "bboxes_csv", "ground_truth_npz", "image_path", "video_path",
    "discover_views", "frame_key", "session_of", "check_tables_agree",
    "read_bboxes", "write_bboxes", "read_ground_truth", "discover_videos", "image_hw",
    "write_labels", "require_file",
]

VIDEO_EXTENSIONS = (".mp4", ".avi", ".mov", ".mkv")
_SEP = r"_.\-"  # separators around a view name (inside a regex character class)


def labels_csv(root: Path, view: str, new: bool = False) -> Path:
    """``root/CollectedData_<view>[_new].csv``."""
    return Path(root) / f"CollectedData_{view}{'_new' if new else ''}.csv"


def bboxes_csv(root: Path, view: str, new: bool = False) -> Path:
    """``root/bboxes_<view>[_new].csv``."""
    return Path(root) / f"bboxes_{view}{'_new' if new else ''}.csv"


def ground_truth_npz(root: Path) -> Path:
    """``root/ground_truth/labeled.npz``."""
    return Path(root) / "ground_truth" / "labeled.npz"


def image_path(session: str, view: str, frame: str) -> str:
    """Relative image path ``labeled-data/<session>_<view>/<frame>`` as the CSV index holds it."""
    return f"labeled-data/{session}_{view}/{frame}"


def video_path(root: Path, session: str, view: str, ext: str = ".mp4") -> Path:
    """``root/videos/<session>_<view><ext>``."""
    return Path(root) / "videos" / f"{session}_{view}{ext}"


def discover_views(root: Path) -> list[str]:
    """View names from ``CollectedData_<view>.csv`` files (``_new`` files excluded), sorted."""
    views = []
    for p in Path(root).glob("CollectedData_*.csv"):
        view = p.stem[len("CollectedData_"):]
        if view.endswith("_new") and (Path(root) / f"CollectedData_{view[:-4]}.csv").exists():
            continue
        views.append(view)
    return sorted(views)


def _view_pattern(view: str) -> re.Pattern:
    # the view name as a whole token: at the start or after a separator, at the end or before one
    return re.compile(rf"(^|[{_SEP}]){re.escape(view)}(?=$|[{_SEP}])")


def frame_key(path: str, view: str) -> str:
    """The image path with the view name removed from every path component.

    ``labeled-data/sess0_Cam-A/img7.png`` -> ``labeled-data/sess0/img7.png`` for view ``Cam-A``;
    ``labeled-data/top/img7.png`` -> ``labeled-data/img7.png``. Frame numbers pass through.
    """
    pattern = _view_pattern(view)
    parts = []
    for part in str(path).replace("\\", "/").split("/"):
        stripped = pattern.sub("", part)
        if stripped != part:
            stripped = stripped.strip("_-")
        if stripped:
            parts.append(stripped)
    return "/".join(parts)


def session_of(path: str, view: str) -> str:
    """Session of an image path: its folder ``<session>_<view>`` minus the view ("" if none)."""
    pattern = _view_pattern(view)
    for part in str(path).replace("\\", "/").split("/")[:-1]:
        if pattern.search(part):
            return pattern.sub("", part).strip("_-")
    return ""


def check_tables_agree(tables: Sequence[LabelTable], views: Sequence[str], files: Sequence[Path]) -> list[str]:
    """Check that the views' tables describe the same instants; return the frame ids.

    Rows must match in count and, after :func:`frame_key`, in name; keypoint sets must match.

    Raises:
        DatasetError: naming the file that disagrees with the first view's file, and how.
    """
    ref, ref_view, ref_file = tables[0], views[0], files[0]
    keys = [frame_key(p, ref_view) for p in ref.index]
    seen: dict[str, int] = {}
    for r, key in enumerate(keys):
        if key in seen:
            raise file_error(ref_file, f"rows {seen[key] + 4} and {r + 4} are the same frame {ref.index[r]!r}")
        seen[key] = r
    for table, view, path in zip(tables[1:], views[1:], files[1:]):
        if len(table.index) != len(ref.index):
            raise file_error(
                path,
                f"has {len(table.index)} rows but {ref_file.name} has {len(ref.index)}; "
                "row n must be the same instant in every view",
            )
        if set(table.keypoints) != set(ref.keypoints):
            missing = [k for k in ref.keypoints if k not in table.keypoints]
            extra = [k for k in table.keypoints if k not in ref.keypoints]
            raise file_error(
                path, f"keypoints differ from {ref_file.name}: missing {missing}, not in {ref_file.name}: {extra}"
            )
        for r, (a, b) in enumerate(zip(ref.index, table.index)):
            if frame_key(b, view) != keys[r]:
                raise file_error(
                    path,
                    f"row {r + 4} is {b!r} but row {r + 4} of {ref_file.name} is {a!r}; "
                    "rows must list the same frames in the same order in every view",
                )
    return keys


def read_bboxes(path: Path, index: Sequence[str]) -> Float[np.ndarray, "rows 4"]:
    """Read ``bboxes_<view>.csv`` (header ``,x,y,h,w``) whose rows must match ``index``.

    Returns:
        ``(N, 4)`` float64 boxes ``(x, y, h, w)`` in full-frame pixels.
    """
    path = Path(path)
    with open(path, newline="", encoding="utf-8-sig") as f:
        rows = [r for r in csv.reader(f) if any(c.strip() for c in r)]
    if not rows or [c.strip() for c in rows[0][1:]] != ["x", "y", "h", "w"]:
        raise file_error(path, f"header must be ',x,y,h,w', found {','.join(rows[0]) if rows else 'an empty file'!r}")
    body = rows[1:]
    if len(body) != len(index):
        raise file_error(path, f"has {len(body)} rows but the label CSV has {len(index)}")
    boxes = np.empty((len(body), 4))
    for r, row in enumerate(body):
        if len(row) != 5:
            raise file_error(path, f"row {r + 2} has {len(row)} cells, expected 5 (index,x,y,h,w)")
        if row[0].strip() != index[r]:
            raise file_error(path, f"row {r + 2} is {row[0]!r} but the label CSV row is {index[r]!r}")
        try:
            boxes[r] = [float(c) for c in row[1:]]
        except ValueError:
            raise file_error(path, f"row {r + 2} has a non-numeric box {row[1:]}") from None
    return boxes


def write_bboxes(path: Path, index: Sequence[str], boxes: np.ndarray) -> Path:
    """Write ``(N, 4)`` boxes ``(x, y, h, w)`` as ``bboxes_<view>.csv``, atomically."""
    boxes = np.asarray(boxes, float)
    if boxes.shape != (len(index), 4):
        raise ValueError(f"{path}: boxes have shape {boxes.shape}, expected {(len(index), 4)}")
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(["", "x", "y", "h", "w"])
    for name, box in zip(index, boxes.tolist()):
        w.writerow([name, *(repr(v) for v in box)])
    return atomic_write_text(path, buf.getvalue())


def read_ground_truth(root: Path, n_rows: int, n_new: int | None, n_keypoints: int) -> dict[str, np.ndarray]:
    """Read ``ground_truth/labeled.npz`` if present and check its shapes against the labels.

    Returns:
        ``{"points3d": (N, K, 3)}`` plus ``"points3d_new"`` when present; ``{}`` without the file.
    """
    path = ground_truth_npz(root)
    if not path.exists():
        return {}
    with np.load(path) as z:
        arrays = {k: np.asarray(z[k], float) for k in ("points3d", "points3d_new") if k in z.files}
    for key, rows in (("points3d", n_rows), ("points3d_new", n_new)):
        if key in arrays and rows is not None and arrays[key].shape != (rows, n_keypoints, 3):
            raise file_error(
                path, f"{key} has shape {arrays[key].shape}, expected {(rows, n_keypoints, 3)} (rows, keypoints, 3)"
            )
    return arrays


def discover_videos(root: Path, views: Sequence[str]) -> dict[str, dict[str, Path]]:
    """``{session: {view: path}}`` from ``videos/<session>_<view>.<ext>`` (longest view match)."""
    out: dict[str, dict[str, Path]] = {}
    folder = Path(root) / "videos"
    if not folder.is_dir():
        return out
    for p in sorted(folder.iterdir()):
        if p.suffix.lower() not in VIDEO_EXTENSIONS:
            continue
        for view in sorted(views, key=len, reverse=True):
            if p.stem.endswith(f"_{view}"):
                out.setdefault(p.stem[: -len(view) - 1], {})[view] = p
                break
    return out


def image_hw(path: Path) -> tuple[int, int] | None:
    """(height, width) of an image, or None when the file does not exist.

    PNGs are sized from their header (24 bytes, no decoding); other formats are decoded.
    """
    try:
        with open(path, "rb") as f:
            head = f.read(24)
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        return None
    if head[:8] == b"\x89PNG\r\n\x1a\n" and head[12:16] == b"IHDR":
        width, height = struct.unpack(">II", head[16:24])
        return int(height), int(width)
    import cv2

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise file_error(path, "is not an image OpenCV can read")
    return int(img.shape[0]), int(img.shape[1])


def _as_list(view_names: Sequence[str], items, what: str) -> list:
    if items is None:
        return [None] * len(view_names)
    if isinstance(items, Mapping):
        missing = [v for v in view_names if v not in items]
        if missing:
            raise ValueError(f"write_labels: {what} missing for views {missing}")
        return [items[v] for v in view_names]
    items = list(items)
    if len(items) != len(view_names):
        raise ValueError(f"write_labels: {len(items)} {what} for {len(view_names)} views")
    return items


def write_labels(
    root: str | Path,
    view_names: Sequence[str],
    tables: Mapping[str, LabelTable] | Sequence[LabelTable],
    *,
    new_tables: Mapping[str, LabelTable] | Sequence[LabelTable] | None = None,
    bboxes: Mapping[str, np.ndarray] | Sequence[np.ndarray] | None = None,
    bboxes_new: Mapping[str, np.ndarray] | Sequence[np.ndarray] | None = None,
    points3d: Float[np.ndarray, "rows keypoints 3"] | None = None,
    points3d_new: Float[np.ndarray, "rows_new keypoints 3"] | None = None,
) -> list[Path]:
    """Write the label files of a Lightning Pose multiview layout under ``root``.

    Everything is checked first (the same rules the reader applies), then each file is written
    atomically: a call that fails a check writes nothing, and no file is ever half-written
    (whole-folder atomicity is the caller's: write into a temporary folder, then move it). Images, videos and calibration are written by
    the caller (``cv2.imwrite``, ``methods.geometry.write_calibration``).

    Args:
        root: dataset folder.
        view_names: the V views, in order.
        tables: per view label table (mapping view -> table, or a sequence in view order); the
            index holds image paths (see :func:`image_path`).
        new_tables: optional fixed test set, written as ``CollectedData_<view>_new.csv``.
        bboxes: optional per view ``(N, 4)`` crop boxes ``(x, y, h, w)``.
        bboxes_new: optional per view boxes of the ``_new`` rows.
        points3d: optional ``(N, K, 3)`` ground truth aligned with the rows.
        points3d_new: optional ``(N_new, K, 3)`` ground truth of the ``_new`` rows.

    Returns:
        The paths written.
    """
    root = Path(root)
    views = list(view_names)
    plan: list[tuple[Path, object]] = []
    for new, group, boxes in ((False, tables, bboxes), (True, new_tables, bboxes_new)):
        if group is None:
            if boxes is not None:
                raise ValueError("write_labels: bboxes_new given without new_tables")
            continue
        group = _as_list(views, group, "tables")
        files = [labels_csv(root, v, new) for v in views]
        try:
            check_tables_agree(group, views, files)
        except DatasetError as err:
            raise ValueError(f"write_labels: {err}") from None
        plan += list(zip(files, group))
        for view, table, box in zip(views, group, _as_list(views, boxes, "bboxes")):
            if box is not None:
                box = np.asarray(box, float)
                if box.shape != (len(table.index), 4):
                    raise ValueError(f"write_labels: bboxes of {view} have shape {box.shape}")
                plan.append((bboxes_csv(root, view, new), (table.index, box)))
    gt = {}
    for key, arr, group in (("points3d", points3d, tables), ("points3d_new", points3d_new, new_tables)):
        if arr is not None:
            if group is None:
                raise ValueError(f"write_labels: {key} given without its tables")
            first = _as_list(views, group, "tables")[0]
            arr = np.asarray(arr, float)
            if arr.shape != (len(first.index), len(first.keypoints), 3):
                raise ValueError(f"write_labels: {key} has shape {arr.shape}")
            gt[key] = arr
    written = []
    for path, item in plan:
        if isinstance(item, LabelTable):
            written.append(write_lp_csv(path, item))
        else:
            written.append(write_bboxes(path, *item))
    if gt:
        written.append(atomic_save_npz(ground_truth_npz(root), **gt))
    return written


def require_file(path: Path, what: str) -> Path:
    """Raise DatasetFileNotFoundError naming ``path`` unless it is a file."""
    if not Path(path).is_file():
        raise file_error(path, f"{what} not found", DatasetFileNotFoundError)
    return Path(path)
