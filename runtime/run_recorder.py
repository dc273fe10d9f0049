"""The runtime's own recording of what it read and what it sent, streamed to disk as it runs.

Rows are model samples (held-filled ones included); ``sent`` says which went out on the wire. Rows go
into one of a few preallocated chunk buffers (≤ 1 s of samples each, a few stores per sample); a full
chunk is handed to a writer thread that appends it to the journal (``core.recording_journal``) and
fsyncs, so the loop never waits on the disk and a crash or power cut loses at most the chunk in hand.
Memory is those buffers, whatever the run's length. ``finish`` turns the journal into the project's
``.imurec.npz`` and removes it; a killed run's journal is read back by ``imuedge recover``.

The journal file is created when the recorder is made (at start-up), so a path that cannot be written
is an error before the first frame, not at the end of the run.

With ``log.mcap`` each chunk the journal holds is also handed (copied) to ``runtime/mcap_stream.py``, which
has it written as MCAP by a process of its own (IMU in, corrected rate, pose, per-sample status, and the health
the loop hands over with ``note_health``); the MCAP is complete after ``finish``.
"""

from __future__ import annotations

import math
import os
import queue
import threading
import time
from pathlib import Path

import numpy as np

from imuedge.core.errors import ConfigError, DataError
from imuedge.core.recording import FIELD_UNITS, SENSOR_LIMITS, Recording
from imuedge.core.recording_file import ArrayBlocks, write_recording_arrays
from imuedge.core.recording_journal import (
    ROW_DTYPE,
    JournalChunks,
    JournalReadout,
    chunk_bytes,
    journal_header,
    journal_path_for,
    read_journal,
    read_journal_checked,
)
from imuedge.runtime.mcap_stream import McapStream
from imuedge.runtime.sample_output import VALUES as SAMPLE_VALUES
from imuedge.runtime.sample_output import SampleOutput

_FIELDS = {"sample_index": 1, "gyr_in_rad_s": 3, "acc_in_m_s2": 3, "rate_out_rad_s": 3, "quat_out": 4, "position_out_m": 3,
           "latency_s": 1, "sent": 1, "filled_or_catch_up": 1, "fallback": 1, "mag_in_uT": 3}
# columns a journal of an earlier imuedge may lack: read as absent (no magnetometer), never refused
OPTIONAL_COLUMNS = ("mag_in_uT",)
_UNITS = {"sample_index": "sample periods since the first sample (lost samples included)", "rate_out_rad_s": "rad/s",
          "quat_out": "wxyz body->world", "position_out_m": "m", "latency_s": "s", "sent": "bool", "filled_or_catch_up": "bool",
          "fallback": "bool", "gyr_in_rad_s": "rad/s", "acc_in_m_s2": "m/s^2", "mag_in_uT": "uT"}
_COLUMN = {}
_start = 0
for _name, _width in _FIELDS.items():
    _COLUMN[_name] = slice(_start, _start + _width)
    _start += _width
ROW_WIDTH = _start
# SampleOutput.values are the columns after sample_index up to latency_s, in its order; the rest are set one by one
assert list(_FIELDS)[1:6] == ["gyr_in_rad_s", "acc_in_m_s2", "rate_out_rad_s", "quat_out", "position_out_m"]
assert list(SAMPLE_VALUES.values()) == [_FIELDS[k] for k in list(_FIELDS)[1:6]]
_VALUES = slice(_COLUMN["gyr_in_rad_s"].start, _COLUMN["position_out_m"].stop)
_SAMPLE_INDEX, _LATENCY, _SENT, _CATCH_UP, _FALLBACK = (_COLUMN[k].start for k in ("sample_index", "latency_s", "sent",
                                                                                     "filled_or_catch_up", "fallback"))
_POSITION = _COLUMN["position_out_m"]
_MAG = _COLUMN["mag_in_uT"]
CHUNK_BUFFERS = 4  # one being filled, the rest queued for (or being written by) the writer thread
# when the disk falls behind by every buffer (an fsync stalled), more are allocated up to this many — about a
# minute of rows (≤ 6 MB at 500 Hz) — before a chunk is left out and counted: a stall costs memory, not rows
MAX_CHUNK_BUFFERS = 64


