"""python-can's slcan host interface with the two hot paths made cheap, everything else inherited.

python-can 4.6's ``slcanBus`` reads one byte per system call (44 calls per 500-Hz IMU sample, plus an
``in_waiting`` ioctl each) and flushes (``tcdrain``) after every frame it writes, which waits for the
far end to take the bytes. Measured on this machine through a pty at 500 Hz: 70 % of a core and a
3-ms p99 frame-to-output latency, nearly all of it in those two paths. Here ``_read`` takes everything
waiting in one call and ``_write`` hands the line to the kernel without draining; parsing, commands,
bit rates and error handling stay python-can's. Selected with ``interface: slcan`` (``fast: false`` in
the CAN source options gives python-can's own class).
"""

from __future__ import annotations

from typing import Optional

from can.interfaces.slcan import slcanBus

_TERMINATORS = (b"\r", b"\x07")


class FastSlcanBus(slcanBus):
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

    def _take_line(self) -> Optional[str]:
        ends = [i for i in (self._buffer.find(t) for t in _TERMINATORS) if i >= 0]
        if not ends:
            return None
        end = min(ends) + 1
        line = self._buffer[:end].decode()
        del self._buffer[:end]
        return line

    def _write(self, string: str) -> None:
        self.serialPortOrig.write(string.encode() + self.LINE_TERMINATOR)
