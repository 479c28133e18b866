"""`load_dataset`: a dataset config (``benchmark/conf/dataset/<name>.yaml``) to its `MultiViewDataset`.

The top of the loaders: it resolves the root and dispatches on ``kind`` to the format reader
(`benchmark.loaders.lightning_pose`, `benchmark.loaders.mirror_mouse`), which reads the files through
the layout primitives below it.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from benchmark.core.config import to_plain
from benchmark.loaders.dataset import MultiViewDataset
from benchmark.loaders.errors import DatasetError, DatasetFileNotFoundError, file_error
from benchmark.loaders.lightning_pose import load_lightning_pose
from benchmark.loaders.mirror_mouse import load_mirror_fused
from benchmark.loaders.paths import resolve_path

__all__ = ["DATASET_KINDS", "load_dataset"]

DATASET_KINDS = ("lightning_pose", "mirror_fused", "synthetic")


def load_dataset(cfg: Any) -> MultiViewDataset:
    """Build the dataset a dataset config describes (``benchmark/conf/dataset/<name>.yaml``).

    Args:
        cfg: the resolved dataset node (DictConfig or mapping) with ``name``, ``version``,
            ``kind`` (lightning_pose | mirror_fused | synthetic), ``root``, ``views``,
            ``keypoints``, ``calibrated`` and, for mirror_fused, a ``mirror`` block. A relative
            ``root`` is resolved against the current directory, then the repository root.

    Returns:
        The dataset, with the whole config kept in ``meta``.
    """
    cfg = dict(to_plain(cfg))
    missing = [k for k in ("name", "root") if cfg.get(k) in (None, "")]
    if missing:
        raise DatasetError(f"dataset config {cfg.get('name', '?')!r}: missing {missing}")
    name, kind = str(cfg["name"]), str(cfg.get("kind", "lightning_pose"))
    root = resolve_path(cfg["root"])
    common = dict(name=name, version=int(cfg.get("version", 0)), meta=cfg)
    if kind in ("lightning_pose", "synthetic"):
        if kind == "synthetic" and not root.exists():
            raise file_error(
                root,
                f"synthetic dataset not generated yet; run `bench data make dataset={name}`",
                DatasetFileNotFoundError,
            )
        if (root / "README.md").is_file() and not any(root.glob("CollectedData_*.csv")):
            raise file_error(
                root,
                f"has no labeled data yet; {root / 'README.md'} says where the {name} data is published "
                "and how to lay it out",
                DatasetFileNotFoundError,
            )
        return load_lightning_pose(
            root, views=cfg.get("views"), keypoints=cfg.get("keypoints"), calibrated=cfg.get("calibrated"), **common
        )
    if kind == "mirror_fused":
        if not isinstance(cfg.get("mirror"), Mapping):
            raise DatasetError(f"dataset config {name!r}: kind mirror_fused needs a 'mirror' block")
        mirror = dict(cfg["mirror"])
        if cfg.get("views"):
            if mirror.setdefault("views", cfg["views"]) != cfg["views"]:
                raise DatasetError(f"dataset config {name!r}: views {cfg['views']} != mirror.views {mirror['views']}")
        return load_mirror_fused(root, mirror, keypoints=cfg.get("keypoints"), **common)
    raise DatasetError(f"dataset config {name!r}: unknown kind {kind!r}; expected one of {list(DATASET_KINDS)}")
