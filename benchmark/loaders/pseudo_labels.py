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
from methods.fsutil import atomic_dir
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
    if ds.view_crops is not None:
        raise DatasetError(
            f"{ds.root}: views are cut from fused frames (view_crops); pseudo-labeling "
            "writes one image per view, which this dataset's rows cannot mix with"
        )
    if cropped and (crop is None or crop_hw is None):
        raise ValueError(f"{ds.name} is cropped: write_pseudo_labeled needs crop (margin, min_size) and crop_hw")
    if cropped:  # the top-down path's crop sampling
        from methods.contracts import full_to_crop
        from methods.networks.topdown import crop_view
    with atomic_dir(out) as tmp:
        index = {v: [] for v in views}
        labels = {v: [] for v in views}
        boxes = {v: [] for v in views}
        for session, (frames, xy) in sorted(picks.items()):
            frames, xy = np.asarray(frames, int), np.asarray(xy, float)
            if session not in ds.videos:
                raise DatasetError(f"{ds.root}: no video session {session!r} (has {sorted(ds.videos)})")
            if xy.shape != (len(frames), len(views), len(ds.keypoint_names), 2):
                raise ValueError(
                    f"{session}: pseudo-labels have shape {xy.shape}, expected "
                    f"{(len(frames), len(views), len(ds.keypoint_names), 2)}"
                )
            for v, view in enumerate(views):
                images = video_frames(ds.videos[session][view], frames)
                folder = tmp / "labeled-data" / f"{session}_{view}"
                folder.mkdir(parents=True, exist_ok=True)
                for i, frame in enumerate(frames):
                    name = f"img{frame:06d}.png"
                    image, label = images[int(frame)], xy[i, v]
                    if cropped:
                        finite = label[np.isfinite(label).all(axis=-1)]
                        if not len(finite):
                            raise ValueError(
                                f"{session} frame {frame} view {view}: no finite pseudo-label to crop around"
                            )
                        box = crop_boxes(finite, float(crop.get("margin", 0.2)), float(crop.get("min_size", 12)))
                        image = crop_view(image, box, crop_hw)
                        label = full_to_crop(label, box, crop_hw)
                        boxes[view].append(box)
                    if not cv2.imwrite(str(folder / name), np.ascontiguousarray(image[..., ::-1])):  # RGB -> BGR
                        raise OSError(f"{folder / name}: could not write the image")
                    index[view].append(image_path(session, view, name))
                    labels[view].append(label)
        k = len(ds.keypoint_names)
        tables = [
            LabelTable(
                index=index[v], keypoints=ds.keypoint_names, xy=np.asarray(labels[v]).reshape(-1, k, 2), scorer=SCORER
            )
            for v in views
        ]
        write_labels(
            tmp, views, tables, bboxes=[np.asarray(boxes[v]).reshape(-1, 4) for v in views] if cropped else None
        )
        _write_cameras(tmp, ds, sorted(picks))
        record = {
            "source": ds.name,
            "source_root": str(ds.root),
            "source_version": ds.version,
            "sessions": {s: [int(f) for f in picks[s][0]] for s in sorted(picks)},
            **dict(provenance or {}),
        }
        (tmp / "pseudo_labels.json").write_text(json.dumps(record, indent=2))
    return out


def _write_cameras(root: Path, ds: MultiViewDataset, sessions: list[str]) -> None:
    from methods.geometry import write_calibration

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
