"""`make_dataset`: render a synthetic preset and write it as a Lightning Pose multiview dataset.

Layout written at ``out_dir`` (DESIGN §3), built in a temporary sibling folder and moved into place only
when complete (a failure leaves no ``out_dir``, and an existing one untouched):

- ``CollectedData_<view>.csv`` (train/val pool from the labeled sessions) and ``CollectedData_<view>_new.csv``
  (the fixed test set, from held-out sessions): the true 2D of every keypoint, occluded ones too, with a
  ``visible`` column; NaN where the keypoint is out of the frame. Row index
  ``labeled-data/<session>_<view>/img%06d.png``; row n is the same instant in every view.
- ``labeled-data/<session>_<view>/img%06d.png`` and ``videos/<session>_<view>.mp4`` (mp4v).
- ``calibration.toml`` (calibrated presets only); ``bboxes_<view>.csv`` / ``bboxes_<view>_new.csv`` (cropped
  presets: ``x, y, h, w`` of each labeled image's box in full-frame pixels).
- ``ground_truth/labeled.npz`` (``points3d`` aligned with the CollectedData rows, ``points3d_new`` with the
  test rows, plus full-frame ``uv``/``visible`` of both), ``ground_truth/videos/<session>.npz`` (``points3d``,
  ``uv``, ``visible``, ``in_frame``, ``view_names``, ``keypoint_names``, ``fps``), ``dataset_summary.json``.
"""

from __future__ import annotations

import dataclasses
import json
import os
import shutil
import sys
import time
import uuid
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from benchmark.loaders.fsutil import atomic_save_npz, atomic_write_text
from benchmark.loaders.layout import write_bboxes
from benchmark.loaders.lp_csv import LabelTable, write_lp_csv
from benchmark.synthetic.imaging import ViewRenderer, to_uint8
from benchmark.synthetic.presets import SynthConfig, keypoint_names, parse_config, preset_module, rng_for
from benchmark.synthetic.primitives import take_frames
from benchmark.synthetic.simulate import make_rig, project_and_test, session_lighting, session_scene
from methods.contracts import full_to_crop
from methods.geometry import write_calibration

__all__ = ["DatasetSummary", "make_dataset", "occluded_visible_elsewhere", "crop_boxes"]

_BATCH = 2
SCORER = "synthetic"


@dataclasses.dataclass(frozen=True)
class DatasetSummary:
    """What `make_dataset` wrote; ``str()`` is the printed summary."""

    name: str
    preset: str
    preset_version: int
    dataset_version: int
    seed: int
    out_dir: str
    views: list[str]
    keypoints: list[str]
    image_size: tuple[int, int]
    frame_size: tuple[int, int]
    cropped: bool
    calibrated: bool
    n_labeled: int
    n_test: int
    n_labeled_sessions: int
    n_test_sessions: int
    n_videos: int
    video_frames: int
    occluded_visible_elsewhere: float
    occluded_visible_elsewhere_test: float
    visible_fraction: float
    out_of_frame_fraction: float
    seconds: float

    def __str__(self) -> str:
        need = min(2, len(self.views) - 1)
        size = f"{self.image_size[0]}x{self.image_size[1]} (H x W)"
        if self.cropped:
            size += f" crops of {self.frame_size[0]}x{self.frame_size[1]} frames (videos full-frame)"
        return "\n".join(
            [
                f"{self.name}: preset {self.preset} v{self.preset_version}, dataset v{self.dataset_version}, "
                f"seed {self.seed} -> {self.out_dir}",
                f"  views ({len(self.views)}): {', '.join(self.views)}",
                f"  keypoints ({len(self.keypoints)}): {', '.join(self.keypoints)}",
                f"  images: {size}",
                f"  frames: {self.n_labeled} labeled ({self.n_labeled_sessions} sessions), {self.n_test} test "
                f"({self.n_test_sessions} held-out sessions), {self.n_videos} videos x {self.video_frames}",
                f"  occluded in a view but visible in >= {need} other(s): {100 * self.occluded_visible_elsewhere:.1f}% "
                f"of labeled (frame, view, keypoint) entries (test {100 * self.occluded_visible_elsewhere_test:.1f}%)",
                f"  visible {100 * self.visible_fraction:.1f}%, out of frame {100 * self.out_of_frame_fraction:.1f}%",
                f"  calibration: {'calibration.toml' if self.calibrated else 'none (uncalibrated preset)'}",
                f"  time: {self.seconds:.1f} s",
            ]
        )


