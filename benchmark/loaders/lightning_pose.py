"""Read a Lightning Pose multiview layout into a `MultiViewDataset`.

One load goes down the layers: `benchmark.loaders.layout.read_layout` reads and checks the files
(header of every CSV, row count / row order / keypoints agreeing across views, every image present,
crop-box files matching the rows, ground-truth shapes); this module keeps the configured keypoints,
masks labels outside their image (NaN labels are data) and loads the calibration, whose cameras must
match the views. Each error names the file.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.loaders.dataset import MultiViewDataset, dataset_identity, mask_out_of_frame
from benchmark.loaders.errors import DatasetError, DatasetFileNotFoundError, file_error
from benchmark.loaders.layout import LayoutRows, read_layout
from methods.geometry import CalibrationError, read_calibration

__all__ = ["load_lightning_pose", "load_rigs"]


def _read_rig(path: Path, views: Sequence[str]):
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
            root,
            "is configured as calibrated but has neither calibration.toml nor calibrations/<session>.toml",
            DatasetFileNotFoundError,
        )
    return None


def _dataset(rows: LayoutRows, kp_index: list[int], points3d, **common) -> MultiViewDataset:
    """The dataset of one set of rows, with the keypoints ``kp_index`` (indices into the file keypoints)."""
    labels = np.stack([t.xy[:, kp_index] for t in rows.tables], axis=1)  # (N, V, K, 2)
    visible = None
    if all(t.visible is not None for t in rows.tables):
        visible = np.stack([t.visible[:, kp_index] for t in rows.tables], axis=1)
    return MultiViewDataset(
        frame_ids=rows.frame_ids,
        labels=mask_out_of_frame(labels, rows.image_hw),
        image_paths=rows.image_paths,
        image_hw=rows.image_hw,
        visible=visible,
        points3d=None if points3d is None else points3d[:, kp_index],
        bboxes=rows.bboxes,
        sessions=rows.sessions,
        **common,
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
    layout = read_layout(root, views)
    root, views, file_kps = layout.root, layout.views, layout.rows.keypoints
    keypoints = list(file_kps) if keypoints is None else list(keypoints)
    missing = [k for k in keypoints if k not in file_kps]
    if missing:
        raise file_error(
            layout.rows.files[0], f"has no keypoints {missing} (the config asks for them); it has {file_kps}"
        )
    kp_index = [file_kps.index(k) for k in keypoints]
    sessions = sorted({*layout.rows.sessions, *([] if layout.new is None else layout.new.sessions)})
    common = dict(
        **dataset_identity(root, name, version, views, keypoints),
        rigs=load_rigs(root, views, sessions, calibrated),
        videos=layout.videos,
        meta=meta,
    )
    gt = layout.ground_truth
    test = None if layout.new is None else _dataset(layout.new, kp_index, gt.get("points3d_new"), **common)
    return _dataset(layout.rows, kp_index, gt.get("points3d"), test=test, **common)