class RunRecorder:
    def __init__(self, path: str | Path, period_s: float, name: str = "runtime", meta: dict | None = None,
                 mcap_path: str | Path | None = None):
        self.path, self.period_s, self.name = Path(path), period_s, name
        self.rate_hz = 1.0 / period_s
        self.journal_path = journal_path_for(self.path)
        start_ns = time.time_ns()
        # before the journal: a bad path leaves no file
        self.mcap = McapStream(mcap_path, period_s, _COLUMN, start_ns) if mcap_path else None
        try:
            self.journal_path.parent.mkdir(parents=True, exist_ok=True)
            self._file = open(self.journal_path, "wb")  # noqa: SIM115 — open for the whole run, closed in finish
            self._file.write(journal_header(name, self.rate_hz, period_s, dict(_FIELDS), meta or {}))
            self._file.flush()
        except OSError as exc:
            raise ConfigError(f"log.recording: cannot write {self.journal_path} ({exc.strerror or exc})") from None
        self.chunk_rows = max(64, int(round(1.0 / period_s)))
        self._buffers = [np.full((self.chunk_rows, ROW_WIDTH), np.nan) for _ in range(CHUNK_BUFFERS)]
        self._free: queue.SimpleQueue[int] = queue.SimpleQueue()
        for i in range(1, CHUNK_BUFFERS):
            self._free.put(i)
        self._full: queue.SimpleQueue[tuple | None] = queue.SimpleQueue()
        self._current, self._row = 0, 0
        self.n = 0  # rows recorded so far
        self.finished = False  # the recording was written at the end and its journal removed
        self.rows_in_journal = 0  # rows the writer has written and fsynced (what `imuedge recover` gets back)
        self.dropped_rows = 0  # rows lost because the disk could not keep up (every buffer waiting to be written)
        self.error: BaseException | None = None
        self._writer = threading.Thread(target=self._write_chunks, name="imuedge-recorder", daemon=True)
        self._writer.start()

    # --- the loop's side ------------------------------------------------------------------
    def add(self, output: SampleOutput, latency_s: float | None) -> None:
        """Store one sample's output; ``latency_s`` is None for an output that was not sent."""
        if self.error is not None:
            raise self.error  # the writer failed: the loop drops this recorder (counted as log_error)
        if self._row == self.chunk_rows:
            self._hand_over()
        row = self._buffers[self._current][self._row]
        row[_VALUES] = output.values  # inputs, rate, attitude and position in one copy (SampleOutput's layout)
        if not output.position_known:
            row[_POSITION] = np.nan
        # scalars one by one: cheaper than one fancy-indexed assignment of a tuple
        row[_SAMPLE_INDEX] = output.sample_index
        row[_LATENCY] = np.nan if latency_s is None else latency_s
        row[_SENT] = latency_s is not None
        row[_CATCH_UP] = output.catching_up
        row[_FALLBACK] = output.fallback
        row[_MAG] = output.mag_in_uT
        self._row += 1
        self.n += 1

    def _hand_over(self) -> None:
        try:
            spare = self._free.get_nowait()
        except queue.Empty:
            if len(self._buffers) >= MAX_CHUNK_BUFFERS:  # the disk is behind by every buffer: rows lost, counted
                self.dropped_rows += self._row
                self._row = 0
                return
            self._buffers.append(np.full((self.chunk_rows, ROW_WIDTH), np.nan))  # only while the disk is behind
            spare = len(self._buffers) - 1
        self._full.put((self._current, self._row))
        self._current, self._row = spare, 0

    def note_health(self, mode: str, counts: dict[str, int]) -> None:
        """Health for the MCAP (the loop calls this at its health rate; a copy of the counts is queued)."""
        if self.mcap is not None and self.mcap.error is None:
            self.mcap.add_health(mode, counts)

    def keep_mcap_off_loop_cores(self) -> None:
        if self.mcap is not None:
            self.mcap.keep_off_loop_cores()

    @property
    def mcap_error(self) -> BaseException | None:
        """Why the MCAP stopped (disk full, …), or None; the journal goes on either way."""
        return self.mcap.error if self.mcap is not None else None

    def mcap_summary(self) -> dict:
        """Rows the MCAP left out when it fell behind (the journal has them) and its writer's CPU."""
        if self.mcap is None:
            return {}
        out = {"mcap_dropped_rows": self.mcap.dropped_rows}
        if self.mcap.cpu_s is not None:
            out["mcap_writer_cpu_s"] = self.mcap.cpu_s
        return out

    # --- the writer thread ----------------------------------------------------------------
    def _write_chunks(self) -> None:
        while True:
            item = self._full.get()
            if item is None:
                return
            index, rows = item
            chunk = self._buffers[index][:rows]
            try:
                if self.error is None:  # after a failure the journal ends at its last whole chunk
                    self._file.write(chunk_bytes(chunk))
                    self._file.flush()
                    os.fsync(self._file.fileno())
                    self.rows_in_journal += rows
            except (OSError, ValueError) as exc:
                self.error = exc
            if self.mcap is not None:
                self.mcap.add_chunk(chunk)
            self._free.put(index)

    # --- the end --------------------------------------------------------------------------
    def close_journal(self) -> None:
        """Write what is in hand and stop the writer (the journal stays complete on disk)."""
        if self._writer.is_alive():
            if self._row:
                self._full.put((self._current, self._row))
                self._row = 0
            self._full.put(None)
            self._writer.join()
        if not self._file.closed:
            self._file.close()
        if self.mcap is not None:
            self.mcap.close()
        if self.error is not None:
            raise self.error

    def finish(self, meta: dict) -> Path | None:
        """The whole run as ``.imurec.npz`` (read back from the journal), then the journal removed; None (and
        no file) when the run stopped before its first output."""
        try:
            self.close_journal()
            path = None
            if self.n:  # one column at a time: the run's memory stays flat, however long it ran
                path = write_recording_from_journal(self.journal_path, self.path, meta)[0]
            self.journal_path.unlink()
        except BaseException as exc:
            self.error = self.error or exc  # the journal stays: `imuedge recover` rebuilds from it
            raise
        self.finished = True
        return path

    def arrays(self) -> dict[str, np.ndarray]:
        """Everything recorded so far (written chunks and the chunk in hand): for tests and tools."""
        _, written = read_journal(self.journal_path)
        in_hand = self._buffers[self._current][: self._row]
        return {k: np.concatenate([v.reshape(len(v), 1), in_hand[:, _COLUMN[k]]]).squeeze(-1) if _FIELDS[k] == 1
                else np.concatenate([v, in_hand[:, _COLUMN[k]]]) for k, v in written.items()}


