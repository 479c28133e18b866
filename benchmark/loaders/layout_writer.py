"""`write_labels`: the label files of a Lightning Pose multiview layout (`benchmark.loaders.layout`).

Everything is checked with the rules the reader applies before anything is written; each file is then
written atomically (`methods.fsutil`).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np
from jaxtyping import Float

from benchmark.loaders.boxes import write_bboxes
from benchmark.loaders.errors import DatasetError
from benchmark.loaders.layout import bboxes_csv, check_tables_agree, ground_truth_npz, labels_csv
from benchmark.loaders.lp_csv import LabelTable, write_lp_csv
from methods.fsutil import atomic_save_npz

__all__ = ["write_labels"]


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
    (whole-folder atomicity is the caller's: build the folder in `methods.fsutil.atomic_dir`). Images,
    videos and calibration are written by the caller (``cv2.imwrite``, ``methods.geometry.write_calibration``).

    Args:
        root: dataset folder.
        view_names: the V views, in order.
        tables: per view label table (mapping view -> table, or a sequence in view order); the
            index holds image paths (see `benchmark.loaders.layout.image_path`).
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
