"""Read a Lightning Pose multiview layout (see `benchmark.loaders.layout`) into a `MultiViewDataset`.

Checks at load (each error names the file): header of every CSV, row count / row order /
keypoints agreeing across views, every image present, crop-box files matching the rows,
ground-truth shapes, and calibration cameras matching the views. NaN labels and labels outside
their image are data and become NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

from benchmark.loaders.dataset import MultiViewDataset, mask_out_of_frame
from benchmark.loaders.errors import DatasetError, DatasetFileNotFoundError, file_error
from benchmark.loaders.layout import (
    bboxes_csv, check_tables_agree, discover_videos, discover_views, image_hw, labels_csv,
    read_bboxes, read_ground_truth, require_file, session_of,
)
from benchmark.loaders.lp_csv import read_lp_csv

__all__ = ["load_lightning_pose", "load_rigs"]


@dataclass
class _Rows:
    """The arrays of one set of rows (``CollectedData`` or ``CollectedData_new``)."""

    frame_ids: list[str]
    labels: np.ndarray  # (N, V, K, 2), K = selected keypoints
    visible: np.ndarray | None
    bboxes: np.ndarray | None
    image_paths: list[list[Path]]
    image_hw: np.ndarray
    sessions: list[str]
    kp_index: list[int]  # selected keypoints as indices into the file keypoints
    file_keypoints: list[str]


def _image_sizes(root: Path, files: Sequence[Path], indices: Sequence[Sequence[str]]):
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


def _read_rows(root: Path, views: Sequence[str], keypoints: Sequence[str] | None, new: bool) -> _Rows:
    files = [require_file(labels_csv(root, v, new), "label CSV") for v in views]
    tables = [read_lp_csv(f) for f in files]
    frame_ids = check_tables_agree(tables, views, files)
    file_kps = tables[0].keypoints
    tables = [t.select_keypoints(file_kps) for t in tables]  # same order in every view
    if keypoints is None:
        keypoints = list(file_kps)
    missing = [k for k in keypoints if k not in file_kps]
    if missing:
        raise file_error(files[0], f"has no keypoints {missing} (the config asks for them); it has {file_kps}")
    kp_index = [file_kps.index(k) for k in keypoints]
    paths, hw = _image_sizes(root, files, [t.index for t in tables])
    labels = np.stack([t.xy[:, kp_index] for t in tables], axis=1)  # (N, V, K, 2)
    visible = None
    if all(t.visible is not None for t in tables):
        visible = np.stack([t.visible[:, kp_index] for t in tables], axis=1)
    box_files = [bboxes_csv(root, v, new) for v in views]
    present = [p.exists() for p in box_files]
    if any(present) and not all(present):
        absent = [p.name for p, ok in zip(box_files, present) if not ok]
        raise file_error(root, f"has crop boxes for some views but not {absent}")
    bboxes = np.stack([read_bboxes(p, t.index) for p, t in zip(box_files, tables)], axis=1) if all(present) else None
    return _Rows(
        frame_ids=frame_ids,
        labels=mask_out_of_frame(labels, hw),
        visible=visible,
        bboxes=bboxes,
        image_paths=paths,
        image_hw=hw,
        sessions=[session_of(p, views[0]) for p in tables[0].index],
        kp_index=kp_index,
        file_keypoints=list(file_kps),
    )


def _read_rig(path: Path, views: Sequence[str]):
    from methods.geometry import CalibrationError, read_calibration

    try:
        return read_calibration(path, list(views))
    except CalibrationError as err:
        msg = str(err)
        raise DatasetError(msg if str(path) in msg else f"{path}: {msg}") from None


def load_rigs(root: Path, views: Sequence[str], sessions: Sequence[str], required: bool | None):
    """Load the calibration of a layout.

    Args:
        root: dataset folder.
        views: the view names; every one needs a camera of the same name (reordered to them).
        sessions: sessions that need a rig (those with labeled frames).
        required: True = a calibration must exist, False = ignore any, None = load if present.

    Returns:
        One ``CameraRig`` (``calibration.toml``), ``{session: CameraRig}``
        (``calibrations/<session>.toml``), or None.
    """
    if required is False:
        return None
    single, folder = root / "calibration.toml", root / "calibrations"
    if single.exists():
        return _read_rig(single, views)
    tomls = sorted(folder.glob("*.toml")) if folder.is_dir() else []
    if tomls:
        rigs = {p.stem: _read_rig(p, views) for p in tomls}
        lacking = sorted({s for s in sessions if s not in rigs})
        if lacking:
            raise file_error(
                folder,
                f"no calibration for sessions {lacking} (expected {[f'{s}.toml' for s in lacking]}); "
                f"found {sorted(rigs)}",
                DatasetFileNotFoundError,
            )
        return rigs
    if required:
        raise file_error(
            root, "is configured as calibrated but has neither calibration.toml nor calibrations/<session>.toml",
            DatasetFileNotFoundError,
        )
    return None


def _dataset(name, version, root, views, keypoints, rows: _Rows, points3d, rigs, videos, test, meta):
    return MultiViewDataset(
        name=name, version=version, root=root, view_names=views, keypoint_names=keypoints,
        frame_ids=rows.frame_ids, labels=rows.labels, image_paths=rows.image_paths,
        image_hw=rows.image_hw, visible=rows.visible,
        points3d=None if points3d is None else points3d[:, rows.kp_index],
        bboxes=rows.bboxes, sessions=rows.sessions, rigs=rigs, videos=videos, test=test, meta=meta,
    )


def load_lightning_pose(
    root: str | Path,
    *,
    name: str | None = None,
    version: int = 0,
    views: Sequence[str] | None = None,
    keypoints: Sequence[str] | None = None,
    calibrated: bool | None = None,
    meta: Mapping[str, Any] | None = None,
) -> MultiViewDataset:
    """Load a Lightning Pose multiview layout.

    Args:
        root: dataset folder.
        name: dataset name (default: the folder name).
        version: data version (enters the split).
        views: ordered view names; None = from ``CollectedData_<view>.csv`` (sorted).
        keypoints: keypoints to keep, in this order; None = all, in file order.
        calibrated: True = calibration required, False = ignored, None = loaded when present.
        meta: extra config fields kept on the dataset.

    Returns:
        The dataset of ``CollectedData_<view>.csv`` rows, with ``.test`` built from the
        ``CollectedData_<view>_new.csv`` rows when every view has one.

    Raises:
        DatasetFileNotFoundError: missing folder, CSV, image or calibration.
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
    name = name or root.name
    main = _read_rows(root, views, keypoints, new=False)
    keypoints = [main.file_keypoints[i] for i in main.kp_index]
    new_files = [labels_csv(root, v, True) for v in views]
    has_new = [p.exists() for p in new_files]
    if any(has_new) and not all(has_new):
        absent = [p.name for p, ok in zip(new_files, has_new) if not ok]
        raise file_error(root, f"has a test set (_new CSV) for some views but not {absent}", DatasetFileNotFoundError)
    new = _read_rows(root, views, keypoints, new=True) if all(has_new) else None
    if new is not None and new.file_keypoints != main.file_keypoints:
        raise file_error(new_files[0], f"keypoints {new.file_keypoints} differ from {labels_csv(root, views[0]).name}")
    gt = read_ground_truth(root, len(main.frame_ids), None if new is None else len(new.frame_ids),
                           len(main.file_keypoints))
    videos = discover_videos(root, views)
    sessions = sorted({*main.sessions, *([] if new is None else new.sessions)})
    rigs = load_rigs(root, views, sessions, calibrated)
    test = None
    if new is not None:
        test = _dataset(name, version, root, views, keypoints, new, gt.get("points3d_new"), rigs, videos, None, meta)
    return _dataset(name, version, root, views, keypoints, main, gt.get("points3d"), rigs, videos, test, meta)
