"""The Lightning Pose multiview layout on disk: file names, per-view checks, and the reader of its files.

Layout of a dataset folder (docs/design.md §3)::

    CollectedData_<view>.csv           labels; row n is the same instant in every view
    CollectedData_<view>_new.csv       optional fixed test set (same rules)
    labeled-data/<session>_<view>/<frame>.png
    videos/<session>_<view>.mp4
    calibration.toml | calibrations/<session>.toml
    bboxes_<view>.csv, bboxes_<view>_new.csv   optional crop boxes ``,x,y,h,w`` per row (same
                                       index as the CSV, `benchmark.loaders.boxes`); labels
                                       are then in crop pixels
    ground_truth/labeled.npz           optional (synthetic): points3d (N, K, 3), points3d_new

A frame's id is its image path with the view name removed (``labeled-data/sess0_top/img1.png``
-> ``labeled-data/sess0/img1.png``); the views of one row must agree on it. `read_layout` reads and
checks a folder's label files (`benchmark.loaders.lightning_pose` turns them into a dataset);
`benchmark.loaders.layout_writer.write_labels` writes them.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from jaxtyping import Float, Int
from PIL import Image, UnidentifiedImageError

from benchmark.loaders.boxes import read_bboxes
from benchmark.loaders.errors import DatasetFileNotFoundError, file_error
from benchmark.loaders.lp_csv import LabelTable, read_lp_csv

__all__ = [
    "labels_csv",
    "bboxes_csv",
    "ground_truth_npz",
    "image_path",
    "video_path",
    "discover_views",
    "frame_key",
    "session_of",
    "check_tables_agree",
    "read_ground_truth",
    "discover_videos",
    "image_hw",
    "require_file",
    "LayoutRows",
    "Layout",
    "read_rows",
    "read_layout",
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
        view = p.stem[len("CollectedData_") :]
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

    Read from the file's header by PIL (``Image.open`` is lazy: no pixels are decoded).
    """
    try:
        with Image.open(path) as img:
            width, height = img.size
    except (FileNotFoundError, IsADirectoryError, NotADirectoryError):
        return None
    except UnidentifiedImageError:
        raise file_error(path, "is not an image PIL can read") from None
    return int(height), int(width)


def _image_sizes(root: Path, files: Sequence[Path], indices: Sequence[Sequence[str]]):
    """Absolute image paths (N x V) and their ``(N, V, 2)`` sizes; an error names the CSV listing absent images."""
    n, v = len(indices[0]), len(files)
    paths = [[root / indices[j][i] for j in range(v)] for i in range(n)]
    hw = np.zeros((n, v, 2), dtype=np.int64)
    for j, csv_path in enumerate(files):
        missing = []
        for i in range(n):
            size = image_hw(paths[i][j])
            if size is None:
                missing.append(indices[j][i])
            else:
                hw[i, j] = size
        if missing:
            shown = ", ".join(repr(m) for m in missing[:3])
            raise file_error(
                csv_path,
                f"{len(missing)} of {n} listed images are missing under {root} (e.g. {shown})",
                DatasetFileNotFoundError,
            )
    return paths, hw


@dataclass(eq=False)
class LayoutRows:
    """One set of rows of every view (``CollectedData_<view>.csv``, or the ``_new`` test rows), checked.

    Attributes:
        files: the V label CSVs.
        tables: their tables, keypoints in the first view's file order in every view.
        frame_ids: N frame ids (:func:`frame_key` of the first view's image paths).
        sessions: N session names (:func:`session_of`, "" where the paths name none).
        image_paths: N x V absolute image paths.
        image_hw: ``(N, V, 2)`` image (height, width).
        bboxes: ``(N, V, 4)`` crop boxes ``(x, y, h, w)`` from ``bboxes_<view>[_new].csv``, or None.
    """

    files: list[Path]
    tables: list[LabelTable]
    frame_ids: list[str]
    sessions: list[str]
    image_paths: list[list[Path]]
    image_hw: Int[np.ndarray, "rows views 2"]
    bboxes: Float[np.ndarray, "rows views 4"] | None

    @property
    def keypoints(self) -> list[str]:
        return list(self.tables[0].keypoints)


