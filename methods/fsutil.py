"""Atomic writes of files and folders: a reader sees the old content or the new, never a half-written one.

- A file is written to a temporary file in the same folder and moved onto the target with ``os.replace``
  (atomic on POSIX within one file system).
- A folder is built in a temporary sibling folder (`atomic_dir`); on success an existing target is renamed
  to a trash name, the temporary folder renamed to the target, and the trash deleted. Two renames, each
  atomic: the target path always names one complete folder, except for the instant between them.

Temporary files and folders are named ``.<name>.tmp-<hex>`` (so a crash leaves only such orphans, easy to
find and delete). Files are created with mode 0644 and folders with 0755 (less the umask), as ``open`` and
``mkdir`` would, not the 0600 / 0700 of `tempfile`. This module is the bottom layer: `methods` and
`benchmark` both use it, and it imports neither.
"""

from __future__ import annotations

import contextlib
import io
import os
import shutil
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import IO

import numpy as np

__all__ = ["atomic_open", "atomic_write_bytes", "atomic_write_text", "atomic_save_npz", "atomic_dir", "remove_orphans"]

FILE_MODE = 0o644
DIR_MODE = 0o755


def _temp_name(path: str | Path) -> Path:
    """A fresh sibling ``.<name>.tmp-<hex>`` of ``path``."""
    path = Path(path)
    return path.parent / f".{path.name}.tmp-{uuid.uuid4().hex[:12]}"


@contextlib.contextmanager
def atomic_open(path: str | Path, mode: str = "wb", *, fsync: bool = False, **open_kwargs) -> Iterator[IO]:
    """Open a temporary file beside ``path`` for writing; on a clean exit it replaces ``path``.

    Args:
        path: the target file (parent folders are created).
        mode: ``"wb"`` or ``"w"`` (text; ``open_kwargs`` such as ``encoding``, ``newline`` pass through).
        fsync: flush the data to disk before the rename (survives a power cut, slower).

    Yields:
        The open file. On an exception the temporary file is deleted and ``path`` left as it was.
    """
    if mode not in ("w", "wb"):
        raise ValueError(f"atomic_open: mode must be 'w' or 'wb', got {mode!r}")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(path)
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_EXCL, FILE_MODE)
    try:
        with os.fdopen(fd, mode, **open_kwargs) as handle:
            yield handle
            if fsync:
                handle.flush()
                os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_write_bytes(path: str | Path, data: bytes, *, fsync: bool = False) -> Path:
    """Write ``data`` to ``path`` atomically (parents created). Returns the path."""
    with atomic_open(path, "wb", fsync=fsync) as handle:
        handle.write(data)
    return Path(path)


def atomic_write_text(path: str | Path, text: str, *, fsync: bool = False) -> Path:
    """Write UTF-8 ``text`` to ``path`` atomically (parents created). Returns the path."""
    return atomic_write_bytes(path, text.encode("utf-8"), fsync=fsync)


def atomic_save_npz(path: str | Path, **arrays: np.ndarray) -> Path:
    """``np.savez_compressed`` to ``path`` atomically. Returns the path."""
    buf = io.BytesIO()
    np.savez_compressed(buf, **arrays)
    return atomic_write_bytes(path, buf.getvalue())


def remove_orphans(path: str | Path) -> list[Path]:
    """Delete the temporary siblings ``.<name>.tmp-*`` a killed writer of ``path`` left behind.

    Call it only while no other writer of ``path`` can be running (e.g. under the lock that guards the
    writing). Returns what was removed."""
    path = Path(path)
    removed = []
    for orphan in sorted(path.parent.glob(f".{path.name}.tmp-*")):
        if orphan.is_dir() and not orphan.is_symlink():
            shutil.rmtree(orphan, ignore_errors=True)
        else:
            orphan.unlink(missing_ok=True)
        removed.append(orphan)
    return removed


@contextlib.contextmanager
def atomic_dir(path: str | Path) -> Iterator[Path]:
    """Build a folder in a temporary sibling and swap it in as ``path`` on a clean exit.

    On success: an existing ``path`` is renamed to a trash name, the new folder renamed to ``path``, then the
    trash deleted (if the second rename fails, the old folder is renamed back). On an exception the
    temporary folder is deleted and an existing ``path`` is untouched. Two processes finishing the same
    target at the same instant are not arbitrated: the last swap wins, or the loser raises.

    Args:
        path: the folder to create or replace (parent folders are created).

    Yields:
        The empty temporary folder to write into.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = _temp_name(path)
    tmp.mkdir(mode=DIR_MODE)
    try:
        yield tmp
        trash = tmp.with_name(f"{tmp.name}-old")
        try:
            os.replace(path, trash)
        except FileNotFoundError:
            trash = None
        try:
            os.replace(tmp, path)
        except BaseException:
            if trash is not None:
                os.replace(trash, path)
            raise
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    if trash is not None:
        shutil.rmtree(trash, ignore_errors=True)
