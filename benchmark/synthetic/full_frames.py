"""Full frames of the labeled rows of a cropped synthetic dataset: the detector's training data.

A cropped preset (chickadee) writes its labeled frames as crops around the animal; a top-down pipeline's
detector needs the same instants as full camera frames with full-frame labels. The renderer is a pure
function of (config, seed), so they are rendered on demand, from the same sessions, frame numbers, scenes
and lighting as `benchmark.synthetic.writer` used for the crops (both iterate
`benchmark.synthetic.sessions.labeled_sessions`), and written as an ordinary Lightning Pose layout
(``CollectedData_<view>.csv`` with full-frame labels, NaN out of frame, ``labeled-data/<session>_<view>/
img%06d.png``, ``calibration.toml`` copied), built in a temporary sibling folder and swapped into place.
Only the train/val pool (``CollectedData_<view>.csv`` rows) is rendered, not the ``_new`` test rows.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Any

import numpy as np

from benchmark.loaders.errors import DatasetError
from benchmark.loaders.layout_writer import write_labels
from benchmark.synthetic.presets import SynthConfig, parse_config, rng_for
from benchmark.synthetic.sessions import RigRenderer, label_tables, labeled_sessions, write_images
from benchmark.synthetic.simulate import project_and_test
from methods.fsutil import atomic_dir

__all__ = ["DETECTOR_FRAMES", "write_full_frames", "ensure_full_frames"]

DETECTOR_FRAMES = "detector-frames"  # folder inside the dataset root


def dataset_seed(root: Path) -> int:
    """The seed a synthetic dataset was rendered with (``dataset_summary.json``; 0 when absent)."""
    summary = Path(root) / "dataset_summary.json"
    if summary.is_file():
        return int(json.loads(summary.read_text()).get("seed", 0))
    return 0


def write_full_frames(dataset_cfg: Any, dataset_root: Path, out_dir: Path, seed: int | None = None) -> Path:
    """Render the full frames of the labeled pool of the cropped synthetic dataset at ``dataset_root``.

    Args:
        dataset_cfg: the synth-* dataset config the dataset was made from (cropped preset).
        dataset_root: the generated dataset (its ``ground_truth/labeled.npz`` checks the re-rendered instants).
        out_dir: the folder to create (replaced if present, once the new one is complete).
        seed: the dataset seed; None = the one in ``dataset_summary.json``.

    Returns:
        ``out_dir``.

    Raises:
        DatasetError: the config is not a cropped preset, or its re-rendered instants differ from the
            dataset's ground truth (the dataset was made from another config or seed).
    """
    cfg = dataset_cfg if isinstance(dataset_cfg, SynthConfig) else parse_config(dataset_cfg)
    dataset_root, out_dir = Path(dataset_root), Path(out_dir).absolute()
    if not cfg.cropped:
        raise DatasetError(f"{cfg.name}: not a cropped preset; its labeled frames are full frames already")
    seed = dataset_seed(dataset_root) if seed is None else int(seed)
    with np.load(dataset_root / "ground_truth" / "labeled.npz") as gt:
        truth_uv, truth_index = np.asarray(gt["uv"]), [str(s) for s in gt["index"]]
    with atomic_dir(out_dir) as tmp:
        renderer = RigRenderer(cfg, seed)
        index = {v: [] for v in cfg.views}
        xy_all, vis_all, uv_all = [], [], []
        pool = labeled_sessions(cfg, seed, "train", cfg.n_labeled_sessions, cfg.n_labeled)  # the writer's train pool
        for session, frames, scene, lighting in pool:
            uv, visible, in_frame = project_and_test(scene, renderer.rig)
            for v, view in enumerate(cfg.views):
                noise = rng_for(seed, cfg, "full-frame-noise", session, view)
                images = renderer.render(scene, lighting, v, None, noise)
                index[view] += write_images(tmp, session, view, frames, images)
            xy_all.append(np.where(in_frame[..., None], uv, np.nan)), vis_all.append(visible), uv_all.append(uv)
        uv = np.concatenate(uv_all)
        if index[cfg.views[0]] != truth_index or uv.shape != truth_uv.shape or not np.allclose(uv, truth_uv):
            raise DatasetError(
                f"{dataset_root}: re-rendered labeled instants differ from ground_truth/labeled.npz; the dataset was "
                f"made from another config or seed than {cfg.name!r} seed {seed}: regenerate it"
            )
        xy, visible = np.concatenate(xy_all), np.concatenate(vis_all).astype(bool)
        write_labels(tmp, cfg.views, label_tables(cfg.views, index, renderer.keypoints, xy, visible))
        if (dataset_root / "calibration.toml").is_file():
            shutil.copy2(dataset_root / "calibration.toml", tmp / "calibration.toml")
    return out_dir


def ensure_full_frames(dataset_cfg: Any, dataset_root: Path, progress: bool = True) -> Path:
    """``<dataset_root>/detector-frames``, rendered (:func:`write_full_frames`) when missing."""
    out = Path(dataset_root) / DETECTOR_FRAMES
    if not any(out.glob("CollectedData_*.csv")):
        if progress:
            print(f"[detector] rendering the full frames of the labeled rows -> {out}", flush=True)
        write_full_frames(dataset_cfg, dataset_root, out)
    return out
