"""The run as MCAP (``log.mcap``), written by a process of its own from the recorder's chunks.

``runtime/mcap_writer_process.py`` formats (mcap's writer is pure Python); this side hands it each chunk the
journal holds, through ``runtime/writer_child.py`` (its pipe, its bounded backlog, its failure rules). When the
child falls behind by ``BACKLOG_CHUNKS`` chunks, further chunks are left out of the MCAP and counted
(``dropped_rows``), never out of the journal. The MCAP file is opened here, before the run (an unwritable path is
an error at start-up) and handed to the child as an open descriptor.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from imuedge.core.errors import ConfigError
from imuedge.runtime.mcap_writer_process import HEADER, HEALTH, ROWS, frame
from imuedge.runtime.writer_child import WriterChild

# chunks waiting for the child before further ones are left out: 32 s of samples (≤ 3 MB at 500 Hz), more than the
# longest rest window, whose catch-up hands every chunk of it over at once
BACKLOG_CHUNKS = 32
CLOSE_TIMEOUT_S = 60.0  # the child writes at most the backlog and the summary after the end frame


class McapStream:
    def __init__(self, path: str | Path, period_s: float, columns: dict[str, slice], start_ns: int):
        try:
            Path(path).parent.mkdir(parents=True, exist_ok=True)
            out_fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644)
        except OSError as exc:
            raise ConfigError(f"log.mcap: cannot write {path} ({exc.strerror or exc})") from None
        width = max(s.stop for s in columns.values())
        header = {"period_s": period_s, "start_ns": start_ns, "row_width": width,
                  "columns": {k: [s.start, s.stop] for k, s in columns.items()}}
        try:
            self._writer = WriterChild("log.mcap", "imuedge.runtime.mcap_writer_process", [str(out_fd)],
                                       frame(HEADER, json.dumps(header).encode()), BACKLOG_CHUNKS, pass_fds=(out_fd,))
        finally:
            os.close(out_fd)  # the child holds it now
        self._child = self._writer._child

    @property
    def dropped_rows(self) -> int:
        return self._writer.dropped

    @property
    def error(self) -> BaseException | None:
        return self._writer.error

    @property
    def cpu_s(self) -> float | None:
        return self._writer.cpu_s

    # --- the recorder's and the loop's side ---------------------------------------------------
    def add_chunk(self, rows: np.ndarray) -> None:
        """Rows the journal holds now, as bytes (the caller's buffer is free again when this returns)."""
        self._writer.put(frame(ROWS, np.ascontiguousarray(rows, "<f8").tobytes()), len(rows))

    def add_health(self, mode: str, counts: dict[str, int]) -> None:
        if self._writer.error is None:
            self._writer.put(frame(HEALTH, json.dumps({"stamp_ns": time.time_ns(), "mode": mode,
                                                       "counts": counts}).encode()), 0)

    def keep_off_loop_cores(self) -> None:
        self._writer.keep_off_loop_cores()

    def close(self) -> None:
        self._writer.close(CLOSE_TIMEOUT_S)
