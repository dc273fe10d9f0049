"""Every CAN frame in and out (``log.can_log``), written by python-can's log writer in a process of its own.

python-can's writers (BLF, ASC, canutils .log, CSV, MF4, TRC, SQLite) take a ``can.Message`` per frame and format
it in Python; at 500 Hz that is a few thousand messages a second the loop would pay for. So the loop only packs
each frame into a fixed 80-byte record (``RECORD``: timestamp, identifier, length, flags, data), in Python on the
pure-Python path or in C on the compiled one (``sample_path.c`` fills the same records), and hands the records
over in batches; ``runtime/can_log_writer_process.py`` turns them back into messages for python-can's writer.
The pipe, the bounded backlog and the failure rules are ``runtime/writer_child.py``'s: a writer that fails
(disk full) ends the log only, counted once as log_error; a runtime that is killed leaves a complete log of
what it had handed over (up to one batch, ≤ 0.1 s, is lost with it).

The path is opened here, before the run: an unwritable path is an error at start-up.
"""

from __future__ import annotations

import json
import os
import struct
from pathlib import Path

from imuedge.core.errors import ConfigError
from imuedge.runtime.writer_child import WriterChild, frame

RECORD = struct.Struct("<dIBB2x64s")  # must equal ie_log_record in runtime/native/sample_path.h
RX, EXTENDED, REMOTE, FD, BITRATE_SWITCH, ERROR_STATE = 1, 2, 4, 8, 16, 32
HEADER, RECORDS = b"H", b"F"
BATCH_FRAMES = 512  # the Python path's batch: ≈ 0.1 s of frames at 500 Hz (a health period hands it over sooner)
BACKLOG_BATCHES = 256  # batches waiting for the child before further ones are left out (counted)


def flags_of(msg) -> int:
    return ((RX if msg.is_rx else 0) | (EXTENDED if msg.is_extended_id else 0) | (REMOTE if msg.is_remote_frame else 0)
            | (FD if msg.is_fd else 0) | (BITRATE_SWITCH if msg.bitrate_switch else 0)
            | (ERROR_STATE if msg.error_state_indicator else 0))


class CanLogStream:
    def __init__(self, path: str | Path, rx_channel: str | None):
        """``rx_channel``: the channel python-can names on the frames it receives (None where the interface names
        none, as slcan); the frames sent carry none, as on the bus."""
        path = Path(path)
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            os.close(os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o644))
        except OSError as exc:
            raise ConfigError(f"log.can_log: cannot write {path} ({exc.strerror or exc})") from None
        header = {"path": str(path.absolute()), "rx_channel": rx_channel}  # a link stays one: its suffix names the format
        self._writer = WriterChild("log.can_log", "imuedge.runtime.can_log_writer_process", [],
                                   frame(HEADER, json.dumps(header).encode()), BACKLOG_BATCHES)
        self._pending = bytearray()
        self._pending_frames = 0

    @property
    def error(self) -> BaseException | None:
        return self._writer.error

    @property
    def dropped_frames(self) -> int:
        return self._writer.dropped

    @property
    def cpu_s(self) -> float | None:
        return self._writer.cpu_s

    # --- the loop's side ----------------------------------------------------------------------
    def add_message(self, msg) -> None:
        """A frame python-can made (one received): a remote frame's length is its DLC, a data frame's its data's."""
        data = bytes(msg.data)
        self._pending += RECORD.pack(msg.timestamp, msg.arbitration_id, msg.dlc if msg.is_remote_frame else len(data),
                                     flags_of(msg), data)
        self._count_pending(1)

    def add_sent(self, sent_s: float, payloads: list[tuple[int, bytes]]) -> None:
        """Our frames out (standard identifiers, classic CAN), stamped when they went."""
        for frame_id, data in payloads:
            self._pending += RECORD.pack(sent_s, frame_id, len(data), 0, data)
        self._count_pending(len(payloads))

    def add_records(self, records: bytes, dropped: int = 0) -> None:
        """Records already packed (the compiled path's), after what is pending; ``dropped``: frames that found the
        compiled path's log full."""
        self.flush()
        self._writer.dropped += dropped
        if records:
            self._writer.put(frame(RECORDS, records), len(records) // RECORD.size)

    def flush(self) -> None:
        if self._pending_frames:
            self._writer.put(frame(RECORDS, bytes(self._pending)), self._pending_frames)
            self._pending.clear()
            self._pending_frames = 0

    def _count_pending(self, n: int) -> None:
        self._pending_frames += n
        if self._pending_frames >= BATCH_FRAMES:
            self.flush()

    def keep_off_loop_cores(self) -> None:
        self._writer.keep_off_loop_cores()

    def close(self) -> None:
        self.flush()
        self._writer.close()

    def summary(self) -> dict:
        out = {"can_log_dropped_frames": self.dropped_frames}
        if self.cpu_s is not None:
            out["can_log_writer_cpu_s"] = self.cpu_s
        return out