def occluded_visible_elsewhere(visible: np.ndarray, in_frame: np.ndarray) -> float:
    """Fraction of (frame, view, keypoint) entries occluded in that view (in frame, not visible) while visible
    in at least ``min(2, V - 1)`` other views (one other view when there are only two)."""
    visible, in_frame = np.asarray(visible, bool), np.asarray(in_frame, bool)
    if visible.size == 0:
        return 0.0
    need = min(2, visible.shape[1] - 1)
    others = visible.sum(axis=1, keepdims=True) - visible
    return float(np.mean(in_frame & ~visible & (others >= need)))


def crop_boxes(uv: np.ndarray, margin: float, min_size: float) -> np.ndarray:
    """Square boxes ``(..., 4)``: integer ``x, y, h, w`` (Lightning Pose order) around keypoints ``(..., K, 2)``.

    Side ``(1 + 2 margin)`` times the keypoints' larger extent (at least ``min_size``), centered on them.
    """
    lo, hi = uv.min(axis=-2), uv.max(axis=-2)
    side = np.maximum((hi - lo).max(axis=-1) * (1 + 2 * margin), min_size)
    side = np.ceil(side)
    corner = np.round((lo + hi) / 2 - side[..., None] / 2)
    return np.concatenate([corner, side[..., None], side[..., None]], axis=-1)  # h = w


def _stratified_frames(rng: np.random.Generator, n_frames: int, k: int) -> np.ndarray:
    """k distinct sorted frames spread over the session: one uniformly drawn inside each of k integer bins."""
    edges = np.round(np.linspace(0, n_frames, k + 1)).astype(int)
    return edges[:-1] + rng.integers(0, np.maximum(np.diff(edges), 1))


def cat(parts: list[np.ndarray], empty_shape: tuple[int, ...]) -> np.ndarray:
    """Concatenate along frames; an empty split gets a zero-length array of the right shape."""
    return np.concatenate(parts) if parts else np.zeros(empty_shape)


