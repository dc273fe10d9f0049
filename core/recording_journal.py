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


class JournalChunks:
    """Where every whole chunk's rows lie in a journal, found by reading it a chunk at a time: the rows, or one
    column at a time (``column``) — what turns a long run's journal into its recording with flat memory. Plain
    reads, not a memory map: a map would count the whole file in the process's resident memory."""

    def __init__(self, path: str | Path):
        self.path = Path(path)
        self.header, self._offset = _header_of(self.path)
        columns = self.header["columns"]
        self.width = sum(columns.values())
        self._slices, start = {}, 0
        for name, w in columns.items():
            self._slices[name] = (slice(start, start + w), w)
            start += w
        with open(self.path, "rb") as f:
            find = _regions_v1 if self.header["version"] == 1 else _regions_in_chunks
            # [(byte offset of the rows in the file, row count)]
            self.regions, self.readout = find(f, self._offset, self.path.stat().st_size, self.width)
        self.n_rows = sum(count for _, count in self.regions)

    def columns_of(self, rows: np.ndarray, name: str) -> np.ndarray:
        """Column ``name`` of a block of rows from ``each_region``."""
        cut, w = self._slices[name]
        return rows[:, cut.start] if w == 1 else rows[:, cut]

    def each_region(self):
        """(first row, that region's rows), read a chunk (≤ 1 s of rows) at a time."""
        row = 0
        with open(self.path, "rb") as f:
            for at, count in self.regions:
                f.seek(at)
                rows = np.frombuffer(f.read(count * self.width * ROW_DTYPE.itemsize), dtype=ROW_DTYPE)
                yield row, rows.reshape(count, self.width)
                row += count

    def rows(self) -> np.ndarray:
        out = np.empty((self.n_rows, self.width), ROW_DTYPE)
        for row, rows in self.each_region():
            out[row:row + len(rows)] = rows
        return out


def _header_of(path: Path) -> tuple[dict[str, Any], int]:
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
    return header, offset


def read_journal_checked(path: str | Path) -> tuple[dict[str, Any], dict[str, np.ndarray], JournalReadout]:
    """``read_journal`` and the readout: how many rows and chunks were whole, and why reading stopped if it did."""
    chunks = JournalChunks(path)
    rows = chunks.rows()
    out = {name: chunks.columns_of(rows, name) for name in chunks.header["columns"]}
    return chunks.header, out, chunks.readout


def _regions_v1(f, offset: int, size: int, width: int) -> tuple[list[tuple[int, int]], JournalReadout]:
    row_bytes = width * ROW_DTYPE.itemsize
    data_bytes = max(0, size - offset)
    n = data_bytes // row_bytes
    left = data_bytes - n * row_bytes
    return ([(offset, n)] if n else []), JournalReadout(n, 0, "a row cut short at the end" if left else None, left)


def _regions_in_chunks(f, offset: int, size: int, width: int) -> tuple[list[tuple[int, int]], JournalReadout]:
    """Whole chunks from the start, up to the first one that is cut short, fails its checksum or is not a chunk."""
    row_bytes = width * ROW_DTYPE.itemsize
    regions, at, chunks, rows, stopped = [], offset, 0, 0, None
    f.seek(offset)
    while at < size:
        head = f.read(_CHUNK_HEAD.size)
        if len(head) < _CHUNK_HEAD.size:
            stopped = "a chunk head cut short at the end"
            break
        magic, count, crc = _CHUNK_HEAD.unpack(head)
        end = at + _CHUNK_HEAD.size + count * row_bytes
        if magic != CHUNK_MAGIC:
            stopped = f"bytes that are not a chunk after chunk {chunks}"
            break
        if end > size:
            stopped = f"chunk {chunks + 1} cut short ({count} rows announced)"
            break
        if zlib.crc32(f.read(count * row_bytes)) != crc:
            stopped = f"chunk {chunks + 1} fails its checksum (damaged or edited)"
            break
        regions.append((at + _CHUNK_HEAD.size, count))
        at, chunks, rows = end, chunks + 1, rows + count
    return regions, JournalReadout(rows, chunks, stopped, size - at)
