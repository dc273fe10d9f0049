"""The process that writes the run's CAN log (``log.can_log``): ``python -m imuedge.runtime.can_log_writer_process``.

``runtime/can_log_stream.py`` starts it and writes frames to its stdin (``runtime/writer_child.py``'s framing):
``H`` once, first: JSON ``{path, rx_channel}``; ``F``: packed frame records (``can_log_stream.RECORD``); ``E``:
the end. Each record becomes the ``can.Message`` python-can's bus gave the pure-Python loop (or would have, for
a frame decoded in C), and python-can's writer for the path's suffix (``can.Logger``) writes it. The input's end
without ``E`` (the runtime was killed) still closes the log properly. A write that fails (disk full) is one line
on stderr and exit status 2; the runtime sees the pipe close and counts a log_error.
"""

from __future__ import annotations

import json
import sys
from typing import BinaryIO

from imuedge.runtime.can_log_stream import BITRATE_SWITCH, ERROR_STATE, EXTENDED, FD, HEADER, RECORD, REMOTE, RX
from imuedge.runtime.writer_child import END, read_frame, step_aside


def messages(payload: bytes, rx_channel):
    import can

    for timestamp, frame_id, dlc, flags, data in RECORD.iter_unpack(payload):
        remote = bool(flags & REMOTE)
        rx = bool(flags & RX)
        yield can.Message(timestamp=timestamp, arbitration_id=frame_id, is_extended_id=bool(flags & EXTENDED),
                          is_remote_frame=remote, is_fd=bool(flags & FD), bitrate_switch=bool(flags & BITRATE_SWITCH),
                          error_state_indicator=bool(flags & ERROR_STATE), dlc=dlc,
                          data=b"" if remote else data[:dlc], is_rx=rx, channel=rx_channel if rx else None)


def write_can_log(stream: BinaryIO) -> None:
    import can

    first = read_frame(stream)
    if first is None or first[0] != HEADER:
        raise ValueError("no header frame: not started by the runtime's CanLogStream")
    header = json.loads(first[1])
    logger = can.Logger(header["path"])
    try:
        while (item := read_frame(stream)) is not None and item[0] != END:
            for msg in messages(item[1], header["rx_channel"]):
                logger(msg)
    finally:
        logger.stop()


def main(argv: list[str]) -> int:
    import can

    step_aside()
    try:
        write_can_log(sys.stdin.buffer)
    except (OSError, ValueError, KeyError, can.CanError) as exc:
        print(f"imuedge CAN log writer: {exc}", file=sys.stderr, flush=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
