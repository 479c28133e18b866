"""Prediction files of an ensemble: Lightning Pose CSVs, one per (member, view), written and stacked.

The one reader of stacked ensembles: :func:`load_ensemble` turns ``{member: {view: path}}`` into
``(M, T, V, K, 2)`` coordinates and ``(M, T, V, K)`` likelihoods, checking that the files agree on frames
and keypoints. `bench smooth` finds the files by name (:func:`discover_files`); a run folder's files are
``<run_dir>/predictions/<part>_<view>.csv`` (:func:`run_prediction_files`).
"""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from benchmark.core.run_layout import RunFolder
from benchmark.loaders.lp_csv import LabelTable, read_lp_csv, write_lp_csv
from methods.errors import BenchUserError

__all__ = ["PredictionFilesError", "discover_files", "load_ensemble", "run_prediction_files", "write_predictions"]

SCORER = "mvpose-bench"


class PredictionFilesError(BenchUserError, ValueError):
    """The prediction CSVs (or their folder) cannot be paired with the requested views."""


def write_predictions(path: Path, index: list[str], keypoints: list[str], xy: np.ndarray, conf: np.ndarray) -> Path:
    """One view's predictions ``(N, K, 2)`` and confidences ``(N, K)`` as a Lightning Pose CSV (atomic)."""
    return write_lp_csv(path, LabelTable(index=index, keypoints=keypoints, xy=xy, likelihood=conf, scorer=SCORER))


def run_prediction_files(run_dirs: Sequence[str | Path], part: str, views: Sequence[str]) -> dict[str, dict[str, Path]]:
    """``{run folder: {view: <run>/predictions/<part>_<view>.csv}}`` for :func:`load_ensemble`."""
    return {str(run): {v: RunFolder(run).prediction(part, v) for v in views} for run in run_dirs}


def _view_spans(name: str, view: str) -> list[tuple[int, int]]:
    # DeepLabCut names its output after the video with "DLC_<network>" appended (sess-camADLC_resnet50...)
    pattern = r"(?:^|(?<=[._-]))" + re.escape(view) + r"(?=[._-]|DLC_|$)"
    return [(m.start(), m.end()) for m in re.finditer(pattern, name)]


def discover_files(
    input_dir: Path, views: list[str], suffixes: Sequence[str] = (".csv",)
) -> dict[str, dict[str, Path]]:
    """Pair the files of ``input_dir`` ending in ``suffixes`` (CSVs) into members: ``{member key: {view: path}}``.

    A file belongs to view v when v occurs in its stem as a token delimited by ``.``, ``_``, ``-`` or
    the ends (or followed by DeepLabCut's ``DLC_``); when two views match (``top`` inside ``top-left``)
    the longest match wins if it covers
    the others. The member key is the file name with the view token replaced by ``{view}``.

    Raises:
        PredictionFilesError: naming unmatched files, ambiguous files, duplicate or incomplete members.
    """
    if not input_dir.is_dir():
        raise PredictionFilesError(f"{input_dir}: input_dir is not a directory")
    files = sorted(p for p in input_dir.iterdir() if p.suffix.lower() in suffixes and p.is_file())
    if not files:
        raise PredictionFilesError(f"{input_dir}: no {'/'.join(suffixes)} prediction files found")
    members: dict[str, dict[str, Path]] = {}
    unmatched, ambiguous = [], []
    for path in files:
        hits = [(view, span) for view in views for span in _view_spans(path.stem, view)]
        if not hits:
            unmatched.append(path.name)
            continue
        view, (a, b) = max(hits, key=lambda h: h[1][1] - h[1][0])
        if any(not (a <= s and e <= b) for _, (s, e) in hits):
            ambiguous.append(f"{path.name} (matches {sorted({v for v, _ in hits})})")
            continue
        key = path.stem[:a] + "{view}" + path.stem[b:]
        if view in members.setdefault(key, {}):
            raise PredictionFilesError(f"{input_dir}: two files for member {key!r} and view {view!r}")
        members[key][view] = path
    if unmatched:
        raise PredictionFilesError(f"{input_dir}: files whose names contain none of the views {views}: {unmatched}")
    if ambiguous:
        raise PredictionFilesError(f"{input_dir}: files matching several views: {ambiguous}")
    incomplete = {k: sorted(set(views) - set(v)) for k, v in members.items() if set(v) != set(views)}
    if incomplete:
        raise PredictionFilesError(
            f"{input_dir}: members lacking a view's file (member name with {{view}}: missing views): {incomplete}"
        )
    return members


def _refuse_repeated_frames(index: Sequence[str], path) -> None:
    """One row per frame: a frame named twice (even in every file alike) would be two instants to a smoother."""
    seen: dict[str, int] = {}
    for row, name in enumerate(index):
        if name in seen:
            raise PredictionFilesError(
                f"{path}: frame {name!r} is on rows {seen[name]} and {row}; every frame must appear once "
                f"(allow_duplicate_frames=true takes the rows as consecutive instants)"
            )
        seen[name] = row


def load_ensemble(
    members: Mapping[str, Mapping[str, str | Path]],
    views: Sequence[str],
    rows_by_view: bool = False,
    allow_duplicate_frames: bool = False,
):
    """Read every member's CSVs into ``preds (M, T, V, K, 2)``, ``likelihood (M, T, V, K)``.

    Every file has the first file's frame count, frame index and keypoints (in any order; the first file's
    order is used). With ``rows_by_view`` the frame index need only agree among the files of one view
    (labeled-frame predictions name their rows by each view's image path). A file without a likelihood
    column counts as confidence 1. A frame named twice in a file is refused unless ``allow_duplicate_frames``
    (the rows are then taken as consecutive instants, as they stand).

    Returns:
        ``(preds, likelihood, frame index of the first view, keypoint names)``.

    Raises:
        PredictionFilesError: files that disagree on frame count, frame index or keypoints, or that name a
            frame twice (named).
    """
    tables = {key: {v: read_lp_csv(Path(p)) for v, p in per_view.items()} for key, per_view in members.items()}
    first_key = next(iter(tables))
    ref, ref_path = tables[first_key][views[0]], Path(members[first_key][views[0]])
    preds, likes = [], []
    for key, per_view in tables.items():
        for view in views:
            table, path = per_view[view], members[key][view]
            if not allow_duplicate_frames:
                _refuse_repeated_frames(table.index, path)
            view_ref, view_ref_path = (
                (tables[first_key][view], Path(members[first_key][view])) if rows_by_view else (ref, ref_path)
            )
            if len(table.index) != len(ref.index):
                raise PredictionFilesError(
                    f"{path}: {len(table.index)} frames but {ref_path.name} has {len(ref.index)}"
                )
            if table.index != view_ref.index:
                bad = next(i for i, (a, b) in enumerate(zip(table.index, view_ref.index)) if a != b)
                raise PredictionFilesError(
                    f"{path}: row {bad} is frame {table.index[bad]!r} but {view_ref_path.name} has "
                    f"{view_ref.index[bad]!r}"
                )
            if sorted(table.keypoints) != sorted(ref.keypoints):
                raise PredictionFilesError(
                    f"{path}: keypoints {table.keypoints} differ from {ref_path.name}'s {ref.keypoints}"
                )
        ordered = [per_view[v].select_keypoints(ref.keypoints) for v in views]
        preds.append(np.stack([t.xy for t in ordered], axis=1))
        likes.append(
            np.stack([t.likelihood if t.likelihood is not None else np.ones(t.xy.shape[:2]) for t in ordered], axis=1)
        )
    return np.stack(preds), np.stack(likes), ref.index, list(ref.keypoints)
