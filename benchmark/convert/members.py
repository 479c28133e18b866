"""An ensemble of SLEAP or DeepLabCut prediction files as `bench smooth`'s members.

`bench smooth input_dir=<dir>` takes, besides the suite's CSVs:

- one file per member and view, the view named in the file name as for CSVs (``m0_top.slp``,
  ``m0_top.analysis.h5``, ``m0-topDLC_resnet50.h5``, a multi-animal DeepLabCut CSV);
- or multi-camera ``.slp`` files, one per member, whose recording session names the cameras.

Each file gives one individual, picked by name (``individual=<track>``, the same name in every member and
view) or the only one; a file that lacks it, or holds several without ``individual=``, is refused with one
line naming it. The members are written as the suite's CSVs (rows: the union of their frame numbers) into a
folder the caller gives, with a map from each written file back to the file it came from.
"""

from __future__ import annotations

from pathlib import Path

from benchmark.convert.dlc import read_dlc_table
from benchmark.convert.session import ConvertInputError, ViewTable
from benchmark.convert.sleap import read_sleap
from benchmark.loaders.lp_csv import LabelTable, write_lp_csv
from benchmark.loaders.predictions import PredictionFilesError, discover_files

__all__ = ["FOREIGN_SUFFIXES", "holds_foreign_predictions", "write_foreign_members"]

FOREIGN_SUFFIXES = (".slp", ".h5")


def holds_foreign_predictions(input_dir: Path) -> bool:
    """Whether ``input_dir`` holds SLEAP or DeepLabCut ``.slp``/``.h5`` files, or multi-animal DeepLabCut CSVs,
    rather than the suite's CSVs."""
    if not input_dir.is_dir():
        return False
    files = [p for p in input_dir.iterdir() if p.is_file()]
    if any(p.suffix.lower() in FOREIGN_SUFFIXES for p in files):
        return True
    for path in files:
        if path.suffix.lower() == ".csv":
            with open(path, encoding="utf-8", errors="replace") as handle:
                handle.readline()
                if handle.readline().split(",", 1)[0].strip().lower() == "individuals":
                    return True
    return False


def _read_one(path: Path, view: str, individual: str | None):
    """``(frames, keypoints, ViewTable)`` of one single-camera file."""
    if path.suffix.lower() == ".slp" or path.name.lower().endswith(".analysis.h5"):
        session = read_sleap(path, [view], individual)
        if len(session.views) != 1:
            raise ConvertInputError(
                f"{path}: holds {len(session.views)} cameras; name one file per view, or "
                "give multi-camera .slp files whose names hold no view"
            )
        if not session.members:
            raise ConvertInputError(f"{path}: holds no predicted instances (only labels)")
        table = next(iter(session.members.values()))[session.views[0]]
        return session.frames, session.keypoints, table
    frames, keypoints, xy, like, _ = read_dlc_table(path, individual)
    if like is None:
        raise ConvertInputError(f"{path}: a DeepLabCut file without likelihood columns is labels, not predictions")
    return frames, keypoints, ViewTable(xy=xy, likelihood=like)


def _multi_camera(input_dir: Path, views: list[str], individual: str | None) -> dict:
    out = {}
    for path in sorted(p for p in input_dir.iterdir() if p.suffix.lower() == ".slp" and p.is_file()):
        session = read_sleap(path, views, individual)
        if not session.members:
            raise ConvertInputError(f"{path}: holds no predicted instances (only labels)")
        table = next(iter(session.members.values()))
        out[path.stem] = ({v: (session.frames, session.keypoints, table[v]) for v in views}, {v: path for v in views})
    if not out:
        raise ConvertInputError(f"{input_dir}: no .slp files whose recording session holds the views {views}")
    return out


def write_foreign_members(input_dir: Path, views: list[str], individual: str | None, folder: Path) -> dict[Path, Path]:
    """Write ``input_dir``'s members as ``<folder>/<member>_<view>.csv``; returns ``{written: source}``."""
    try:
        members = discover_files(input_dir, views, suffixes=FOREIGN_SUFFIXES + (".csv",))
        read = {
            key.replace("{view}", "").strip("._-") or "member": (
                {v: _read_one(Path(p), v, individual) for v, p in per_view.items()},
                {v: Path(p) for v, p in per_view.items()},
            )
            for key, per_view in members.items()
        }
    except PredictionFilesError as err:
        if "contain none of the views" not in str(err):
            raise ConvertInputError(str(err)) from None
        read = _multi_camera(input_dir, views, individual)
    first_member, (first, first_paths) = next(iter(read.items()))
    keypoints = first[views[0]][1]
    frames = sorted({f for tables, _ in read.values() for got in tables.values() for f in got[0]})
    sources: dict[Path, Path] = {}
    for member, (tables, paths) in read.items():
        for view in views:
            fr, kp, table = tables[view]
            if kp != keypoints:
                raise ConvertInputError(
                    f"{paths[view]}: keypoints {kp} differ from {first_paths[views[0]]}'s {keypoints}"
                )
            full = table.on_frames(fr, frames)
            out = folder / f"{member}_{view}.csv"
            write_lp_csv(
                out, LabelTable([str(f) for f in frames], keypoints, full.xy, likelihood=full.likelihood, scorer=member)
            )
            sources[out] = paths[view]
    return sources
