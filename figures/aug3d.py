"""3D augmentation versus independent per-view augmentation: pixel error and e.s.d. curves."""

from __future__ import annotations

from pathlib import Path

from figures import mvt


def render(tables_dir: Path, out_dir: Path):
    return mvt.render(tables_dir, out_dir, stem="aug3d", title="3D augmentation vs per-view augmentation")
