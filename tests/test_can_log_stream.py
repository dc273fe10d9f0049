"""The CAN log's writer process (``runtime/can_log_stream.py``, ``runtime/can_log_writer_process.py``): each frame
comes back from python-can's reader as the bus gave it, in every format it writes, and a runtime killed mid-run
still leaves a complete log."""

from __future__ import annotations

import json
import subprocess
import sys

import can
import pytest


def _frames():
    return [
        can.Message(timestamp=1000.0, arbitration_id=0x101, data=bytes(range(8)), is_extended_id=False),
        can.Message(timestamp=1000.001, arbitration_id=0x0CF02A80, data=b"\x7d" * 8, is_extended_id=True),
        can.Message(timestamp=1000.002, arbitration_id=0x118, is_remote_frame=True, dlc=8, is_extended_id=False),
        can.Message(timestamp=1000.003, arbitration_id=0x101, data=bytes(range(12)), is_fd=True, bitrate_switch=True,
                    is_extended_id=False),
        can.Message(timestamp=1000.004, arbitration_id=0x102, data=b"", is_extended_id=False),
    ]


def _fields(m):
    return (m.arbitration_id, m.is_extended_id, m.is_remote_frame, m.is_fd, m.bitrate_switch, m.dlc, bytes(m.data), m.is_rx)


@pytest.mark.parametrize("suffix", [".blf", ".asc", ".log", ".csv"])
def test_every_frame_comes_back_as_the_bus_gave_it(tmp_path, suffix):
    from imuedge.runtime.can_log_stream import CanLogStream

    path = tmp_path / f"frames{suffix}"
    stream = CanLogStream(path, rx_channel=None)
    received = _frames()
    for msg in received:
        stream.add_message(msg)
    stream.add_sent(1000.005, [(0x201, b"\x01\x02\x03\x04\x05\x06\x07\x08"), (0x202, b"\xff" * 8)])
    stream.close()
    assert stream.error is None and stream.dropped_frames == 0
    back = list(can.LogReader(path))
    assert len(back) == len(received) + 2
    if suffix in (".blf", ".asc"):  # the formats that keep every flag (canutils and CSV keep fewer)
        assert [_fields(m) for m in back[:len(received)]] == [_fields(m) for m in received]
        assert [m.is_rx for m in back[len(received):]] == [False, False]
    assert [m.arbitration_id for m in back] == [m.arbitration_id for m in received] + [0x201, 0x202]
    assert [bytes(m.data) for m in back[-2:]] == [b"\x01\x02\x03\x04\x05\x06\x07\x08", b"\xff" * 8]
    stamps = [m.timestamp for m in back]  # BLF and ASC count from the first frame
    assert stamps == sorted(stamps) and stamps[-1] - stamps[0] == pytest.approx(0.005, abs=1e-4)


def test_a_runtime_killed_mid_run_leaves_a_complete_log(tmp_path):
    """The runtime's end of the pipe closes without the end frame (and a batch cut short): the writer still closes
    the log with every whole batch it got."""
    from imuedge.core.python_command import python_module
    from imuedge.runtime.can_log_stream import HEADER, RECORD, RECORDS, RX
    from imuedge.runtime.writer_child import frame

    path = tmp_path / "cut.blf"
    child = subprocess.Popen(python_module("imuedge.runtime.can_log_writer_process"), stdin=subprocess.PIPE,
                             stderr=subprocess.PIPE)
    child.stdin.write(frame(HEADER, json.dumps({"path": str(path), "rx_channel": None}).encode()))
    records = b"".join(RECORD.pack(2000.0 + k * 0.002, 0x101 + k % 2, 8, RX, k.to_bytes(8, "little")) for k in range(700))
    child.stdin.write(frame(RECORDS, records[:500 * RECORD.size]) + frame(RECORDS, records[500 * RECORD.size:]))
    child.stdin.write(frame(RECORDS, records[:10 * RECORD.size])[:-7])  # cut mid-frame, as a killed process leaves it
    child.stdin.close()
    assert child.wait(timeout=30) == 0, child.stderr.read()
    back = list(can.LogReader(path))
    assert [int.from_bytes(m.data, "little") for m in back] == list(range(700))
    assert all(m.is_rx for m in back) and back[1].timestamp - back[0].timestamp == pytest.approx(0.002, abs=1e-5)


def test_an_unwritable_path_is_an_error_at_start(tmp_path):
    from imuedge.core.errors import ConfigError
    from imuedge.runtime.can_log_stream import CanLogStream

    (tmp_path / "ro").mkdir(mode=0o500)
    if sys.platform != "linux" or __import__("os").geteuid() == 0:
        target = tmp_path / "a_file"
        target.write_text("")
        path = target / "x.blf"  # a file where a directory is named: unwritable for root too
    else:
        path = tmp_path / "ro" / "x.blf"
    with pytest.raises(ConfigError, match="log.can_log: cannot write"):
        CanLogStream(path, rx_channel=None)
