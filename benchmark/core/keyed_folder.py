"""Folders cached by key: made once, under a lock, in a temporary folder that is swapped into place whole.

Every cache of the harness that is a folder named by its key uses these: the top-down detector
(`benchmark.network_run.topdown`), the pretrained backbones (`benchmark.network_run.pretrain`), the generated
synthetic datasets (`benchmark.network_run.shared.load_or_make_dataset`) and the network run folders
(`benchmark.network_run.spec`, which trains in place under :func:`folder_lock`; its MLflow run is the record).

    <parent>/<name>/                the finished folder (it holds ``marker`` once complete)
    <parent>/.<name>.lock           held while one process checks for the folder and makes it
    <parent>/.<name>.tmp-*          what is being written (`methods.fsutil.atomic_dir`); a killed writer's is removed
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

from filelock import FileLock

from methods.fsutil import atomic_dir, remove_orphans

__all__ = ["folder_lock", "build_once"]

T = TypeVar("T")


@contextlib.contextmanager
def folder_lock(folder: str | Path, *, on_orphan: Callable[[Path], None] | None = None) -> Iterator[None]:
    """Hold ``<parent>/.<name>.lock`` for ``folder``, and remove the ``.<name>.tmp-*`` folders a killed writer
    left (``on_orphan`` is told of each): under the lock no other writer of ``folder`` runs."""

    folder = Path(folder)
    folder.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(folder.parent / f".{folder.name}.lock"):
        for orphan in remove_orphans(folder):
            if on_orphan is not None:
                on_orphan(orphan)
        yield


def build_once(folder: str | Path, marker: str, build: Callable[[Path], T]) -> tuple[bool, T | None]:
    """Make ``folder`` with ``build(tmp)`` unless ``folder/marker`` exists, checked again under the lock.

    ``build`` writes into the empty temporary folder it is given; the folder replaces ``folder`` only when
    ``build`` returns, so a failure leaves nothing half-written.

    Returns:
        ``(True, build's value)`` when this call made the folder, ``(False, None)`` when it was there.
    """
    folder = Path(folder)
    if (folder / marker).is_file():
        return False, None
    with folder_lock(folder):
        if (folder / marker).is_file():  # another process made it while this one waited
            return False, None
        with atomic_dir(folder) as tmp:
            value = build(tmp)
    return True, value
