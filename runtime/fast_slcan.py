"""python-can's slcan host interface with the two hot paths made cheap, everything else inherited.

python-can 4.6's ``slcanBus`` reads one byte per system call (44 calls per 500-Hz IMU sample, plus an
``in_waiting`` ioctl each) and flushes (``tcdrain``) after every frame it writes, which waits for the
far end to take the bytes. Measured on this machine through a pty at 500 Hz: 70 % of a core and a
3-ms p99 frame-to-output latency, nearly all of it in those two paths. Here ``_read`` takes everything
waiting in one ``os.read`` on the port's descriptor, classic data frames (every IMU frame) are parsed
straight from the checked line, the outputs of a sample go out in one ``os.write``, and ``_write`` hands
a command to the kernel without draining; remote and FD frames, commands, bit rates and error handling
stay python-can's (pyserial finishes a write the kernel only partly took, with its timeout). Selected
with ``interface: slcan`` (``fast: false`` in the CAN source options gives python-can's own class).

Lines are checked before python-can parses them: a frame line that is not well formed (a sign or a
non-hex digit in the id, a DLC beyond 8, data that does not match the DLC — python-can would raise, or
worse accept ``t-108…`` as id −16 for the log writer to choke on) is dropped and reported to
``on_malformed`` (the link counts it); the port stays open. A run of bytes with no terminator is cut
at ``MAX_LINE_BYTES``, so the buffer is bounded. A line that is neither a frame nor an adapter's response
(``Q…``, binary noise) is dropped and reported the same way.
"""

from __future__ import annotations

import os
import re
import select
import time
from collections.abc import Callable
from typing import Optional

import can
import serial
from can import Message
from can.interfaces.slcan import slcanBus

from imuedge.core.errors import TransportError
from imuedge.core.protocol.slcan_lines import slcan_data_line

READ_BYTES = 4096  # one read takes everything a 500-Hz loop finds waiting (a sample is ~50 bytes)
MAX_LINE_BYTES = 256  # the longest slcan line (CAN FD extended, 64 bytes) is 139 characters
_HEX = "[0-9A-Fa-f]"
_CLASSIC = re.compile(rf"(?:t{_HEX}{{3}}|[Tx]{_HEX}{{8}})([0-8])({_HEX}*)\r")  # x: CANDapter's T
_REMOTE = re.compile(rf"(?:r{_HEX}{{3}}|R{_HEX}{{8}})[0-8]\r")
_FD = re.compile(rf"(?:[db]{_HEX}{{3}}|[DB]{_HEX}{{8}})({_HEX})({_HEX}*)\r")
_FD_BYTES = (0, 1, 2, 3, 4, 5, 6, 7, 8, 12, 16, 20, 24, 32, 48, 64)
_FRAME_STARTS = frozenset("tTxrRdDbB")  # the first characters python-can parses as a frame
# What else an adapter answers: OK (bare CR), error (BEL), transmit acks, status flags, version, serial number.
# A line starting with anything else is noise on the link, counted like a malformed frame.
_RESPONSE_STARTS = frozenset("\r\x07zZFVvN")


def well_formed_frame_line(line: str) -> bool:
    """A received frame line python-can can parse into the frame it says (non-frame lines are not checked)."""
    m = _CLASSIC.fullmatch(line)
    if m:
        return len(m.group(2)) == 2 * int(m.group(1))
    if _REMOTE.fullmatch(line):
        return True
    m = _FD.fullmatch(line)
    return bool(m) and len(m.group(2)) == 2 * _FD_BYTES[int(m.group(1), 16)]
# The private members overridden or used below exist in these python-can releases (checked against 4.3–4.6's
# slcan.py); pyproject pins the same range. Outside it the speed-up refuses to load rather than misbehave.
TESTED_PYTHON_CAN = ((4, 3), (4, 7))  # [from, to)


def _check_python_can() -> None:
    version = tuple(int(x) for x in can.__version__.split(".")[:2] if x.isdigit())
    missing = [name for name in ("_read", "_write", "_recv_internal") if not hasattr(slcanBus, name)]
    if not (TESTED_PYTHON_CAN[0] <= version < TESTED_PYTHON_CAN[1]) or missing:
        raise TransportError(
            f"the slcan speed-up (runtime/fast_slcan.py) relies on python-can's private slcanBus._read/_write, tested "
            f"on python-can {TESTED_PYTHON_CAN[0][0]}.{TESTED_PYTHON_CAN[0][1]} to before "
            f"{TESTED_PYTHON_CAN[1][0]}.{TESTED_PYTHON_CAN[1][1]}; this is {can.__version__}"
            + (f" (missing {missing})" if missing else "")
            + ". Install a tested python-can, or set `options: {fast: false}` in the CAN source to use python-can's own class")


_check_python_can()


