"""The runtime recording's crash-safe form: an append-only journal, ``*.imurec.journal``.

While ``imuedge run`` runs, its recording goes to disk a chunk (≤ 1 s of samples) at a time as fixed-width
rows, so memory does not grow with the run and a crash or power cut loses at most the last chunk; at a clean
exit the journal becomes the usual ``.imurec.npz`` and is removed. What a killed run leaves behind is read
back here (``read_journal``; ``imuedge recover`` writes it as ``.imurec.npz``).

Layout (version 2): one JSON line (format, version, name, rate, period, meta, the column names and widths), then
chunks, each a 12-byte head — ``b"ROWS"``, the row count and the CRC-32 of the rows (little-endian uint32) — and
its rows of little-endian float64, every column of ``columns`` in order. Reading stops at the first chunk that is
cut short (the crash's torn tail), fails its checksum (a damaged disk, an edited file) or is not a chunk, and says
which and how many bytes it left: rows are whole chunks the runtime wrote, never bytes that merely parse. Version 1
journals (rows without chunk heads) are still read, a cut-short last row dropped. numpy only (the vehicle install).
"""

from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from imuedge.core.errors import DataError

JOURNAL_FORMAT = "imuedge-recording-journal"
JOURNAL_VERSION = 2
READS_VERSIONS = (1, 2)
JOURNAL_SUFFIX = ".imurec.journal"
ROW_DTYPE = np.dtype("<f8")
CHUNK_MAGIC = b"ROWS"
_CHUNK_HEAD = struct.Struct("<4sII")  # magic, rows, CRC-32 of the rows' bytes


def chunk_bytes(rows: np.ndarray) -> bytes:
    """One chunk of the journal: its head and its rows (the recorder's writer thread appends these)."""
    data = np.ascontiguousarray(rows, dtype=ROW_DTYPE).tobytes()
    return _CHUNK_HEAD.pack(CHUNK_MAGIC, len(rows), zlib.crc32(data)) + data


@dataclass(frozen=True)
class JournalReadout:
    """How much of the journal was whole: ``stopped`` says why reading ended early (None: it ran to the end)."""

    rows: int
    chunks: int
    stopped: str | None = None
    bytes_left: int = 0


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
    """(header, {column: array (rows,) or (rows, width)}) of every whole chunk; DataError on a bad header."""
    header, columns, _ = read_journal_checked(path)
    return header, columns


def read_journal_checked(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray], JournalReadout]:
    """``read_journal`` and the readout: how many rows and chunks were whole, and why reading stopped if it did."""
    path = Path(path)
    try:
        with open(path, "rb") as f:
            line = f.readline(1 << 20)
            header = json.loads(line.decode("utf-8"))
            offset = f.tell()
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise DataError(f"{path}: not an imuedge recording journal: {exc}") from None
    if not isinstance(header, dict) or header.get("format") != JOURNAL_FORMAT or header.get("version") not in READS_VERSIONS:
        raise DataError(f"{path}: header is not {JOURNAL_FORMAT} version {' or '.join(map(str, READS_VERSIONS))}")
    columns = header.get("columns")
    if not isinstance(columns, dict) or not all(isinstance(w, int) and w > 0 for w in columns.values()):
        raise DataError(f"{path}: header 'columns' must map names to positive widths")
    width = sum(columns.values())
    data = np.memmap(path, dtype=np.uint8, mode="r", offset=offset) if path.stat().st_size > offset \
        else np.zeros(0, np.uint8)
    rows, readout = (_rows_v1(data, width) if header["version"] == 1 else _rows_in_chunks(data, width))
    out, start = {}, 0
    for name, w in columns.items():
        out[name] = rows[:, start] if w == 1 else rows[:, start:start + w]
        start += w
    return header, out, readout


def _rows_v1(data: np.ndarray, width: int) -> tuple[np.ndarray, JournalReadout]:
    row_bytes = width * ROW_DTYPE.itemsize
    n = len(data) // row_bytes
    rows = np.frombuffer(data[: n * row_bytes].tobytes(), dtype=ROW_DTYPE).reshape(-1, width)
    left = len(data) - n * row_bytes
    return rows, JournalReadout(n, 0, "a row cut short at the end" if left else None, left)


def _rows_in_chunks(data: np.ndarray, width: int) -> tuple[np.ndarray, JournalReadout]:
    """Whole chunks from the start, up to the first one that is cut short, fails its checksum or is not a chunk."""
    row_bytes = width * ROW_DTYPE.itemsize
    parts, at, chunks, stopped = [], 0, 0, None
    while at < len(data):
        if len(data) - at < _CHUNK_HEAD.size:
            stopped = "a chunk head cut short at the end"
            break
        magic, count, crc = _CHUNK_HEAD.unpack(bytes(data[at:at + _CHUNK_HEAD.size]))
        end = at + _CHUNK_HEAD.size + count * row_bytes
        if magic != CHUNK_MAGIC:
            stopped = f"bytes that are not a chunk after chunk {chunks}"
            break
        if end > len(data):
            stopped = f"chunk {chunks + 1} cut short ({count} rows announced)"
            break
        payload = bytes(data[at + _CHUNK_HEAD.size:end])
        if zlib.crc32(payload) != crc:
            stopped = f"chunk {chunks + 1} fails its checksum (damaged or edited)"
            break
        parts.append(np.frombuffer(payload, dtype=ROW_DTYPE).reshape(count, width))
        at, chunks = end, chunks + 1
    rows = np.concatenate(parts) if parts else np.zeros((0, width), ROW_DTYPE)
    return rows, JournalReadout(len(rows), chunks, stopped, len(data) - at)
