"""One multi-camera session read from another tool, and its writer into the Lightning Pose multi-view layout.

Every reader (`benchmark.convert.sleap`, `.dlc`, `.dannce`) returns a `Session`: per view, the labeled frames
and each member's predictions as arrays over one shared list of frame numbers, plus the rig and 3D labels when
the input carries them. `write_session` lays it out as the suite's loaders and `bench smooth` read it::

    <out_dir>/CollectedData_<view>.csv         labels, rows labeled-data/<name>_<view>/img%08d.png
    <out_dir>/predictions/<member>_<view>.csv  x, y, likelihood per keypoint, rows = frame numbers
    <out_dir>/calibration.toml                 Anipose TOML (skew and all five distortion terms kept)
    <out_dir>/labels3d.csv                     frame, keypoint, x, y, z (3D labels; benchmark.loaders.points3d)
    <out_dir>/videos/<name>_<view>.<ext>       links to the session's videos, where they were found
    <out_dir>/convert.json                     what was taken and what was dropped

Row ``n`` is the same instant in every view's file (a frame one view lacks is a row of empty cells), so the
predictions folder is `bench smooth`'s ``input_dir`` as it stands. Pixel coordinates follow OpenCV: the
centre of the top-left pixel is (0, 0) (docs/calibration.md says what each tool stores).
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

import numpy as np
from jaxtyping import Float

from benchmark.loaders.lp_csv import LabelTable, write_lp_csv
from benchmark.loaders.points3d import write_points3d
from methods.errors import BenchUserError
from methods.fsutil import atomic_dir, atomic_write_text
from methods.geometry import CameraRig
from methods.geometry.calibration import read_calibration, write_calibration

__all__ = ["ConvertInputError", "Session", "ViewTable", "label_row", "rig_for_views", "write_session"]

PREDICTIONS_DIR = "predictions"
LABELS_3D = "labels3d.csv"
REPORT = "convert.json"


class ConvertInputError(BenchUserError, ValueError):
    """An input `bench convert` cannot read; the message names the file and the problem."""


@dataclasses.dataclass
class ViewTable:
    """One view's points over the session's frames: ``xy (T, K, 2)`` (NaN: absent) and ``likelihood (T, K)``
    (None for labels)."""

    xy: Float[np.ndarray, "frames keypoints 2"]
    likelihood: Float[np.ndarray, "frames keypoints"] | None = None

    def on_frames(self, own: list[int], frames: list[int]) -> ViewTable:
        """This table, whose rows are frames ``own``, spread over the rows ``frames`` (a superset, sorted);
        the rows it lacks are NaN."""
        row = {f: i for i, f in enumerate(frames)}
        idx = [row[f] for f in own]
        xy = np.full((len(frames), *self.xy.shape[1:]), np.nan)
        xy[idx] = self.xy
        if self.likelihood is None:
            return ViewTable(xy=xy)
        like = np.full((len(frames), *self.likelihood.shape[1:]), np.nan)
        like[idx] = self.likelihood
        return ViewTable(xy=xy, likelihood=like)


@dataclasses.dataclass
class Session:
    """A multi-camera session in the suite's terms.

    Attributes:
        name: the session name (rows and video links are named by it).
        views: camera names, in the rig's order when there is one.
        keypoints: keypoint names.
        frames: frame numbers of the rows (sorted, shared by every view and member).
        labels: per view, the labeled points (``ViewTable`` without likelihood), or empty.
        members: per member name, per view, the predicted points.
        rig: the cameras in ``views`` order, when the input carries a calibration.
        points3d: ``(T, K, 3)`` 3D labels in the rig's units, when the input has them.
        edges: skeleton edges as keypoint-index pairs (the input's, possibly empty).
        videos: per view, the video file found for it.
        taken, dropped: one line each on what was read and what was left out (the printed summary).
    """

    name: str
    views: list[str]
    keypoints: list[str]
    frames: list[int]
    labels: dict[str, ViewTable] = dataclasses.field(default_factory=dict)
    members: dict[str, dict[str, ViewTable]] = dataclasses.field(default_factory=dict)
    rig: CameraRig | None = None
    points3d: Float[np.ndarray, "frames keypoints 3"] | None = None
    edges: list[tuple[int, int]] = dataclasses.field(default_factory=list)
    videos: dict[str, Path] = dataclasses.field(default_factory=dict)
    taken: list[str] = dataclasses.field(default_factory=list)
    dropped: list[str] = dataclasses.field(default_factory=list)

    def select_views(self, views: list[str], source: Path) -> Session:
        """The session restricted to ``views``, in that order (refused, naming the file, if one is missing)."""
        missing = [v for v in views if v not in self.views]
        if missing:
            raise ConvertInputError(f"{source}: views={missing} are not in the input; its cameras are {self.views}")
        left_out = [v for v in self.views if v not in views]
        out = dataclasses.replace(
            self,
            views=list(views),
            labels={v: self.labels[v] for v in views if v in self.labels},
            members={m: {v: t[v] for v in views} for m, t in self.members.items()},
            rig=self.rig.subset(views) if self.rig is not None else None,
            videos={v: p for v, p in self.videos.items() if v in views},
            dropped=self.dropped + ([f"cameras not asked for: {left_out}"] if left_out else []),
        )
        return out


def rig_for_views(toml: Path, views: list[str]) -> CameraRig:
    """The cameras of an Anipose TOML named by ``views``, in that order; a view it lacks is one line naming the file."""
    rig = read_calibration(toml)
    missing = [v for v in views if v not in rig.names]
    if missing:
        raise ConvertInputError(f"{toml}: no camera for views {missing}; its cameras are {rig.names}")
    return rig.subset(views)


def label_row(name: str, view: str, frame: int) -> str:
    """The row name of a labeled frame in ``CollectedData_<view>.csv`` (the suite's multi-view layout)."""
    return f"labeled-data/{name}_{view}/img{int(frame):08d}.png"


def _check_session(session: Session, source: Path) -> None:
    T, K = len(session.frames), len(session.keypoints)
    if T == 0 and session.rig is None:
        raise ConvertInputError(f"{source}: no frames with points and no calibration: nothing to convert")
    if len(set(session.keypoints)) != K:
        raise ConvertInputError(f"{source}: keypoint names repeat: {session.keypoints}")
    if session.rig is not None and session.rig.names != session.views:
        raise ConvertInputError(f"{source}: the rig's cameras {session.rig.names} are not the views {session.views}")
    tables = list(session.labels.values()) + [t for m in session.members.values() for t in m.values()]
    for table in tables:
        if table.xy.shape != (T, K, 2):
            raise ValueError(f"a view table of shape {table.xy.shape} for {T} frames and {K} keypoints")
    for view in session.views:
        if "/" in view or os.sep in view:
            raise ConvertInputError(f"{source}: camera name {view!r} cannot be part of a file name")


def _link_video(src: Path, dest: Path) -> None:
    dest.parent.mkdir(exist_ok=True)
    os.symlink(src.resolve(), dest)


def write_session(session: Session, out_dir: Path, source: Path, overwrite: bool = False) -> list[Path]:
    """Write ``session`` under ``out_dir`` (see the module docstring), all at once: the folder is built beside
    it and swapped in, so a failure leaves ``out_dir`` as it was.

    Raises:
        ConvertInputError: an ``out_dir`` that is a file, or a non-empty folder without ``overwrite``.
    """
    _check_session(session, source)
    if out_dir.exists() and not out_dir.is_dir():
        raise ConvertInputError(f"out_dir={out_dir}: is a file, not a folder")
    if out_dir.is_dir() and any(out_dir.iterdir()) and not overwrite:
        raise ConvertInputError(f"out_dir={out_dir}: is not empty; give another folder or overwrite=true")
    written: list[str] = []
    with atomic_dir(out_dir) as tmp:
        for view, table in session.labels.items():
            rows = [label_row(session.name, view, f) for f in session.frames]
            labeled = np.any(np.isfinite(table.xy[..., 0]), axis=1)
            lp = LabelTable(
                index=[r for r, keep in zip(rows, labeled) if keep],
                keypoints=session.keypoints,
                xy=table.xy[labeled],
                scorer="converted",
            )
            written.append(write_lp_csv(tmp / f"CollectedData_{view}.csv", lp).name)
        if session.members:
            (tmp / PREDICTIONS_DIR).mkdir()
        index = [str(f) for f in session.frames]
        for member, per_view in session.members.items():
            for view, table in per_view.items():
                like = table.likelihood if table.likelihood is not None else np.isfinite(table.xy[..., 0]) * 1.0
                like = np.where(np.isfinite(table.xy[..., 0]), like, np.nan)
                lp = LabelTable(index=index, keypoints=session.keypoints, xy=table.xy, likelihood=like, scorer=member)
                path = write_lp_csv(tmp / PREDICTIONS_DIR / f"{member}_{view}.csv", lp)
                written.append(f"{PREDICTIONS_DIR}/{path.name}")
        if session.rig is not None:
            write_calibration(session.rig, tmp / "calibration.toml")
            written.append("calibration.toml")
        if session.points3d is not None:
            write_points3d(tmp / LABELS_3D, [str(f) for f in session.frames], session.keypoints, session.points3d)
            written.append(LABELS_3D)
        for view, video in session.videos.items():
            name = f"videos/{session.name}_{view}{video.suffix}"
            _link_video(video, tmp / name)
            written.append(name)
        report = {
            "source": str(source),
            "session": session.name,
            "views": session.views,
            "keypoints": session.keypoints,
            "frames": session.frames,
            "members": sorted(session.members),
            "edges": [[session.keypoints[a], session.keypoints[b]] for a, b in session.edges],
            "taken": session.taken,
            "dropped": session.dropped,
            "files": written,
        }
        atomic_write_text(tmp / REPORT, json.dumps(report, indent=2) + "\n")
        written.append(REPORT)
    return [out_dir / name for name in written]
