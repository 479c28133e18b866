"""Appendix "example 3D augmentations": one labeled instance as the network sees it (top row) and draws of the
3D augmentation (scale and translate the triangulated pose, reproject, warp each view) below, every view, the
labels as dots. Reads ``aug_examples.npz`` and ``aug_examples.csv`` (`benchmark.ablations.aug_examples`)."""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.figure import Figure

from figures.common import read_table, save

__all__ = ["plot", "render", "available"]

LABEL_COLOR = "#009E73"


def available(tables_dir: Path) -> bool:
    return (Path(tables_dir) / "aug_examples.npz").is_file() and read_table(tables_dir, "aug_examples.csv") is not None


def plot(tables_dir: Path) -> Figure:
    """Rows: original, augmentation 1, 2, ...; columns: views."""
    with np.load(Path(tables_dir) / "aug_examples.npz") as f:
        images = f["images"]
    labels = read_table(tables_dir, "aug_examples.csv")
    views = list(dict.fromkeys(labels["view"]))
    n_examples, n_views = images.shape[:2]
    fig, axes = plt.subplots(n_examples, n_views, figsize=(1.9 * n_views, 2.0 * n_examples), squeeze=False)
    for e in range(n_examples):
        for v, view in enumerate(views):
            ax = axes[e, v]
            ax.imshow(images[e, v])
            pts = labels[(labels["example"] == e) & (labels["view"] == view)]
            ax.plot(pts["x"], pts["y"], "o", color=LABEL_COLOR, ms=2.0, mew=0)
            ax.set_xticks([])
            ax.set_yticks([])
            if e == 0:
                ax.set_title(view, fontsize=8)
        axes[e, 0].set_ylabel("original" if e == 0 else f"3D augmentation {e}", fontsize=8)
    fig.suptitle(f"{labels['dataset'].iloc[0]}: one training instance and 3D augmentations of it", fontsize=9)
    fig.tight_layout()
    return fig


def render(tables_dir: Path, out_dir: Path, stem: str = "aug3d_examples") -> list[Path]:
    """``<stem>.png`` and ``<stem>.pdf`` in ``out_dir``."""
    return save(plot(tables_dir), out_dir, stem)
