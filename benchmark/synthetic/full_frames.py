"""Full frames of the labeled rows of a cropped synthetic dataset: the detector's training data.

A cropped preset (chickadee) writes its labeled frames as crops around the animal; a top-down pipeline's
detector needs the same instants as full camera frames with full-frame labels. The renderer is a pure
function of (config, seed), so they are rendered on demand, from the same sessions, frame numbers, scenes
and lighting as `benchmark.synthetic.writer` used for the crops, and written as an ordinary Lightning Pose
layout (``CollectedData_<view>.csv`` with full-frame labels, NaN out of frame, ``labeled-data/<session>_<view>/
img%06d.png``, ``calibration.toml`` copied), built in a temporary sibling folder and renamed into place.
Only the train/val pool (``CollectedData_<view>.csv`` rows) is rendered, not the ``_new`` test rows.
"""

from __future__ import annotations

import json
import shutil
import uuid
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from benchmark.loaders.errors import DatasetError
from benchmark.loaders.lp_csv import LabelTable, write_lp_csv
from benchmark.synthetic.presets import SynthConfig, parse_config, rng_for
from benchmark.synthetic.primitives import take_frames
from benchmark.synthetic.simulate import project_and_test, session_lighting, session_scene
from benchmark.synthetic.writer import SCORER, _Job, _Progress, _replace_dir, _split_counts, _stratified_frames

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
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        job = _Job(cfg, seed, tmp, _Progress(cfg.name, cfg.n_labeled * cfg.n_views, False))
        index = {v: [] for v in cfg.views}
        xy_all, vis_all, uv_all = [], [], []
        for s, count in enumerate(_split_counts(cfg.n_labeled, cfg.n_labeled_sessions)):
            if count == 0:
                continue
            session = f"train{s}"  # writer.labeled_split("train", ...): the same sessions, frames and scenes
            frames = _stratified_frames(rng_for(seed, cfg, "frames", session), cfg.session_frames, count)
            scene = take_frames(session_scene(cfg, seed, session, cfg.session_frames), frames)
            lighting = session_lighting(cfg, seed, session, cfg.session_frames)
            lighting = lighting._replace(direction=lighting.direction[frames], gain=lighting.gain[frames])
            uv, visible, in_frame = project_and_test(scene, job.rig)
            for v, view in enumerate(cfg.views):
                folder = tmp / "labeled-data" / f"{session}_{view}"
                folder.mkdir(parents=True, exist_ok=True)
                images = job.render(scene, lighting, v, None, rng_for(seed, cfg, "full-frame-noise", session, view))
                for frame, image in zip(frames, images):
                    name = f"img{frame:06d}.png"
                    if not cv2.imwrite(str(folder / name), image[..., ::-1]):
                        raise OSError(f"{folder / name}: could not write the image")
                    index[view].append(f"labeled-data/{session}_{view}/{name}")
            xy_all.append(np.where(in_frame[..., None], uv, np.nan)), vis_all.append(visible), uv_all.append(uv)
        uv = np.concatenate(uv_all)
        if index[cfg.views[0]] != truth_index or uv.shape != truth_uv.shape or not np.allclose(uv, truth_uv):
            raise DatasetError(
                f"{dataset_root}: re-rendered labeled instants differ from ground_truth/labeled.npz; the dataset was "
                f"made from another config or seed than {cfg.name!r} seed {seed}: regenerate it"
            )
        xy, visible = np.concatenate(xy_all), np.concatenate(vis_all).astype(bool)
        for v, view in enumerate(cfg.views):
            write_lp_csv(tmp / f"CollectedData_{view}.csv",
                         LabelTable(index=index[view], keypoints=job.keypoints, xy=xy[:, v], visible=visible[:, v],
                                    scorer=SCORER))
        if (dataset_root / "calibration.toml").is_file():
            shutil.copy2(dataset_root / "calibration.toml", tmp / "calibration.toml")
        _replace_dir(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return out_dir


def ensure_full_frames(dataset_cfg: Any, dataset_root: Path, progress: bool = True) -> Path:
    """``<dataset_root>/detector-frames``, rendered (:func:`write_full_frames`) when missing."""
    out = Path(dataset_root) / DETECTOR_FRAMES
    if not any(out.glob("CollectedData_*.csv")):
        if progress:
            print(f"[detector] rendering the full frames of the labeled rows -> {out}", flush=True)
        write_full_frames(dataset_cfg, dataset_root, out)
    return out