def _split_counts(total: int, parts: int) -> list[int]:
    return [total // parts + (i < total % parts) for i in range(parts)]


class _Progress:
    def __init__(self, name: str, total: int, enabled: bool):
        self.name, self.total, self.enabled, self.done = name, total, enabled, 0
        self.start, self.last = time.perf_counter(), -1.0

    def step(self, n: int, what: str) -> None:
        self.done += n
        now = time.perf_counter()
        if self.enabled and (now - self.last > 2.0 or self.done >= self.total):
            self.last = now
            pct = 100.0 * self.done / max(self.total, 1)
            print(f"[{self.name}] {pct:5.1f}% rendered ({what}), {now - self.start:.1f} s", file=sys.stdout, flush=True)


class _Job:
    """State shared while writing one dataset."""

    def __init__(self, cfg: SynthConfig, seed: int, root: Path, progress: _Progress):
        self.cfg, self.seed, self.root, self.progress = cfg, seed, root, progress
        self.rig = make_rig(cfg, seed)
        backdrop = preset_module(cfg).make_backdrop(cfg, rng_for(seed, cfg, "backdrop"))
        self.renderers = [ViewRenderer(cam, backdrop, cfg.supersample, with_lookup=cfg.cropped) for cam in self.rig]
        self.keypoints = keypoint_names(cfg)

    def render(self, scene, lighting, view: int, boxes: np.ndarray | None, noise: np.random.Generator):
        """uint8 images of every frame of ``scene`` in one view (crops when ``boxes`` is given)."""
        renderer, out = self.renderers[view], []
        for start in range(0, scene.keypoints.shape[0], _BATCH):
            sl = slice(start, start + _BATCH)
            part = take_frames(scene, sl)
            light = lighting._replace(direction=lighting.direction[sl], gain=lighting.gain[sl])
            if boxes is None:
                images = renderer.full(part, light)
            else:
                images = renderer.crops(part, light, boxes[sl], self.cfg.image_size)
            out.append(to_uint8(images, self.cfg.noise_std, noise))
        return np.concatenate(out, axis=0)

    def labeled_split(self, kind: str, n_sessions: int, n_total: int) -> dict[str, Any]:
        """Render and label the frames of one split (``train`` pool or ``test``) in every view."""
        cfg = self.cfg
        index = {v: [] for v in cfg.views}
        labels, vis_all, inf_all, uv_all, pts_all, boxes_all = [], [], [], [], [], []
        for s, count in enumerate(_split_counts(n_total, n_sessions)):
            if count == 0:
                continue
            session = f"{kind}{s}"
            frames = _stratified_frames(rng_for(self.seed, cfg, "frames", session), cfg.session_frames, count)
            scene = take_frames(session_scene(cfg, self.seed, session, cfg.session_frames), frames)
            lighting = session_lighting(cfg, self.seed, session, cfg.session_frames)
            lighting = lighting._replace(direction=lighting.direction[frames], gain=lighting.gain[frames])
            uv, visible, in_frame = project_and_test(scene, self.rig)
            boxes = None
            if cfg.cropped:
                boxes = crop_boxes(uv, float(cfg.crop.get("margin", 0.2)), float(cfg.crop.get("min_size", 12)))
                boxes_all.append(boxes)
            xy = np.where(in_frame[..., None], uv, np.nan)
            for v, view in enumerate(cfg.views):
                folder = self.root / "labeled-data" / f"{session}_{view}"
                folder.mkdir(parents=True, exist_ok=True)
                images = self.render(scene, lighting, v, None if boxes is None else boxes[:, v],
                                     rng_for(self.seed, cfg, "noise", session, view))  # fmt: skip
                for frame, image in zip(frames, images):
                    name = f"img{frame:06d}.png"
                    if not cv2.imwrite(str(folder / name), image[..., ::-1]):
                        raise OSError(f"{folder / name}: could not write the image")
                    index[view].append(f"labeled-data/{session}_{view}/{name}")
                if boxes is not None:
                    xy[:, v] = full_to_crop(xy[:, v], boxes[:, v, None, :], cfg.image_size)
                self.progress.step(len(frames), f"{kind} {session} {view}")
            labels.append(xy), vis_all.append(visible), inf_all.append(in_frame)
            uv_all.append(uv), pts_all.append(scene.keypoints)
        n_v, n_k = cfg.n_views, len(self.keypoints)
        return {
            "index": index,
            "xy": cat(labels, (0, n_v, n_k, 2)),
            "visible": cat(vis_all, (0, n_v, n_k)).astype(bool),
            "in_frame": cat(inf_all, (0, n_v, n_k)).astype(bool),
            "uv": cat(uv_all, (0, n_v, n_k, 2)),
            "points3d": cat(pts_all, (0, n_k, 3)),
            "boxes": cat(boxes_all, (0, n_v, 4)) if cfg.cropped else None,
        }

    def write_split(self, split: dict[str, Any], suffix: str) -> None:
        for v, view in enumerate(self.cfg.views):
            table = LabelTable(
                index=split["index"][view],
                keypoints=self.keypoints,
                xy=split["xy"][:, v],
                visible=split["visible"][:, v],
                scorer=SCORER,
            )
            write_lp_csv(self.root / f"CollectedData_{view}{suffix}.csv", table)
            if split["boxes"] is not None:
                write_bboxes(self.root / f"bboxes_{view}{suffix}.csv", split["index"][view], split["boxes"][:, v])

    def video(self, i: int) -> None:
        cfg = self.cfg
        session = f"video{i}"
        scene = session_scene(cfg, self.seed, session, cfg.video_frames)
        lighting = session_lighting(cfg, self.seed, session, cfg.video_frames)
        uv, visible, in_frame = project_and_test(scene, self.rig)
        (self.root / "videos").mkdir(exist_ok=True)
        height, width = cfg.frame_size
        for v, view in enumerate(cfg.views):
            path = self.root / "videos" / f"{session}_{view}.mp4"
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), cfg.fps, (width, height))
            if not writer.isOpened():
                raise OSError(f"{path}: cv2.VideoWriter (mp4v) could not open the file")
            noise = rng_for(self.seed, cfg, "noise", session, view)
            for start in range(0, cfg.video_frames, 100):
                sl = slice(start, start + 100)
                part = take_frames(scene, sl)
                light = lighting._replace(direction=lighting.direction[sl], gain=lighting.gain[sl])
                for image in self.render(part, light, v, None, noise):
                    writer.write(np.ascontiguousarray(image[..., ::-1]))
                self.progress.step(part.keypoints.shape[0], f"{session} {view}")
            writer.release()
        atomic_save_npz(
            self.root / "ground_truth" / "videos" / f"{session}.npz",
            points3d=scene.keypoints, uv=uv, visible=visible, in_frame=in_frame,
            view_names=np.array(cfg.views), keypoint_names=np.array(self.keypoints), fps=np.array(cfg.fps),
        )  # fmt: skip


