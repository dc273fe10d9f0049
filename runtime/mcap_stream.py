"""The run as MCAP, written by a thread of its own from copies of the recorder's chunks (``log.mcap``).

Its own thread and a bounded queue, so MCAP can never hold up the crash-safe journal: the recorder's writer
hands over a copy of each chunk it has written and returns the buffer at once; when MCAP falls behind (a
replay faster than real time, a slow disk) whole chunks are left out of the MCAP and counted
(``dropped_rows``), never out of the journal. Messages are formatted a few rows at a time with the GIL given
back in between: formatting is pure Python, and one thread holding the GIL for a whole chunk (≈ 2,500 messages
at 500 Hz) made the loop wait for it — 243 deadline misses in 3 minutes against 5 with the recording alone.
Sample k is at ``start_ns`` + k × period (the run's wall-clock start). An MCAP write that fails (disk full, …)
ends the MCAP only (``error``: the loop counts it as log_error); the journal and the run go on.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path

import numpy as np

from imuedge.core.errors import ConfigError

BACKLOG_CHUNKS = 8  # chunks waiting for MCAP before further ones are left out (8 s of samples)
ROWS_PER_SLICE = 10  # rows formatted between two releases of the GIL (≈ 50 messages, well under 1 ms)
PAUSE_S = 0.0002  # off the GIL this long: sleep(0) drops and re-takes it at once, and a waiting loop thread loses


class McapStream:
    def __init__(self, path: str | Path, period_s: float, columns: dict[str, slice], start_ns: int):
        from imuedge.core.mcap_log import McapLog

        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            self._log = McapLog(path)
        except OSError as exc:
            raise ConfigError(f"log.mcap: cannot write {path} ({exc.strerror or exc})") from None
        self.period_s, self.start_ns, self._columns = period_s, start_ns, columns
        self._queue: queue.Queue = queue.Queue(maxsize=BACKLOG_CHUNKS)
        self.dropped_rows = 0
        self.error: BaseException | None = None
        self._thread = threading.Thread(target=self._run, name="imuedge-mcap", daemon=True)
        self._thread.start()

    # --- the recorder's and the loop's side ---------------------------------------------------
    def add_chunk(self, rows: np.ndarray) -> None:
        """A copy of rows the journal holds now (the caller's buffer is free again when this returns)."""
        self._put(("rows", rows.copy()), len(rows))

    def add_health(self, mode: str, counts: dict[str, int]) -> None:
        self._put(("health", time.time_ns(), mode, dict(counts)), 0)

    def _put(self, item, rows: int) -> None:
        if self.error is not None:
            return
        try:
            self._queue.put_nowait(item)
        except queue.Full:
            self.dropped_rows += rows

    def close(self) -> None:
        """Write what is queued, then the MCAP's summary (complete after this)."""
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        if self.error is None:
            self._guarded(self._log.close)

    # --- the thread -------------------------------------------------------------------------
    def _run(self) -> None:
        while (item := self._queue.get()) is not None:
            if self.error is not None:
                continue  # drain: the MCAP has ended
            if item[0] == "health":
                self._guarded(self._log.health, *item[1:])
            else:
                for start in range(0, len(item[1]), ROWS_PER_SLICE):
                    self._guarded(self._rows, item[1][start:start + ROWS_PER_SLICE])
                    time.sleep(PAUSE_S)

    def _rows(self, chunk: np.ndarray) -> None:
        column = {k: chunk[:, c] for k, c in self._columns.items()}
        stamps = self.start_ns + np.round(column["sample_index"][:, 0] * self.period_s * 1e9).astype(np.int64)
        self._log.runtime_samples(stamps, column["sample_index"][:, 0], column["gyr_in_rad_s"], column["acc_in_m_s2"],
                                  column["rate_out_rad_s"], column["quat_out"], column["position_out_m"], column["sent"][:, 0] > 0,
                                  column["fallback"][:, 0] > 0, column["filled_or_catch_up"][:, 0] > 0,
                                  np.nan_to_num(column["latency_s"][:, 0], nan=-1e-3))

    def _guarded(self, write, *args) -> None:
        if self.error is not None:
            return
        try:
            write(*args)
        except (OSError, ValueError) as exc:
            self.error = exc
