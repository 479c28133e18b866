"""Pseudo-labeled video frames as an ordinary Lightning Pose multiview dataset.

`write_pseudo_labeled` extracts the picked frames of a dataset's videos and writes them with their
pseudo-labels in the layout every loader reads (`benchmark.loaders.layout`)::

    <out>/CollectedData_<view>.csv             the pseudo-labels (x, y per keypoint)
    <out>/labeled-data/<session>_<view>/img%06d.png
    <out>/bboxes_<view>.csv                    cropped datasets: crop boxes around the pseudo-labels
    <out>/calibration.toml | calibrations/<session>.toml   the videos' cameras (calibrated datasets)
    <out>/pseudo_labels.json                   provenance: source dataset, sessions, frames, settings

For a cropped dataset (labeled images are crops, videos are full frames) each picked frame is cut
around its pseudo-labels with the same square-box rule the labeled crops follow and sampled at the
dataset's crop size as top-down prediction samples its crops (`methods.networks.topdown.crop_view`); the
labels are then crop pixels, exactly like the dataset's own labeled rows.
The folder is built next to ``out`` and swapped into place when complete (`methods.fsutil.atomic_dir`).
"""

from __future__ import annotations

import json
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from benchmark.loaders.boxes import crop_boxes
from benchmark.loaders.dataset import MultiViewDataset
from benchmark.loaders.dispatch import load_dataset
from benchmark.loaders.errors import DatasetError, file_error
from benchmark.loaders.layout import image_path
from benchmark.loaders.layout_writer import write_labels
from benchmark.loaders.lp_csv import LabelTable
from methods.contracts import full_to_crop
from methods.fsutil import atomic_dir
from methods.geometry import write_calibration
from methods.video import iter_video_frames

__all__ = ["write_pseudo_labeled", "load_pseudo_labeled", "video_frames", "SCORER"]

SCORER = "eks-pseudo-labels"


def video_frames(path: Path, frames: np.ndarray) -> dict[int, np.ndarray]:
    """The requested frames (RGB uint8) of one video, read in one sequential pass."""

    wanted = set(int(f) for f in frames)
    out: dict[int, np.ndarray] = {}
    read = 0
    try:
        for read, (image,) in enumerate(iter_video_frames([path], max(wanted, default=-1) + 1), 1):
            if read - 1 in wanted:
                out[read - 1] = image
    except FileNotFoundError:
        raise file_error(path, "OpenCV cannot open this video") from None
    missing = sorted(wanted - set(out))
    if missing:
        raise file_error(path, f"has only {read} readable frames; pseudo-labels ask for frames {missing[:5]}")
    return out


def write_pseudo_labeled(
    out: str | Path,
    ds: MultiViewDataset,
    picks: Mapping[str, tuple[np.ndarray, np.ndarray]],
    *,
    crop: Mapping[str, float] | None = None,
    crop_hw: tuple[int, int] | None = None,
    provenance: Mapping[str, Any] | None = None,
) -> Path:
    """Write pseudo-labeled video frames of ``ds`` as a Lightning Pose layout at ``out``.

    Args:
        out: the dataset folder to create (replaced if it exists).
        ds: the source dataset (its videos, views, keypoints and cameras).
        picks: ``{session: (frames (N,), xy (N, V, K, 2))}``, pseudo-labels in the video's pixels.
        crop: for a cropped dataset, the box rule ``{margin, min_size}`` of its labeled crops.
        crop_hw: for a cropped dataset, the (height, width) of its crop images.
        provenance: extra fields for ``pseudo_labels.json`` (selector, counts, ...).

    Returns:
        ``out``.
    """
    out = Path(out)
    views, cropped = list(ds.view_names), ds.bboxes is not None
    _check_writable(ds, crop, crop_hw)
    with atomic_dir(out) as tmp:
        rows = {v: _ViewRows() for v in views}
        for session, (frames, xy) in sorted(picks.items()):
            frames, xy = _session_picks(ds, session, frames, xy)
            for v, view in enumerate(views):
                images = video_frames(ds.videos[session][view], frames)
                folder = tmp / "labeled-data" / f"{session}_{view}"
                folder.mkdir(parents=True, exist_ok=True)
                for i, frame in enumerate(frames):
                    name = f"img{frame:06d}.png"
                    image, label = images[int(frame)], xy[i, v]
                    if cropped:
                        where = f"{session} frame {frame} view {view}"
                        image, label, box = _crop_around_labels(image, label, crop, crop_hw, where)
                        rows[view].boxes.append(box)
                    _write_png(folder / name, image)
                    rows[view].index.append(image_path(session, view, name))
                    rows[view].labels.append(label)
        _write_tables(tmp, ds, rows, cropped)
        _write_cameras(tmp, ds, sorted(picks))
        _write_record(tmp, ds, picks, provenance)
    return out


@dataclass
class _ViewRows:
    """One view's label rows as they are written: image paths, labels and (cropped datasets) crop boxes."""

    index: list[str] = field(default_factory=list)
    labels: list[np.ndarray] = field(default_factory=list)
    boxes: list[np.ndarray] = field(default_factory=list)


