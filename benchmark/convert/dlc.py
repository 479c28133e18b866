"""DeepLabCut files, one per camera: CSV (3 header rows, or 4 with ``individuals`` for multi-animal projects)
and ``.h5`` (the same table, read by pandas).

A file with ``likelihood`` columns is a member's predictions; one without is labels. Rows are frame numbers
(video predictions) or image paths (labels: ``labeled-data/<video>/img0123.png``, in one column or DLC's three),
whose last run of digits is the frame number. Multi-animal files give one individual: ``individual=<name>``,
or the only one; DLC's ``single`` (unique body parts) is added to the chosen animal's keypoints when present.
Coordinates are taken as DeepLabCut writes them, in pixels of the video frame.
"""

from __future__ import annotations

import csv
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pandas as pd

from benchmark.convert.session import ConvertInputError, Session, ViewTable
from benchmark.loaders.predictions import PredictionFilesError, discover_files

__all__ = ["DLC_SUFFIXES", "read_dlc", "read_dlc_table"]

DLC_SUFFIXES = (".csv", ".h5")
_DIGITS = re.compile(r"(\d+)(?!.*\d)")


def _frame_number(name: str, path: Path) -> int:
    text = str(name)
    if text.lstrip("-").isdigit():
        return int(text)
    match = _DIGITS.search(Path(text).stem)
    if match is None:
        raise ConvertInputError(f"{path}: row {text!r} names no frame number (expected a number or img<digits>.png)")
    return int(match.group(1))


def _read_frame(path: Path) -> pd.DataFrame:
    try:
        if path.suffix.lower() == ".h5":
            table = pd.read_hdf(path)
            if not isinstance(table, pd.DataFrame):
                raise ConvertInputError(f"{path}: holds a {type(table).__name__}, not DeepLabCut's table")
            return table
        with open(path, newline="", encoding="utf-8") as handle:
            head = [row for _, row in zip(range(4), csv.reader(handle))]
        levels = 4 if len(head) > 1 and head[1] and head[1][0].strip().lower() == "individuals" else 3
        if len(head) < levels or head[levels - 1][0].strip().lower() != "coords":
            raise ConvertInputError(
                f"{path}: not a DeepLabCut CSV: expected header rows scorer/[individuals/]bodyparts/coords"
            )
        width = 1
        while width < len(head[levels - 1]) and head[levels - 1][width].strip() == "":
            width += 1
        return pd.read_csv(path, header=list(range(levels)), index_col=list(range(width)))
    except ConvertInputError:
        raise
    except (OSError, ValueError, KeyError, UnicodeDecodeError, ImportError, pd.errors.ParserError) as err:
        reason = str(err).splitlines()[0] if str(err) else type(err).__name__
        raise ConvertInputError(f"{path}: not a DeepLabCut file pandas can read ({reason})") from None


def read_dlc_table(path: Path, individual: str | None = None):
    """One DeepLabCut file as ``(frames, keypoints, xy (T, K, 2), likelihood (T, K) or None, individuals)``."""
    table = _read_frame(path)
    columns = table.columns
    names = [str(n).lower() if n is not None else "" for n in columns.names]
    if columns.nlevels not in (3, 4):
        raise ConvertInputError(f"{path}: {columns.nlevels} column levels; DeepLabCut has 3 or 4")
    if columns.nlevels == 4 or "individuals" in names:
        animals = list(dict.fromkeys(columns.get_level_values(1)))
        real = [a for a in animals if a != "single"]
        if individual is None:
            if len(real) > 1:
                raise ConvertInputError(f"{path}: {len(real)} individuals {real}; pick one with individual=<name>")
            individual = real[0] if real else "single"
        elif individual not in animals:
            raise ConvertInputError(f"{path}: individual={individual!r} is not in the file; it has {animals}")
        keep = [individual] + (["single"] if "single" in animals and individual != "single" else [])
        table = pd.concat([table.xs(a, axis=1, level=1, drop_level=True) for a in keep], axis=1)
    else:
        animals = []
    table = table.droplevel(0, axis=1)  # the scorer
    keypoints = list(dict.fromkeys(table.columns.get_level_values(0)))
    coords = set(table.columns.get_level_values(1))
    if not {"x", "y"} <= coords:
        raise ConvertInputError(f"{path}: coords {sorted(coords)} lack x and y")
    frames = [_frame_number(i if not isinstance(i, tuple) else i[-1], path) for i in table.index]
    if len(set(frames)) != len(frames):
        raise ConvertInputError(f"{path}: a frame number repeats among its rows")
    try:
        xy = np.stack([table.xs(c, axis=1, level=1)[keypoints].to_numpy(dtype=np.float64) for c in "xy"], axis=-1)
        like = (
            table.xs("likelihood", axis=1, level=1)[keypoints].to_numpy(np.float64) if "likelihood" in coords else None
        )
    except ValueError as err:
        raise ConvertInputError(f"{path}: a coordinate is not a number ({err})") from None
    order = np.argsort(frames, kind="stable")
    return [frames[i] for i in order], keypoints, xy[order], None if like is None else like[order], animals


def read_dlc(path: Path, views: Sequence[str] | None, individual: str | None = None) -> Session:
    """A folder of DeepLabCut files (one per camera and member, the camera named in the file name as
    `bench smooth` matches it), or one file for ``views=[<name>]``."""
    if path.is_file():
        if not views or len(views) != 1:
            raise ConvertInputError(f"{path}: one DeepLabCut file is one camera; name it with views=[<name>]")
        members = {
            path.stem.replace(views[0], "{view}") if views[0] in path.stem else path.stem + "_{view}": {views[0]: path}
        }
    else:
        if not views:
            raise ConvertInputError(
                f"{path}: a folder of DeepLabCut files needs views=[...] (the cameras in the file names)"
            )
        try:
            members = discover_files(path, list(views), suffixes=DLC_SUFFIXES)
        except PredictionFilesError as err:
            raise ConvertInputError(str(err)) from None
    read = {m: {v: read_dlc_table(Path(p), individual) for v, p in per_view.items()} for m, per_view in members.items()}
    first = next(iter(read.values()))[views[0]]
    keypoints, animals = first[1], first[4]
    for m, per_view in read.items():
        for v, got in per_view.items():
            if got[1] != keypoints:
                raise ConvertInputError(f"{members[m][v]}: keypoints {got[1]} differ from the first file's {keypoints}")
    frames = sorted({f for per_view in read.values() for got in per_view.values() for f in got[0]})
    T, K = len(frames), len(keypoints)
    session = Session(
        name=path.stem if path.is_file() else path.name, views=list(views), keypoints=keypoints, frames=frames
    )
    for m, per_view in read.items():
        tables = {
            v: ViewTable(xy=xy, likelihood=like).on_frames(fr, frames) for v, (fr, _, xy, like, _) in per_view.items()
        }
        is_labels = all(t.likelihood is None for t in tables.values())
        if is_labels:
            if session.labels:
                raise ConvertInputError(f"{path}: two sets of label files (no likelihood columns): {sorted(members)}")
            session.labels = tables
        else:
            name = re.sub(r"[._-]*\{view\}[._-]*", "_", m).strip("_") or "dlc"
            session.members[name] = tables
    chosen = individual or (animals[0] if animals else None)
    session.taken.append(
        f"{len(members)} file set(s) over {len(views)} cameras, {T} frames, {K} keypoints"
        + (f"; individual {chosen!r}" if animals else "")
    )
    others = [a for a in animals if a not in (chosen, "single")]
    if others:
        session.dropped.append(f"other individuals {others}")
    return session