def _read_waiting(fd: int) -> bytes:
    """What waits on the descriptor, or b"" for nothing: a tty in raw mode with VMIN = 0 returns an empty read
    when nothing waits, with or without O_NONBLOCK (EAGAIN) — only ``select`` tells that from a hang-up."""
    try:
        return os.read(fd, READ_BYTES)
    except BlockingIOError:
        return b""


class FastSlcanBus(slcanBus):
    on_malformed: Optional[Callable[[str], None]] = None  # set by the link: counts what was dropped
    _nonblocking_fd: Optional[int] = None

    def _read(self, timeout: Optional[float]) -> Optional[str]:
        """The next line: from the buffer, else one ``os.read`` of all that waits on the descriptor, else one
        ``select`` for up to ``timeout`` and that read (pyserial's ``read`` adds a ``Timeout`` object, a one-byte
        read and an ``in_waiting`` ioctl)."""
        line = self._take_line()
        if line is not None:
            return line
        fd = self._fd
        chunk = _read_waiting(fd)
        if not chunk:
            if not select.select((fd,), (), (), timeout)[0]:
                return None
            chunk = _read_waiting(fd)
            if not chunk:  # readable yet empty: the far end hung up (pyserial raises the same; the link reconnects)
                raise serial.SerialException("device reports readiness to read but returned no data (disconnected?)")
        self._buffer.extend(chunk)
        return self._take_line()

    def _recv_internal(self, timeout: Optional[float]):
        """Classic data frames (every IMU frame) parsed here from the line already checked; any other line
        (remote, FD, an adapter's response) goes through python-can's parser unchanged."""
        line = self._queue.get_nowait() if self._queue.qsize() else self._read(timeout)
        if not line:
            return None, False
        start = line[0]
        if start == "t":
            dlc = ord(line[4]) - 48
            return Message(arbitration_id=int(line[1:4], 16), is_extended_id=False, timestamp=time.time(), dlc=dlc,
                           data=bytes.fromhex(line[5:5 + 2 * dlc])), False
        if start == "T" or start == "x":
            dlc = ord(line[9]) - 48
            return Message(arbitration_id=int(line[1:9], 16), is_extended_id=True, timestamp=time.time(), dlc=dlc,
                           data=bytes.fromhex(line[10:10 + 2 * dlc])), False
        self._queue.put_nowait(line)
        return super()._recv_internal(0)

    @property
    def _fd(self) -> int:
        fd = self.serialPortOrig.fd
        if fd != self._nonblocking_fd:  # once per opened port: pyserial opens O_NONBLOCK; make sure of it
            os.set_blocking(fd, False)
            self._nonblocking_fd = fd
        return fd

    def has_complete_line(self) -> bool:
        """Lines already read off the port (one read takes all that waits): the port may then not be readable."""
        return b"\r" in self._buffer or b"\x07" in self._buffer

    def _take_line(self) -> Optional[str]:
        """The next complete, well-formed line in the buffer, or None; malformed ones are dropped and reported."""
        buffer = self._buffer
        while True:
            end = buffer.find(b"\r")
            bell = buffer.find(b"\x07", 0, end if end >= 0 else len(buffer))  # an adapter's error answer
            if bell >= 0:
                end = bell
            if end < 0:
                if len(buffer) > MAX_LINE_BYTES:
                    self._malformed(buffer[:40].decode("ascii", "replace"))
                    buffer.clear()
                return None
            line = buffer[:end + 1].decode("ascii", "replace")
            del buffer[:end + 1]
            if (line[0] not in _FRAME_STARTS and line[0] not in _RESPONSE_STARTS) or (
                    line[0] in _FRAME_STARTS and not well_formed_frame_line(line)):
                self._malformed(line)
                continue
            return line

    def _malformed(self, line: str) -> None:
        if self.on_malformed is not None:
            self.on_malformed(line)

    def send_standard_frames(self, payloads, timeout: Optional[float]) -> None:
        """Classic standard-id data frames given as (id, data) pairs (``CanCodec.output_payloads``), in one write:
        the outputs of a sample cost one system call, and no ``can.Message`` is built per frame."""
        self.write_lines("".join([slcan_data_line(frame_id, data) for frame_id, data in payloads]).encode(), timeout)

    def write_lines(self, data: bytes, timeout: Optional[float]) -> None:
        """Whole lines to the adapter: one ``os.write`` when the kernel takes them all (the usual case); a
        write the kernel takes only part of, or none of, is finished by pyserial's, which waits up to
        ``timeout`` and raises ``SerialTimeoutException`` (the link counts tx_overflow) — never half a line."""
        try:
            written = os.write(self._fd, data)
        except BlockingIOError:
            written = 0
        if written < len(data):
            port = self.serialPortOrig
            if timeout != port.write_timeout:
                port.write_timeout = timeout
            port.write(data[written:])

    def _write(self, string: str) -> None:
        self.serialPortOrig.write(string.encode() + self.LINE_TERMINATOR)