def recording_from_journal(journal_path: str | Path, meta: dict | None = None) -> Recording:
    """The recording a journal holds (a killed run's too: its whole chunks), as the runtime writes it at exit."""
    return recover_from_journal(journal_path, meta)[0]


def recover_from_journal(journal_path: str | Path, meta: dict | None = None) -> tuple[Recording, JournalReadout, dict[str, int]]:
    """(the recording, how much of the journal was whole, rows left out by reason); ``kept_rows`` says which rows are
    left out and why. DataError on a header that is not a run's."""
    header, a, readout = read_journal_checked(journal_path)
    period_s = check_journal_header(journal_path, header)
    keep, left_out, _ = kept_rows(a["sample_index"], a["gyr_in_rad_s"], a["acc_in_m_s2"], period_s)
    left_out = {k: v for k, v in left_out.items() if v}
    if not keep.all():
        a = {k: v[keep] for k, v in a.items()}
    return _recording(header, a, meta), readout, left_out


def kept_rows(sample_index: np.ndarray, gyr: np.ndarray, acc: np.ndarray, period_s: float,
              last: float = -1.0) -> tuple[np.ndarray, dict[str, int], float]:
    """(which rows the recording keeps, rows left out by reason, the last index kept). A row is left out when its
    input is no IMU's (non-finite or beyond ``SENSOR_LIMITS``: the runtime never writes such rows, so they are damage
    the checksum cannot see in a version-1 journal) or its ``sample_index`` is out of order (not a whole number, not
    after the last row kept, or further ahead of it than ``MAX_GAP_S``). ``last``: the index kept before these rows
    (a journal is read a chunk at a time)."""
    plausible = np.ones(len(sample_index), bool)
    for name, values in (("gyr_rad_s", gyr), ("acc_m_s2", acc)):
        plausible &= np.all(np.isfinite(values), axis=1) & np.all(np.abs(values) <= SENSOR_LIMITS[name], axis=1)
    left_out = {"implausible_input": int((~plausible).sum())}
    in_order, last = _in_order(sample_index, int(MAX_GAP_S / period_s), last)
    keep = in_order & plausible
    left_out["out_of_order"] = int((plausible & ~keep).sum())
    return keep, left_out, last


