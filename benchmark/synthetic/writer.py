"""`make_dataset`: render a synthetic preset and write it as a Lightning Pose multiview dataset.

Layout written at ``out_dir`` (docs/design.md §3), built in a temporary sibling folder and swapped into place only
when complete (`methods.fsutil.atomic_dir`: a failure leaves no ``out_dir``, and an existing one untouched).
The labeled instants come from `benchmark.synthetic.sessions`:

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
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from tqdm import tqdm

from benchmark.loaders.boxes import crop_boxes
from benchmark.loaders.layout import video_path
from benchmark.loaders.layout_writer import write_labels
from benchmark.loaders.lp_csv import LabelTable
from benchmark.synthetic.presets import SynthConfig, parse_config, rng_for
from benchmark.synthetic.primitives import take_frames
from benchmark.synthetic.render import take_lighting
from benchmark.synthetic.sessions import RigRenderer, label_tables, labeled_sessions, write_images
from benchmark.synthetic.simulate import project_and_test, session_lighting, session_scene
from methods.contracts import full_to_crop
from methods.fsutil import atomic_dir, atomic_save_npz, atomic_write_text
from methods.geometry import write_calibration

__all__ = ["DatasetSummary", "make_dataset", "occluded_visible_elsewhere"]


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


def cat(parts: list[np.ndarray], empty_shape: tuple[int, ...]) -> np.ndarray:
    """Concatenate along frames; an empty split gets a zero-length array of the right shape."""
    return np.concatenate(parts) if parts else np.zeros(empty_shape)


class _Job:
    """State shared while writing one dataset into ``root``."""

    def __init__(self, cfg: SynthConfig, seed: int, root: Path, progress: tqdm):
        self.cfg, self.seed, self.root, self.progress = cfg, seed, root, progress
        self.renderer = RigRenderer(cfg, seed)
        self.rig, self.keypoints = self.renderer.rig, self.renderer.keypoints

    def _step(self, n: int, what: str) -> None:
        self.progress.set_postfix_str(what, refresh=False)
        self.progress.update(n)

    def labeled_split(self, kind: str, n_sessions: int, n_total: int) -> dict[str, Any]:
        """Render and label the frames of one split (``train`` pool or ``test``) in every view."""
        cfg = self.cfg
        index = {v: [] for v in cfg.views}
        labels, vis_all, inf_all, uv_all, pts_all, boxes_all = [], [], [], [], [], []
        for session, frames, scene, lighting in labeled_sessions(cfg, self.seed, kind, n_sessions, n_total):
            uv, visible, in_frame = project_and_test(scene, self.rig)
            boxes = None
            if cfg.cropped:
                boxes = crop_boxes(uv, float(cfg.crop.get("margin", 0.2)), float(cfg.crop.get("min_size", 12)))
                boxes_all.append(boxes)
            xy = np.where(in_frame[..., None], uv, np.nan)
            for v, view in enumerate(cfg.views):
                images = self.renderer.render(scene, lighting, v, None if boxes is None else boxes[:, v],
                                              rng_for(self.seed, cfg, "noise", session, view))  # fmt: skip
                index[view] += write_images(self.root, session, view, frames, images)
                if boxes is not None:
                    xy[:, v] = full_to_crop(xy[:, v], boxes[:, v, None, :], cfg.image_size)
                self._step(len(frames), f"{kind} {session} {view}")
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

    def tables(self, split: dict[str, Any]) -> list[LabelTable]:
        """The split's label table of every view."""
        return label_tables(self.cfg.views, split["index"], self.keypoints, split["xy"], split["visible"])

    def video(self, i: int) -> None:
        cfg = self.cfg
        session = f"video{i}"
        scene = session_scene(cfg, self.seed, session, cfg.video_frames)
        lighting = session_lighting(cfg, self.seed, session, cfg.video_frames)
        uv, visible, in_frame = project_and_test(scene, self.rig)
        height, width = cfg.frame_size
        for v, view in enumerate(cfg.views):
            path = video_path(self.root, session, view)
            path.parent.mkdir(exist_ok=True)
            writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"mp4v"), cfg.fps, (width, height))
            if not writer.isOpened():
                raise OSError(f"{path}: cv2.VideoWriter (mp4v) could not open the file")
            noise = rng_for(self.seed, cfg, "noise", session, view)
            for start in range(0, cfg.video_frames, 100):
                sl = slice(start, start + 100)
                part = take_frames(scene, sl)
                for image in self.renderer.render(part, take_lighting(lighting, sl), v, None, noise):
                    writer.write(np.ascontiguousarray(image[..., ::-1]))
                self._step(part.keypoints.shape[0], f"{session} {view}")
            writer.release()
        atomic_save_npz(
            self.root / "ground_truth" / "videos" / f"{session}.npz",
            points3d=scene.keypoints, uv=uv, visible=visible, in_frame=in_frame,
            view_names=np.array(cfg.views), keypoint_names=np.array(self.keypoints), fps=np.array(cfg.fps),
        )  # fmt: skip


def make_dataset(dataset_cfg: Any, out_dir: Path, seed: int = 0, progress: bool = True) -> DatasetSummary:
    """Render a synthetic dataset (a pure function of the config and the seed) into ``out_dir``.

    Args:
        dataset_cfg: a synth-* dataset config (``cfg.dataset``; DictConfig or mapping).
        out_dir: the dataset folder to create (replaced if it exists, only once the new one is complete).
        seed: the dataset seed.
        progress: show a tqdm progress bar of the frames rendered (stderr; the caller prints the summary).

    Returns:
        The `DatasetSummary` (also written to ``dataset_summary.json``).
    """
    start = time.perf_counter()
    cfg = dataset_cfg if isinstance(dataset_cfg, SynthConfig) else parse_config(dataset_cfg)
    out_dir = Path(out_dir).absolute()
    total = (cfg.n_labeled + cfg.n_test + cfg.n_videos * cfg.video_frames) * cfg.n_views
    bar = tqdm(total=total, desc=f"[{cfg.name}] rendered", unit="frame", disable=not progress, mininterval=2.0)
    with atomic_dir(out_dir) as tmp, bar:
        job = _Job(cfg, seed, tmp, bar)
        pool = job.labeled_split("train", cfg.n_labeled_sessions, cfg.n_labeled)
        test = job.labeled_split("test", cfg.n_test_sessions, cfg.n_test)
        write_labels(tmp, cfg.views, job.tables(pool), new_tables=job.tables(test),
                     bboxes=_view_boxes(pool["boxes"]), bboxes_new=_view_boxes(test["boxes"]))  # fmt: skip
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
    return summary


def _view_boxes(boxes: np.ndarray | None) -> list[np.ndarray] | None:
    """``(N, V, 4)`` boxes as one ``(N, 4)`` array per view (None stays None)."""
    return None if boxes is None else [boxes[:, v] for v in range(boxes.shape[1])]