@dataclass(eq=False)
class Layout:
    """The label files of a Lightning Pose multiview layout, read and checked (:func:`read_layout`).

    Attributes:
        root, views: the folder and its V views.
        rows: the ``CollectedData_<view>.csv`` rows.
        new: the ``CollectedData_<view>_new.csv`` rows (fixed test set), or None.
        ground_truth: ``ground_truth/labeled.npz`` arrays (:func:`read_ground_truth`; ``{}`` without it).
        videos: ``{session: {view: path}}`` (:func:`discover_videos`).
    """

    root: Path
    views: list[str]
    rows: LayoutRows
    new: LayoutRows | None
    ground_truth: dict[str, np.ndarray]
    videos: dict[str, dict[str, Path]]


def read_rows(root: Path, views: Sequence[str], new: bool = False) -> LayoutRows:
    """Read and check one set of rows of every view: label CSVs, their images' sizes, crop boxes."""
    root = Path(root)
    files = [require_file(labels_csv(root, v, new), "label CSV") for v in views]
    tables = [read_lp_csv(f) for f in files]
    frame_ids = check_tables_agree(tables, views, files)
    tables = [t.select_keypoints(tables[0].keypoints) for t in tables]  # same order in every view
    paths, hw = _image_sizes(root, files, [t.index for t in tables])
    box_files = [bboxes_csv(root, v, new) for v in views]
    present = [p.exists() for p in box_files]
    if any(present) and not all(present):
        absent = [p.name for p, ok in zip(box_files, present) if not ok]
        raise file_error(root, f"has crop boxes for some views but not {absent}")
    bboxes = np.stack([read_bboxes(p, t.index) for p, t in zip(box_files, tables)], axis=1) if all(present) else None
    sessions = [session_of(p, views[0]) for p in tables[0].index]
    return LayoutRows(files, tables, frame_ids, sessions, paths, hw, bboxes)


def read_layout(root: str | Path, views: Sequence[str] | None = None) -> Layout:
    """Read the label files of a Lightning Pose multiview layout (calibration is read by the loader).

    Args:
        root: dataset folder.
        views: ordered view names; None = from ``CollectedData_<view>.csv`` (sorted).

    Raises:
        DatasetFileNotFoundError: missing folder, CSV or image; a ``_new`` CSV for some views only.
        DatasetError: malformed files or views that disagree (the message names the file).
    """
    root = Path(root)
    if not root.is_dir():
        raise file_error(root, "dataset folder not found", DatasetFileNotFoundError)
    views = list(views) if views else discover_views(root)
    if not views:
        raise file_error(
            root, "has no CollectedData_<view>.csv files (Lightning Pose multiview layout)", DatasetFileNotFoundError
        )
    rows = read_rows(root, views)
    new_files = [labels_csv(root, v, True) for v in views]
    has_new = [p.exists() for p in new_files]
    if any(has_new) and not all(has_new):
        absent = [p.name for p, ok in zip(new_files, has_new) if not ok]
        raise file_error(root, f"has a test set (_new CSV) for some views but not {absent}", DatasetFileNotFoundError)
    new = read_rows(root, views, new=True) if all(has_new) else None
    if new is not None and new.keypoints != rows.keypoints:
        raise file_error(new_files[0], f"keypoints {new.keypoints} differ from {rows.files[0].name}")
    gt = read_ground_truth(root, len(rows.frame_ids), None if new is None else len(new.frame_ids), len(rows.keypoints))
    return Layout(root, views, rows, new, gt, discover_videos(root, views))


def require_file(path: Path, what: str) -> Path:
    """Raise DatasetFileNotFoundError naming ``path`` unless it is a file."""
    if not Path(path).is_file():
        raise file_error(path, f"{what} not found", DatasetFileNotFoundError)
    return Path(path)