def _kept_rows_by_chunk(chunks: JournalChunks, period_s: float) -> tuple[np.ndarray, dict[str, int]]:
    """``kept_rows`` over a journal a chunk at a time: memory is the mask, not the columns."""
    keep = np.zeros(chunks.n_rows, bool)
    left_out, last = {"implausible_input": 0, "out_of_order": 0}, -1.0
    for row, rows in chunks.each_region():
        kept, left, last = kept_rows(chunks.columns_of(rows, "sample_index"), chunks.columns_of(rows, "gyr_in_rad_s"),
                                     chunks.columns_of(rows, "acc_in_m_s2"), period_s, last)
        keep[row:row + len(rows)] = kept
        left_out = {k: left_out[k] + left[k] for k in left_out}
    return keep, {k: v for k, v in left_out.items() if v}


def write_recording_from_journal(journal_path: str | Path, out_path: str | Path, meta: dict | None = None
                                 ) -> tuple[Path, int, JournalReadout, dict[str, int]]:
    """The journal as ``.imurec.npz``, each column streamed into the file a journal region at a time (memory: one
    region's rows, not the run), the same bytes as ``write_recording(recover_from_journal(…))``. Returns (path, rows
    kept, readout, rows left out by reason)."""
    chunks = JournalChunks(journal_path)
    period_s = check_journal_header(journal_path, chunks.header)
    keep, left_out = _kept_rows_by_chunk(chunks, period_s)
    n = int(keep.sum())

    def column(name: str, transform=None):
        """The column as blocks: a journal region at a time, its kept rows, transformed."""
        width = _FIELDS[name]

        def blocks():
            for row, rows in chunks.each_region():
                values = chunks.columns_of(rows, name)
                values = values[keep[row:row + len(rows)]]
                yield transform(values) if transform else values

        def make() -> ArrayBlocks:
            empty = np.empty((0,) if width == 1 else (0, width), ROW_DTYPE)
            dtype = (transform(empty) if transform else empty).dtype
            return ArrayBlocks(dtype, (n,) if width == 1 else (n, width), blocks())
        return make

    standard = [("t_s", (n,), column("sample_index", lambda v: v * period_s)),
                ("gyr_rad_s", (n, 3), column("gyr_in_rad_s")), ("acc_m_s2", (n, 3), column("acc_in_m_s2"))]
    if "mag_in_uT" in chunks.header["columns"] and _any_magnetometer_reading(chunks, keep):
        standard.append(("mag_uT", (n, 3), column("mag_in_uT")))
    standard += [("ref_valid", (n,), lambda: np.zeros(n, bool)), ("eval_mask", (n,), lambda: np.zeros(n, bool))]
    arrays = [(key, shape, *FIELD_UNITS[key], make) for key, shape, make in standard]
    extras = [k for k in chunks.header["columns"] if k not in ("gyr_in_rad_s", "acc_in_m_s2", "mag_in_uT")]
    for name in extras:
        arrays.append((f"extra__{name}", (n,) if _FIELDS[name] == 1 else (n, _FIELDS[name]), _UNITS[name], "extra array",
                       column(name, _EXTRA_TRANSFORMS.get(name))))
    header_meta = {**chunks.header.get("meta", {}), **(meta or {}), "extra_units": {k: _UNITS[k] for k in extras}}
    path = write_recording_arrays(out_path, str(chunks.header["name"]), "imuedge-runtime", float(chunks.header["rate_hz"]),
                                  header_meta, arrays)
    return path, n, chunks.readout, left_out


# as the recording holds them: flags as booleans, −1 latency where not sent, 0 m where the position is not known yet
_EXTRA_TRANSFORMS = {"sent": lambda v: v.astype(bool), "filled_or_catch_up": lambda v: v.astype(bool),
                     "fallback": lambda v: v.astype(bool), "latency_s": lambda v: np.nan_to_num(v, nan=-1.0),
                     "position_out_m": lambda v: np.nan_to_num(v, nan=0.0)}


