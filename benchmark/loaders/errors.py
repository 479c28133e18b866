"""Errors raised by the loaders. Every message starts with the file it is about."""

from __future__ import annotations

from pathlib import Path

from methods.errors import BenchUserError

__all__ = ["DatasetError", "DatasetFileNotFoundError", "LabelCSVError", "SplitTooSmallError", "file_error"]


class DatasetError(BenchUserError, ValueError):
    """A dataset on disk is malformed: wrong header, views that disagree, bad calibration, ..."""


class LabelCSVError(DatasetError):
    """A Lightning Pose / DeepLabCut label or prediction CSV cannot be read."""


class SplitTooSmallError(DatasetError):
    """``n_train`` asks for more training frames than the split holds."""


class DatasetFileNotFoundError(DatasetError, FileNotFoundError):
    """A file the layout requires (CSV, image, calibration) does not exist."""


def file_error(path: str | Path, problem: str, cls: type[DatasetError] = DatasetError) -> DatasetError:
    """Build ``cls(f"{path}: {problem}")`` so every message names the file first."""
    return cls(f"{path}: {problem}")
