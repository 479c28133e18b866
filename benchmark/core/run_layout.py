"""Where everything of a network run lives on disk: the one definition of a run folder's paths.

    <results_dir>/networks/<dataset>/<method>/<backbone>/n<n_train>/<leaf>/   a run (`RunFolder`)
        best.ckpt, last.ckpt        the kept (best validation) and last states
        metrics.csv                 the training curves
        config.json                 the composed config that made the run
        summary.json                timings and pixel errors per split
        predictions/<part>_<view>.csv               labeled frames (part: train | val | test) and videos
                                                    (part: video_<session>), Lightning Pose CSVs
        predictions/video_<session>_boxes_<view>.csv  cropped datasets: every video frame's box (x, y, h, w)
    <results_dir>/networks/<dataset>/detector/<key>/  the top-down detector of a cropped dataset (`detector_dir`)

The leaf and the backbone part are made by `benchmark.network_run.shared.run_dir_for`, which says what each
part of the name means.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

__all__ = ["RunFolder", "network_run_dir", "detector_dir", "BEST_CKPT", "LAST_CKPT"]

BEST_CKPT = "best.ckpt"
LAST_CKPT = "last.ckpt"


@dataclass(frozen=True)
class RunFolder:
    """The paths of one network run's folder (see the module docstring)."""

    root: Path

    def __post_init__(self) -> None:
        object.__setattr__(self, "root", Path(self.root))

    best_checkpoint = property(lambda self: self.root / BEST_CKPT, doc="the best validation state")
    last_checkpoint = property(lambda self: self.root / LAST_CKPT, doc="the last state")
    curves = property(lambda self: self.root / "metrics.csv", doc="the training curves (Lightning's CSV logger)")
    config = property(lambda self: self.root / "config.json", doc="the composed config that made the run")
    summary = property(lambda self: self.root / "summary.json", doc="timings and pixel errors per split")
    predictions = property(lambda self: self.root / "predictions", doc="the prediction CSVs")

    def prediction(self, part: str, view: str) -> Path:
        """``predictions/<part>_<view>.csv``: ``part`` is train, val, test or ``video_<session>``."""
        return self.predictions / f"{part}_{view}.csv"

    def video_prediction(self, session: str, view: str) -> Path:
        return self.prediction(f"video_{session}", view)

    def video_boxes(self, session: str, view: str) -> Path:
        """The boxes a top-down run cut video ``session``'s view at, one row a frame."""
        return self.predictions / f"video_{session}_boxes_{view}.csv"


def network_run_dir(results_dir: str | Path, dataset: str, method: str, backbone: str, n_train, leaf: str) -> Path:
    """``<results_dir>/networks/<dataset>/<method>/<backbone>/n<n_train>/<leaf>``."""
    return Path(results_dir) / "networks" / dataset / method / backbone / f"n{n_train}" / leaf


def detector_dir(results_dir: str | Path, dataset: str, key: str) -> Path:
    """``<results_dir>/networks/<dataset>/detector/<key>``: the detector a cropped dataset's runs share."""
    return Path(results_dir) / "networks" / dataset / "detector" / key
