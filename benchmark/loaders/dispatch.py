"""`load_dataset`: a dataset config (``benchmark/conf/dataset/<name>.yaml``) to its `MultiViewDataset`.

The top of the loaders: it resolves the root and dispatches on ``kind`` to the format reader
(`benchmark.loaders.lightning_pose`, `benchmark.loaders.mirror_mouse`), which reads the files through
the layout primitives below it.
"""

from __future__ import annotations

from typing import Any

from benchmark.core.config import to_plain
from benchmark.loaders.dataset import MultiViewDataset
from benchmark.loaders.dataset_config import DATASET_KINDS, dataset_section
from benchmark.loaders.errors import DatasetFileNotFoundError, file_error
from benchmark.loaders.lightning_pose import load_lightning_pose
from benchmark.loaders.mirror_mouse import load_mirror_fused
from benchmark.loaders.paths import resolve_path

__all__ = ["DATASET_KINDS", "load_dataset"]


def load_dataset(cfg: Any) -> MultiViewDataset:
    """Build the dataset a dataset config describes (``benchmark/conf/dataset/<name>.yaml``).

    Args:
        cfg: the resolved dataset node (DictConfig or mapping) with ``name``, ``version``,
            ``kind`` (lightning_pose | mirror_fused | synthetic), ``root``, ``views``,
            ``keypoints``, ``calibrated`` and, for mirror_fused, a ``mirror`` block. A relative
            ``root`` is resolved against the current directory, then the repository root.

    Returns:
        The dataset, with the whole config kept in ``meta``.

    Raises:
        DatasetConfigError: the config does not fit `benchmark.loaders.dataset_config.DatasetSection`.
    """
    cfg = dict(to_plain(cfg))
    section = dataset_section(cfg)  # refuses an unknown key, a bad value or kind, naming the dataset and key
    name, kind, root = section.name, section.kind, resolve_path(section.root)
    common = dict(name=name, version=section.version or 0, meta=cfg)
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
            root, views=section.views, keypoints=section.keypoints, calibrated=section.calibrated, **common
        )
    mirror = dict(cfg["mirror"])  # as given: the reader's defaults fill the rest
    if section.views:
        mirror.setdefault("views", section.views)
    return load_mirror_fused(root, mirror, keypoints=section.keypoints, **common)