def _any_magnetometer_reading(chunks: JournalChunks, keep: np.ndarray) -> bool:
    """Whether a kept row has a whole magnetometer reading (else the recording has no mag_uT), a region at a time."""
    for row, rows in chunks.each_region():
        mag = chunks.columns_of(rows, "mag_in_uT")[keep[row:row + len(rows)]]
        if np.isfinite(mag).all(axis=1).any():
            return True
    return False


def _magnetometer_or_none(mag: np.ndarray | None) -> np.ndarray | None:
    """The run's magnetometer column as the recording's mag_uT; None where the source sent no reading at all."""
    if mag is None or not np.isfinite(mag).all(axis=1).any():
        return None
    return np.array(mag)


# No outage a run survives is longer than this: a sample_index further ahead of the row before is damage
MAX_GAP_S = 7 * 24 * 3600.0


def rows_in_order(sample_index: np.ndarray, max_gap_periods: int, last: float = -1.0) -> np.ndarray:
    """Which rows continue the run: a whole, non-negative index after the last row kept and at most
    ``max_gap_periods`` ahead of it (the first row kept may start anywhere below ``max_gap_periods``)."""
    return _in_order(sample_index, max_gap_periods, last)[0]


def _in_order(sample_index: np.ndarray, max_gap_periods: int, last: float) -> tuple[np.ndarray, float]:
    """``rows_in_order`` from ``last`` (the index of the row kept before these), and the last index kept."""
    keep = np.zeros(len(sample_index), bool)
    for i, index in enumerate(sample_index.tolist()):
        if math.isfinite(index) and index == int(index) and last < index <= last + max_gap_periods + 1:
            keep[i], last = True, index
    return keep, last


def check_journal_header(path, header: dict) -> float:
    """The period a run's journal header gives, checked with its name, rate and columns (DataError naming what is wrong)."""
    period_s, rate_hz = header.get("period_s"), header.get("rate_hz")
    for key, value in (("period_s", period_s), ("rate_hz", rate_hz)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise DataError(f"{path}: header {key} is {value!r}, expected a finite number > 0")
    if abs(rate_hz * period_s - 1.0) > 1e-6:
        raise DataError(f"{path}: header rate_hz {rate_hz!r} and period_s {period_s!r} disagree")
    if not isinstance(header.get("name"), str):
        raise DataError(f"{path}: header name is {header.get('name')!r}, expected a string")
    if not isinstance(header.get("meta", {}), dict):
        raise DataError(f"{path}: header meta is {header.get('meta')!r}, expected a mapping")
    columns = header["columns"]
    for name, width in _FIELDS.items():
        if name in OPTIONAL_COLUMNS and name not in columns:
            continue
        if columns.get(name) != width:
            raise DataError(f"{path}: header column {name!r} is {columns.get(name)!r} wide, expected {width}: "
                            "not a journal imuedge run writes")
    return float(period_s)


def _recording(header: dict, a: dict, meta: dict | None) -> Recording:
    extras = {k: v for k, v in a.items() if k not in ("gyr_in_rad_s", "acc_in_m_s2", "mag_in_uT")}
    for k in ("sent", "filled_or_catch_up", "fallback"):
        extras[k] = extras[k].astype(bool)
    extras["latency_s"] = np.nan_to_num(extras["latency_s"], nan=-1.0)  # −1: not sent
    extras["position_out_m"] = np.nan_to_num(extras["position_out_m"], nan=0.0)
    period_s = float(header["period_s"])
    # the one clock: sample periods since the first sample, lost ones included (the MCAP stamps the same)
    return Recording(name=str(header["name"]), source="imuedge-runtime", rate_hz=float(header["rate_hz"]),
                     t_s=np.asarray(a["sample_index"], float) * period_s,
                     gyr_rad_s=np.array(a["gyr_in_rad_s"]), acc_m_s2=np.array(a["acc_in_m_s2"]),
                     mag_uT=_magnetometer_or_none(a.get("mag_in_uT")),
                     extras={k: np.array(v) for k, v in extras.items()},
                     meta={**header.get("meta", {}), **(meta or {}), "extra_units": {k: _UNITS[k] for k in extras}})