def _check_writable(ds: MultiViewDataset, crop: Mapping[str, float] | None, crop_hw: tuple[int, int] | None) -> None:
    """Refuse a source whose rows a one-image-per-view layout cannot hold, or a cropped one without its box rule."""
    if ds.view_crops is not None:
        raise DatasetError(
            f"{ds.root}: views are cut from fused frames (view_crops); pseudo-labeling "
            "writes one image per view, which this dataset's rows cannot mix with"
        )
    if ds.bboxes is not None and (crop is None or crop_hw is None):
        raise ValueError(f"{ds.name} is cropped: write_pseudo_labeled needs crop (margin, min_size) and crop_hw")


def _session_picks(ds: MultiViewDataset, session: str, frames, xy) -> tuple[np.ndarray, np.ndarray]:
    """One session's picks as ``(frames (N,) int, xy (N, V, K, 2) float)``, refused when ``ds`` has no video
    session of that name or the pseudo-labels do not have one point per frame, view and keypoint."""
    frames, xy = np.asarray(frames, int), np.asarray(xy, float)
    if session not in ds.videos:
        raise DatasetError(f"{ds.root}: no video session {session!r} (has {sorted(ds.videos)})")
    expected = (len(frames), len(ds.view_names), len(ds.keypoint_names), 2)
    if xy.shape != expected:
        raise ValueError(f"{session}: pseudo-labels have shape {xy.shape}, expected {expected}")
    return frames, xy


def _crop_around_labels(
    image: np.ndarray, label: np.ndarray, crop: Mapping[str, float], crop_hw: tuple[int, int], where: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(crop image, label in crop pixels, box)``: the square box around the finite pseudo-labels that the
    dataset's labeled crops follow (``crop``'s margin and min_size), sampled at ``crop_hw`` as top-down
    prediction samples its crops, so the row is like the dataset's own."""
    # lazy: methods.networks (torch, Lightning), only to crop around a cropped dataset's labels
    from methods.networks.topdown import crop_view

    finite = label[np.isfinite(label).all(axis=-1)]
    if not len(finite):
        raise ValueError(f"{where}: no finite pseudo-label to crop around")
    box = crop_boxes(finite, float(crop.get("margin", 0.2)), float(crop.get("min_size", 12)))
    return crop_view(image, box, crop_hw), full_to_crop(label, box, crop_hw), box


def _write_png(path: Path, image: np.ndarray) -> None:
    """Write an RGB uint8 image as PNG (OpenCV takes BGR); a failed write raises instead of passing silently."""
    if not cv2.imwrite(str(path), np.ascontiguousarray(image[..., ::-1])):
        raise OSError(f"{path}: could not write the image")


def _write_tables(root: Path, ds: MultiViewDataset, rows: Mapping[str, _ViewRows], cropped: bool) -> None:
    """The ``CollectedData_<view>.csv`` of every view and, for a cropped dataset, its ``bboxes_<view>.csv``."""
    views, k = list(ds.view_names), len(ds.keypoint_names)
    tables = [
        LabelTable(
            index=rows[v].index,
            keypoints=ds.keypoint_names,
            xy=np.asarray(rows[v].labels).reshape(-1, k, 2),
            scorer=SCORER,
        )
        for v in views
    ]
    boxes = [np.asarray(rows[v].boxes).reshape(-1, 4) for v in views] if cropped else None
    write_labels(root, views, tables, bboxes=boxes)


def _write_record(
    root: Path,
    ds: MultiViewDataset,
    picks: Mapping[str, tuple[np.ndarray, np.ndarray]],
    provenance: Mapping[str, Any] | None,
) -> None:
    """``pseudo_labels.json``: the source dataset, the frames picked per session and ``provenance``'s fields."""
    record = {
        "source": ds.name,
        "source_root": str(ds.root),
        "source_version": ds.version,
        "sessions": {s: [int(f) for f in picks[s][0]] for s in sorted(picks)},
        **dict(provenance or {}),
    }
    (root / "pseudo_labels.json").write_text(json.dumps(record, indent=2))


def _write_cameras(root: Path, ds: MultiViewDataset, sessions: list[str]) -> None:
    """The cameras of a calibrated ``ds``: one ``calibration.toml`` where every session has the same rig, else one
    ``calibrations/<session>.toml`` per session written."""
    if not ds.calibrated:
        return
    rigs = {s: ds.rigs[s].subset(ds.view_names) for s in sessions}
    if ds.shared_rig is not None or len({id(r) for r in ds.rigs.values()}) == 1:
        write_calibration(
            next(iter(rigs.values())) if rigs else ds.rig.subset(ds.view_names), root / "calibration.toml"
        )
        return
    (root / "calibrations").mkdir()
    for session, rig in rigs.items():
        write_calibration(rig, root / "calibrations" / f"{session}.toml")


def load_pseudo_labeled(root: str | Path, ds: MultiViewDataset) -> MultiViewDataset:
    """Read a folder `write_pseudo_labeled` wrote, with ``ds``'s views and keypoints."""
    return load_dataset(
        {
            "name": f"{ds.name}-pseudo",
            "kind": "lightning_pose",
            "root": str(root),
            "views": list(ds.view_names),
            "keypoints": list(ds.keypoint_names),
            "calibrated": ds.calibrated,
            "version": ds.version,
        }
    )
