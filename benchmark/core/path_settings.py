"""Folder settings checked where a command starts: ``data_root``, ``results_dir``, ``out_dir``, ``jax_cache_dir``.

A folder setting that names a file, a dangling link, nothing at all (``out_dir=``) or a place that cannot be
made is a user error: one line naming the key, the path and the reason (`benchmark.commands.cli` ends it with exit 2),
before anything is computed or written. ``None`` (``jax_cache_dir=null``: the cache off) is not checked.
"""

from __future__ import annotations

import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from methods.errors import BenchUserError

__all__ = ["FolderSettingError", "check_folder", "check_folder_settings", "FOLDER_KEYS"]

FOLDER_KEYS = ("results_dir", "out_dir", "jax_cache_dir", "data_root")  # folders a command may create or write


class FolderSettingError(BenchUserError, ValueError):
    """A folder setting that cannot be used (the message names the key and the path)."""


def check_folder(key: str, value: Any, writable: bool = True) -> Path | None:
    """The folder ``value`` of setting ``key`` as a path, after refusing what cannot be one.

    Raises:
        FolderSettingError: empty; a file; a link to nothing; under a file; (``writable``) a place this
            process cannot create or write.
    """
    if value is None:
        return None
    if not str(value).strip():
        raise FolderSettingError(f"{key}: empty; give a folder path")
    path = Path(str(value)).expanduser()
    if path.is_symlink() and not path.exists():
        raise FolderSettingError(f"{key}={value}: a link to {os.readlink(path)}, which does not exist")
    if path.exists() and not path.is_dir():
        raise FolderSettingError(f"{key}={value}: is a file, not a folder")
    base = path
    while not base.exists() and not base.is_symlink():
        base = base.parent
    if not base.is_dir():
        raise FolderSettingError(f"{key}={value}: {base} is a file, not a folder")
    if writable and not os.access(base, os.W_OK | os.X_OK):
        what = "is not writable" if base == path else f"cannot be made: {base} is not writable"
        raise FolderSettingError(f"{key}={value}: {what}")
    return path


def check_folder_settings(cfg: Any, keys: Iterable[str] = FOLDER_KEYS) -> None:
    """`check_folder` on each of ``keys`` a config sets (a key it lacks is left alone)."""
    for key in keys:
        if key in cfg:
            check_folder(key, cfg.get(key))
