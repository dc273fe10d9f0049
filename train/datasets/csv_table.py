"""Read a numeric CSV with a header row into named columns, with errors that name file and column."""

from __future__ import annotations

import warnings
from pathlib import Path

import numpy as np

from imuedge.core.errors import DataError


def read_header(path: Path) -> list[str]:
    """The header row's column names; DataError for a missing file or one that is not UTF-8 text."""
    if not path.is_file():
        raise DataError(f"{path}: file not found")
    try:
        with open(path, encoding="utf-8-sig") as fh:  # -sig: a byte-order mark (spreadsheet exports) is not text
            return [h.strip() for h in fh.readline().strip().split(",")]
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} at byte offset {exc.start})") from None


def _float_or_nan(text: str) -> float:
    return float(text) if text.strip() else np.nan


def read_csv_columns(path: Path, columns: list[str], header_aliases: dict[str, str] | None = None,
                     empty_as_nan: bool = False) -> dict[str, np.ndarray]:
    """Columns of ``path`` by name (float64). ``header_aliases`` maps a file's header text to our name;
    ``empty_as_nan``: an empty cell is NaN (a CSV merging streams), text is still an error."""
    header = read_header(path)
    if header_aliases:
        header = [header_aliases.get(h, h) for h in header]
    for name in columns:
        if name not in header:
            raise DataError(f"{path}: column {name!r} is missing (header has {header})")
    try:
        with warnings.catch_warnings():  # an empty table is reported below, as an error naming the file
            warnings.simplefilter("ignore", UserWarning)
            table = np.loadtxt(path, delimiter=",", skiprows=1, ndmin=2, dtype=float, encoding="utf-8-sig",
                               converters=_float_or_nan if empty_as_nan else None)
    except UnicodeDecodeError as exc:
        raise DataError(f"{path}: not UTF-8 text (byte 0x{exc.object[exc.start]:02x} in the data rows)") from None
    except ValueError as exc:
        raise DataError(f"{path}: not a numeric CSV table: {exc}") from None
    if table.shape[1] != len(header):
        raise DataError(f"{path}: rows have {table.shape[1]} values but the header names {len(header)} columns")
    if table.shape[0] < 2:
        raise DataError(f"{path}: needs at least 2 data rows, found {table.shape[0]}")
    return {name: table[:, header.index(name)] for name in columns}


def check_increasing(path: Path, column: str, t: np.ndarray) -> None:
    """Raise DataError naming the row where time ``t`` first fails to increase."""
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        raise DataError(f"{path}: column {column!r} is not strictly increasing at data row {int(bad[0]) + 2}")


def check_finite_rows(path: Path, column_group: str, values: np.ndarray) -> None:
    """Raise DataError naming the first data row where ``values`` (rows × columns) has NaN or Inf."""
    bad = ~np.all(np.isfinite(values), axis=1)
    if bad.any():
        raise DataError(f"{path}: column {column_group} has NaN or Inf in {int(bad.sum())} rows, first at data row "
                        f"{int(np.flatnonzero(bad)[0]) + 2}")
