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

import codecs
import csv
import io
import re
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


# A numeric cell: ASCII decimal digits, optional sign, point and exponent, or NaN spelled out; nothing else
# (Python's float() also takes "1_000", non-ASCII digits and "inf", numpy's str arrays drop a trailing NUL).
_NUMBER = re.compile(r"[+-]?(?:[0-9]+\.?[0-9]*|\.[0-9]+)(?:[eE][+-]?[0-9]+)?|[+-]?[nN][aA][nN]")
_NOT_NUMBER_CHAR = re.compile(r"[^0-9eE+\-.nNaA,]")  # a character no numeric cell holds ("," joins them)
_BLANK = " \t"  # what a cell may carry around its number


def _to_float(path: Path, texts: list[list[str]], lines: list[int], names: list[tuple[str, str]]) -> np.ndarray:
    """Numbers of an ``(N, C)`` block of text cells (column c is ``names[c]`` = (keypoint, coord)); empty ->
    NaN. A cell that is not a plain finite decimal number is refused, naming file, row and column."""
    n, c = len(texts), len(names)
    flat = [cell.strip(_BLANK) for row in texts for cell in row]
    if not _NOT_NUMBER_CHAR.search(",".join(flat)):  # the fast path: one check, one numpy cast
        try:
            # float() per cell, not a numpy str cast (5x slower): the check above leaves no "_", "inf" or
            # non-ASCII digit for float() to accept, and anything else it refuses goes to the slow path
            values = np.array([float(cell) if cell else np.nan for cell in flat], dtype=np.float64).reshape(n, c)
        except ValueError:
            values = None
        if values is not None and not np.isinf(values).any():
            return values
    out = np.empty(n * c)
    for i, cell in enumerate(flat):  # the slow path: find the first bad cell and say what is wrong with it
        if not cell:
            out[i] = np.nan
            continue
        r, j = divmod(i, c)
        where = f"in row {lines[r]} (keypoint {names[j][0]!r}, column {names[j][1]!r})"
        if _NUMBER.fullmatch(cell):
            out[i] = float(cell)
            if not np.isinf(out[i]):
                continue
        elif cell.lower().lstrip("+-") not in ("inf", "infinity"):
            raise file_error(
                path,
                f"non-numeric value {_show(texts[r][j])} {where}; expected a plain decimal number or an empty cell",
                LabelCSVError,
            )
        raise file_error(path, f"value {_show(texts[r][j])} {where} is not a finite number", LabelCSVError)
    return out.reshape(n, c)


def _show(text: str, limit: int = 40) -> str:
    """A cell for a message: its repr, shortened."""
    return repr(text) if len(text) <= limit else repr(text[:limit]) + f"... ({len(text)} characters)"


_BOMS = (
    (codecs.BOM_UTF32_LE, "utf-32"),
    (codecs.BOM_UTF32_BE, "utf-32"),
    (codecs.BOM_UTF16_LE, "utf-16"),
    (codecs.BOM_UTF16_BE, "utf-16"),
    (codecs.BOM_UTF8, "utf-8-sig"),
)


def _read_text(path: Path) -> str:
    """The file as text: UTF-8, or UTF-8 / UTF-16 / UTF-32 with a byte-order mark; anything else is refused."""
    if path.is_dir():
        raise file_error(path, "is a folder, not a label CSV", LabelCSVError)
    if not path.is_file():
        raise file_error(path, "label CSV not found", DatasetFileNotFoundError)
    try:
        raw = path.read_bytes()
    except OSError as err:
        raise file_error(path, f"cannot be read ({err.strerror or err})", LabelCSVError) from None
    encoding = next((codec for bom, codec in _BOMS if raw.startswith(bom)), "utf-8")
    try:
        text = raw.decode(encoding)
    except UnicodeDecodeError as err:
        raise file_error(
            path,
            f"not {encoding.upper().replace('-SIG', '')} text (byte 0x{raw[err.start]:02x} at offset {err.start}); "
            "save it as UTF-8 (or UTF-16 with a byte-order mark)",
            LabelCSVError,
        ) from None
    if text and text.count("\x00") * 4 >= len(text):  # every other byte NUL: UTF-16 that lost its mark
        raise file_error(
            path,
            "is mostly NUL characters: UTF-16 or UTF-32 without a byte-order mark? save it as UTF-8",
            LabelCSVError,
        )
    return text


