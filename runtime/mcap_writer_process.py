"""The process that writes the run's MCAP (``log.mcap``): ``python -m imuedge.runtime.mcap_writer_process FD``.

mcap's writer is pure Python (≈ 15 µs a message here one at a time; ``core/mcap_batch.py`` adds a batch at once);
on a thread of the runtime it shared the GIL with the 500 Hz loop, and the loop missed deadlines while it
formatted (45 → 358 misses in 2 minutes). In a process of
its own it takes nothing from the loop but the pipe: ``runtime/mcap_stream.py`` starts it, hands it the MCAP
file already opened (fd ``FD``, so an unwritable path is an error at start-up), and writes frames to its stdin:

- ``H`` once, first: JSON ``{period_s, start_ns, row_width, columns: {name: [start, stop]}}``;
- ``R``: rows of the recorder's journal (little-endian float64, ``row_width`` per row);
- ``S``: JSON ``{stamp_ns, mode, counts}``, the loop's health;
- ``E``: the end; then stdin closes.

Each frame is a 1-byte kind and a little-endian uint32 length before its payload. End of input without ``E``
(the runtime was killed) still finishes the MCAP with what it got, so the file is complete either way.
SIGINT and SIGTERM are ignored: a Ctrl-C or a service stop reaches the whole process group, and this
process must outlive the runtime's last rows, not die before them. A write that fails (disk full) is one
line on stderr and exit status 2; the runtime sees the pipe close and counts a log_error.
"""

from __future__ import annotations

import json
import os
import sys
from typing import BinaryIO

import numpy as np

from imuedge.runtime.writer_child import END, frame, read_frame, step_aside  # noqa: F401 — frame: the format's, for callers

HEADER, ROWS, HEALTH = b"H", b"R", b"S"


class RowsToMcap:
    """Journal rows and health → the MCAP's channels (``core/mcap_log``'s runtime layout)."""

    def __init__(self, log, header: dict):
        self.log, self.period_s, self.start_ns = log, float(header["period_s"]), int(header["start_ns"])
        self.row_width = int(header["row_width"])
        self.columns = {k: slice(*v) for k, v in header["columns"].items()}

    def rows(self, payload: bytes) -> None:
        chunk = np.frombuffer(payload, "<f8").reshape(-1, self.row_width)
        c = {k: chunk[:, s] for k, s in self.columns.items()}
        index = c["sample_index"][:, 0]
        stamps = self.start_ns + np.round(index * self.period_s * 1e9).astype(np.int64)
        self.log.runtime_samples(stamps, index, c["gyr_in_rad_s"], c["acc_in_m_s2"], c["rate_out_rad_s"], c["quat_out"],
                                 c["position_out_m"], c["sent"][:, 0] > 0, c["fallback"][:, 0] > 0,
                                 c["filled_or_catch_up"][:, 0] > 0, np.nan_to_num(c["latency_s"][:, 0], nan=-1e-3))

    def health(self, payload: bytes) -> None:
        h = json.loads(payload)
        self.log.health(int(h["stamp_ns"]), str(h["mode"]), h["counts"])


def write_mcap(fd: int, stream: BinaryIO) -> None:
    from imuedge.core.mcap_log import McapLog

    first = read_frame(stream)
    if first is None or first[0] != HEADER:
        raise ValueError("no header frame: not started by the runtime's McapStream")
    with os.fdopen(fd, "wb") as out:
        log = McapLog(out)
        writer = RowsToMcap(log, json.loads(first[1]))
        try:
            while (item := read_frame(stream)) is not None and item[0] != END:
                (writer.rows if item[0] == ROWS else writer.health)(item[1])
        finally:
            log.close()


def main(argv: list[str]) -> int:
    step_aside()
    try:
        write_mcap(int(argv[0]), sys.stdin.buffer)
    except (OSError, ValueError, KeyError) as exc:
        print(f"imuedge mcap writer: {exc}", file=sys.stderr, flush=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
