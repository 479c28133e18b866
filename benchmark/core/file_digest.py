"""The digest of a set of files: what a cache or a run key records of a folder's content."""

from __future__ import annotations

import hashlib
from collections.abc import Iterable
from pathlib import Path

__all__ = ["files_digest"]


def files_digest(paths: Iterable[str | Path], extra: Iterable[bytes] = ()) -> str:
    """16 hex digits of sha256 over each file's name and bytes (``name \\0 bytes``, in the order given), then
    each of ``extra``: a file renamed, edited or added changes it; the folder it sits in does not."""
    h = hashlib.sha256()
    for path in paths:
        path = Path(path)
        h.update(path.name.encode() + b"\0" + path.read_bytes())
    for part in extra:
        h.update(part)
    return h.hexdigest()[:16]
