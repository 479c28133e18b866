"""Resolving dataset roots given in configs.

Configs hold paths such as ``datasets/fly`` that are relative to the repository root. A relative
path is resolved against the current directory first and the repository root second, taking the
first that exists, so ``bench`` works from the repository root, from a subfolder, and from a Hydra
run directory alike.
"""

from __future__ import annotations

from pathlib import Path

__all__ = ["repo_root", "resolve_path"]


def repo_root() -> Path:
    """The folder holding ``benchmark/`` (the repository root of an editable install)."""
    return Path(__file__).resolve().parents[2]


def resolve_path(path: str | Path, *, must_exist: bool = False) -> Path:
    """Absolute path for a config path.

    Args:
        path: absolute, or relative to the current directory or to the repository root.
        must_exist: raise FileNotFoundError (naming every place tried) when no candidate exists.

    Returns:
        The first existing candidate among ``cwd/path`` and ``repo_root()/path``; when none
        exists, ``repo_root()/path`` (or ``path`` itself when absolute).
    """
    path = Path(path).expanduser()
    if path.is_absolute():
        candidates = [path]
    else:
        candidates = [Path.cwd() / path, repo_root() / path]
    for candidate in candidates:
        if candidate.exists():
            return candidate.resolve()
    if must_exist:
        tried = ", ".join(str(c) for c in dict.fromkeys(candidates))
        raise FileNotFoundError(f"{path}: not found (tried {tried})")
    return candidates[-1].resolve()
