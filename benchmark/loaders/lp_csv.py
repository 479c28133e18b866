"""Lightning Pose / DeepLabCut label and prediction CSVs.

File format (one file per view)::

    scorer,    rick, rick, rick, ...
    bodyparts, nose, nose, paw,  ...
    coords,    x,    y,    x,    ...
    labeled-data/sess_view/img0001.png, 12.5, 40.25, , ...

Per keypoint the coords are ``x, y`` and optionally ``likelihood``, ``visible`` and other
per-keypoint columns (EKS writes ``x_ens_median, y_ens_median, x_ens_var, y_ens_var,
x_posterior_var, y_posterior_var``). Every keypoint must carry the same coords. Empty cells
are NaN (unlabeled): data, not an error. The index is one column (image path or frame number)
or several (DeepLabCut sometimes splits the image path over 3 columns); several are joined with
``/``. A round trip keeps every column of a keypoint, in file order.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from jaxtyping import Bool, Float

from benchmark.loaders.errors import DatasetFileNotFoundError, LabelCSVError, file_error
from methods.fsutil import atomic_write_text

__all__ = ["LabelTable", "read_lp_csv", "write_lp_csv", "HEADER_ROWS"]

HEADER_ROWS = ("scorer", "bodyparts", "coords")
_CORE = ("x", "y", "likelihood", "visible")
_TRUE = {"true", "1", "1.0", "yes"}
_FALSE = {"false", "0", "0.0", "no", ""}


@dataclass(eq=False)
class LabelTable:
    """The content of one label/prediction CSV.

    Attributes:
        index: N row names (image paths like ``labeled-data/sess_view/img0001.png`` or frame
            numbers as text).
        keypoints: K keypoint (body part) names in file order.
        xy: ``(N, K, 2)`` float64 coordinates, NaN = unlabeled.
        likelihood: ``(N, K)`` float64 or None.
        visible: ``(N, K)`` bool or None.
        extra: other per-keypoint columns, name -> ``(N, K)`` float64 (e.g. ``x_ens_median``).
        scorer: the scorer name of row 1.
        coords: per-keypoint column order on disk; None = ``x, y, likelihood, visible, *extra``
            (those present).
    """

    index: list[str]
    keypoints: list[str]
    xy: Float[np.ndarray, "rows keypoints 2"]
    likelihood: Float[np.ndarray, "rows keypoints"] | None = None
    visible: Bool[np.ndarray, "rows keypoints"] | None = None
    extra: dict[str, Float[np.ndarray, "rows keypoints"]] = field(default_factory=dict)
    scorer: str = "scorer"
    coords: tuple[str, ...] | None = None

    def __post_init__(self) -> None:
        self.index = [str(i) for i in self.index]
        self.keypoints = [str(k) for k in self.keypoints]
        self.xy = np.asarray(self.xy, dtype=np.float64)
        n, k = len(self.index), len(self.keypoints)
        if self.xy.shape != (n, k, 2):
            raise ValueError(f"LabelTable: xy has shape {self.xy.shape}, expected {(n, k, 2)}")
        if len(set(self.keypoints)) != k:
            raise ValueError(f"LabelTable: duplicate keypoint names in {self.keypoints}")
        if self.likelihood is not None:
            self.likelihood = np.asarray(self.likelihood, dtype=np.float64)
        if self.visible is not None:
            self.visible = np.asarray(self.visible, dtype=bool)
        self.extra = {str(c): np.asarray(v, dtype=np.float64) for c, v in self.extra.items()}
        for name, arr in [("likelihood", self.likelihood), ("visible", self.visible), *self.extra.items()]:
            if arr is not None and arr.shape != (n, k):
                raise ValueError(f"LabelTable: {name} has shape {arr.shape}, expected {(n, k)}")
        clash = set(self.extra) & set(_CORE)
        if clash:
            raise ValueError(f"LabelTable: extra columns {sorted(clash)} must be given as fields")
        if self.coords is not None:
            self.coords = tuple(self.coords)
            if sorted(self.coords) != sorted(self._present()):
                raise ValueError(f"LabelTable: coords {self.coords} do not match the columns {self._present()}")

    def _present(self) -> tuple[str, ...]:
        cols = ["x", "y"]
        if self.likelihood is not None:
            cols.append("likelihood")
        if self.visible is not None:
            cols.append("visible")
        return (*cols, *self.extra)

    @property
    def column_order(self) -> tuple[str, ...]:
        """Per-keypoint column names in the order they are written."""
        return self.coords if self.coords is not None else self._present()

    def column(self, coord: str) -> np.ndarray:
        """``(N, K)`` values of one per-keypoint column (``x``, ``y``, ``likelihood``, ...)."""
        if coord == "x":
            return self.xy[..., 0]
        if coord == "y":
            return self.xy[..., 1]
        if coord == "likelihood" and self.likelihood is not None:
            return self.likelihood
        if coord == "visible" and self.visible is not None:
            return self.visible
        if coord in self.extra:
            return self.extra[coord]
        raise KeyError(f"LabelTable has no column {coord!r}; it has {list(self.column_order)}")

    def select_keypoints(self, names: Sequence[str]) -> LabelTable:
        """A table with only ``names``, in that order (KeyError naming the missing ones)."""
        missing = [n for n in names if n not in self.keypoints]
        if missing:
            raise KeyError(f"keypoints {missing} not in table (it has {self.keypoints})")
        idx = [self.keypoints.index(n) for n in names]
        return LabelTable(
            index=list(self.index),
            keypoints=list(names),
            xy=self.xy[:, idx],
            likelihood=None if self.likelihood is None else self.likelihood[:, idx],
            visible=None if self.visible is None else self.visible[:, idx],
            extra={c: v[:, idx] for c, v in self.extra.items()},
            scorer=self.scorer,
            coords=self.coords,
        )


def _index_width(coords_row: list[str]) -> int:
    width = 1
    while width < len(coords_row) and coords_row[width].strip() == "":
        width += 1
    return width


def _parse_header(path: Path, rows: list[list[str]]):
    if len(rows) < 3:
        raise file_error(
            path,
            f"has {len(rows)} non-empty rows; expected the 3-row header scorer / bodyparts / coords",
            LabelCSVError,
        )
    for i, name in enumerate(HEADER_ROWS):
        first = rows[i][0].strip() if rows[i] else ""
        if first != name:
            raise file_error(
                path,
                f"header row {i + 1} must start with {name!r}, found {first!r} "
                "(expected the DeepLabCut 3-row header scorer / bodyparts / coords)",
                LabelCSVError,
            )
    width = len(rows[2])
    for i in (0, 1):
        if len(rows[i]) != width:
            raise file_error(
                path, f"header row {i + 1} has {len(rows[i])} cells but the coords row has {width}", LabelCSVError
            )
    n_idx = _index_width(rows[2])
    if n_idx >= width:
        raise file_error(path, "header has no data columns", LabelCSVError)
    scorers = [c for c in rows[0][n_idx:] if c.strip()]
    columns: dict[str, list[tuple[str, int]]] = {}
    for j in range(n_idx, width):
        bp, coord = rows[1][j].strip(), rows[2][j].strip()
        if not bp or not coord:
            raise file_error(path, f"column {j + 1} has an empty bodyparts or coords header cell", LabelCSVError)
        cols = columns.setdefault(bp, [])
        if any(c == coord for c, _ in cols):
            raise file_error(path, f"keypoint {bp!r} has column {coord!r} twice", LabelCSVError)
        cols.append((coord, j))
    order: tuple[str, ...] | None = None
    for bp, cols in columns.items():
        names = [c for c, _ in cols]
        for a, b in (("x", "y"), ("y", "x")):
            if a in names and b not in names:
                raise file_error(path, f"keypoint {bp!r} has a {a!r} column but no {b!r} column", LabelCSVError)
        if "x" not in names:
            raise file_error(path, f"keypoint {bp!r} has no x/y columns (has {names})", LabelCSVError)
        if order is None:
            order = tuple(names)
        elif sorted(order) != sorted(names):
            raise file_error(
                path, f"keypoint {bp!r} has columns {names} but the first keypoint has {list(order)}", LabelCSVError
            )
    return n_idx, width, (scorers[0] if scorers else ""), columns, order


def _to_float(path: Path, cells: np.ndarray, rows0: int, cols: np.ndarray, header: list[list[str]]) -> np.ndarray:
    """Convert a (N, C) array of text cells to float, empty -> NaN; error names the first bad cell."""
    filled = np.where(np.char.strip(cells) == "", "nan", cells)
    try:
        return filled.astype(np.float64)
    except ValueError:
        for (r, c), text in np.ndenumerate(filled):
            try:
                float(text)
            except ValueError:
                j = cols[c]
                raise file_error(
                    path,
                    f"non-numeric value {str(text)!r} in row {rows0 + r + 1} (keypoint {header[1][j]!r}, "
                    f"column {header[2][j]!r})",
                    LabelCSVError,
                ) from None
        raise


def read_lp_csv(path: str | Path) -> LabelTable:
    """Read a Lightning Pose / DeepLabCut CSV.

    Args:
        path: the CSV file.

    Returns:
        The :class:`LabelTable` with every column of the file.

    Raises:
        DatasetFileNotFoundError: the file does not exist.
        LabelCSVError: wrong header rows, ragged rows, a keypoint with x but no y, keypoints with
            different column sets, or a non-numeric cell; the message names the file.
    """
    path = Path(path)
    if not path.is_file():
        raise file_error(path, "label CSV not found", DatasetFileNotFoundError)
    with open(path, newline="", encoding="utf-8-sig") as f:
        rows = [r for r in csv.reader(f) if any(c.strip() for c in r)]
    n_idx, width, scorer, columns, order = _parse_header(path, rows)
    header, body = rows[:3], rows[3:]
    for r, row in enumerate(body):
        if len(row) != width:
            raise file_error(path, f"row {r + 4} has {len(row)} cells but the header has {width}", LabelCSVError)
    cells = np.array([row[n_idx:] for row in body], dtype=str).reshape(len(body), width - n_idx)
    index = ["/".join(p.strip() for p in row[:n_idx] if p.strip()) for row in body]
    keypoints = list(columns)
    n, k = len(body), len(keypoints)

    def gather(coord: str) -> np.ndarray:
        cols = np.array([dict(columns[bp])[coord] - n_idx for bp in keypoints], dtype=int)
        return _to_float(path, cells[:, cols], 3, cols + n_idx, header)

    xy = np.stack([gather("x"), gather("y")], axis=-1) if n else np.zeros((0, k, 2))
    likelihood = visible = None
    extra: dict[str, np.ndarray] = {}
    for coord in order or ():
        if coord in ("x", "y"):
            continue
        if coord == "visible":
            cols = [dict(columns[bp])["visible"] - n_idx for bp in keypoints]
            text = np.char.lower(np.char.strip(cells[:, cols])) if n else np.zeros((0, k), str)
            bad = ~(np.isin(text, list(_TRUE)) | np.isin(text, list(_FALSE)))
            if bad.any():
                r, c = np.argwhere(bad)[0]
                raise file_error(
                    path,
                    f"visible value {str(cells[r, cols[c]])!r} in row {r + 4} (keypoint {keypoints[c]!r}) "
                    "is not one of True/False/1/0/empty",
                    LabelCSVError,
                )
            visible = np.isin(text, list(_TRUE)).reshape(n, k)
        else:
            values = gather(coord) if n else np.zeros((0, k))
            if coord == "likelihood":
                likelihood = values
            else:
                extra[coord] = values
    return LabelTable(index, keypoints, xy, likelihood, visible, extra, scorer, order)


def _fmt(v: float) -> str:
    return "" if v != v else repr(v)


def write_lp_csv(path: str | Path, table: LabelTable) -> Path:
    """Write ``table`` as a DeepLabCut 3-row-header CSV, atomically (tmp file + ``os.replace``).

    NaN becomes an empty cell; floats are written with ``repr`` so they read back bit-exact;
    ``visible`` is written as 1/0. The index is written as one column.

    Returns:
        The path written.
    """
    order = table.column_order
    header = [["scorer"], ["bodyparts"], ["coords"]]
    for kp in table.keypoints:
        for coord in order:
            header[0].append(table.scorer)
            header[1].append(kp)
            header[2].append(coord)
    n, k = len(table.index), len(table.keypoints)
    blocks = []
    for coord in order:
        values = table.column(coord)
        if coord == "visible":
            blocks.append(np.where(values, "1", "0"))
        else:
            text = [_fmt(v) for v in values.ravel().tolist()]
            blocks.append(np.array(text, dtype=object).reshape(n, k))
    # (N, K, C) -> (N, K*C) with the coords of a keypoint adjacent
    body = np.stack(blocks, axis=-1).reshape(n, k * len(order)) if n else np.zeros((0, k * len(order)))
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerows(header)
    for name, row in zip(table.index, body):
        writer.writerow([name, *row])
    return atomic_write_text(path, buf.getvalue())
