"""python-can's slcan host interface with the two hot paths made cheap, everything else inherited.

python-can 4.6's ``slcanBus`` reads one byte per system call (44 calls per 500-Hz IMU sample, plus an
``in_waiting`` ioctl each) and flushes (``tcdrain``) after every frame it writes, which waits for the
far end to take the bytes. Measured on this machine through a pty at 500 Hz: 70 % of a core and a
3-ms p99 frame-to-output latency, nearly all of it in those two paths. Here ``_read`` takes everything
waiting in one call and ``_write`` hands the line to the kernel without draining; parsing, commands,
bit rates and error handling stay python-can's. Selected with ``interface: slcan`` (``fast: false`` in
the CAN source options gives python-can's own class).

Lines are checked before python-can parses them: a frame line that is not well formed (a sign or a
non-hex digit in the id, a DLC beyond 8, data that does not match the DLC — python-can would raise, or
worse accept ``t-108…`` as id −16 for the log writer to choke on) is dropped and reported to
``on_malformed`` (the link counts it); the port stays open. A run of bytes with no terminator is cut
at ``MAX_LINE_BYTES``, so the buffer is bounded. A line that is neither a frame nor an adapter's response
(``Q…``, binary noise) is dropped and reported the same way.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from typing import Optional

import can
from can.interfaces.slcan import slcanBus

from imuedge.core.errors import TransportError

_TERMINATORS = (b"\r", b"\x07")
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
    missing = [name for name in ("_read", "_write") if not hasattr(slcanBus, name)]
    if not (TESTED_PYTHON_CAN[0] <= version < TESTED_PYTHON_CAN[1]) or missing:
        raise TransportError(
            f"the slcan speed-up (runtime/fast_slcan.py) relies on python-can's private slcanBus._read/_write, tested "
            f"on python-can {TESTED_PYTHON_CAN[0][0]}.{TESTED_PYTHON_CAN[0][1]} to before "
            f"{TESTED_PYTHON_CAN[1][0]}.{TESTED_PYTHON_CAN[1][1]}; this is {can.__version__}"
            + (f" (missing {missing})" if missing else "")
            + ". Install a tested python-can, or set `options: {fast: false}` in the CAN source to use python-can's own class")


_check_python_can()


class FastSlcanBus(slcanBus):
    on_malformed: Optional[Callable[[str], None]] = None  # set by the link: counts what was dropped

    def _read(self, timeout: Optional[float]) -> Optional[str]:
        port = self.serialPortOrig
        line = self._take_line()
        if line is not None:
            return line
        if timeout is not None and port.timeout != timeout:
            port.timeout = timeout
        first = port.read(1)  # blocks until a byte arrives or the timeout passes
        if not first:
            return None
        self._buffer.extend(first)
        waiting = port.in_waiting
        if waiting:
            self._buffer.extend(port.read(waiting))
        return self._take_line()

    def has_complete_line(self) -> bool:
        """Lines already read off the port (one read takes all that waits): the port may then not be readable."""
        return b"\r" in self._buffer or b"\x07" in self._buffer

    def _take_line(self) -> Optional[str]:
        """The next complete, well-formed line in the buffer, or None; malformed ones are dropped and reported."""
        while True:
            ends = [i for i in (self._buffer.find(t) for t in _TERMINATORS) if i >= 0]
            if not ends:
                if len(self._buffer) > MAX_LINE_BYTES:
                    self._malformed(self._buffer[:40].decode("ascii", "replace"))
                    self._buffer.clear()
                return None
            end = min(ends) + 1
            raw = bytes(self._buffer[:end])
            del self._buffer[:end]
            line = raw.decode("ascii", "replace")
            if (line[0] not in _FRAME_STARTS and line[0] not in _RESPONSE_STARTS) or (
                    line[0] in _FRAME_STARTS and not well_formed_frame_line(line)):
                self._malformed(line)
                continue
            return line

    def _malformed(self, line: str) -> None:
        if self.on_malformed is not None:
            self.on_malformed(line)

    def send_batch(self, messages, timeout: Optional[float]) -> None:
        """Classic data frames in one write (the outputs of one sample: one system call instead of three);
        anything else goes through python-can's ``send``."""
        port = self.serialPortOrig
        if timeout != port.write_timeout:
            port.write_timeout = timeout
        lines = []
        for m in messages:
            if m.is_remote_frame or m.is_fd:
                self.send(m, timeout)
                continue
            head = f"T{m.arbitration_id:08X}{m.dlc:d}" if m.is_extended_id else f"t{m.arbitration_id:03X}{m.dlc:d}"
            lines.append(head + m.data.hex().upper() + "\r")
        if lines:
            port.write("".join(lines).encode())

    def _write(self, string: str) -> None:
        self.serialPortOrig.write(string.encode() + self.LINE_TERMINATOR)
