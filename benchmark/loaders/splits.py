"""Seeded train / val / test splits (docs/design.md §5), a pure function of
(dataset name + version, seed, n_train).

* **Test** is fixed: the ``CollectedData_<view>_new.csv`` rows when the layout has them, else the
  ``round(test_fraction * N)`` frames with the smallest ``sha256(f"{name}:v{version}:test:{id}")``
  (independent of the seed).
* The remaining frames are shuffled by sorting on ``sha256(f"{name}:v{version}:{seed}:{id}")``;
  the first ``max(1, round(val_fraction * n))`` are validation, the rest training.
* ``n_train`` keeps the first n of the shuffled training list, so the 100-frame set is inside the
  200-frame set of the same seed; ``"all"`` keeps every one.

Hashing instead of a numpy RNG makes the lists identical on every machine and numpy version,
and independent of the order frame ids are given in. Change the algorithm only together with
``SPLIT_VERSION`` (the golden-list test pins it).
"""

from __future__ import annotations

import hashlib
from collections.abc import Iterable, Mapping, Sequence
from typing import Any, NamedTuple

from benchmark.core.sentinels import ALL
from benchmark.loaders.errors import DatasetError, SplitTooSmallError

__all__ = ["SPLIT_VERSION", "Split", "make_split", "select_test_ids", "split_for_dataset", "split_datasets"]

SPLIT_VERSION = 1


class Split(NamedTuple):
    """Frame ids of one split; train and val in shuffled order, test in hash order (:func:`split_datasets` puts
    each in the label file's row order)."""

    train: list[str]
    val: list[str]
    test: list[str]


def _digest(text: str) -> str:
    return hashlib.sha256(text.encode("utf-8")).hexdigest()


def _hash_order(ids: Iterable[str], prefix: str) -> list[str]:
    return sorted(set(ids), key=lambda f: (_digest(f"{prefix}:{f}"), f))


def _round(x: float) -> int:
    return int(x + 0.5)


def select_test_ids(
    frame_ids: Sequence[str], *, dataset_name: str, dataset_version: int, test_fraction: float
) -> list[str]:
    """The seed-independent test set of a layout without ``_new`` files.

    Returns:
        ``round(test_fraction * N)`` frame ids with the smallest test hash, in hash order.
    """
    if not 0.0 <= test_fraction < 1.0:
        raise ValueError(f"{dataset_name}: test_fraction must be in [0, 1), got {test_fraction}")
    order = _hash_order(frame_ids, f"{dataset_name}:v{dataset_version}:test")
    return order[: _round(test_fraction * len(order))]


def make_split(
    frame_ids: Sequence[str],
    test_ids: Sequence[str],
    *,
    dataset_name: str,
    dataset_version: int,
    seed: int,
    n_train: int | str,
    val_fraction: float = 0.05,
) -> Split:
    """Split ``frame_ids`` into train / val around a fixed test set.

    Args:
        frame_ids: ids of the frames available for training and validation (duplicates and
            order do not matter); any that are also in ``test_ids`` are left out.
        test_ids: the fixed test frame ids.
        dataset_name, dataset_version: the dataset the split belongs to.
        seed: the run seed.
        n_train: number of training frames (the first n of the shuffled list) or ``"all"``.
        val_fraction: share of the non-test frames used for validation (at least one frame
            when positive).

    Returns:
        The split.

    Raises:
        DatasetError: ``n_train`` larger than the available training frames (names the dataset
            and both counts), or a bad ``n_train`` / ``val_fraction``.
    """
    if not 0.0 <= val_fraction < 1.0:
        raise ValueError(f"{dataset_name}: val_fraction must be in [0, 1), got {val_fraction}")
    test = _hash_order(test_ids, f"{dataset_name}:v{dataset_version}:test")
    test_set = set(test)
    pool = _hash_order((f for f in frame_ids if f not in test_set), f"{dataset_name}:v{dataset_version}:{seed}")
    n_val = max(1, _round(val_fraction * len(pool))) if val_fraction > 0 and len(pool) > 1 else 0
    val, train = pool[:n_val], pool[n_val:]
    if isinstance(n_train, str):
        if n_train != ALL:
            raise DatasetError(f"{dataset_name}: n_train must be an integer or 'all', got {n_train!r}")
    else:
        if int(n_train) != n_train or n_train < 1:
            raise DatasetError(f"{dataset_name}: n_train must be a positive integer or 'all', got {n_train!r}")
        if n_train > len(train):
            raise SplitTooSmallError(
                f"{dataset_name} v{dataset_version}: n_train={n_train} but only {len(train)} training frames "
                f"are available ({len(pool) + len(test)} frames: {len(test)} test, {len(val)} val); "
                f"ask for n_train=all or n_train<={len(train)}"
            )
        train = train[: int(n_train)]
    return Split(train=train, val=val, test=test)


def _split_cfg(ds: Any, cfg: Mapping[str, Any] | None) -> Mapping[str, Any]:
    if cfg is None:
        cfg = ds.meta
    if hasattr(cfg, "items") and "split" in cfg:
        cfg = cfg["split"]
    return cfg or {}


def split_for_dataset(ds: Any, cfg: Mapping[str, Any] | None, seed: int, n_train: int | str) -> Split:
    """The split of a `MultiViewDataset` for one run.

    Args:
        ds: the dataset (its name, version, frame ids and ``.test``).
        cfg: the dataset config or its ``split`` block (``val_fraction``, ``test_fraction``);
            None = ``ds.meta``.
        seed: the run seed.
        n_train: int or ``"all"``.

    Returns:
        The split. With a ``_new`` test set, ``test`` holds ``ds.test``'s frame ids; otherwise
        they are rows of ``ds`` (see :func:`split_datasets`).
    """
    split = _split_cfg(ds, cfg)
    val_fraction = float(split.get("val_fraction", 0.05))
    if ds.test is not None:
        test_ids = list(ds.test.frame_ids)
    else:
        test_ids = select_test_ids(
            ds.frame_ids,
            dataset_name=ds.name,
            dataset_version=ds.version,
            test_fraction=float(split.get("test_fraction", 0.25)),
        )
    return make_split(
        ds.frame_ids,
        test_ids,
        dataset_name=ds.name,
        dataset_version=ds.version,
        seed=seed,
        n_train=n_train,
        val_fraction=val_fraction,
    )


def split_datasets(ds: Any, split: Split):
    """``(train, val, test)`` datasets of a split (test taken from ``ds.test`` when it has one).

    Each holds its split's frames in the row order of the label file they come from (``CollectedData_<view>.csv``,
    or ``CollectedData_<view>_new.csv`` for a ``_new`` test set), not in the split's shuffled or hash order: the
    order a run's labeled-frame predictions (``predictions/<train|val|test>_<view>.csv``) and their scoring take,
    so those files line up with the label files row by row, as Lightning Pose writes its own.
    """
    test_source = ds.test if ds.test is not None else ds
    return _in_file_order(ds, split.train), _in_file_order(ds, split.val), _in_file_order(test_source, split.test)


def _in_file_order(source: Any, frame_ids: Sequence[str]):
    """``source``'s rows ``frame_ids``, in ``source``'s own (label file) row order."""
    return source.select(sorted(frame_ids, key=source.index_of))
