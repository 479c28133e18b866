"""Fused mirror frames (Treadmill Mouse, one camera + a mirror) split into a multi-view dataset.

Lightning Pose's "multiview fused" layout: one ``CollectedData.csv`` whose keypoints carry a view
suffix (``paw1LH_top``, ``paw1LH_bot``), and one image per row holding every view stacked
vertically. View ``v`` is the row band ``[b_v, b_{v+1})`` with boundaries ``0 < split_y < H``;
a label ``(x, y)`` of that view becomes ``(x, y - b_v)`` in the view's own pixels, NaN when it
falls outside the band. Only keypoints present in every view (same base name) are kept;
keypoints starting with ``drop_prefix`` (the obstacle markers ``obs*``) are dropped.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.loaders.dataset import MultiViewDataset, dataset_identity, mask_out_of_frame
from benchmark.loaders.errors import DatasetFileNotFoundError, file_error
from benchmark.loaders.layout import VIDEO_EXTENSIONS, image_hw, require_file
from benchmark.loaders.lp_csv import read_lp_csv

__all__ = ["load_mirror_fused", "shared_keypoints"]


def shared_keypoints(names: Sequence[str], suffixes: Sequence[str], drop_prefix: str = "") -> list[str]:
    """Base names present with every suffix, in the order of the first suffix's keypoints.

    >>> shared_keypoints(["a_top", "obs_top", "a_bot", "b_bot"], ["_top", "_bot"], "obs")
    ['a']
    """
    per_view = [
        [n[: -len(s)] for n in names if n.endswith(s) and not (drop_prefix and n.startswith(drop_prefix))]
        for s in suffixes
    ]
    return [b for b in per_view[0] if all(b in other for other in per_view[1:])]


def load_mirror_fused(
    root: str | Path,
    mirror: Mapping[str, Any],
    *,
    name: str | None = None,
    version: int = 0,
    keypoints: Sequence[str] | None = None,
    meta: Mapping[str, Any] | None = None,
) -> MultiViewDataset:
    """Load a fused mirror dataset as a V-view dataset (images cut lazily).

    Args:
        root: folder with ``CollectedData.csv``, ``labeled-data/`` and ``videos/``.
        mirror: ``split_y`` (int, or V-1 increasing row boundaries), ``views`` (names, top to
            bottom), ``suffixes`` (keypoint suffix per view, default ``_<view>``),
            ``drop_prefix`` (default ``obs``), ``csv`` (default ``CollectedData.csv``).
        name, version, meta: as for `load_lightning_pose`. A ``<csv>_new.csv`` beside the CSV
            (e.g. ``CollectedData_new.csv``) becomes the fixed test set ``.test``.
        keypoints: base keypoint names to keep, in this order; None = every shared one.

    Returns:
        The dataset; ``view_crops`` holds each view's ``(y0, y1, x0, x1)`` window and
        ``videos`` maps every view of a fused video to the same file.
    """
    root = Path(root)
    if not root.is_dir():
        raise file_error(root, "dataset folder not found", DatasetFileNotFoundError)
    csv_path = require_file(root / str(mirror.get("csv", "CollectedData.csv")), "label CSV")
    views = [str(v) for v in mirror.get("views", ["top", "bot"])]
    suffixes = [str(s) for s in mirror.get("suffixes", [f"_{v}" for v in views])]
    drop = str(mirror.get("drop_prefix", "obs") or "")
    split = mirror.get("split_y")
    bounds = [int(split)] if isinstance(split, (int, float)) else [int(b) for b in (split or [])]
    if len(suffixes) != len(views) or len(bounds) != len(views) - 1 or bounds != sorted(bounds):
        raise file_error(
            csv_path,
            f"mirror config needs one suffix per view and {len(views) - 1} increasing split_y "
            f"boundaries; got views {views}, suffixes {suffixes}, split_y {split}",
        )
    table = read_lp_csv(csv_path)
    shared = shared_keypoints(table.keypoints, suffixes, drop)
    keypoints = list(keypoints) if keypoints else shared
    missing = [k for k in keypoints if k not in shared]
    if missing:
        raise file_error(csv_path, f"keypoints {missing} are not labeled in every view {views} (shared: {shared})")
    if not keypoints:
        raise file_error(csv_path, f"no keypoint has every suffix {suffixes}")
    videos = {}
    if (root / "videos").is_dir():
        for p in sorted((root / "videos").iterdir()):
            if p.suffix.lower() in VIDEO_EXTENSIONS:
                videos[p.stem] = {v: p for v in views}
    common = dict(**dataset_identity(root, name, version, views, keypoints), videos=videos, meta=meta)
    test = None
    new_path = csv_path.with_name(f"{csv_path.stem}_new{csv_path.suffix}")
    if new_path.exists():
        new_table = read_lp_csv(new_path)
        absent = [k + s for k in keypoints for s in suffixes if k + s not in new_table.keypoints]
        if absent:
            raise file_error(new_path, f"lacks keypoints {absent} that {csv_path.name} has")
        test = MultiViewDataset(**common, **_split_rows(root, new_path, new_table, keypoints, suffixes, bounds))
    return MultiViewDataset(**common, **_split_rows(root, csv_path, table, keypoints, suffixes, bounds), test=test)


def _split_rows(root: Path, csv_path: Path, table, keypoints, suffixes, bounds) -> dict[str, Any]:
    """Labels, image paths and view windows of the rows of one fused CSV."""
    paths = [root / p for p in table.index]
    sizes = [image_hw(p) for p in paths]
    absent = [table.index[i] for i, s in enumerate(sizes) if s is None]
    if absent:
        raise file_error(
            csv_path,
            f"{len(absent)} of {len(paths)} listed images are missing under {root} (e.g. {absent[:3]})",
            DatasetFileNotFoundError,
        )
    shapes = sorted(set(sizes))
    if len(shapes) != 1:
        raise file_error(csv_path, f"fused images differ in size: {shapes}")
    height, width = shapes[0]
    if not (0 < bounds[0] and bounds[-1] < height):
        raise file_error(csv_path, f"split_y {bounds} must lie inside the image height {height}")
    edges = [0, *bounds, height]
    windows = [(edges[v], edges[v + 1], 0, width) for v in range(len(suffixes))]
    labels = np.empty((len(paths), len(suffixes), len(keypoints), 2))
    for v, (suffix, (y0, _, _, _)) in enumerate(zip(suffixes, windows)):
        cols = [table.keypoints.index(k + suffix) for k in keypoints]
        labels[:, v] = table.xy[:, cols] - np.array([0.0, y0])
    hw = np.array([[(y1 - y0, x1 - x0) for y0, y1, x0, x1 in windows]] * len(paths)).reshape(len(paths), -1, 2)
    return dict(
        frame_ids=list(table.index),
        labels=mask_out_of_frame(labels, hw),
        image_hw=hw,
        image_paths=[[p] * len(suffixes) for p in paths],
        view_crops=windows,
    )