def _replace_dir(tmp: Path, out_dir: Path) -> None:
    """Move the finished ``tmp`` to ``out_dir``; an existing ``out_dir`` is swapped out first, then removed."""
    old = None
    if out_dir.exists():
        old = out_dir.parent / f".{out_dir.name}.old-{uuid.uuid4().hex[:8]}"
        os.replace(out_dir, old)
    try:
        os.replace(tmp, out_dir)
    except BaseException:
        if old is not None:
            os.replace(old, out_dir)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def make_dataset(dataset_cfg: Any, out_dir: Path, seed: int = 0, progress: bool = True) -> DatasetSummary:
    """Render a synthetic dataset (a pure function of the config and the seed) into ``out_dir``.

    Args:
        dataset_cfg: a synth-* dataset config (``cfg.dataset``; DictConfig or mapping).
        out_dir: the dataset folder to create (replaced if it exists, only once the new one is complete).
        seed: the dataset seed.
        progress: print progress lines while rendering (the caller prints the summary).

    Returns:
        The `DatasetSummary` (also written to ``dataset_summary.json``).
    """
    start = time.perf_counter()
    cfg = dataset_cfg if isinstance(dataset_cfg, SynthConfig) else parse_config(dataset_cfg)
    out_dir = Path(out_dir).absolute()
    out_dir.parent.mkdir(parents=True, exist_ok=True)
    tmp = out_dir.parent / f".{out_dir.name}.tmp-{uuid.uuid4().hex[:8]}"
    tmp.mkdir()
    try:
        total = (cfg.n_labeled + cfg.n_test + cfg.n_videos * cfg.video_frames) * cfg.n_views
        job = _Job(cfg, seed, tmp, _Progress(cfg.name, total, progress))
        pool = job.labeled_split("train", cfg.n_labeled_sessions, cfg.n_labeled)
        test = job.labeled_split("test", cfg.n_test_sessions, cfg.n_test)
        job.write_split(pool, "")
        job.write_split(test, "_new")
        if cfg.calibrated:
            write_calibration(job.rig, tmp / "calibration.toml")
        atomic_save_npz(
            tmp / "ground_truth" / "labeled.npz",
            points3d=pool["points3d"], points3d_new=test["points3d"],
            uv=pool["uv"], visible=pool["visible"], in_frame=pool["in_frame"],
            uv_new=test["uv"], visible_new=test["visible"], in_frame_new=test["in_frame"],
            index=np.array(pool["index"][cfg.views[0]]), index_new=np.array(test["index"][cfg.views[0]]),
            view_names=np.array(cfg.views), keypoint_names=np.array(job.keypoints),
        )  # fmt: skip
        for i in range(cfg.n_videos):
            job.video(i)
        summary = DatasetSummary(
            name=cfg.name,
            preset=cfg.preset,
            preset_version=cfg.preset_version,
            dataset_version=cfg.version,
            seed=int(seed),
            out_dir=str(out_dir),
            views=list(cfg.views),
            keypoints=list(job.keypoints),
            image_size=cfg.image_size,
            frame_size=cfg.frame_size,
            cropped=cfg.cropped,
            calibrated=cfg.calibrated,
            n_labeled=int(pool["points3d"].shape[0]),
            n_test=int(test["points3d"].shape[0]),
            n_labeled_sessions=cfg.n_labeled_sessions,
            n_test_sessions=cfg.n_test_sessions,
            n_videos=cfg.n_videos,
            video_frames=cfg.video_frames,
            occluded_visible_elsewhere=occluded_visible_elsewhere(pool["visible"], pool["in_frame"]),
            occluded_visible_elsewhere_test=occluded_visible_elsewhere(test["visible"], test["in_frame"]),
            visible_fraction=float(pool["visible"].mean()) if pool["visible"].size else 0.0,
            out_of_frame_fraction=float(1 - pool["in_frame"].mean()) if pool["in_frame"].size else 0.0,
            seconds=time.perf_counter() - start,
        )
        record = dataclasses.asdict(summary)
        record["config"] = dataclasses.asdict(cfg)
        atomic_write_text(tmp / "dataset_summary.json", json.dumps(record, indent=2, default=list) + "\n")
        _replace_dir(tmp, out_dir)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    return summary
