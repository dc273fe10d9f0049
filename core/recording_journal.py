"""The runtime recording's crash-safe form: an append-only journal, ``*.imurec.journal``.

While ``imuedge run`` runs, its recording goes to disk a chunk (≤ 1 s of samples) at a time as fixed-width
rows, so memory does not grow with the run and a crash or power cut loses at most the last chunk; at a clean
exit the journal becomes the usual ``.imurec.npz`` and is removed. What a killed run leaves behind is read
back here (``read_journal``; ``imuedge recover`` writes it as ``.imurec.npz``): a row cut short by the crash
is dropped.

Layout: one JSON line (format, version, name, rate, period, meta, the column names and widths), then rows
of little-endian float64, every column of ``columns`` in order. numpy only (the vehicle install).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.errors import DataError

JOURNAL_FORMAT = "imuedge-recording-journal"
JOURNAL_VERSION = 1
JOURNAL_SUFFIX = ".imurec.journal"
ROW_DTYPE = np.dtype("<f8")


def journal_header(name: str, rate_hz: float, period_s: float, columns: dict[str, int], meta: dict[str, Any]) -> bytes:
    header = {"format": JOURNAL_FORMAT, "version": JOURNAL_VERSION, "name": name, "rate_hz": rate_hz,
              "period_s": period_s, "columns": columns, "meta": meta}
    return (json.dumps(header) + "\n").encode("utf-8")


def journal_path_for(recording_path: str | Path) -> Path:
    """``runtime.imurec.npz`` → ``runtime.imurec.journal`` (beside it)."""
    path = Path(recording_path)
    stem = path.name[: -len(".imurec.npz")] if path.name.endswith(".imurec.npz") else path.name
    return path.with_name(stem + JOURNAL_SUFFIX)


def read_journal(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray]]:
    """(header, {column: array (rows,) or (rows, width)}) of every complete row; DataError on a bad header."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            line = f.readline(1 << 20)
            header = json.loads(line.decode("utf-8"))
            offset = f.tell()
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not an imuedge recording journal: {exc}") from None
    if not isinstance(header, dict) or header.get("format") != JOURNAL_FORMAT or header.get("version") != JOURNAL_VERSION:
        raise DataError(f"{path}: header is not {JOURNAL_FORMAT} version {JOURNAL_VERSION}")
    columns = header.get("columns")
    if not isinstance(columns, dict) or not all(isinstance(w, int) and w > 0 for w in columns.values()):
        raise DataError(f"{path}: header 'columns' must map names to positive widths")
    width = sum(columns.values())
    values = np.memmap(path, dtype=ROW_DTYPE, mode="r", offset=offset) if path.stat().st_size > offset \
        else np.zeros(0, ROW_DTYPE)
    rows = np.asarray(values[: len(values) - len(values) % width]).reshape(-1, width)  # a cut-short last row is dropped
    out, start = {}, 0
    for name, w in columns.items():
        out[name] = rows[:, start] if w == 1 else rows[:, start:start + w]
        start += w
    return header, out
