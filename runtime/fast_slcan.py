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

import can
from can.interfaces.slcan import slcanBus

from imuedge.core.errors import TransportError

_TERMINATORS = (b"\r", b"\x07")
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
