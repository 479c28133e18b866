"""A factory for small Lightning Pose multiview layouts written into tmp_path."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest

from benchmark.loaders import LabelTable, image_path, write_labels
from methods.geometry import Camera, CameraRig, write_calibration

VIEWS = ("camB", "camA")
KEYPOINTS = ("nose", "tail", "paw")
SIZES = {"camB": (40, 60), "camA": (30, 50)}  # (H, W); views differ in size
GRAY_VIEW = "camA"  # written as a 1-channel PNG


@dataclass
class Layout:
    root: Path
    views: tuple[str, ...]
    keypoints: tuple[str, ...]
    frames: list[str]  # expected frame ids, row order
    sessions: list[str]
    labels: np.ndarray  # (N, V, K, 2) as written (before out-of-frame masking)
    new_labels: np.ndarray | None = None
    points3d: np.ndarray | None = None
    bboxes: np.ndarray | None = None
    extra: dict = field(default_factory=dict)


def pixel_value(row: int, view: int, new: bool = False) -> int:
    return (7 * row + 50 * view + (100 if new else 0)) % 250 + 1


def rig_for(views, offset: float = 0.0, extra_camera: bool = True) -> CameraRig:
    cams = []
    names = list(reversed(views)) + (["camZ"] if extra_camera else [])  # file order != view order
    for i, name in enumerate(names):
        h, w = SIZES.get(name, (30, 30))
        cams.append(
            Camera(
                name=name,
                size=(w, h),
                matrix=[[100.0 + offset, 0, w / 2], [0, 100.0 + offset, h / 2], [0, 0, 1]],
                dist=[0.01 * i, 0, 0, 0, 0],
                rvec=[0.0, 0.1 * i, 0.0],
                tvec=[0.0, 0.0, 5.0 + i],
            )
        )
    return CameraRig(tuple(cams), {"note": "test"})


def _rows(rng, root, views, sessions, n_per, new: bool):
    index = {v: [] for v in views}
    frames, sess_of = [], []
    for s in sessions:
        for f in range(n_per):
            name = f"img{f + (50 if new else 0):04d}.png"
            frames.append(f"labeled-data/{s}/{name}")
            sess_of.append(s)
            for v in views:
                index[v].append(image_path(s, v, name))
    n = len(frames)
    labels = np.empty((n, len(views), len(KEYPOINTS), 2))
    for j, v in enumerate(views):
        h, w = SIZES[v]
        labels[:, j, :, 0] = rng.uniform(1, w - 1, (n, len(KEYPOINTS)))
        labels[:, j, :, 1] = rng.uniform(1, h - 1, (n, len(KEYPOINTS)))
    labels[0, 0, 1] = np.nan  # unlabeled
    for i in range(n):
        for j, v in enumerate(views):
            h, w = SIZES[v]
            val = pixel_value(i, j, new)
            path = root / index[v][i]
            path.parent.mkdir(parents=True, exist_ok=True)
            if v == GRAY_VIEW:
                img = np.full((h, w), val, np.uint8)
            else:
                img = np.zeros((h, w, 3), np.uint8)
                img[..., 2] = val  # BGR on disk: red channel
            cv2.imwrite(str(path), img)
    return index, frames, sess_of, labels


@pytest.fixture
def make_layout(tmp_path):
    """``make_layout(**options) -> Layout`` writing a 2-view, 3-keypoint layout."""

    def make(
        *,
        sessions=("s1", "s2"),
        n_per=3,
        n_new_per=0,
        calibration=None,
        bboxes=False,
        ground_truth=False,
        videos=False,
        out_of_frame=True,
        visible=False,
        seed=0,
        name="toy",
    ) -> Layout:
        rng = np.random.default_rng(seed)
        root = tmp_path / name
        views = VIEWS
        index, frames, sess_of, labels = _rows(rng, root, views, sessions, n_per, False)
        if out_of_frame:
            labels[1, 0, 2, 0] = SIZES[views[0]][1] + 5.0  # x beyond the width of view 0
        tables = [
            LabelTable(
                index[v],
                list(KEYPOINTS),
                labels[:, j],
                visible=(np.isfinite(labels[:, j, :, 0]) if visible else None),
                scorer="tester",
            )
            for j, v in enumerate(views)
        ]
        out = Layout(root, views, KEYPOINTS, frames, sess_of, labels)
        new_tables = None
        if n_new_per:
            nidx, _, _, new_labels = _rows(rng, root, views, sessions, n_new_per, True)
            new_tables = [LabelTable(nidx[v], list(KEYPOINTS), new_labels[:, j]) for j, v in enumerate(views)]
            out.new_labels = new_labels
        boxes = None
        if bboxes:
            boxes = rng.uniform(0, 500, (len(frames), len(views), 4))
            out.bboxes = boxes
        if ground_truth:
            out.points3d = rng.normal(size=(len(frames), len(KEYPOINTS), 3))
        write_labels(
            root,
            views,
            tables,
            new_tables=new_tables,
            bboxes=None if boxes is None else [boxes[:, j] for j in range(len(views))],
            points3d=out.points3d,
        )
        if calibration == "single":
            write_calibration(rig_for(views), root / "calibration.toml")
        elif calibration == "per_session":
            for k, s in enumerate(sessions):
                write_calibration(rig_for(views, offset=10.0 * k), root / "calibrations" / f"{s}.toml")
        if videos:
            for s in sessions:
                for v in views:
                    p = root / "videos" / f"{s}_{v}.mp4"
                    p.parent.mkdir(parents=True, exist_ok=True)
                    p.write_bytes(b"")
        return out

    return make


@pytest.fixture
def layout_helpers():
    """The constants and helpers of the layout factory (no cross-file test imports needed)."""
    return SimpleNamespace(SIZES=SIZES, GRAY_VIEW=GRAY_VIEW, pixel_value=pixel_value, rig_for=rig_for)