def _read_rows(path: Path) -> tuple[list[list[str]], list[int]]:
    """The non-empty CSV records and the file line each ends on (what error messages call its row)."""
    text = _read_text(path)
    reader = csv.reader(io.StringIO(text, newline=""))
    rows, lines = [], []
    try:
        for row in reader:
            if any(c.strip() for c in row):
                rows.append(row)
                lines.append(reader.line_num)
    except csv.Error as err:
        where = f"row {reader.line_num}"
        limit = csv.field_size_limit()
        if "field larger than field limit" in str(err):
            line = text.splitlines()[reader.line_num - 1] if reader.line_num else ""
            long = [j for j, cell in enumerate(line.split(",")) if len(cell) > limit]
            where += f", column {long[0] + 1}" if long else ""  # unquoted cells: the naive split finds it
            raise file_error(path, f"{where}: a cell of more than {limit} characters", LabelCSVError) from None
        raise file_error(path, f"{where} is not valid CSV ({err})", LabelCSVError) from None
    return rows, lines


def read_lp_csv(path: str | Path) -> LabelTable:
    """Read a Lightning Pose / DeepLabCut CSV.

    Args:
        path: the CSV file: UTF-8, or UTF-8 / UTF-16 / UTF-32 with a byte-order mark.

    Returns:
        The :class:`LabelTable` with every column of the file.

    Raises:
        DatasetFileNotFoundError: the file does not exist.
        LabelCSVError: a folder or unreadable file, another encoding, invalid CSV (a cell over the csv
            module's field limit), wrong header rows, ragged rows, a keypoint with x but no y, keypoints
            with different column sets, a numeric cell that is not a plain finite decimal number (``inf``,
            ``1e400``, ``1_000``, non-ASCII digits, control characters), a likelihood outside [0, 1] or a
            visible cell other than True/False/1/0/empty. The message names the file, and the row (the
            file's line number) and column where there is one.
    """
    path = Path(path)
    rows, lines = _read_rows(path)
    n_idx, width, scorer, columns, order = _parse_header(path, rows)
    body, body_lines = rows[3:], lines[3:]
    for row, line in zip(body, body_lines):
        if len(row) != width:
            raise file_error(path, f"row {line} has {len(row)} cells but the header has {width}", LabelCSVError)
    index = ["/".join(p.strip() for p in row[:n_idx] if p.strip()) for row in body]
    keypoints = list(columns)
    n, k = len(body), len(keypoints)

    def cells(coord: str) -> list[list[str]]:
        cols = [dict(columns[bp])[coord] for bp in keypoints]
        return [[row[j] for j in cols] for row in body]

    def gather(coord: str) -> np.ndarray:
        return _to_float(path, cells(coord), body_lines, [(bp, coord) for bp in keypoints]) if n else np.zeros((0, k))

    xy = np.stack([gather("x"), gather("y")], axis=-1)
    likelihood = visible = None
    extra: dict[str, np.ndarray] = {}
    for coord in order or ():
        if coord in ("x", "y"):
            continue
        if coord == "visible":
            visible = np.zeros((n, k), dtype=bool)
            for r, row in enumerate(cells("visible")):
                for c, cell in enumerate(row):
                    text = cell.strip(_BLANK).lower()
                    if text not in _TRUE and text not in _FALSE:
                        raise file_error(
                            path,
                            f"visible value {_show(cell)} in row {body_lines[r]} (keypoint {keypoints[c]!r}) "
                            "is not one of True/False/1/0/empty",
                            LabelCSVError,
                        )
                    visible[r, c] = text in _TRUE
        else:
            values = gather(coord)
            if coord == "likelihood":
                outside = np.argwhere((values < 0) | (values > 1))  # NaN compares False: empty cells pass
                if len(outside):
                    r, c = outside[0]
                    raise file_error(
                        path,
                        f"likelihood {float(values[r, c])!r} in row {body_lines[r]} (keypoint {keypoints[c]!r}) "
                        "is outside [0, 1]",
                        LabelCSVError,
                    )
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
