"""The schema of a dataset config (``benchmark/conf/dataset/<name>.yaml``): its keys, their types and defaults.

`dataset_section` checks a config against `DatasetSection` with OmegaConf, then checks the values no type
says (a known ``kind``, fractions in range, lists not empty), and returns the typed section. A misspelt key,
a value of the wrong type or out of range is refused with one line naming the dataset and the key
(`DatasetConfigError`, which `bench` prints and exits 2 on). The verbs check their composed ``dataset:`` at
the start (`benchmark.commands.checks`); `benchmark.loaders.dispatch.load_dataset` and
`benchmark.synthetic.presets.parse_config` read their keys through it.

The ``synthetic:`` section of a synthetic dataset is a mapping here: its own schema is
`benchmark.synthetic.presets.SyntheticSection`, checked by ``parse_config``. The schema only checks: the
defaults below say what a missing key means, and a config is never rewritten with them (its resolved form
keys runs and records).
"""

from __future__ import annotations

import dataclasses
import difflib
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Dict, List, Optional, Union

from omegaconf import MISSING, OmegaConf
from omegaconf.errors import ConfigKeyError, InterpolationResolutionError, OmegaConfBaseException

from benchmark.core.config import to_plain
from benchmark.core.sentinels import ALL
from benchmark.loaders.errors import DatasetError

__all__ = [
    "DATASET_KINDS",
    "CropSection",
    "DatasetConfigError",
    "DatasetSection",
    "MirrorSection",
    "SplitSection",
    "dataset_section",
]

DATASET_KINDS = ("lightning_pose", "mirror_fused", "synthetic")


class DatasetConfigError(DatasetError):
    """A dataset config with an unknown key or a bad value (the message names the dataset and the key)."""


@dataclass
class SplitSection:
    """``split:`` (`benchmark.loaders.splits`): the shares of the fixed test set and of validation."""

    val_fraction: float = 0.05  # share of the non-test frames held out for validation, in [0, 1)
    test_fraction: float = 0.25  # share of the frames in the test set, in [0, 1); unused with _new files
    n_train: List[Union[int, str]] = field(default_factory=list)  # the training-set sizes it is run at, or "all"


@dataclass
class MirrorSection:
    """``mirror:`` of ``kind: mirror_fused`` (`benchmark.loaders.mirror_mouse.load_mirror_fused`)."""

    csv: str = "CollectedData.csv"
    split_y: Any = None  # the row where the bottom view starts, or V-1 increasing rows
    views: Optional[List[str]] = None  # null: the dataset's views
    suffixes: Optional[List[str]] = None  # keypoint suffix of each view in the fused CSV; null: _<view>
    drop_prefix: Optional[str] = "obs"  # keypoints starting with it are not body parts; null: keep all


@dataclass
class CropSection:
    """``crop:`` of a real cropped dataset: the crop rule its boxes follow (a synthetic one's is
    ``synthetic.crop``); the detector's boxes take it (`benchmark.network_run.topdown.box_rule`)."""

    margin: float = 0.2  # box side = (1 + 2 margin) x the keypoints' extent
    min_size: float = 12.0  # px


@dataclass
class DatasetSection:
    """A dataset config. ``version`` and ``calibrated`` null mean the key was not given: a loaded dataset
    is then version 0 and its calibration is read when present; a rendered one is version 1 and calibrated."""

    name: str = MISSING
    root: str = MISSING  # the dataset folder
    version: Optional[int] = None  # enters the split; bump when the data or its split changes
    kind: str = "lightning_pose"  # one of DATASET_KINDS: the reader (`benchmark.loaders.dispatch`)
    animal: Optional[str] = None  # the animal shown (a synthetic dataset's is its preset)
    views: Optional[List[str]] = None  # ordered view names; null: from CollectedData_<view>.csv, sorted
    keypoints: Optional[List[str]] = None  # null: every keypoint of the label files, in file order
    calibrated: Optional[bool] = None
    latent_dim: int = 3  # mvEKS latent dimension
    fps: Optional[float] = None
    image_size: Optional[List[int]] = None  # (H, W) the networks resize views to; null: the images' own
    detector_data: Optional[str] = None  # full frames of a cropped dataset's labeled rows (top-down detector)
    distill_keep_fraction: Optional[float] = None  # distillation's N_f share of each video; null: 0.75
    crop: Optional[CropSection] = None
    mirror: Optional[MirrorSection] = None  # required by kind mirror_fused
    split: SplitSection = field(default_factory=SplitSection)
    synthetic: Optional[Dict[str, Any]] = None  # a synthetic dataset's generation (its own schema)


_NESTED = {"split": SplitSection, "mirror": MirrorSection, "crop": CropSection}


