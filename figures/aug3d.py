"""3D augmentation versus independent per-view augmentation: pixel error and e.s.d. curves."""

from __future__ import annotations

from pathlib import Path

from matplotlib.figure import Figure

from figures import aug_examples, mvt
from figures.common import save

TITLE = "3D augmentation vs per-view augmentation"


def plot(tables_dir: Path) -> Figure:
    """The MVT figure's layout on this ablation's ``curves.csv``."""
    return mvt.plot(tables_dir, TITLE)


def render(tables_dir: Path, out_dir: Path) -> list[Path]:
    """aug3d.png and aug3d.pdf in ``out_dir``, and aug3d_examples (`figures.aug_examples`) when the run wrote
    the examples."""
    paths = save(plot(tables_dir), out_dir, "aug3d")
    if aug_examples.available(tables_dir):
        paths += aug_examples.render(tables_dir, out_dir, "aug3d_examples")
    return paths