def dataset_section(cfg: Mapping[str, Any]) -> DatasetSection:
    """The typed section of a dataset config (a mapping or DictConfig), after checking it.

    A value whose interpolation cannot be resolved where the config is read (``root: ${data_root}/...`` in a
    dataset file read alone) is kept as written and not checked.

    Raises:
        DatasetConfigError: an unknown key, a value of the wrong type, an unknown ``kind``, empty ``views`` or
            ``keypoints``, a fraction out of range, a ``mirror`` block that ``kind`` lacks or that disagrees with
            ``views``; the message names the dataset and the key.
    """
    data = _plain(cfg)
    name = data.get("name") or "?"
    try:
        merged = OmegaConf.merge(OmegaConf.structured(DatasetSection), OmegaConf.create(data))
        values = OmegaConf.to_container(merged, resolve=False, throw_on_missing=True)
    except OmegaConfBaseException as err:
        raise DatasetConfigError(f"dataset {name!r}: {_reason(err)}") from None
    for key, section in _NESTED.items():
        if values[key] is not None:
            values[key] = section(**values[key])
    parsed = DatasetSection(**values)
    _check(parsed)
    return parsed


def _plain(cfg: Mapping[str, Any]) -> dict[str, Any]:
    """``cfg`` as plain values, key by key, each resolved where it can be."""
    out, raw = {}, None
    for key in cfg:
        try:
            out[key] = to_plain(cfg[key])
        except InterpolationResolutionError:
            raw = OmegaConf.to_container(cfg, resolve=False) if raw is None else raw
            out[key] = raw[key]
    return out


def _reason(err: OmegaConfBaseException) -> str:
    """``<key>: <OmegaConf's reason>``, with the closest key for an unknown one."""
    key = str(getattr(err, "full_key", None) or getattr(err, "key", None) or "?")
    reason = str(err).splitlines()[0]
    if isinstance(err, ConfigKeyError):
        parent, _, last = key.rpartition(".")
        names = [f.name for f in dataclasses.fields(_NESTED.get(parent, DatasetSection))]
        close = difflib.get_close_matches(last, names, n=1)
        reason += f"; did you mean {(parent + '.' if parent else '') + close[0]!r}?" if close else ""
    return f"{key}: {reason}"


def _refuse(section: DatasetSection, key: str, reason: str) -> DatasetConfigError:
    return DatasetConfigError(f"dataset {section.name!r}: {key}: {reason}")


def _written(value: Any) -> bool:
    """Whether ``value`` was resolved (not an interpolation kept as written)."""
    return not (isinstance(value, str) and "${" in value)


def _check(section: DatasetSection) -> None:
    """The checks of `dataset_section` that the types do not make."""
    for key in ("name", "root"):
        if not str(getattr(section, key)).strip():
            raise _refuse(section, key, "empty")
    if section.kind not in DATASET_KINDS:
        raise _refuse(section, "kind", f"unknown kind {section.kind!r}; expected one of {list(DATASET_KINDS)}")
    for key in ("views", "keypoints"):
        names = getattr(section, key)
        if isinstance(names, list) and (not names or len(set(names)) != len(names)):
            raise _refuse(section, key, f"{names} must be distinct names, at least one (null: all of the files')")
    _check_numbers(section)
    _check_split(section)
    _check_mirror(section)


def _check_numbers(section: DatasetSection) -> None:
    if isinstance(section.version, int) and section.version < 0:
        raise _refuse(section, "version", f"must be >= 0, got {section.version}")
    if isinstance(section.latent_dim, int) and section.latent_dim < 1:
        raise _refuse(section, "latent_dim", f"must be an integer >= 1, got {section.latent_dim}")
    if isinstance(section.fps, float) and not section.fps > 0:
        raise _refuse(section, "fps", f"must be positive, got {section.fps}")
    size = section.image_size
    if isinstance(size, list) and all(map(_written, size)) and (len(size) != 2 or min(size) < 1):
        raise _refuse(section, "image_size", f"must be [height, width], both >= 1, got {size}")
    keep = section.distill_keep_fraction
    if isinstance(keep, float) and not 0.0 < keep <= 1.0:
        raise _refuse(section, "distill_keep_fraction", f"must be in (0, 1], got {keep}")


def _check_split(section: DatasetSection) -> None:
    split = section.split
    for key in ("val_fraction", "test_fraction"):
        value = getattr(split, key)
        if isinstance(value, float) and not 0.0 <= value < 1.0:
            raise _refuse(section, f"split.{key}", f"must be in [0, 1), got {value}")
    sizes = split.n_train if isinstance(split.n_train, list) else []
    bad = [n for n in sizes if _written(n) and n != ALL and not (isinstance(n, int) and n >= 1)]
    if bad:
        raise _refuse(section, "split.n_train", f"{bad}: each must be a positive integer or {ALL!r}")


def _check_mirror(section: DatasetSection) -> None:
    mirror = section.mirror
    if mirror is None:
        if section.kind == "mirror_fused":
            raise _refuse(section, "mirror", "kind mirror_fused needs a 'mirror' block")
        return
    rows = mirror.split_y if isinstance(mirror.split_y, list) else [mirror.split_y]
    if mirror.split_y is not None and _written(mirror.split_y) and not all(type(r) is int for r in rows):
        raise _refuse(section, "mirror.split_y", f"must be a row or a list of rows (integers), got {mirror.split_y}")
    views = section.views
    if isinstance(views, list) and isinstance(mirror.views, list) and mirror.views != views:
        raise _refuse(section, "mirror.views", f"{mirror.views} != views {views}")
